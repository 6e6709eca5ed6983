"""Tests of fjcal.timestep (pure numpy) and fjcal.specimen (grain-scaling packing in LAMMPS).

The packing tests use small specimens (W = 0.02 m, H = 0.04 m, R = 10: about 220 discs, a few
seconds each). Every property is re-measured here from the saved files, independently of the
numbers the packing loop logged: the mean stress by a fresh LAMMPS evaluation of the saved
state (its own wall forces, and the pair virial from ``compute stress/atom``), the porosity,
B_CN and installation gaps from the data files by brute force.
"""

from __future__ import annotations

import json
import math
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from fjcal.config import Micro, Packing
from fjcal.timestep import (
    TimestepError,
    critical_timestep,
    flatjoint_stiffness,
    linear_critical_timestep,
    timestep_limits,
)

REPO = Path(__file__).resolve().parents[1]
SMALL = Packing(width=0.02, height=0.04, resolution=10)
SEED = 7


# --------------------------------------------------------------------------------------------
# Timestep (doc/formulation.md Sect. 2.1)


def _star() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A disc with 4 equal neighbours touching it (R_p = 1 mm, rho = 2650)."""
    r = np.full(5, 1e-3)
    m = 2650.0 * math.pi * r**2 * 1.0
    joints = np.array([[0, 1], [0, 2], [0, 3], [0, 4]])
    x = np.array([[0.0, 0.0], [2e-3, 0.0], [-2e-3, 0.0], [0.0, 2e-3], [0.0, -2e-3]])
    return r, m, joints, x


def test_flatjoint_timestep_worked_example() -> None:
    # By hand (E* = 3 GPa, kappa* = 1.5, lambda = 1, R_p = 1 mm, t = 1 m, 4 joints):
    #   kn = E*/(R_i + R_j) = 3e9/2e-3 = 1.5e12 Pa/m, ks = kn/1.5 = 1e12 Pa/m
    #   R = lambda min(R_i, R_j) = 1e-3 m, A = 2 R t = 2e-3 m^2
    #   per joint: kn A = 3e9 N/m, ks A = 2e9 N/m -> k_tr = 5e9 N/m; 4 joints: 2e10 N/m
    #   per joint: kn t (2R)^3/12 = 1.5e12 * 8e-9/12 = 1e3 N m; ks A r^2 = 2e9 * 1e-6 = 2e3 N m
    #              -> k_rot = 3e3 N m/rad; 4 joints: 1.2e4 N m/rad
    #   m = 2650 pi (1e-3)^2 = 8.3252e-3 kg, I = m R^2/2 = 4.1626e-9 kg m^2
    #   sqrt(m/k_tr) = sqrt(8.3252e-3/2e10) = 6.4518e-7 s   (an earlier note rounded it to ~6.6e-7)
    #   sqrt(I/k_rot) = sqrt(4.1626e-9/1.2e4) = 5.8897e-7 s (reference: ~5.9e-7)
    r, m, joints, x = _star()
    mass = 2650.0 * math.pi * 1e-6
    t_tr = math.sqrt(mass / 2e10)
    t_rot = math.sqrt(0.5 * mass * 1e-6 / 1.2e4)
    assert t_tr == pytest.approx(6.4518e-7, rel=1e-4)
    assert t_rot == pytest.approx(5.8897e-7, rel=1e-4)

    k = flatjoint_stiffness(r, joints, 3e9, 1.5, 1.0)
    assert k.translational[0] == pytest.approx(2e10, rel=1e-12)
    assert k.rotational[0] == pytest.approx(1.2e4, rel=1e-12)
    assert k.translational[1] == pytest.approx(5e9, rel=1e-12)  # an outer disc: one joint
    limits = timestep_limits(r, m, k)
    assert limits.translational[0] == pytest.approx(t_tr, rel=1e-12)
    assert limits.rotational[0] == pytest.approx(t_rot, rel=1e-12)
    # rotation controls; touching discs: lever arm R + g/2 = R, positions change nothing
    assert critical_timestep(r, m, joints, 3e9, 1.5, 1.0) == pytest.approx(t_rot, rel=1e-12)
    assert critical_timestep(r, m, joints, 3e9, 1.5, 1.0, positions=x) == pytest.approx(
        t_rot, rel=1e-12
    )


def test_flatjoint_timestep_lever_arm_wall_and_rmul() -> None:
    r, m, joints, x = _star()
    # gap g = 0.2 mm: lever arm 1.1 mm; kn = 3e9/2e-3 still (radii-based), k_rot per joint
    # = 1e3 + 2e9 * (1.1e-3)^2 = 1e3 + 2.42e3 = 3.42e3
    xg = x * 1.1  # centres 2.2 mm apart
    k = flatjoint_stiffness(r, joints, 3e9, 1.5, 1.0, positions=xg)
    assert k.rotational[0] == pytest.approx(4 * 3.42e3, rel=1e-12)
    # lambda = 0.5: R = 0.5 mm, A = 1e-3: kn A = 1.5e9, ks A = 1e9 -> k_tr = 2.5e9 per joint;
    # bending 1.5e12 * (1e-3)^3/12 = 125; shear 1e9 * 1e-6 = 1e3 -> 1125 per joint
    k = flatjoint_stiffness(r, joints, 3e9, 1.5, 0.5)
    assert k.translational[0] == pytest.approx(1e10, rel=1e-12)
    assert k.rotational[0] == pytest.approx(4500.0, rel=1e-12)
    # a frictionless wall of kn = 2E* t = 6e9 adds to k_tr only: 2e10 + 6e9 = 2.6e10
    mass = 2650.0 * math.pi * 1e-6
    with_wall = critical_timestep(r[:1], m[:1], np.zeros((0, 2), int), 3e9, 1.5, 1.0, 6e9)
    assert with_wall == pytest.approx(math.sqrt(mass / 6e9), rel=1e-12)
    dt = critical_timestep(r, m, joints, 3e9, 1.5, 1.0, 6e9, wall_bodies=[1])
    assert dt == pytest.approx(math.sqrt(0.5 * mass * 1e-6 / 1.2e4), rel=1e-12)


def test_linear_timestep_two_discs() -> None:
    # two equal discs, one contact kn = 1e9 N/m, ks = 0.5e9 N/m:
    # k_tr = 1.5e9 -> sqrt(m/1.5e9); k_rot = ks R^2 = 0.5e9 * 1e-6 = 500 -> sqrt(m R^2/2 / 500)
    r = np.full(2, 1e-3)
    m = 2650.0 * math.pi * r**2
    t_tr = math.sqrt(m[0] / 1.5e9)
    t_rot = math.sqrt(0.5 * m[0] * 1e-6 / 500.0)
    dt = linear_critical_timestep(r, m, [[0, 1]], 1e9, 0.5e9)
    assert dt == pytest.approx(min(t_tr, t_rot), rel=1e-12)
    # frictionless packing contacts: rotation is free, translation controls
    assert linear_critical_timestep(r, m, [[0, 1]], 1e9) == pytest.approx(
        math.sqrt(m[0] / 1e9), rel=1e-12
    )
    # nothing in contact: no limit
    assert math.isinf(linear_critical_timestep(r, m, np.zeros((0, 2), int), 1e9))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"emod": -1.0}, "emod"),
        ({"kratio": 0.0}, "kratio"),
        ({"rmul": 1.5}, "rmul"),
        ({"joints": [[0, 0]]}, "itself"),
        ({"joints": [[0, 9]]}, r"\[0, 4\]"),
        ({"radius": np.full(5, -1.0)}, "radius"),
    ],
)
def test_timestep_bad_inputs(kwargs: dict, match: str) -> None:
    r, m, joints, _ = _star()
    args = {"radius": r, "mass": m, "joints": joints, "emod": 3e9, "kratio": 1.5, "rmul": 1.0}
    args.update(kwargs)
    with pytest.raises(TimestepError, match=match):
        critical_timestep(**args)


# --------------------------------------------------------------------------------------------
# Joint installation on a hand-made arrangement (no LAMMPS)


def _row_of_discs() -> tuple[np.ndarray, np.ndarray, list[float]]:
    """Five discs R = 1 mm on a line with surface gaps 0, 0.1, 0.3, 0.6 mm (D = 2 mm)."""
    gaps = [0.0, 0.1e-3, 0.3e-3, 0.6e-3]
    r = np.full(5, 1e-3)
    xs = [0.0]
    for g in gaps:
        xs.append(xs[-1] + 2e-3 + g)
    x = np.column_stack([xs, np.zeros(5)])
    return x, r, gaps


def test_install_joints_by_gap_ratio_and_by_bcn() -> None:
    from fjcal.specimen import BOND_BONDED, bond_coordination, install_joints

    x, r, gaps = _row_of_discs()
    # D_avg = min(W, H)/R = 0.02/10 = 2 mm; g_i = 0.1 D_avg = 0.2 mm joins the first two gaps
    base = Packing(width=0.02, height=0.04, resolution=10, bcn=None, gap_ratio=0.1)
    js = install_joints(x, r, base, np.random.default_rng(0))
    assert js.installation_gap == pytest.approx(0.2e-3)
    assert js.pairs.tolist() == [[0, 1], [1, 2]]
    assert np.all(js.types == BOND_BONDED)
    # bcn = 2 nr n / N: with nr = 2, N = 5, bcn = 2.4 -> n = 2.4 * 5 / 4 = 3 joints; g_i = the
    # 3rd smallest gap (0.3 mm)
    js = install_joints(x, r, replace(base, bcn=2.4, nr=2), np.random.default_rng(0))
    assert js.n_joints == 3
    assert js.installation_gap == pytest.approx(gaps[2])
    assert bond_coordination(js.count(BOND_BONDED), 5, 2) == pytest.approx(2.4)
    # nr = 1 needs twice the joints: n = 2.4 * 5 / 2 = 6 > the 4 neighbour pairs on the line:
    # the next pairs are second neighbours (gap = 2 mm + the two gaps between)
    js = install_joints(x, r, replace(base, bcn=2.4, nr=1), np.random.default_rng(0))
    assert js.n_joints == 6


def test_install_joints_type_fractions_are_seeded() -> None:
    from fjcal.specimen import BOND_BONDED, BOND_GAPPED, BOND_SLIT, install_joints

    rng = np.random.default_rng(3)
    x = rng.uniform(0.0, 0.02, (400, 2))
    r = np.full(400, 0.4e-3)
    p = Packing(
        width=0.02,
        height=0.02,
        resolution=20,
        bcn=None,
        gap_ratio=0.5,
        slit_fraction=0.25,
        gapped_fraction=0.15,
        gap0_mean=1e-5,
    )
    a = install_joints(x, r, p, np.random.default_rng(11))
    b = install_joints(x, r, p, np.random.default_rng(11))
    c = install_joints(x, r, p, np.random.default_rng(12))
    n = a.n_joints
    assert n > 100
    assert a.count(BOND_BONDED) == round(0.60 * n)
    assert a.count(BOND_GAPPED) == round(0.15 * n)
    assert a.count(BOND_SLIT) == n - round(0.60 * n) - round(0.15 * n)
    assert np.array_equal(a.types, b.types)
    assert not np.array_equal(a.types, c.types)


# --------------------------------------------------------------------------------------------
# Packing in LAMMPS


@pytest.fixture(scope="module")
def packed(tmp_path_factory: pytest.TempPathFactory, templates: None):
    from fjcal.specimen import pack

    out = tmp_path_factory.mktemp("specimen")
    return pack(SMALL, out, seed=SEED)


def _lammps_stress(data_file: Path, packing: Packing) -> dict[str, float]:
    """Mean stresses of a saved state by a fresh LAMMPS evaluation (``run 0``), Pa.

    The packing contacts (frictionless hooke) act between every touching pair, joined or not
    (``special_bonds lj/coul 1 1 1``).
    """
    from lammps import LMP_STYLE_ATOM, LMP_TYPE_ARRAY

    from fjcal.session import open_lammps

    w, h = packing.width, packing.height
    kn = packing.pack_modulus  # t = 1 m
    wall = f"granular hooke {2 * kn!r} 0.0 tangential linear_nohistory 0.0 0.0"
    with open_lammps(plugin=False) as lmp:
        lmp.commands_string(f"""
