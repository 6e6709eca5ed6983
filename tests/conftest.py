"""Shared pytest set-up: the ``requires_plugin`` and ``ovito`` markers and the ``templates``
and ``fake_specimen`` fixtures.

A test (or a module, through ``pytestmark``) marked ``@pytest.mark.requires_plugin`` needs the
compiled FLATJOINT plugin (``fjcal.plugin_path()``; ``FJCAL_PLUGIN`` points at a build) and is
skipped when it is not found. The ``lammps`` and ``mpi`` markers (pyproject.toml) say what a
test runs, for selection (``-m "not lammps and not mpi"`` is the fast lane); they skip nothing.
The packing tests (test_specimen.py, test_pack_robustness.py) take ``templates``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from fjcal.session import has_plugin

REPO = Path(__file__).resolve().parents[1]

PLUGIN_MISSING = "FLATJOINT plugin not built (set FJCAL_PLUGIN)"


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "requires_plugin: needs the compiled FLATJOINT plugin (skipped without it)"
    )
    config.addinivalue_line(
        "markers",
        "ovito: opt-in, needs the ovito module (a 116 MB wheel, not a dependency); "
        "runs only with FJCAL_TEST_OVITO=1",
    )


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("FJCAL_TEST_OVITO") != "1":
        opt_in = pytest.mark.skip(reason="opt-in: set FJCAL_TEST_OVITO=1 (and pip install ovito)")
        for item in items:
            if item.get_closest_marker("ovito") is not None:
                item.add_marker(opt_in)
    if has_plugin():
        return
    skip = pytest.mark.skip(reason=PLUGIN_MISSING)
    for item in items:
        if item.get_closest_marker("requires_plugin") is not None:
            item.add_marker(skip)


def _fake_specimen(folder: Path, seed: int = 11) -> Path:
    """A specimen directory that ``load_specimen`` accepts (four discs; never run)."""
    from fjcal.config import Packing
    from fjcal.specimen.files import (
        FREE_FILE,
        SPECIMEN_FILE,
        VESSEL_FILE,
        JointSet,
        Walls,
        write_data_file,
    )

    folder.mkdir(parents=True)
    packing = Packing(width=0.016, height=0.032, resolution=8, bcn=None)
    x = np.array([[0.004, 0.008], [0.012, 0.008], [0.004, 0.024], [0.012, 0.024]])
    r = np.full(4, 0.0039)
    joints = JointSet(
        pairs=np.array([[0, 1], [0, 2]]),
        types=np.array([1, 1]),
        gaps=np.zeros(2),
        installation_gap=0.0,
    )
    box = ((-0.008, 0.024), (-0.008, 0.040), (-0.5, 0.5))
    for name in (VESSEL_FILE, FREE_FILE):
        write_data_file(folder / name, x, r, 2650.0, box, joints)
    info = {
        "porosity": 0.2,
        "bcn": 4.0,
        "joint_coordination": 1.0,
        "n_particles": 4,
        "n_joints": 2,
        "seed": seed,
        "gap_ratio_used": 0.0,
        "walls": Walls(0.0, 0.016, 0.0, 0.032).to_dict(),
        "packing": packing.to_dict(),
        "sigma_m": 1e5,
        "iterations": 1,
        "relaxed": False,
        "micro": None,
        "files": {"vessel": VESSEL_FILE, "free": FREE_FILE},
    }
    (folder / SPECIMEN_FILE).write_text(json.dumps(info))
    return folder


@pytest.fixture(scope="session")
def fake_specimen() -> Callable[..., Path]:
    """``fake_specimen(folder, seed=11)`` writes a specimen directory that
    :func:`fjcal.specimen.load_specimen` accepts (four discs, R = 8 packing; for input checks,
    never for a run)."""
    return _fake_specimen


@pytest.fixture(scope="module")
def templates() -> Iterator[None]:
    """Point fjcal at the source tree's deck templates when the installed package lacks them."""
    from fjcal.lammps_input import template_dir

    with pytest.MonkeyPatch.context() as mp:
        try:
            template_dir("pack.lmp.j2")
        except FileNotFoundError:
            mp.setenv("FJCAL_TEMPLATES", str(REPO / "inputs" / "templates"))
        yield
