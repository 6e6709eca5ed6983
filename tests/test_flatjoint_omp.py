"""``bond_style flatjoint/omp``: the OpenMP variant gives bitwise the results of ``flatjoint``.

The specimen of ``tests/mpi_flatjoint_run.py`` (336 discs, 933 joints, pulled and sheared, 52
elements broken by step 900) runs with ``bond_style flatjoint`` and with ``flatjoint/omp`` on 1,
2 and 3 OpenMP threads (``package omp N``), and through ``suffix omp``. flatjoint/omp computes
each joint exactly as flatjoint does, on the threads, then sums the joint forces into each atom in
the order flatjoint adds them and records cracks and virial in that order: positions,
velocities, spins, forces, torques, the crack-count vector, the crack records in their recorded
order, the global virial and the per-atom virial are asserted bitwise equal.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fjcal.session import open_lammps

pytestmark = [
    pytest.mark.lammps,
    pytest.mark.requires_plugin,
]

HELPER_PATH = Path(__file__).resolve().with_name("mpi_flatjoint_run.py")
STYLE_GLOBAL, STYLE_ATOM, STYLE_LOCAL = 0, 1, 2
TYPE_VECTOR, TYPE_ARRAY = 1, 2
STEPS = 900


def _load_helper() -> Any:
    spec = importlib.util.spec_from_file_location("mpi_flatjoint_run", HELPER_PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


H = _load_helper()


def _run(workdir: Path, threads: int | None, suffix: bool = False) -> dict[str, np.ndarray]:
    """The specimen after STEPS steps; threads None: bond_style flatjoint, else flatjoint/omp on
    that many threads (by name, or by ``suffix omp`` with ``suffix``)."""
    lattice = H.specimen_lattice()
    data = workdir / "specimen.data"
    H.write_data(data, lattice, margin=10 * H.SPACING)
    cmds = H.specimen_system(data, lattice) + H.specimen_settings()
    if threads is not None:
        cmds.insert(0, f"package omp {threads}")
        if suffix:
            # LAMMPS's nve/sphere/omp has no disc option: keep the integrator unsuffixed
            cmds.insert(1, "suffix omp")
            k = next(n for n, c in enumerate(cmds) if c.startswith("fix integrate"))
            cmds[k : k + 1] = ["suffix off", cmds[k], "suffix on"]
        else:
            cmds = [c.replace("bond_style flatjoint ", "bond_style flatjoint/omp ") for c in cmds]
    cmds += [
        "compute p all pressure NULL bond",
        "compute sa all stress/atom NULL bond",
        "thermo_style custom step c_cr[1] c_cr[2] c_cr[3] c_p[1] c_p[2] c_p[4]",
        "thermo 300",
        f"run {STEPS}",
    ]
    with open_lammps() as lmp:
        lmp.commands_list(cmds)
        from mpi4py import MPI

        out = H.snapshot(lmp, MPI.COMM_WORLD)
        out["recorded"] = np.array(lmp.numpy.extract_compute("cr", STYLE_LOCAL, TYPE_ARRAY)).copy()
        out["virial"] = np.array(lmp.numpy.extract_compute("p", STYLE_GLOBAL, TYPE_VECTOR)).copy()
        ids = np.array(lmp.numpy.extract_atom("id"))
        stress = np.array(lmp.numpy.extract_compute("sa", STYLE_ATOM, TYPE_ARRAY))
        out["stress_atom"] = stress[np.argsort(ids)].copy()
    return out


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    return _run(tmp_path_factory.mktemp("serial"), None)


@pytest.mark.parametrize("threads", [1, 2, 3])
def test_omp_equals_serial_bitwise(serial: dict, threads: int, tmp_path: Path) -> None:
    omp = _run(tmp_path, threads)
    assert serial["counts"][1] + serial["counts"][2] > 0  # past first cracking
    assert len(serial["recorded"]) == serial["counts"][1] + serial["counts"][2]
    assert np.any(serial["virial"] != 0.0) and np.any(serial["stress_atom"] != 0.0)
    for key in ("x", "v", "omega", "f", "torque", "counts", "recorded", "virial", "stress_atom"):
        assert np.array_equal(serial[key], omp[key]), key


def test_suffix_omp_selects_flatjoint_omp(serial: dict, tmp_path: Path) -> None:
    """``suffix omp`` turns ``bond_style flatjoint`` into flatjoint/omp (the data file names the
    style in use) with the same results; the integrator is defined with the suffix off (see the
    next test)."""
    omp = _run(tmp_path, 2, suffix=True)
    for key in ("x", "v", "f", "torque", "recorded"):
        assert np.array_equal(serial[key], omp[key]), key
    lattice = H.specimen_lattice()
    data = tmp_path / "specimen.data"
    H.write_data(data, lattice, margin=10 * H.SPACING)
    written = tmp_path / "written.data"
    with open_lammps() as lmp:
        lmp.commands_list(
            [
                "package omp 2",
                "suffix omp",
                *H.specimen_system(data, lattice),
                "comm_modify vel yes",
                f"write_data {written}",
            ]
        )
    assert "Bond Coeffs # flatjoint/omp" in written.read_text()


def test_nve_sphere_omp_is_refused(tmp_path: Path) -> None:
    """LAMMPS's fix nve/sphere/omp ignores the disc keyword (it integrates every particle as a
    sphere, I = 0.4 m r^2): the inertia probe catches it and says how to avoid it."""
    lattice = H.specimen_lattice()
    data = tmp_path / "specimen.data"
    H.write_data(data, lattice, margin=10 * H.SPACING)
    cmds = ["package omp 1", "suffix omp", *H.specimen_system(data, lattice)]
    cmds += [*H.specimen_settings(), "run 0"]
    with open_lammps() as lmp, pytest.raises(Exception) as info:
        lmp.commands_list(cmds)
    message = str(info.value)
    assert "fix integrate (nve/sphere/omp) integrates the discs as spheres" in message
    assert "define it as nve/sphere disc with the suffix off" in message
