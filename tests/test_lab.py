"""Tests of fjcal.lab (deck rendering, measurement, results) and fjcal.plots.

Pure tests use a small jittered hex-lattice specimen written here (no LAMMPS). The LAMMPS tests
pack a ~225-disc specimen once with fjcal.specimen.pack and run the real decks with the
FLATJOINT plugin at a fast loading rate (step_strain 1e-6, 90x the paper's); they are skipped
when the plugin is missing. Expected values are worked out by hand or analytically, or are
physical directions (E doubles when every stiffness doubles; softer shear lowers E and raises nu;
sigma_t tracks the bond tensile strength).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fjcal import measure
from fjcal.config import Loading, Micro, Packing
from fjcal.lab import (
    LabError,
    TensionResult,
    TriaxialResult,
    TriaxialStageResult,
    UCSResult,
    deck_context,
    fit_triaxial,
    lab_timestep,
    measure_tension,
    measure_triaxial_stage,
    measure_ucs,
    read_status,
    read_timeseries,
    render_deck,
    render_template,
    run_tension,
    run_triaxial,
    run_triaxial_stage,
    run_ucs,
    triaxial_sigma3,
)
from fjcal.specimen import (
    BOND_BONDED,
    Specimen,
    bond_coordination,
    install_joints,
    load_specimen,
    write_data_file,
)

FAST = Loading(step_strain=1.0e-6, sample_every=50, triaxial_post_peak_drop=0.2)
MICRO = Micro()  # Rewan Table 5 values


# --------------------------------------------------------------------------------------------
# specimens


def lattice_specimen(out: Path, nx: int = 10, d: float = 0.002, seed: int = 7) -> Specimen:
    """A jittered hex lattice of discs in a W x 2W vessel, joints by fjcal.specimen (no LAMMPS)."""
    rng = np.random.default_rng(seed)
    width = nx * d
    height = 2.0 * width
    ny = int((height - d) / (math.sqrt(3) / 2 * d)) + 1
    dy = (height - d) / (ny - 1)
    rows = [
        ((i + 0.5 + 0.5 * (j % 2)) * d, 0.5 * d + j * dy, i, j)
        for j in range(ny)
        for i in range(nx - (j % 2))
    ]
    a = np.array(rows)
    x = a[:, :2] + rng.uniform(-0.04, 0.04, (len(a), 2)) * d
    r = rng.uniform(0.40, 0.50, len(a)) * d
    col, row = a[:, 2].astype(int), a[:, 3].astype(int)
    x[row == 0, 1] = r[row == 0]
    x[row == ny - 1, 1] = height - r[row == ny - 1]
    first, last = col == 0, col == nx - 1 - (row % 2)
    x[first, 0] = r[first]
    x[last, 0] = width - r[last]
    packing = Packing(width=width, height=height, resolution=nx, d_ratio=1.25, bcn=10.0)
    joints = install_joints(x, r, packing, rng)
    out.mkdir(parents=True, exist_ok=True)
    box = ((-0.5 * width, 1.5 * width), (-0.25 * height, 1.25 * height), (-0.5, 0.5))
    write_data_file(out / "vessel.data", x, r, packing.density, box, joints)
    write_data_file(out / "free.data", x, r, packing.density, box, joints)
    n = len(r)
    info = {
        "porosity": 1.0 - float(np.sum(math.pi * r**2)) / (width * height),
        "bcn": bond_coordination(joints.count(BOND_BONDED), n, packing.nr),
        "joint_coordination": 2.0 * joints.n_joints / n,
        "n_particles": n,
        "n_joints": joints.n_joints,
        "seed": seed,
        "gap_ratio_used": joints.installation_gap / packing.d_avg,
        "walls": {"xlo": 0.0, "xhi": width, "ylo": 0.0, "yhi": height},
        "packing": packing.to_dict(),
        "sigma_m": 0.0,
        "iterations": 0,
        "relaxed": False,
        "files": {"vessel": "vessel.data", "free": "free.data"},
    }
    (out / "specimen.json").write_text(json.dumps(info), encoding="utf-8")
    return load_specimen(out)


@pytest.fixture(scope="module")
def lattice(tmp_path_factory: pytest.TempPathFactory) -> Specimen:
    return lattice_specimen(tmp_path_factory.mktemp("lattice"))


@pytest.fixture(scope="module")
def packed(tmp_path_factory: pytest.TempPathFactory) -> Specimen:
    """A grain-scaled specimen of ~225 discs (20 x 40 mm, R = 10), unrelaxed."""
    from fjcal.specimen import pack

    return pack(
        Packing(width=0.02, height=0.04, resolution=10), tmp_path_factory.mktemp("pack"), seed=3
    )


@pytest.fixture(scope="module")
def ucs_base(packed: Specimen, tmp_path_factory: pytest.TempPathFactory) -> UCSResult:
    """UCS at kratio 1.5 (the reference of the stiffness tests)."""
    return run_ucs(packed, MICRO.replace(kratio=1.5), FAST, tmp_path_factory.mktemp("ucs_base"))


def _deck_number(deck: str, name: str) -> float:
    match = re.search(rf"^variable\s+{name}\s+equal\s+(\S+)", deck, flags=re.MULTILINE)
    assert match, f"variable {name} not in the deck"
    return float(match.group(1))


# --------------------------------------------------------------------------------------------
# rendering (no LAMMPS)


PARAMS = {"ucs": {}, "tension": {}, "triaxial": {"sigma3": 2.0e6}}


@pytest.mark.parametrize("test", ["ucs", "tension", "triaxial"])
def test_deck_renders_with_every_variable(lattice: Specimen, tmp_path: Path, test: str) -> None:
    out = tmp_path / "run"
    deck = render_deck(
        test, lattice, MICRO, FAST, out, plugin="/opt/fj/flatjointplugin.so", **PARAMS[test]
    )
    assert not out.exists(), "render_deck must not write anything"
    assert "{{" not in deck and "{%" not in deck
    assert "read_data       ${data_file}" in deck
    state = lattice.free_data if test == "tension" else lattice.vessel_data
    assert f"variable        data_file index {state}" in deck
    assert "plugin          load /opt/fj/flatjointplugin.so" in deck
    assert f"bond_style      flatjoint nr {lattice.packing.nr} seed " in deck
    assert "special_bonds   lj 0 1 1 coul 0 1 1" in deck
    assert "label           fjcal_load" in deck and "jump            SELF fjcal_load" in deck
    assert "timeseries.csv" in deck and "status.yaml" in deck
    # damping after every force-adding fix (doc/formulation.md Sect. 2.2)
    fixes = re.findall(r"^fix\s+(\S+)\s+\S+\s+(\S+)", deck, flags=re.MULTILINE)
    styles = [style for _, style in fixes]
    damping = styles.index("damping/cundall")
    assert all(i < damping for i, s in enumerate(styles) if s == "flatjoint/wall")
    # nothing evaluated every step: no controller, ave/time or region walls
    assert not {"controller", "ave/time", "wall/gran/region"} & set(styles)
    # every run but the first set-up is a `pre no` chunk without the timer breakdown
    assert "post yes" not in deck and "pre no post no" in deck
    # numbers worked out by hand from Eqs 4-5
    ts = lab_timestep(lattice, MICRO, FAST)
    assert _deck_number(deck, "dt") == pytest.approx(FAST.timestep_factor * ts.t_crit, rel=1e-15)
    rate = FAST.step_strain / ts.t_crit
    assert _deck_number(deck, "rate") == pytest.approx(rate, rel=1e-15)
    assert _deck_number(deck, "vload") == pytest.approx(
        0.5 * rate * lattice.walls.height, rel=1e-15
    )
    assert _deck_number(deck, "vlimit") == pytest.approx(
        20 * 0.5 * rate * lattice.walls.height, rel=1e-15
    )
    assert _deck_number(deck, "wall_kn") == pytest.approx(2 * 1.15 * MICRO.emod, rel=1e-15)
    wall_kn = "${wall_kn}"
    if test == "ucs":
        w0 = lattice.walls.width
        assert (
            f"fix             top all flatjoint/wall yhi {lattice.walls.yhi!r} {wall_kn} "
            "length ${W0}"
        ) in deck
        assert "fix_modify      top servo ${seat} ${vlimit}" in deck
        assert "fix_modify      bottom move -${vload} ${ramp_steps}" in deck
        assert _deck_number(deck, "W0") == pytest.approx(w0, rel=1e-15)
    if test == "triaxial":
        assert (
            f"fix             left all flatjoint/wall xlo {lattice.walls.xlo!r} {wall_kn} "
            "length top bottom"
        ) in deck
        assert (
            f"fix             top all flatjoint/wall yhi {lattice.walls.yhi!r} {wall_kn} "
            "length right left"
        ) in deck
        assert "fix_modify      left servo ${sigma3} ${vlimit}" in deck
        assert "fix_modify      top move -${vload} ${ramp_steps}" in deck
        assert _deck_number(deck, "sigma3") == 2.0e6
        assert _deck_number(deck, "settle_tol") == pytest.approx(0.01 * 2.0e6)


@pytest.mark.parametrize("test", ["ucs", "tension", "triaxial"])
def test_deck_fails_on_any_missing_variable(lattice: Specimen, tmp_path: Path, test: str) -> None:
    context = deck_context(test, lattice, MICRO, FAST, tmp_path, **PARAMS[test])
    render_template(test, context)
    for key in context:
        partial = {k: v for k, v in context.items() if k != key}
        with pytest.raises(LabError, match=re.escape(key)):
            render_template(test, partial)


def test_bad_parameters_are_rejected(lattice: Specimen, tmp_path: Path) -> None:
    with pytest.raises(LabError, match="bogus"):
        render_deck("ucs", lattice, MICRO, FAST, tmp_path, bogus=1)
    with pytest.raises(LabError, match=r"region_fraction = 1\.5"):
        render_deck("ucs", lattice, MICRO, FAST, tmp_path, region_fraction=1.5)
    with pytest.raises(LabError, match="sigma3: required"):
        render_deck("triaxial", lattice, MICRO, FAST, tmp_path)
    with pytest.raises(LabError, match="sigma3 = -1"):
        render_deck("triaxial", lattice, MICRO, FAST, tmp_path, sigma3=-1.0)
    with pytest.raises(LabError, match="test = 'brazil'"):
        render_deck("brazil", lattice, MICRO, FAST, tmp_path)


def test_timing_parameter_prints_the_timer_breakdown(lattice: Specimen, tmp_path: Path) -> None:
    for test in ("ucs", "tension", "triaxial"):
        deck = render_deck(test, lattice, MICRO, FAST, tmp_path, timing=1, **PARAMS[test])
        assert "pre no post yes" in deck and "pre no post no" not in deck
    with pytest.raises(LabError, match="timing = 2"):
        render_deck("ucs", lattice, MICRO, FAST, tmp_path, timing=2)


def test_gauge_and_grips_geometry(lattice: Specimen, tmp_path: Path) -> None:
    w, h = lattice.walls.width, lattice.walls.height
    ctx = deck_context(
        "tension", lattice, MICRO, FAST, tmp_path, grip_fraction=0.1, region_fraction=0.8
    )
    assert float(ctx["grip_thickness"]) == pytest.approx(0.1 * h)
    assert float(ctx["gauge"]["height"]) == pytest.approx(0.8 * (h - 0.2 * h))
    assert float(ctx["gauge"]["width"]) == pytest.approx(0.8 * w)
    assert float(ctx["gauge"]["area"]) == pytest.approx(0.64 * w * 0.8 * h)
    assert ctx["relax_steps"] % FAST.sample_every == 0
    ucs = deck_context("ucs", lattice, MICRO, FAST, tmp_path)
    assert float(ucs["gauge"]["height"]) == pytest.approx(0.8 * h)
    assert ucs["ramp_steps"] % FAST.sample_every == 0 and ucs["settle_max_steps"] > 0


# --------------------------------------------------------------------------------------------
# measurement and results (no LAMMPS)


def _linear_ucs_series(n: int = 201, e_mod: float = 8e9, nu: float = 0.25, peak: float = 20e6):
    """Linear rise to the peak at sample 150, then a drop; strains compression positive."""
    ea = np.linspace(0.0, 1.0, n) * (peak / e_mod) * (n - 1) / 150
    sa = e_mod * ea + 1.0e5
    sa[151:] = peak + 1.0e5 - 2e11 * (ea[151:] - ea[150])
    el = -nu * ea
    ct = np.floor(np.linspace(0, 40, n))
    cs = np.floor(np.linspace(0, 8, n))
    return {
        "axial_stress": sa,
        "axial_strain": ea,
        "axial_strain_region": ea,
        "lateral_strain": el,
        "volumetric_strain": ea + el,
        "cracks_tensile": ct,
        "cracks_shear": cs,
    }


def test_measure_ucs_on_a_linear_curve() -> None:
    s = _linear_ucs_series()
    v = measure_ucs(s)
    assert v["E"] == pytest.approx(8e9, rel=1e-9)
    assert v["E_secant"] == pytest.approx(8e9, rel=1e-9)
    assert v["E_tangent"] == pytest.approx(8e9, rel=1e-9)
    assert v["nu"] == pytest.approx(0.25, rel=1e-9)
    assert v["nu_tangent"] == pytest.approx(0.25, rel=1e-9)
    assert v["sigma_c"] == pytest.approx(20e6 + 1e5)
    assert v["cracks_tensile"] == int(np.floor(40 * 150 / 200))
    assert v["cracks_shear"] == int(np.floor(8 * 150 / 200))
    assert v["shear_crack_share"] == pytest.approx(6 / (30 + 6))
    assert math.isnan(v["sigma_cd"])  # volumetric strain still compacting at the peak


def test_measure_ucs_crack_initiation_from_the_lateral_strain_response() -> None:
    """sigma_ci is the end of the linear lateral-strain response (Nicksiar & Martin 2012): on a
    lateral strain that is linear (nu 0.25) to sample 180, steeper to 320 (nu 0.75, cracking) and
    dilating after (nu 1.75, volumetric reversal: sigma_cd) sigma_ci is the stress at sample 180.
    A one-sample blip of the lateral strain at 10 % of the peak (a disc meeting a platen) fires
    the first-event detector (sigma_ci_ratio) there but does not move sigma_ci."""
    n, k_ci, k_cd, k_blip = 401, 180, 320, 40
    ea = np.linspace(0.0, 2.5e-3, n)
    sa = 1.0e5 + 8e9 * ea  # peak at the last sample
    slope = np.where(np.arange(n - 1) < k_ci, 0.25, np.where(np.arange(n - 1) < k_cd, 0.75, 1.75))
    el = np.concatenate([[0.0], -np.cumsum(slope * np.diff(ea))])
    el[k_blip] += 0.01 * (ea[1] - ea[0])
    s = {
        "axial_stress": sa,
        "axial_strain": ea,
        "axial_strain_region": ea,
        "lateral_strain": el,
        "volumetric_strain": ea + el,
        "cracks_tensile": np.zeros(n),
        "cracks_shear": np.zeros(n),
    }
    v = measure_ucs(s)
    assert sa[k_cd - 1] < v["sigma_cd"] < sa[k_cd]
    assert v["sigma_ci"] == pytest.approx(sa[k_ci], rel=1e-12)
    assert v["sigma_ci_ratio"] == pytest.approx(sa[k_blip], rel=1e-12)
    assert math.isnan(
        measure_ucs({**s, "lateral_strain": -0.25 * ea, "volumetric_strain": 0.75 * ea})["sigma_ci"]
    )  # no sigma_cd


def test_measure_tension_and_stage() -> None:
    st = np.array([0.0, 1e6, 2e6, 3e6, 2.5e6, 1e6])
    s = {
        "axial_stress": st,
        "axial_strain": np.arange(6) * 1e-4,
        "cracks_tensile": np.array([0, 0, 1, 5, 9, 20.0]),
        "cracks_shear": np.zeros(6),
    }
    v = measure_tension(s)
    assert v["sigma_t"] == 3e6 and v["peak_strain"] == pytest.approx(3e-4)
    assert v["cracks_tensile"] == 5 and v["cracks_tensile_end"] == 20
    with pytest.raises(ValueError, match="no tension"):
        measure_tension({**s, "axial_stress": -st})
    q = np.array([0.0, 10e6, 30e6, 25e6])
    stage = measure_triaxial_stage(
        {
            "deviator_stress": q,
            "axial_stress": q + 2e6,
            "lateral_stress": np.full(4, 2.01e6),
            "axial_strain": np.arange(4) * 1e-3,
            "servo_deviation": np.array([0.001, 0.004, 0.002, 0.03]),
            "cracks_tensile": np.array([0, 3, 7, 9.0]),
            "cracks_shear": np.array([0, 0, 2, 5.0]),
        }
    )
    assert stage["sigma1"] == 32e6 and stage["deviator"] == 30e6
    assert stage["servo_max_deviation"] == 0.004 and stage["servo_max_deviation_end"] == 0.03
    assert stage["servo_mean_deviation"] == pytest.approx((0.001 + 0.004 + 0.002) / 3)
    assert stage["servo_within_tolerance"] == 1.0  # all of 0.001, 0.004, 0.002 <= 1 %
    assert math.isnan(stage["servo_max_deviation_mean"])  # no interval-mean column
    stage = measure_triaxial_stage(
        {
            "deviator_stress": q,
            "axial_stress": q + 2e6,
            "lateral_stress": np.full(4, 2.01e6),
            "axial_strain": np.arange(4) * 1e-3,
            "servo_deviation": np.array([0.001, 0.04, 0.002, 0.03]),
            "servo_deviation_mean": np.array([0.5, 0.008, 0.003, 0.2]),
            "cracks_tensile": np.zeros(4),
            "cracks_shear": np.zeros(4),
        },
        tolerance=0.01,
    )
    assert stage["servo_within_tolerance"] == pytest.approx(2 / 3)
    assert stage["servo_max_deviation_mean"] == 0.008  # sample 0 (no interval) and post-peak out


def test_fit_triaxial_recovers_hoek_brown() -> None:
    sci, m_i = 30e6, 12.0
    s3 = np.array([0.0, 2.5e6, 5e6, 7.5e6])
    s1 = s3 + sci * np.sqrt(m_i * s3 / sci + 1.0)
    fit = fit_triaxial(s3, s1, 7.5e6)
    assert fit["m_i"] == pytest.approx(m_i, rel=1e-9)
    assert fit["sigma_ci_hb"] == pytest.approx(sci, rel=1e-9)
    # Hoek, Carranza-Torres & Corkum (2002) by hand, s = 1, a = 0.5
    base = 1.0 + m_i * 7.5e6 / sci
    t = 6 * 0.5 * m_i * base**-0.5
    phi = math.degrees(math.asin(t / (2 * 1.5 * 2.5 + t)))
    assert fit["phi"] == pytest.approx(phi, rel=1e-12)
    # Mohr-Coulomb line through the same points: slope from least squares by hand
    k = np.polyfit(s3, s1, 1)[0]
    assert fit["phi_mc"] == pytest.approx(math.degrees(math.asin((k - 1) / (k + 1))), rel=1e-9)


def test_triaxial_sigma3_spacing() -> None:
    s3 = triaxial_sigma3(20e6, Loading(triaxial_stages=5, sigma3_max_ratio=0.25))
    assert s3 == pytest.approx((0.0, 1.25e6, 2.5e6, 3.75e6, 5e6))
    with pytest.raises(LabError, match="sigma_c"):
        triaxial_sigma3(float("nan"), FAST)


def test_result_dict_is_json_with_schema_keys(tmp_path: Path) -> None:
    r = UCSResult(
        success=False,
        reason="no peak: test",
        seed=4,
        micro=MICRO,
        loading=FAST,
        run_dir=tmp_path,
        wall_time=1.5,
    )
    d = r.to_dict()
    text = json.dumps(d)  # NaN must have become null
    assert "NaN" not in text
    for key in (
        "E",
        "nu",
        "sigma_c",
        "sigma_ci",
        "sigma_cd",
        "cracks_tensile",
        "cracks_shear",
        "micro",
        "loading",
        "seed",
        "success",
        "reason",
    ):
        assert key in d
    assert d["E"] is None and d["micro"]["emod"] == MICRO.emod and d["loading"] == FAST.to_dict()
    t = TriaxialResult(
        success=True,
        reason="",
        seed=1,
        micro=MICRO,
        loading=FAST,
        run_dir=None,
        wall_time=0.0,
        sigma3=(0.0, 1e6),
        sigma1=(2e7, 2.6e7),
        phi=50.0,
        stages=(
            TriaxialStageResult(
                success=True,
                reason="",
                seed=1,
                micro=MICRO,
                loading=FAST,
                run_dir=None,
                wall_time=0.0,
                sigma3=1e6,
            ),
        ),
    )
    td = json.loads(json.dumps(t.to_dict()))
    assert td["phi"] == 50.0 and td["sigma1"] == [2e7, 2.6e7] and "micro" not in td["stages"][0]
    assert (
        TensionResult(
            success=True,
            reason="",
            seed=1,
            micro=MICRO,
            loading=FAST,
            run_dir=None,
            wall_time=0.0,
            sigma_t=3e6,
        ).to_dict()["sigma_t"]
        == 3e6
    )


def test_results_expose_their_finite_macro_properties() -> None:
    common = {
        "success": True,
        "reason": "",
        "seed": 1,
        "micro": MICRO,
        "loading": FAST,
        "run_dir": None,
        "wall_time": 0.0,
    }
    u = UCSResult(E=5e9, nu=0.2, sigma_c=2e7, cracks_tensile=7, cracks_shear=2, **common)
    # nu is reported beside E and sigma_c, not required: an impossible nu is dropped (issue 9)
    assert UCSResult.MACRO == ("E", "sigma_c") and UCSResult.MACRO_EXTRA[0] == "nu"
    assert u.macro() == {
        "E": 5e9,
        "nu": 0.2,
        "sigma_c": 2e7,
        "ucs.cracks_tensile": 7.0,
        "ucs.cracks_shear": 2.0,
    }  # NaN sigma_ci, sigma_cd, ... left out
    t = TensionResult(sigma_t=3e6, **common)
    assert t.macro() == {"sigma_t": 3e6, "tension.cracks_tensile": 0.0, "tension.cracks_shear": 0.0}
    tri = TriaxialResult(phi=50.0, m_i=12.0, **common)
    assert TriaxialResult.MACRO == ("phi",) and tri.macro() == {"phi": 50.0, "m_i": 12.0}
    assert TriaxialStageResult(sigma3=1e6, **common).macro() == {}


def test_status_and_series_readers(tmp_path: Path) -> None:
    (tmp_path / "status.yaml").write_text("test: ucs\nstatus: peak\nstep: 1040\npeak: nan\n")
    st = read_status(tmp_path / "status.yaml")
    assert st["status"] == "peak" and st["step"] == 1040 and math.isnan(st["peak"])
    (tmp_path / "ts.csv").write_text("step,a,b\n0,1.5,nan\n10,2.5,-nan\n")
    ts = read_timeseries(tmp_path / "ts.csv")
    assert ts["step"].tolist() == [0.0, 10.0] and ts["a"].tolist() == [1.5, 2.5]
    assert np.isnan(ts["b"]).all()


def test_plots_from_series(tmp_path: Path) -> None:
    from fjcal import plots

    s = _linear_ucs_series()
    s["abs_delta_eps_ratio"] = measure.strain_ratio_change(
        s["axial_strain_region"], s["lateral_strain"]
    )
    files = [
        plots.plot_stress_strain(s, tmp_path / "ss.png"),
        plots.plot_damage(s, tmp_path / "dmg.png"),
    ]
    sci, m_i = 30e6, 12.0
    s3 = np.array([0.0, 2.5e6, 5e6])
    s1 = s3 + sci * np.sqrt(m_i * s3 / sci + 1.0)
    fit = fit_triaxial(s3, s1, 5e6)
    tri = TriaxialResult(
        success=True,
        reason="",
        seed=1,
        micro=MICRO,
        loading=FAST,
        run_dir=None,
        wall_time=0.0,
        sigma3=tuple(s3),
        sigma1=tuple(s1),
        **fit,
    )
    files.append(plots.plot_triaxial(tri, tmp_path / "tri.png"))
    for f in files:
        assert f.is_file() and f.stat().st_size > 5000


# --------------------------------------------------------------------------------------------
# LAMMPS


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_ucs_runs_and_measures(ucs_base: UCSResult) -> None:
    r = ucs_base
    assert r.success, r.reason
    assert r.status == "peak" and r.steps > 0 and r.run_dir is not None
    assert 1e9 < r.E < MICRO.emod  # a bonded granular solid is softer than its contacts
    assert 0.0 < r.nu < 0.5
    assert 1e6 < r.sigma_c < 1e9
    assert 0.0 < r.peak_strain < FAST.max_strain
    assert r.cracks_tensile + r.cracks_shear > 0
    run = r.run_dir
    saved = json.loads((run / "result.json").read_text())
    assert saved["E"] == pytest.approx(r.E) and saved["sigma_c"] == pytest.approx(r.sigma_c)
    series = read_timeseries(run / "timeseries.csv")
    # the deck stopped drop below the peak, and the time series holds that peak
    assert series["axial_stress"].max() == pytest.approx(r.sigma_c)
    assert series["axial_stress"][-1] <= (1 - FAST.post_peak_drop) * r.sigma_c
    # the deck's stop rule is measure.post_peak_reached: met at the last sample, not before
    assert measure.post_peak_reached(series["axial_stress"], FAST.post_peak_drop)
    assert not measure.post_peak_reached(series["axial_stress"][:-1], FAST.post_peak_drop)
    # its areal strain is measure.volumetric_strain_2d of its region strains
    np.testing.assert_allclose(
        series["volumetric_strain"],
        measure.volumetric_strain_2d(series["axial_strain_region"], series["lateral_strain"]),
        rtol=1e-9,
        atol=1e-15,
    )
    # |delta eps_ratio| computed in the deck = fjcal.measure on the same columns
    d = measure.strain_ratio_change(series["axial_strain_region"], series["lateral_strain"])
    col = series["abs_delta_eps_ratio"]
    ok = np.isfinite(d)
    assert np.array_equal(ok, np.isfinite(col))
    np.testing.assert_allclose(col[ok], d[ok], rtol=1e-6, atol=1e-9)
    # the in-deck gauge strain = measure.displacement_gradient on the dumped positions
    from fjcal.plots import read_dump

    ref = read_dump(run / "gauge_reference.dump")[-1]
    cur = read_dump(run / "final.dump")[-1]
    pick = np.searchsorted(cur["id"], ref["id"])
    grad = measure.displacement_gradient(
        np.column_stack([ref["x"], ref["y"]]), np.column_stack([cur["x"][pick], cur["y"][pick]])
    )
    assert -grad[0, 0] == pytest.approx(series["lateral_strain"][-1], rel=1e-6)
    assert -grad[1, 1] == pytest.approx(series["axial_strain_region"][-1], rel=1e-6)
    axial, lateral = measure.axial_lateral_strain(grad)  # the same, compression positive
    assert axial == pytest.approx(series["axial_strain_region"][-1], rel=1e-6)
    assert lateral == pytest.approx(series["lateral_strain"][-1], rel=1e-6)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_platens_follow_the_ramped_loading_speed(ucs_base: UCSResult) -> None:
    """Platen strain = 2 u(k) / h0 after k loading steps, both platens moving inward by
    u(k) = vload dt sum_{m=1..k} min(m/R, 1): vload dt k(k+1)/(2R) for k < R, else
    vload dt (k - (R-1)/2), R = ramp_steps (worked out by hand; fix flatjoint/wall move)."""
    run = ucs_base.run_dir
    deck = (run / "ucs.lmp").read_text()
    vload, dt, ramp = (_deck_number(deck, n) for n in ("vload", "dt", "ramp_steps"))
    status = read_status(run / "status.yaml")
    series = read_timeseries(run / "timeseries.csv")
    k = series["step"] - status["load_step0"]
    assert k[0] == 0 and ramp > 0 and k[-1] > ramp  # the test covers the ramp and beyond
    u = vload * dt * np.where(k < ramp, k * (k + 1) / (2 * ramp), k - (ramp - 1) / 2)
    # (rounding of the platen positions ~1e-17 m: 1e-13 in strain; one step of lag would be
    # a strain error of step_strain * timestep_factor = 5e-7)
    np.testing.assert_allclose(series["axial_strain"], 2 * u / status["h0"], rtol=1e-9, atol=1e-13)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_fast_start_until_the_first_cracks(packed: Specimen, tmp_path: Path) -> None:
    """loading.fast_factor = 4 in a triaxial stage: the platens converge at 4 vload (ramped as
    usual) until fast_crack_fraction of the bonded elements have broken (after the ramp); then
    the speed falls linearly to vload over ramp_steps, chunk by chunk; a sample every
    sample_every steps throughout. Platen strain = 2 u / h0 with u summed from that speed
    profile by hand. The UCS and tension decks and the default stage deck have none of it."""
    fast = replace(FAST, fast_factor=4.0, fast_crack_fraction=0.002)
    r = run_triaxial_stage(packed, MICRO, fast, 2.0e6, tmp_path / "fast")
    assert r.success, r.reason
    deck = (r.run_dir / "triaxial.lmp").read_text()
    for test, extra in (("ucs", {}), ("tension", {}), ("triaxial", {"sigma3": 2.0e6})):
        loading = fast if test != "triaxial" else FAST
        assert "fast_factor" not in render_deck(test, packed, MICRO, loading, tmp_path, **extra)
    vload, dt, ramp, n_sample = (
        _deck_number(deck, n) for n in ("vload", "dt", "ramp_steps", "n_sample")
    )
    status = read_status(r.run_dir / "status.yaml")
    s = read_timeseries(r.run_dir / "timeseries.csv")
    step, speed = s["step"], s["speed_factor"]
    k0, kf = status["load_step0"], status["fast_step"]
    assert np.all(np.diff(step) == n_sample)
    i_f = int(np.flatnonzero(step == kf)[0])
    cracks = s["cracks_tensile"] + s["cracks_shear"]
    need = math.ceil(0.002 * s["bonded_elements"][0])
    assert kf - k0 >= ramp and cracks[i_f] >= need  # the first sample after the ramp with them
    assert np.all((cracks[:i_f] < need) | (step[:i_f] - k0 < ramp))
    assert np.all(speed[: i_f + 2] == 4.0)
    # after the switch, the speed of the chunk ending at sample i: 4 - 3 (step - kf) / ramp
    later = step[i_f + 1 :]
    want = np.where(later - n_sample - kf < ramp, 4.0 - 3.0 * (later - n_sample - kf) / ramp, 1.0)
    np.testing.assert_allclose(speed[i_f + 1 :], want, rtol=0, atol=1e-12)
    assert np.count_nonzero(speed == 1.0) > 10 and np.count_nonzero((speed > 1) & (speed < 4)) > 3
    # platen displacement: the ramp at 4 vload, then the speed of each chunk
    k = step - k0
    u = 4 * vload * dt * np.where(k < ramp, k * (k + 1) / (2 * ramp), k - (ramp - 1) / 2)
    for i in range(i_f + 1, len(step)):
        u[i] = u[i - 1] + vload * dt * speed[i] * (step[i] - step[i - 1])
    np.testing.assert_allclose(s["axial_strain"], 2 * u / status["h0"], rtol=1e-9, atol=1e-13)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_elastic_constants_follow_emod_and_kratio(
    packed: Specimen, ucs_base: UCSResult, tmp_path: Path
) -> None:
    base = MICRO.replace(kratio=1.5)
    stiff = run_ucs(packed, base.replace(emod=2 * base.emod), FAST, tmp_path / "stiff")
    soft_shear = run_ucs(packed, base.replace(kratio=4.0), FAST, tmp_path / "kratio")
    for r in (ucs_base, stiff, soft_shear):
        assert r.success, r.reason
    # every stiffness doubles (joints, contacts, platens): E doubles at the same strain rate
    assert stiff.E / ucs_base.E == pytest.approx(2.0, rel=0.15)
    assert stiff.nu == pytest.approx(ucs_base.nu, abs=0.05)
    # a softer shear stiffness: lower E, higher nu
    assert soft_shear.E < 0.95 * ucs_base.E
    assert soft_shear.nu > ucs_base.nu + 0.02


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_tension_peak_tracks_bond_tensile_strength(packed: Specimen, tmp_path: Path) -> None:
    weak = run_tension(packed, MICRO.replace(ten=2e6, coh=40e6), FAST, tmp_path / "weak")
    strong = run_tension(packed, MICRO.replace(ten=4e6, coh=40e6), FAST, tmp_path / "strong")
    for r in (weak, strong):
        assert r.success, r.reason
        assert r.sigma_t > 0.0  # stress/atom with the bond virial: tension positive
        assert r.cracks_tensile > 0
        # the deck's stop rule is measure.post_peak_reached on its (tension-positive) stress
        stress = read_timeseries(r.run_dir / "timeseries.csv")["axial_stress"]
        assert measure.post_peak_reached(stress, FAST.post_peak_drop)
        assert not measure.post_peak_reached(stress[:-1], FAST.post_peak_drop)
    assert strong.sigma_t / weak.sigma_t == pytest.approx(2.0, rel=0.2)
    assert 0.1 * 2e6 < weak.sigma_t < 2e6  # below the bond strength, same order


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_servo_holds_confining_stress(packed: Specimen, tmp_path: Path) -> None:
    # slower rate for the servo (its lag scales with the wall speed); stop after 0.15 % strain
    loading = Loading(step_strain=2.5e-7, sample_every=100, max_strain=1.5e-3)
    sigma3 = 2.0e6
    r = run_triaxial_stage(packed, MICRO, loading, sigma3, tmp_path / "servo")
    assert not r.success and r.status == "no_peak" and r.reason.startswith("no peak")
    conf = read_timeseries(tmp_path / "servo" / "confinement.csv")
    for wall in ("top", "bottom", "left", "right"):
        assert abs(conf[f"{wall}_sig"][-1] - sigma3) <= loading.servo_tolerance * sigma3
    s = read_timeseries(tmp_path / "servo" / "timeseries.csv")
    assert s["axial_strain"][-1] >= 1.5e-3  # it did load
    assert s["axial_stress"][-1] > 3 * sigma3
    for wall in ("left", "right"):
        dev = np.abs(s[f"{wall}_stress"] - sigma3) / sigma3
        assert dev.max() <= loading.servo_tolerance
    np.testing.assert_allclose(
        s["servo_deviation"],
        np.maximum(np.abs(s["left_stress"] - sigma3), np.abs(s["right_stress"] - sigma3)) / sigma3,
        rtol=1e-6,
        atol=1e-9,
    )
    # the wall stresses averaged between samples hold it as well
    assert np.all(s["servo_deviation_mean"][1:] <= loading.servo_tolerance)
    assert np.all(s["servo_deviation_mean"][1:] > 0.0)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_run_without_peak_fails_with_reason(packed: Specimen, tmp_path: Path) -> None:
    loading = Loading(step_strain=1e-6, sample_every=50, max_strain=2e-4)
    r = run_ucs(packed, MICRO, loading, tmp_path / "nopeak")
    assert not r.success and r.status == "no_peak"
    assert r.reason.startswith("no peak") and "strain 0.0002" in r.reason
    assert math.isnan(r.E) and math.isnan(r.sigma_c)
    saved = json.loads((tmp_path / "nopeak" / "result.json").read_text())
    assert saved["success"] is False and saved["E"] is None


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_servo_timeout_and_wall_limit_are_reported(packed: Specimen, tmp_path: Path) -> None:
    # 3 in-tolerance samples in a row can never happen within one sample
    r = run_ucs(packed, MICRO, FAST, tmp_path / "seat", settle_max_steps=FAST.sample_every)
    assert not r.success and r.status == "not_seated"
    assert r.reason.startswith("servo did not settle within 50 steps"), r.reason
    # a lateral wall may not move at all: the first loading sample breaks the limit
    t = run_triaxial_stage(packed, MICRO, FAST, 1e6, tmp_path / "wall", wall_limit_fraction=1e-12)
    assert not t.success and t.status == "wall_limit" and t.reason.startswith("wall limit")
    assert math.isnan(t.sigma1)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_kinetic_energy_limit_reports_unstable(packed: Specimen, tmp_path: Path) -> None:
    # a kinetic-energy limit far below what loading produces trips the instability rule
    r = run_ucs(packed, MICRO, FAST, tmp_path / "blowup", ke_limit=1e-12)
    assert not r.success and r.status == "unstable"
    assert r.reason.startswith("unstable") and "kinetic energy" in r.reason, r.reason
    assert math.isnan(r.sigma_c)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_rendered_deck_runs_standalone(packed: Specimen, tmp_path: Path) -> None:
    lmp = shutil.which("lmp", path=str(Path(sys.executable).parent)) or shutil.which("lmp")
    if lmp is None:
        pytest.skip("no lmp executable")
    loading = Loading(step_strain=1e-6, sample_every=50, max_strain=3e-4)
    run = tmp_path / "alone"
    run.mkdir()
    deck = render_deck("ucs", packed, MICRO, loading, tmp_path / "elsewhere")
    (run / "ucs.lmp").write_text(deck)
    env = dict(os.environ)
    env["LD_LIBRARY_PATH"] = f"{Path(sys.prefix) / 'lib'}:{env.get('LD_LIBRARY_PATH', '')}"
    proc = subprocess.run(
        [lmp, "-in", "ucs.lmp", "-var", "run_dir", str(run), "-log", "none", "-screen", "none"],
        cwd=run,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    status = read_status(run / "status.yaml")
    assert status["status"] == "no_peak" and status["test"] == "ucs"
    series = read_timeseries(run / "timeseries.csv")
    assert series["axial_strain"][-1] >= 3e-4
    assert not (tmp_path / "elsewhere").exists()


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_triaxial_series_and_plots(packed: Specimen, ucs_base: UCSResult, tmp_path: Path) -> None:
    from fjcal import plots
    from fjcal.parallel import SerialExecutor

    loading = Loading(
        step_strain=1e-6,
        sample_every=50,
        triaxial_stages=3,
        sigma3_max_ratio=0.2,
        triaxial_post_peak_drop=0.2,
    )
    r = run_triaxial(
        packed,
        MICRO.replace(kratio=1.5),
        loading,
        tmp_path / "tri",
        ucs=ucs_base,
        executor=SerialExecutor(),
    )
    assert r.success, r.reason
    assert r.sigma3 == pytest.approx((0.0, 0.1 * ucs_base.sigma_c, 0.2 * ucs_base.sigma_c))
    assert r.sigma1[0] < r.sigma1[1] < r.sigma1[2]
    assert 0.0 < r.phi < 90.0 and r.m_i > 0.0 and 0.0 < r.phi_mc < 90.0
    assert all(st.success for st in r.stages)
    assert (tmp_path / "tri" / "stage02" / "timeseries.csv").is_file()
    files = plots.plot_run(tmp_path / "tri", r)
    files += plots.plot_run(ucs_base.run_dir)
    names = {f.name for f in files}
    assert {"triaxial.png", "stress_strain.png", "damage.png", "specimen.png"} <= names
    assert all(f.stat().st_size > 5000 for f in files)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_macro_properties_do_not_depend_on_the_width(
    packed: Specimen, ucs_base: UCSResult, tmp_path: Path
) -> None:
    """At a fixed resolution R = W / D_avg the model has no length scale of its own (stiffness
    and strength per unit area, rate as strain per step): the specimen of twice the width, from
    the same seed, is the same specimen scaled by 2 (exact in binary floating point), so E, nu
    and sigma_c agree to round-off amplified by the failure process (measured at R = 10,
    1e-7: 1e-13 to 4e-5), and porosity, joints and bcn exactly. Differences between seeds
    are the specimen scatter (bench/size_study.py)."""
    from fjcal.specimen import pack

    big = pack(Packing(width=0.04, height=0.08, resolution=10), tmp_path / "pack", seed=3)
    a = json.loads((Path(packed.directory) / "specimen.json").read_text())
    b = json.loads((Path(big.directory) / "specimen.json").read_text())
    for key in ("n_particles", "n_joints", "bcn", "porosity", "gap_ratio_used"):
        assert a[key] == pytest.approx(b[key], rel=1e-12, abs=0), key
    r = run_ucs(big, MICRO.replace(kratio=1.5), FAST, tmp_path / "ucs")
    assert r.success and ucs_base.success
    for key in ("E", "nu", "sigma_c"):
        assert getattr(r, key) == pytest.approx(getattr(ucs_base, key), rel=1e-3), key
    assert r.dt == pytest.approx(2.0 * ucs_base.dt, rel=1e-12)  # t_crit scales with the size
