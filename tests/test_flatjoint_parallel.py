"""Many joints at once: restart, 1 vs 2 MPI ranks, strength scatter and energy of ``bond_style
flatjoint``.

The models live in ``tests/mpi_flatjoint_run.py`` (imported here for the serial runs, launched
with ``mpiexec -n 2`` for the parallel ones, so both execute the same deck):

- *specimen*: 336 discs (jittered hexagonal lattice, radii 0.8-1 mm, 933 joints, nr 2,
  sigma_b = 2 +/- 0.4 MPa, c_b = 4 +/- 0.8 MPa) pulled apart and sheared by its top and bottom
  rows, ``pair_style granular`` contacts, Cundall damping 0.7, dt = 1e-7 s. The first elements
  break near step 700; by step 900 52 have broken (24 joints fully), by step 1400 194.
- *strength*: 1000 isolated pairs, one joint each (nr 1), sigma_b = 1 +/- 0.3 MPa and
  c_b = 2 +/- 2 MPa (truncated at zero, i.e. at -1 sd), loaded in tension or in pure shear by a
  fixed increment per step; the break step of each joint brackets its drawn strength.

The MPI tests are marked ``mpi`` and run by default; they are skipped when mpiexec
(``<sys.prefix>/bin/mpiexec``) or mpi4py is missing, the whole module when the plugin is.
"""

from __future__ import annotations

import importlib.util
import math
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest
from scipy import stats

from fjcal import plugin_path
from fjcal.session import open_lammps

pytestmark = [
    pytest.mark.lammps,
    pytest.mark.requires_plugin,
]

HELPER_PATH = Path(__file__).resolve().with_name("mpi_flatjoint_run.py")
MPIEXEC = Path(sys.prefix) / "bin" / "mpiexec"
NPROCS = 2

STYLE_GLOBAL, STYLE_LOCAL = 0, 2
TYPE_VECTOR, TYPE_ARRAY = 1, 2