units si
dimension 2
boundary f f p
atom_style bpm/sphere
atom_modify map array
newton on
comm_modify vel yes
special_bonds lj/coul 1.0 1.0 1.0
read_data {data_file}
pair_style granular
pair_coeff * * hooke {kn!r} 0.0 tangential linear_nohistory 0.0 0.0
fix wxlo all wall/gran {wall} xplane 0.0 NULL contacts
fix wxhi all wall/gran {wall} xplane NULL {w!r} contacts
fix wylo all wall/gran {wall} yplane 0.0 NULL contacts
fix wyhi all wall/gran {wall} yplane NULL {h!r} contacts
compute s all stress/atom NULL pair
fix nve all nve/sphere disc
run 0
""")
        x = np.array(lmp.numpy.extract_atom("x"))[:, :2]
        radius = np.array(lmp.numpy.extract_atom("radius"))
        rmass = np.array(lmp.numpy.extract_atom("rmass"))
        s = np.array(lmp.numpy.extract_compute("s", LMP_STYLE_ATOM, LMP_TYPE_ARRAY))
        forces = {
            name: np.array(lmp.numpy.extract_fix(name, LMP_STYLE_ATOM, LMP_TYPE_ARRAY))
            for name in ("wxlo", "wxhi", "wylo", "wyhi")
        }
    area = w * h
    fx_lo, fx_hi = forces["wxlo"][:, 1], forces["wxhi"][:, 1]
    fy_lo, fy_hi = forces["wylo"][:, 2], forces["wyhi"][:, 2]
    sigma_xx = 0.5 * (fx_lo.sum() - fx_hi.sum()) / h
    sigma_yy = 0.5 * (fy_lo.sum() - fy_hi.sum()) / w
    # pair virial plus the wall contacts' branch vectors (centre -> contact point), area W H:
    # compression-positive trace = sum_pairs d f + sum_walls l F
    wall_virial = (
        np.sum((x[:, 0] - 0.0) * fx_lo)
        + np.sum((w - x[:, 0]) * -fx_hi)
        + np.sum((x[:, 1] - 0.0) * fy_lo)
        + np.sum((h - x[:, 1]) * -fy_hi)
    )
    virial = 0.5 * (-np.sum(s[:, 0] + s[:, 1]) + wall_virial) / area
    return {
        "walls": 0.5 * (sigma_xx + sigma_yy),
        "virial": float(virial),
        "mass_error": float(np.max(np.abs(rmass / (packing.density * math.pi * radius**2) - 1))),
    }


def _gaps_brute_force(x: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    i, j = np.triu_indices(len(r), k=1)
    d = np.hypot(x[j, 0] - x[i, 0], x[j, 1] - x[i, 1])
    return np.column_stack([i, j]), d - r[i] - r[j]


@pytest.mark.lammps
def test_pack_reaches_sigma0(packed) -> None:
    from fjcal.specimen import read_data_file

    tol = SMALL.sigma0_tol * SMALL.sigma0
    measured = _lammps_stress(packed.vessel_data, SMALL)
    assert abs(measured["walls"] - SMALL.sigma0) <= tol
    # the internal (pair-virial) stress agrees with the wall stress: the state is in equilibrium
    assert measured["virial"] == pytest.approx(measured["walls"], rel=0.01)
    assert abs(measured["virial"] - SMALL.sigma0) <= 2 * tol
    # the density column gives disc masses rho pi r^2 t
    assert measured["mass_error"] < 1e-12
    # every centre lies inside the vessel
    x = read_data_file(packed.vessel_data)["x"]
    assert np.all((x[:, 0] > 0) & (x[:, 0] < SMALL.width))
    assert np.all((x[:, 1] > 0) & (x[:, 1] < SMALL.height))
    assert packed.info["relaxed"] is False
    assert "unrelaxed" in packed.info["relaxation"]


@pytest.mark.lammps
def test_pack_bcn_porosity_and_files(packed) -> None:
    from fjcal.specimen import BOND_BONDED, load_specimen, read_data_file

    data = read_data_file(packed.vessel_data)
    x, r, bonds = data["x"], data["r"], data["bonds"]
    n = len(r)
    assert n == packed.n_particles
    assert len(bonds) == packed.n_joints
    # B_CN = 2 nr n_bonded / N, matched to within half a joint (k is rounded)
    n_bonded = int(np.sum(bonds[:, 0] == BOND_BONDED))
    bcn = 2 * SMALL.nr * n_bonded / n
    assert abs(bcn - SMALL.bcn) <= SMALL.nr / n + 1e-12
    assert packed.bcn == pytest.approx(bcn, rel=1e-12)
    # porosity of the discs in the W x H vessel, 2D, D_ratio = 2
    porosity = 1.0 - np.sum(math.pi * r**2) / (SMALL.width * SMALL.height)
    assert 0.10 <= porosity <= 0.25
    assert packed.porosity == pytest.approx(porosity, rel=1e-12)
    # the joints are exactly the pairs with gap <= g_i
    pairs, gaps = _gaps_brute_force(x, r)
    g_i = packed.gap_ratio_used * SMALL.d_avg
    expected = {tuple(p) for p in pairs[gaps <= g_i * (1 + 1e-12)].tolist()}
    assert {(int(i), int(j)) for i, j in bonds[:, 1:]} == expected
    # the file layout: box margins, 3 bond types, JSON keys; load_specimen reads it back
    text = packed.vessel_data.read_text()
    assert "3 bond types" in text
    assert f"{-0.5 * SMALL.width!r} {1.5 * SMALL.width!r} xlo xhi" in text
    info = json.loads((packed.directory / "specimen.json").read_text())
    for key in (
        "porosity",
        "bcn",
        "n_particles",
        "n_joints",
        "seed",
        "gap_ratio_used",
        "walls",
        "packing",
        "sigma_m",
        "iterations",
        "relaxed",
        "fjcal_version",
        "files",
    ):
        assert key in info
    assert info["walls"] == {"xlo": 0.0, "xhi": SMALL.width, "ylo": 0.0, "yhi": SMALL.height}
    assert info["packing"] == SMALL.to_dict()
    assert load_specimen(packed.directory) == packed


@pytest.mark.lammps
def test_pack_is_deterministic(packed, tmp_path: Path) -> None:
    from fjcal.specimen import pack

    again = pack(SMALL, tmp_path / "again", seed=SEED)
    for name in ("vessel.data", "free.data", "specimen.json"):
        assert (again.directory / name).read_bytes() == (packed.directory / name).read_bytes()
    other = pack(SMALL, tmp_path / "other", seed=SEED + 1)
    assert other.vessel_data.read_bytes() != packed.vessel_data.read_bytes()


@pytest.mark.lammps
def test_pack_gap_ratio_path(tmp_path: Path, templates: None) -> None:
    from fjcal.specimen import pack, read_data_file

    p = replace(SMALL, bcn=None, gap_ratio=0.05)
    spec = pack(p, tmp_path / "gi", seed=SEED)
    assert spec.gap_ratio_used == pytest.approx(0.05, rel=1e-12)
    assert spec.info["bcn_target"] is None
    data = read_data_file(spec.vessel_data)
    pairs, gaps = _gaps_brute_force(data["x"], data["r"])
    expected = {tuple(q) for q in pairs[gaps <= 0.05 * p.d_avg].tolist()}
    assert {(int(i), int(j)) for i, j in data["bonds"][:, 1:]} == expected
    assert spec.bcn == pytest.approx(2 * p.nr * len(expected) / spec.n_particles, rel=1e-12)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_pack_relaxed_with_flat_joints(tmp_path: Path, templates: None) -> None:
    from fjcal.specimen import pack, read_data_file

    spec = pack(SMALL, tmp_path / "relaxed", seed=SEED, micro=Micro())
    assert spec.relaxed and spec.info["micro"] == Micro().to_dict()
    vessel = read_data_file(spec.vessel_data)
    free = read_data_file(spec.free_data)
    assert np.array_equal(vessel["bonds"], free["bonds"])
    assert np.array_equal(vessel["r"], free["r"])
    # both states moved, but only a little (stiff joints, 100 kPa)
    move = np.hypot(*(free["x"] - vessel["x"]).T)
    assert 0.0 < move.max() < 0.01 * SMALL.d_avg
    for state in ("vessel", "free"):
        assert spec.info["relax"][state]["force_ratio"] <= 8e-3


def test_pack_rejects_bad_inputs(tmp_path: Path) -> None:
    from fjcal.specimen import SpecimenError, pack

    # packing.gap0_sd > 0 is refused by the case itself (tests/test_config.py)
    with pytest.raises(SpecimenError, match="seed = -1"):
        pack(SMALL, tmp_path, seed=-1)
    assert not (tmp_path / "specimen.json").exists()


def test_install_joints_unreachable_bcn() -> None:
    from fjcal.specimen import SpecimenError, install_joints

    x, r, _ = _row_of_discs()
    # 5 discs on a line have 10 pairs; bcn = 40 with nr = 2 needs 40 * 5 / 4 = 50 joints
    with pytest.raises(SpecimenError, match=r"packing\.bcn = 40\.0: not reachable"):
        install_joints(x, r, replace(SMALL, bcn=40.0), np.random.default_rng(0))


def test_load_specimen_missing_files(tmp_path: Path) -> None:
    from fjcal.specimen import SpecimenError, SpecimenFileError, load_specimen

    with pytest.raises(SpecimenFileError, match="specimen directory not found"):
        load_specimen(tmp_path / "nowhere")
    with pytest.raises(SpecimenFileError, match=r"specimen.json not found"):
        load_specimen(tmp_path)
    (tmp_path / "specimen.json").write_text("{not json")
    with pytest.raises(SpecimenError, match="not valid JSON"):
        load_specimen(tmp_path)
    (tmp_path / "specimen.json").write_text(json.dumps({"porosity": 0.1}))
    with pytest.raises(SpecimenError, match=r"missing keys .*n_particles"):
        load_specimen(tmp_path)


@pytest.mark.lammps
def test_load_specimen_missing_state(packed, tmp_path: Path) -> None:
    from fjcal.specimen import SpecimenFileError, load_specimen

    copy = tmp_path / "copy"
    shutil.copytree(packed.directory, copy)
    (copy / "free.data").unlink()
    with pytest.raises(SpecimenFileError, match="free state not found"):
        load_specimen(copy)
    # FileNotFoundError callers catch it too
    with pytest.raises(FileNotFoundError):
        load_specimen(copy)
