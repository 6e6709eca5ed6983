"""Grain scaling that converges for every seed, ends early on hopeless inputs, and refuses a
packing too large for the particle limit before anything runs (issue 9).

Seeds 102, 121 and 144 of ``inputs/rewan-quick.yaml`` at R = 10 failed before: near sigma0
(mean overlaps ~1e-4 of a diameter) the frictionless pack rearranged, and the root finder kept
bracketing with states of the collapsed arrangement (102: the pack came apart and ran
400 000-step equilibrations with free grains; 121: the same after a step up; 144: the stress
fell as the radii grew, bisection converged onto a stale end at 65 kPa). Every property is
re-measured here from the saved files.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fjcal.config import CaseError, Packing, load_case

REPO = Path(__file__).resolve().parents[1]
QUICK = REPO / "inputs" / "rewan-quick.yaml"
SMALL = Packing(width=0.02, height=0.04, resolution=10)
# discs of the rewan-quick cloud at R = 10 (worked in test_estimate_packing_worked_example)
N_QUICK_R10 = 0.92 * 54 * 108 / (math.pi / 4 * 30.24)


# --------------------------------------------------------------------------------------------
# Size estimate and refusal (no LAMMPS)


def test_estimate_packing_worked_example() -> None:
    from fjcal.specimen import estimate_packing

    # rewan-quick, R = 10: D_avg = 0.054/10, D_min = 2 D_avg/3 = 3.6 mm, D_max = 7.2 mm;
    # E[D^2] = (3.6^2 + 3.6 7.2 + 7.2^2)/3 mm^2 = 30.24 mm^2;
    # n = 0.92 * 54 * 108 mm^2 / (pi/4 * 30.24 mm^2) = 5365.44 / 23.750 = 225.9
    packing = load_case(QUICK).packing
    assert N_QUICK_R10 == pytest.approx(225.91, abs=0.01)
    assert estimate_packing(packing).n_particles == 226
    # the count grows as R^2 and (1 - n_c)
    assert estimate_packing(replace(packing, resolution=20)).n_particles == round(N_QUICK_R10 * 4)
    n_c = estimate_packing(replace(packing, cloud_porosity=0.46)).n_particles
    assert n_c == round(N_QUICK_R10 * 0.54 / 0.92)


@pytest.mark.parametrize(
    ("resolution", "d_ratio", "cloud_porosity"),
    [
        (10, 2.0, 0.08),
        (20, 2.0, 0.08),
        (15, 1.0, 0.2),
        (12, 4.0, 0.05),
    ],
)
def test_estimate_packing_matches_the_cloud(
    resolution: int, d_ratio: float, cloud_porosity: float
) -> None:
    from fjcal.specimen import estimate_packing
    from fjcal.specimen.packing import _make_cloud

    packing = replace(SMALL, resolution=resolution, d_ratio=d_ratio, cloud_porosity=cloud_porosity)
    counts = [len(_make_cloud(packing, np.random.default_rng(s))[1]) for s in range(20)]
    # sampling scatter of the count: relative sd of D^2 over sqrt(n), a few per cent
    assert np.mean(counts) == pytest.approx(estimate_packing(packing).n_particles, rel=0.02)


def test_check_packing_size_refuses_past_the_limit() -> None:
    from fjcal.specimen import (
        MAX_PARTICLES,
        PackingInputError,
        SpecimenError,
        check_packing_size,
        estimate_packing,
    )

    packing = load_case(QUICK).packing
    # 225.91 (R / 10)^2 <= 50 000 up to R = 148
    assert check_packing_size(replace(packing, resolution=148)).n_particles == 49_483
    with pytest.raises(PackingInputError) as info:
        check_packing_size(replace(packing, resolution=149))
    err = info.value
    assert isinstance(err, CaseError) and isinstance(err, SpecimenError)
    assert err.key == "packing.resolution"
    text = str(err)
    assert "\n" not in text
    assert text.startswith("packing.resolution = 149: about 5.02e+04 discs")
    assert f"above the limit of {MAX_PARTICLES} discs" in text
    assert "must be <= 148 (discs across the width)" in text
    assert "0.054 m x 0.108 m vessel" in text
    memory = estimate_packing(replace(packing, resolution=149)).memory
    assert f"about {memory / 1e9:.2g} GB of memory" in text
    # the user raises the limit
    big = replace(packing, resolution=400)
    assert check_packing_size(big, 400_000).n_particles == round(N_QUICK_R10 * 1600)
    # a height in mm instead of m shows in the message's vessel
    with pytest.raises(PackingInputError, match=r"0\.054 m x 108 m vessel"):
        check_packing_size(replace(packing, height=108.0))


def test_estimate_memory_grows_with_the_count() -> None:
    from fjcal.specimen import estimate_packing

    packing = load_case(QUICK).packing
    small, large = (estimate_packing(replace(packing, resolution=r)) for r in (20, 160))
    # linear in the count, within the measured 133 MB (R = 20) and 489 MB (R = 160) + 10 %
    per_disc = (large.memory - small.memory) / (large.n_particles - small.n_particles)
    assert small.memory == pytest.approx(133e6, rel=0.1)
    assert large.memory == pytest.approx(489e6, rel=0.1)
    assert per_disc > 0.0


def test_cli_pack_refuses_a_large_packing(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    from fjcal import specimen
    from fjcal.cli import build_parser, main

    out = tmp_path / "spec"
    assert main(["pack", str(QUICK), "--out", str(out), "--resolution", "400"]) == 2
    assert not out.exists()
    lines = [r.getMessage() for r in caplog.records if r.levelname == "ERROR"]
    assert len(lines) == 1 and lines[0].startswith("bad input: packing.resolution = 400: about")
    assert "--max-particles" in lines[0]
    # --max-particles reaches pack(); the help quotes the default
    seen = {}

    def fake_pack(packing, out_dir, *, seed, micro=None, max_particles):
        seen["max_particles"] = max_particles
        raise specimen.PackingInputError("stop here", key="packing.resolution")

    monkeypatch.setattr(specimen, "pack", fake_pack)
    args = ["pack", str(QUICK), "--out", str(out), "--resolution", "400"]
    assert main([*args, "--max-particles", "400000"]) == 2
    assert seen["max_particles"] == 400_000
    assert main(args) == 2
    assert seen["max_particles"] == specimen.MAX_PARTICLES
    pack_help = build_parser()._subparsers._group_actions[0].choices["pack"].format_help()
    assert f"MAX_PARTICLES = {specimen.MAX_PARTICLES};" in " ".join(pack_help.split())


def test_cli_calibrate_refuses_a_large_packing_before_writing(tmp_path: Path) -> None:
    from fjcal.cli import main

    out = tmp_path / "run"
    assert main(["calibrate", str(QUICK), "--out", str(out), "--resolution", "400"]) == 2
    assert not out.exists()


def test_hopeless_messages_name_the_key() -> None:
    from fjcal.specimen import PackingError, PackingInputError
    from fjcal.specimen.driver import _Mechanics
    from fjcal.specimen.packing import _ARATIO_LIMIT, _EQ_STEP_LIMIT, _hopeless_error

    mech = _Mechanics(0.09, 0.1, 5e-3, 0.0, 1.0, 1, 1, np.zeros((0, 2), np.int64), (0.0,) * 4)
    err = _hopeless_error(replace(SMALL, sigma0=0.1), mech, 4, 0, 17)
    assert isinstance(err, PackingInputError) and err.key == "packing.sigma0"
    assert str(err).startswith("packing.sigma0 = 0.1: grain scaling stopped after 17 iterations")
    assert "sigma0 / pack_modulus = 1e-10" in str(err)
    err = _hopeless_error(SMALL, mech, 1, 3, 9)
    assert type(err) is PackingError
    assert str(err) == (
        f"grain scaling stopped after 9 iterations: no static equilibrium (aratio 0.005 > "
        f"{_ARATIO_LIMIT}) within {_EQ_STEP_LIMIT} steps, 3 times in a row, at sigma_m = "
        "0.095 Pa (packing.sigma0 = 100000.0 Pa)"
    )


# --------------------------------------------------------------------------------------------
# The root finder's bookkeeping (no LAMMPS)


def test_same_arrangement_drops_contradicted_states() -> None:
    from fjcal.specimen.packing import _same_arrangement

    slope = 1e9  # Pa per unit ln(scale), affine bound
    # a consistent descent: every secant positive and below 3 x 1e9
    descent = [(0.0, 5e6), (-2e-3, 2e6), (-3e-3, 6e5), (-3.4e-3, 2e5)]
    assert _same_arrangement(descent, slope, 1e3) == descent
    # seed 144: the radii grew by 1.5e-5 and the stress fell 122 -> 86 kPa: the older states
    # belong to a collapsed arrangement (they would bracket the target at the wrong size)
    fell = [(0.0, 5.1e5), (-6.7e-4, 1.22e5), (-7.1e-4, 8.58e4), (-6.95e-4, 5.26e4)]
    assert _same_arrangement(fell, slope, 1e3) == fell[-1:]
    # within the noise (tol sigma0 = 1 kPa) the same size may read a little lower
    assert len(_same_arrangement([(0.0, 1.01e5), (0.0, 1.002e5)], slope, 1e3)) == 2
    assert _same_arrangement([(0.0, 1.03e5), (0.0, 1.01e5)], slope, 1e3) == [(0.0, 1.01e5)]
    # seed 102 after regrowth: 146.7 kPa and 1.4 kPa 5e-6 apart is 20 x the affine rate
    steep = [(-5.92e-2, 0.0), (-5.9491e-2, 1.467e5), (-5.9496e-2, 1.4e3)]
    assert _same_arrangement(steep, slope, 1e3) == steep[-1:]


def test_next_log_scale_regrows_a_pack_that_came_apart() -> None:
    from fjcal.specimen.driver import _Mechanics
    from fjcal.specimen.packing import _MAX_LOG_STEP, _REGROWTH_FACTOR, _next_log_scale

    empty = _Mechanics(0.0, 0.0, math.inf, 0.0, 0.0, 0, 0, np.zeros((0, 2), np.int64), (0.0,) * 4)
    growth = 1e-4
    c, how = _next_log_scale([(-0.06, 0.0)], empty, 1e5, 1.0, growth)
    assert how == "growth" and c == pytest.approx(-0.06 + growth, rel=1e-12)
    history = [(-0.06, 0.0), (-0.06 + 1e-4, 10.0), (-0.06 + 5e-4, 0.0)]
    c, how = _next_log_scale(history, empty, 1e5, 1.0, growth)
    assert c == pytest.approx(-0.06 + 5e-4 + growth * _REGROWTH_FACTOR**2, rel=1e-12)
    c, _ = _next_log_scale([(0.0, 0.0)] * 12, empty, 1e5, 1.0, growth)
    assert c == pytest.approx(_MAX_LOG_STEP, rel=1e-12)


# --------------------------------------------------------------------------------------------
# Packing in LAMMPS


def _wall_stress(data_file: Path, packing: Packing) -> float:
    """Mean wall stress of a saved state, Pa, from the disc overlaps with the four walls."""
    from fjcal.specimen import read_data_file

    data = read_data_file(data_file)
    x, r = data["x"], data["r"]
    kw = 2.0 * packing.pack_modulus  # wall kn = 2 E_pack t, t = 1 m
    w, h = packing.width, packing.height
    push = [
        np.clip(r - d, 0.0, None).sum() * kw for d in (x[:, 0], w - x[:, 0], x[:, 1], h - x[:, 1])
    ]
    return 0.5 * (0.5 * (push[0] + push[1]) / h + 0.5 * (push[2] + push[3]) / w)


@pytest.mark.lammps
@pytest.mark.parametrize("seed", [102, 121, 144, 0, 1, 2, 3])
def test_pack_converges_for_every_seed(seed: int, tmp_path: Path, templates: None) -> None:
    from fjcal.specimen import pack

    packing = load_case(QUICK).packing
    spec = pack(packing, tmp_path / "s", seed=seed)
    sigma = _wall_stress(spec.vessel_data, packing)
    assert abs(sigma - packing.sigma0) <= packing.sigma0_tol * packing.sigma0
    assert sigma == pytest.approx(spec.sigma_m, rel=1e-9)
    assert spec.info["aratio"] <= 2e-3
    assert abs(spec.bcn - packing.bcn) <= packing.nr / spec.n_particles + 1e-12
    assert 0.15 <= spec.porosity <= 0.22
    assert spec.iterations < 20


@pytest.mark.lammps
def test_pack_refuses_a_loose_cloud_at_once(tmp_path: Path, templates: None) -> None:
    from fjcal.specimen import PackingInputError, pack

    with pytest.raises(PackingInputError) as info:
        pack(replace(SMALL, cloud_porosity=0.49), tmp_path / "loose", seed=1)
    text = str(info.value)
    assert info.value.key == "packing.cloud_porosity" and "\n" not in text
    assert text.startswith(
        "packing.cloud_porosity = 0.49: the calmed cloud is loose (its grains cover 5"
    )
    assert "must be well below the porosity of a jammed pack (dimensionless;" in text


@pytest.mark.lammps
def test_pack_ends_early_when_sigma0_is_at_jamming(tmp_path: Path, templates: None) -> None:
    from fjcal.specimen import PackingInputError, pack
    from fjcal.specimen.packing import _MAX_ITERATIONS

    with pytest.raises(PackingInputError) as info:
        pack(replace(SMALL, resolution=6, sigma0=0.1), tmp_path / "s0", seed=1)
    text = str(info.value)
    assert info.value.key == "packing.sigma0" and "\n" not in text
    iterations = int(text.split("stopped after ")[1].split(maxsplit=1)[0])
    assert iterations < _MAX_ITERATIONS
    assert "sigma0 / pack_modulus = 1e-10" in text