def _load_helper() -> ModuleType:
    spec = importlib.util.spec_from_file_location("mpi_flatjoint_run", HELPER_PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


H = _load_helper()


def _has_mpi4py() -> bool:
    return importlib.util.find_spec("mpi4py") is not None


_MPI_MARKS = (
    pytest.mark.mpi,
    pytest.mark.skipif(not MPIEXEC.is_file(), reason=f"mpiexec not found at {MPIEXEC}"),
    pytest.mark.skipif(not _has_mpi4py(), reason="mpi4py not installed"),
)


def needs_mpi(test: Any) -> Any:
    """Mark a test ``mpi`` and skip it without mpiexec or mpi4py."""
    for mark in _MPI_MARKS:
        test = mark(test)
    return test


def _serial_comm() -> Any:
    from mpi4py import MPI

    return MPI.COMM_WORLD


def _child_env(workdir: Path) -> dict[str, str]:
    """Environment of the mpiexec children: the same plugin as this process, and the repo root
    on PYTHONPATH only if ``import fjcal`` fails without it (source tree, no install)."""
    env = dict(os.environ)
    env["FJCAL_PLUGIN"] = str(plugin_path())
    probe = subprocess.run(
        [sys.executable, "-c", "import fjcal"],
        cwd=workdir,
        env=env,
        capture_output=True,
        check=False,
    )
    if probe.returncode != 0:
        import fjcal

        root = str(Path(fjcal.__file__).resolve().parents[1])
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    return env


def _mpirun(workdir: Path, *args: str) -> dict[str, np.ndarray]:
    """Run the helper under ``mpiexec -n 2`` and load the .npz it writes."""
    out = workdir / f"{args[0]}-np{NPROCS}.npz"
    cmd = [
        str(MPIEXEC),
        "-n",
        str(NPROCS),
        sys.executable,
        str(HELPER_PATH),
        args[0],
        str(out),
        *args[1:],
    ]
    proc = subprocess.run(
        cmd,
        cwd=workdir,
        env=_child_env(workdir),
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert proc.returncode == 0, f"{' '.join(cmd)} failed:\n{proc.stdout}\n{proc.stderr}"
    with np.load(out) as data:
        result = {key: data[key] for key in data.files}
    assert int(result["nprocs"]) == NPROCS
    return result


# ------------------------------------------------------------------------------------------------
# 1. restart
# ------------------------------------------------------------------------------------------------

RESTART_N = 900  # 52 cracks by then
RESTART_M = 500  # 142 more during the continuation


def test_restart_continues_exactly(tmp_path: Path) -> None:
    """A restart written past first cracking continues bit for bit like the uninterrupted run.

    Run A: the specimen runs N = 900 steps (52 elements broken), writes a restart file and
    continues M = 500 steps. Run B, a fresh instance: read_restart, ``pair_style granular`` and
    the non-restart settings re-issued (atom sorting off, comm_modify vel yes and cutoff,
    neighbor settings, the fixes with their IDs, so ``fix move`` resumes its trajectory, the
    computes), ``run 0``, ``run M``.
    Bond style, coefficients, seed and the whole joint state (reference distance, strengths,
    gap, rotation, shear displacement, element states and shear forces) come from the file.

    Proves: the history fix restores every joint (after ``run 0`` the crack-count vector equals
    run A's at step N, which would not hold if joints were re-installed: they would count as
    intact); and the restored state is complete and exact: positions, velocities, spins,
    forces, torques, the crack-count vector and the crack records (step, joint, element, mode,
    centroid) of the M continued steps are bitwise identical. Any lost or rounded history value
    (e.g. a shear force, the rotation theta_b) changes the trajectory and fails the test.
    """
    lattice = H.specimen_lattice()
    data = tmp_path / "specimen.data"
    H.write_data(data, lattice, margin=10 * H.SPACING)
    restart = tmp_path / "specimen.restart"
    comm = _serial_comm()

    with open_lammps() as lmp:
        lmp.commands_list(H.specimen_system(data, lattice) + H.specimen_settings())
        lmp.command(f"run {RESTART_N}")
        counts_n = np.array(lmp.numpy.extract_compute("cr", STYLE_GLOBAL, TYPE_VECTOR))
        lmp.command(f"write_restart {restart}")
        lmp.command(f"run {RESTART_M}")
        a = H.snapshot(lmp, comm)

    with open_lammps() as lmp:
        lmp.command(f"read_restart {restart}")
        # pair granular (LAMMPS 22 Jul 2025) neither stores its global cutoff in a restart file
        # nor initializes it in its constructor: re-issuing the style only resets it (the
        # coefficients stay), else the contact cutoff is whatever the heap held
        lmp.command("pair_style granular")
        lmp.commands_list(H.specimen_settings())
        lmp.command("run 0")
        counts_restart = np.array(lmp.numpy.extract_compute("cr", STYLE_GLOBAL, TYPE_VECTOR))
        lmp.command(f"run {RESTART_M}")
        b = H.snapshot(lmp, comm)

    n_joints = len(lattice.bonds)
    assert counts_n[3] == n_joints
    assert counts_n[1] + counts_n[2] > 0  # past first cracking at the restart point
    assert np.array_equal(counts_restart, counts_n)
    assert a["counts"][1] + a["counts"][2] > counts_n[1] + counts_n[2]  # cracks after it too
    assert np.array_equal(a["counts"], b["counts"])
    for key in ("x", "v", "omega", "f", "torque"):
        assert np.array_equal(a[key], b[key]), (key, float(np.max(np.abs(a[key] - b[key]))))
    # the crack list is not in the restart file: B lists the cracks since the restart
    later = a["cracks"][a["cracks"][:, 0] > RESTART_N]
    assert len(later) > 0
    assert np.array_equal(later, b["cracks"])


# ------------------------------------------------------------------------------------------------
# 2. one rank vs two
# ------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def specimen_runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    """The specimen after SPEC_STEPS steps on one rank (here) and on two (mpiexec)."""
    workdir = tmp_path_factory.mktemp("specimen")
    with open_lammps() as lmp:
        serial = H.run_specimen(lmp, _serial_comm(), workdir, H.SPEC_STEPS)
    parallel = _mpirun(workdir, "specimen", "--steps", str(H.SPEC_STEPS))
    return serial, parallel


@needs_mpi
def test_two_ranks_match_one(specimen_runs: tuple[dict, dict]) -> None:
    """The specimen on 1 and on 2 MPI ranks (side by side), 900 steps: 52 elements broken.

    Decomposition: both ranks own atoms (168 each), 47 joints join atoms owned by different
    ranks, 3 of the broken elements are in such joints, and both ranks record cracks (22 and
    30); half the joints are stored by their higher-ID atom. So the comparison covers ghost
    partners on either side of a joint, the reverse communication of their forces and torques
    and the per-rank crack lists.

    With two ranks only the order in which forces are summed changes (ghost contributions are
    added in the reverse communication): last-bit differences. The joint force k_n (d - d_0)
    is the small difference of two ~2 mm distances, so once a position differs in its last bit
    (after ~300 steps) the relative force difference is ulp(d)/(d - d_0) ~ 1e-12; after cracking
    the dynamics amplify it ~10x per 100 steps. Measured (relative force difference): 1e-15 at
    step 100, 4e-11 at 500, 6e-10 at 700, 3e-8 at 900, 3e-7 at 1000. At step 900: positions
    differ by 2.8e-14 m (7e-13 of the 40 mm specimen height), crack centroids by 4e-15 m,
    velocities, forces, spins and torques by 7e-8, 3e-8, 2e-7 and 2e-7 of their maxima.
    Asserted: crack counts identical; crack records identical in step, joint, element and mode
    (no threshold decision differs); positions and crack centroids within 1e-9 of the specimen
    height; velocities, spins, forces and torques within 1e-4 of their maxima (a joint missing
    its ghost partner's velocity or force, or computed twice, gives O(1) differences).
    """
    s, p = specimen_runs
    n_atoms = len(s["id"])
    assert np.array_equal(s["id"], np.arange(1, n_atoms + 1))
    assert np.array_equal(p["id"], s["id"])

    assert len(p["owned"]) == NPROCS and np.all(p["owned"] > 0)
    assert int(p["owned"].sum()) == n_atoms
    assert int(p["cross"].sum()) > 0  # joints across the processor boundary
    assert np.all(p["cracks_per_rank"] > 0)
    owner = p["rank"]
    ids = p["cracks"][:, 1:3].astype(np.int64) - 1
    assert np.sum(owner[ids[:, 0]] != owner[ids[:, 1]]) > 0  # cracked joints across it too

    assert s["counts"][1] + s["counts"][2] > 0
    assert np.array_equal(s["counts"], p["counts"])
    sc, pc = s["cracks"], p["cracks"]
    assert len(sc) == int(s["counts"][1] + s["counts"][2])
    assert np.array_equal(sc[:, :5], pc[:, :5])

    height = float(np.ptp(s["x"][:, 1]))
    assert np.max(np.abs(s["x"] - p["x"])) <= 1e-9 * height
    assert np.max(np.abs(sc[:, 5:] - pc[:, 5:])) <= 1e-9 * height
    for key in ("v", "omega", "f", "torque"):
        scale = float(np.max(np.abs(s[key])))
        assert np.max(np.abs(s[key] - p[key])) <= 1e-4 * scale, key


# ------------------------------------------------------------------------------------------------
# 3. strength scatter
# ------------------------------------------------------------------------------------------------

SEED_A, SEED_B = 8127, 30011


def _serial_strength(workdir: Path, seed: int, mode: str) -> np.ndarray:
    with open_lammps() as lmp:
        snap = H.run_strength(lmp, _serial_comm(), workdir, seed, mode)
    return H.break_steps(snap["cracks"], mode)


@pytest.fixture(scope="module")
def strength_serial(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[int, str], np.ndarray]:
    workdir = tmp_path_factory.mktemp("strength")
    return {
        (seed, mode): _serial_strength(workdir, seed, mode)
        for seed in (SEED_A, SEED_B)
        for mode in H.STR_MODES
    }


def _truncated(mode: str) -> Any:
    mean, sd = (H.STR_TEN, H.STR_TEN_SD) if mode == "tension" else (H.STR_COH, H.STR_COH_SD)
    return stats.truncnorm(-mean / sd, np.inf, loc=mean, scale=sd)


@pytest.mark.parametrize("seed", [SEED_A, SEED_B])
@pytest.mark.parametrize("mode", ["tension", "shear"])
def test_strengths_follow_truncated_normal(strength_serial: dict, seed: int, mode: str) -> None:
    """The drawn strengths of 1000 joints are a sample of the normal distribution truncated at
    zero: mean ``ten`` / ``coh``, sd ``ten_sd`` / ``coh_sd``, negative draws redrawn.

    Each strength is known to one load step (1/360 sd in tension, 1/500 sd in shear: the
    midpoint of the bracket is used, its error is negligible here). Expected, from the
    truncated normal (scipy.stats.truncnorm): tension mean 1.0005 MPa, sd 0.2992 MPa; shear
    (truncated at -1 sd) mean = mu + sd phi(1)/Phi(1) = 2.5752 MPa, sd 0.7935 * 2 MPa = 1.5871 MPa.
    Asserted: sample mean within 4 standard errors, sample sd within 5 of its standard errors
    (from the truncated normal's kurtosis), Kolmogorov-Smirnov p > 1e-3, and no joint weaker than
    zero: at most 5 joints break at the first step (truncation expects 0.6 in shear, 0 in
    tension; a clipped or negative draw would break 16 % of the shear joints there).
    Measured, seed 8127: tension mean 1.0027 MPa (+0.2 SE), sd 0.2923 MPa, KS p 0.89; shear
    mean 2.590 MPa (+0.3 SE), sd 1.561 MPa, KS p 0.58, one joint below 4 kPa. Seed 30011:
    tension 1.0087 MPa (+0.9 SE), sd 0.2976 MPa, KS p 0.45; shear 2.563 MPa (-0.3 SE),
    sd 1.584 MPa, KS p 0.55.
    """
    steps = strength_serial[seed, mode]
    lower, upper = H.strength_bounds(steps, mode)
    assert int(np.sum(steps == 1)) <= 5
    values = 0.5 * (lower + upper)
    dist = _truncated(mode)
    n = len(values)
    mean, var, _, kurt = (float(m) for m in dist.stats(moments="mvsk"))
    sd = math.sqrt(var)
    assert abs(values.mean() - mean) <= 4.0 * sd / math.sqrt(n)
    se_sd = sd * math.sqrt((kurt + 2.0) / (4.0 * n))  # var(s^2) ~ sd^4 (kurt_excess + 2) / n
    assert abs(values.std(ddof=1) - sd) <= 5.0 * se_sd
    assert stats.kstest(values, dist.cdf).pvalue > 1e-3


def test_strengths_reproducible_and_seeded(strength_serial: dict, tmp_path: Path) -> None:
    """Same seed, same strengths; another seed, other strengths; sigma_b and c_b independent.

    A fresh instance with seed 8127 breaks every joint at the same step in tension. With seed
    30011 the break steps of the same joints (same atom IDs) are a fresh sample: fewer than 5 %
    of them coincide (chance: about 1 in 1300 per joint for bins of 1/360 sd; measured 0.2 % in
    tension, 0 in shear) and the correlation with seed 8127 is below 0.15 in magnitude (standard
    error 0.03; measured 0.010 and 0.005). The tensile strength and the cohesion of one joint
    come from separate streams: their correlation over the 1000 joints is below 0.15 too
    (measured -0.019 and -0.020).
    """
    again = _serial_strength(tmp_path, SEED_A, "tension")
    assert np.array_equal(again, strength_serial[SEED_A, "tension"])
    for mode in H.STR_MODES:
        a, b = strength_serial[SEED_A, mode], strength_serial[SEED_B, mode]
        assert np.mean(a == b) < 0.05, mode
        assert abs(np.corrcoef(a, b)[0, 1]) < 0.15, mode
    for seed in (SEED_A, SEED_B):
        ten, coh = strength_serial[seed, "tension"], strength_serial[seed, "shear"]
        assert abs(np.corrcoef(ten, coh)[0, 1]) < 0.15, seed


@needs_mpi
def test_strengths_independent_of_ranks(strength_serial: dict, tmp_path: Path) -> None:
    """The same 1000 joints on 2 MPI ranks (seed 8127) break at exactly the same steps, in
    tension and in shear, as on one rank: the draw depends on the seed, the atom IDs and the
    bond type only. Both ranks own pairs and record cracks."""
    p = _mpirun(tmp_path, "strength", "--seed", str(SEED_A))
    for mode in H.STR_MODES:
        assert len(p[f"{mode}_owned"]) == NPROCS and np.all(p[f"{mode}_owned"] > 0)
        assert np.all(p[f"{mode}_cracks_per_rank"] > 0)
        steps = H.break_steps(p[f"{mode}_cracks"], mode)
        assert np.array_equal(steps, strength_serial[SEED_A, mode]), mode


# ------------------------------------------------------------------------------------------------
# 4. energy
# ------------------------------------------------------------------------------------------------

E_EMOD, E_KRATIO, E_RMUL = 3.0e9, 1.5, 1.0
E_TIME = 2.0e-4  # s: 7 periods of the slowest elastic mode
E_DT = 1.0e-7


def _joint_stiffness(lattice: Any) -> tuple[np.ndarray, ...]:
    """Per joint: axial k_n 2R t, shear k_s 2R t, bending k_n t (2R)^3/12 (t = 1 m)."""
    r = lattice.radius
    i, j = lattice.bonds[:, 0] - 1, lattice.bonds[:, 1] - 1
    kn = E_EMOD / (r[i] + r[j])
    width = 2.0 * E_RMUL * np.minimum(r[i], r[j])
    return kn * width, kn / E_KRATIO * width, kn * width**3 / 12.0


def _omega_max(lattice: Any) -> float:
    """Highest angular frequency of the linearised joint network (x, y, rotation per disc):
    g_s = n.(u_j - u_i), u_s = t.(u_j - u_i) - r_j th_j - r_i th_i, theta_b = th_j - th_i."""
    n = lattice.n_atoms
    k_ax, k_sh, k_be = _joint_stiffness(lattice)
    r = lattice.radius
    stiff = np.zeros((3 * n, 3 * n))
    for k, (a, b) in enumerate(lattice.bonds):
        i, j = a - 1, b - 1
        d = lattice.xy[j] - lattice.xy[i]
        dist = float(np.hypot(*d))
        nx, ny = d / dist
        gap = dist - r[i] - r[j]
        ri, rj = r[i] + gap / 2, r[j] + gap / 2
        for coef, rows in (
            (k_ax[k], {3 * j: nx, 3 * j + 1: ny, 3 * i: -nx, 3 * i + 1: -ny}),
            (
                k_sh[k],
                {
                    3 * j: -ny,
                    3 * j + 1: nx,
                    3 * i: ny,
                    3 * i + 1: -nx,
                    3 * j + 2: -rj,
                    3 * i + 2: -ri,
                },
            ),
            (k_be[k], {3 * j + 2: 1.0, 3 * i + 2: -1.0}),
        ):
            vec = np.zeros(3 * n)
            for idx, c in rows.items():
                vec[idx] += c
            stiff += coef * np.outer(vec, vec)
    mass = H.DENSITY * math.pi * r**2
    inertia = np.repeat(mass, 3)
    inertia[2::3] = 0.5 * mass * r**2
    scale = 1.0 / np.sqrt(inertia)
    return math.sqrt(float(np.linalg.eigvalsh(scale[:, None] * stiff * scale[None, :]).max()))


def _energies(lmp: Any, lattice: Any) -> tuple[float, float, float, float]:
    """Kinetic energy and the axial, bending and shear elastic energies of the joints, J."""
    n = lmp.extract_global("nlocal")
    order = np.argsort(np.array(lmp.numpy.extract_atom("id")[:n]))

    def atom(name: str) -> np.ndarray:
        return np.array(lmp.numpy.extract_atom(name)[:n], dtype=float)[order]

    x, v, w, m, r = atom("x"), atom("v"), atom("omega"), atom("rmass"), atom("radius")
    kinetic = 0.5 * np.sum(m * (v[:, 0] ** 2 + v[:, 1] ** 2)) + 0.5 * np.sum(
        0.5 * m * r**2 * w[:, 2] ** 2
    )  # disc inertia m r^2 / 2 (fix nve/sphere disc)
    rows = np.atleast_2d(np.asarray(lmp.numpy.extract_compute("bl", STYLE_LOCAL, TYPE_ARRAY)))
    pairs = np.atleast_2d(np.asarray(lmp.numpy.extract_compute("pl", STYLE_LOCAL, TYPE_ARRAY)))
    pairs = pairs.astype(np.int64) - 1
    # bond/local and property/local list the joints in the same order: check it by distance
    dist = np.hypot(*(x[pairs[:, 1], :2] - x[pairs[:, 0], :2]).T)
    assert np.allclose(dist, rows[:, 0], rtol=1e-12, atol=0.0)
    ri, rj = r[pairs[:, 0]], r[pairs[:, 1]]
    kn = E_EMOD / (ri + rj)
    width = 2.0 * E_RMUL * np.minimum(ri, rj)
    gs, theta, us = rows[:, 1], rows[:, 2], rows[:, 3]
    axial = float(np.sum(0.5 * kn * width * gs**2))
    bending = float(np.sum(0.5 * kn * width**3 / 12.0 * theta**2))
    shear = float(np.sum(0.5 * kn / E_KRATIO * width * us**2))
    return float(kinetic), axial, bending, shear


def _energy_history(data: Path, lattice: Any, dt: float) -> np.ndarray:
    nsteps = int(round(E_TIME / dt))
    chunk = nsteps // 100
    with open_lammps() as lmp:
        lmp.commands_list(
            [
                "dimension 2",
                "units si",
                "atom_style bpm/sphere",
                "boundary f f p",
                "newton on",
                "comm_modify vel yes",
                f"read_data {data}",
                f"set type 1 density/disc {H.DENSITY!r}",
                "special_bonds lj 0 1 1 coul 0 1 1",
                "pair_style zero 0.003",
                "pair_coeff * *",
                "bond_style flatjoint nr 3 seed 5",
                (
                    f"bond_coeff 1 emod {E_EMOD!r} kratio {E_KRATIO!r} ten 1e12 coh 1e12 fa 30 "
                    f"fric 0.5 rmul {E_RMUL!r}"
                ),
                "fix integrate all nve/sphere disc",
                "fix planar all enforce2d",
                f"timestep {dt!r}",
                "compute bl all bond/local dist b5 b6 b7",
                "compute pl all property/local batom1 batom2",
                "compute cr all flatjoint/cracks",
                "thermo 0",
            ]
        )
        rng = np.random.default_rng(5)
        for tag in range(1, lattice.n_atoms + 1):
            vx, vy = rng.normal(0.0, 0.05, 2)
            spin = rng.normal(0.0, 50.0)
            lmp.command(
                f"set atom {tag} vx {float(vx)!r} vy {float(vy)!r} omega 0 0 {float(spin)!r}"
            )
        lmp.command("run 0")
        history = [_energies(lmp, lattice)]
        for _ in range(nsteps // chunk):
            lmp.command(f"run {chunk}")
            history.append(_energies(lmp, lattice))
        counts = lmp.numpy.extract_compute("cr", STYLE_GLOBAL, TYPE_VECTOR)
        assert counts[0] == 3 * len(lattice.bonds)  # nothing broke
    return np.array(history)


def test_energy_is_conserved(tmp_path: Path) -> None:
    """64 free discs, 161 joints (nr 3), random velocities (0.05 m/s) and spins (50 rad/s), no
    damping, strengths huge: kinetic energy (translation + m r^2/2 omega^2) plus the elastic
    energy of the joints computed here from b5..b7 of compute bond/local,
    sum k_n 2R t g_s^2/2 + k_n t (2R)^3/12 theta_b^2/2 + k_s 2R t u_s^2/2, is conserved.

    Velocity Verlet exactly conserves a shadow energy of a linear system; for a mode of angular
    frequency w the on-step energy differs from it by at most (w dt)^2/4 of the mode energy,
    so |E(t) - E(0)| <= (w_max dt)^2/4 E(0), with w_max the highest frequency of the
    linearised joint network (computed here: 3.07e6 rad/s, so w_max dt = 0.31 and the bound is
    2.3 %). Asserted: the bound at dt = 1e-7 s, and second order: halving dt divides the largest
    deviation (sampled at the same times) by 4 +/- 0.6 (the next-order term is (w dt)^2 ~ 0.1
    relative). The elastic energy reaches 60 % of the total, the axial, bending and shear terms
    31, 8 and 24 %, so an energy term the bond does not store (or stores with another
    stiffness: a bending moment 5 % too stiff fails) leaves a dt-independent error, and a
    non-conservative force law (a torque or a shear increment with the wrong lever arm fails)
    an error that does not scale as dt^2. Measured: 3.4e-3 at dt = 1e-7 s, 8.6e-4 at 5e-8 s
    (ratio 3.9).
    """
    lattice = H.hex_lattice(8, 8, seed=99)
    data = tmp_path / "cluster.data"
    H.write_data(data, lattice, margin=10 * H.SPACING)
    w_max = _omega_max(lattice)
    deviation = {}
    for dt in (E_DT, E_DT / 2):
        history = _energy_history(data, lattice, dt)
        total = history.sum(axis=1)
        e0 = total[0]
        assert history[0, 1:].sum() == 0.0  # joints start stress-free
        for term in (1, 2, 3):
            assert history[:, term].max() > 0.03 * e0
        assert history[:, 1:].sum(axis=1).max() > 0.5 * e0
        deviation[dt] = float(np.max(np.abs(total - e0)) / e0)
    assert deviation[E_DT] <= (w_max * E_DT) ** 2 / 4.0
    assert deviation[E_DT] / deviation[E_DT / 2] == pytest.approx(4.0, abs=0.6)
