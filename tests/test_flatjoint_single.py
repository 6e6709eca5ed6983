"""One- and two-joint physics of ``bond_style flatjoint`` against hand-worked values.

Every test runs a tiny 2D LAMMPS model through the Python API with the compiled plugin
(``FJCAL_PLUGIN`` or the installed package); the module is skipped when the plugin is missing.

Common numbers (SI, unit thickness t = 1 m), unless a test says otherwise:

- disc radius R_p = 1 mm, centres 2 mm apart (touching), density 2650 kg/m^3 per unit thickness,
  so m = 2650 * pi * 1e-6 = 8.3252e-3 kg;
- E* = 3 GPa, kappa* = 1.5: k_n = E*/(R_i + R_j) = 1.5e12 Pa/m, k_s = k_n/kappa* = 1.0e12 Pa/m;
- rmul = 1: interface half-length R = 1 mm, width 2R = 2 mm; axial stiffness
  k_n * 2R * t = 3e9 N/m, shear stiffness k_s * 2R * t = 2e9 N/m;
- prescribed motion at 0.01 m/s with dt = 1e-6 s moves a disc 1e-8 m per step.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np
import pytest

from fjcal.session import open_lammps

pytestmark = [
    pytest.mark.lammps,
    pytest.mark.requires_plugin,
]

# library constants (lammps.constants), repeated so that lammps is imported only after MPI
STYLE_GLOBAL, STYLE_LOCAL = 0, 2
TYPE_SCALAR, TYPE_VECTOR, TYPE_ARRAY = 0, 1, 2

RADIUS = 1.0e-3
DENSITY = 2650.0
EMOD = 3.0e9
KRATIO = 1.5
KN = EMOD / (2 * RADIUS)  # 1.5e12 Pa/m
KS = KN / KRATIO  # 1.0e12 Pa/m
WIDTH = 2 * RADIUS  # 2R with rmul = 1
MASS = DENSITY * math.pi * RADIUS**2

HEADER = """
dimension 2
units si
atom_style bpm/sphere
boundary f f p
newton on
comm_modify vel yes
region box block -0.01 0.01 -0.01 0.01 -0.001 0.001
create_box 1 box bond/types 1 extra/bond/per/atom 6 extra/special/per/atom 12
"""


def coeff(**overrides: object) -> str:
    """``bond_coeff 1 ...`` with the common values, overridden by keyword."""
    values: dict[str, object] = {
        "emod": EMOD,
        "kratio": KRATIO,
        "ten": 1.0e6,
        "coh": 2.0e7,
        "fa": 0.0,
        "fric": 0.4,
        "rmul": 1.0,
    }
    values.update(overrides)
    return "bond_coeff 1 " + " ".join(f"{k} {v}" for k, v in values.items())


def build(
    lmp: Any,
    atoms: Sequence[tuple[float, float]],
    bonds: Sequence[tuple[int, int]],
    *,
    style: str = "nr 2",
    bond_coeff: str | None = None,
    dt: float = 1.0e-6,
) -> None:
    """Create discs of radius RADIUS at ``atoms``, join ``bonds`` (stored on the first atom)."""
    cmds = [HEADER]
    for x, y in atoms:
        cmds.append(f"create_atoms 1 single {x!r} {y!r} 0.0")
    cmds += [
        f"set type 1 diameter {2 * RADIUS!r}",
        f"set type 1 density/disc {DENSITY!r}",
        "pair_style zero 0.003",
        "pair_coeff * *",
        f"bond_style flatjoint {style}",
        bond_coeff if bond_coeff is not None else coeff(),
        "special_bonds lj 0 1 1 coul 0 1 1",
    ]
    cmds += [f"create_bonds single/bond 1 {a} {b}" for a, b in bonds]
    cmds += [
        "fix planar all enforce2d",
        "compute cr all flatjoint/cracks",
        "compute bl all bond/local dist b1 b2 b3 b4 b5 b6 b7 b8",
        f"timestep {dt!r}",
        "thermo_style custom step c_cr[1] c_cr[2] c_cr[3]",
        "thermo 1000000",
    ]
    lmp.commands_string("\n".join(cmds))


@pytest.fixture
def lmp() -> Iterator[Any]:
    with open_lammps() as instance:
        yield instance


def counts(lmp: Any) -> list[int]:
    """compute flatjoint/cracks global vector as integers."""
    return [int(round(lmp.extract_compute("cr", STYLE_GLOBAL, TYPE_VECTOR)[k])) for k in range(6)]


def crack_rows(lmp: Any) -> np.ndarray:
    """compute flatjoint/cracks local array (step, id_lo, id_hi, element, mode, x, y)."""
    rows = lmp.numpy.extract_compute("cr", STYLE_LOCAL, TYPE_ARRAY)
    if rows is None:
        return np.zeros((0, 7))
    return np.atleast_2d(np.asarray(rows, dtype=float)).reshape(-1, 7).copy()


def bond_local(lmp: Any) -> np.ndarray:
    """compute bond/local rows: dist, nbonded, fn, fs, moment, gs, theta_b, us, mode."""
    rows = lmp.numpy.extract_compute("bl", STYLE_LOCAL, TYPE_ARRAY)
    return np.atleast_2d(np.asarray(rows, dtype=float)).copy()


def per_atom(lmp: Any, name: str) -> np.ndarray:
    """Per-atom array ordered by atom ID (LAMMPS sorts atoms in memory every 1000 steps)."""
    n = lmp.extract_global("nlocal")
    ids = np.array(lmp.numpy.extract_atom("id")[:n])
    values = np.array(lmp.numpy.extract_atom(name)[:n], dtype=float)
    return values[np.argsort(ids)]


def forces(lmp: Any) -> np.ndarray:
    return per_atom(lmp, "f")


def torques(lmp: Any) -> np.ndarray:
    return per_atom(lmp, "torque")


# ------------------------------------------------------------------------------------------------
# (a) pull to failure
# ------------------------------------------------------------------------------------------------


def test_pull_to_failure(lmp: Any) -> None:
    """Disc 2 pulled along +x at 0.01 m/s, disc 1 held, nr = 2, sigma_b = 1 MPa.

    After k steps the opening is delta = k * 1e-8 m and both elements carry
    sigma = k_n * delta = 1.5e4 * k Pa; tension failure at sigma > 1e6 Pa, i.e. k > 66.67:
    both elements break in tension at step 67. At step 66 the force on disc 2 is
    -k_n * 2R * t * delta = -1.5e12 * 2e-3 * 6.6e-7 = -1980 N (along x, towards disc 1).
    After failure the faces are open (gs > 0), so the force is exactly 0.

    Virial: the bond force on disc 1 is +1980 N at x_1 - x_2 = -d, so W_xx = -d * 1980 N m;
    compute pressure p_xx = W_xx / (Lx Ly) < 0 and the summed stress/atom xx = -W_xx > 0.
    """
    build(lmp, [(0.0, 0.0), (2 * RADIUS, 0.0)], [(1, 2)])
    lmp.commands_string(
        """
        group two id 2
        fix mv two move linear 0.01 0 0 units box
        compute p all pressure NULL virial
        compute s all stress/atom NULL virial
        compute ss all reduce sum c_s[1]
        thermo_style custom step c_p[1] c_ss c_cr[1]
        run 66
        """
    )
    delta = 66 * 1e-8
    f = forces(lmp)
    expected = -KN * WIDTH * delta
    assert f[1, 0] == pytest.approx(expected, rel=1e-9)
    assert f[0, 0] == pytest.approx(-expected, rel=1e-9)
    assert abs(f[0, 1]) < 1e-9 and abs(f[1, 1]) < 1e-9
    assert counts(lmp) == [2, 0, 0, 1, 1, 0]

    d = 2 * RADIUS + delta
    pxx = lmp.extract_compute("p", STYLE_GLOBAL, TYPE_VECTOR)[0]
    sxx = lmp.extract_compute("ss", STYLE_GLOBAL, TYPE_SCALAR)
    assert pxx < 0.0 and sxx > 0.0
    assert pxx == pytest.approx(-d * abs(expected) / (0.02 * 0.02), rel=1e-9)
    assert sxx == pytest.approx(d * abs(expected), rel=1e-9)

    lmp.command("run 1")
    assert np.all(forces(lmp) == 0.0)
    assert counts(lmp) == [0, 2, 0, 1, 0, 1]
    rows = crack_rows(lmp)
    assert rows.shape == (2, 7)
    assert list(rows[:, 0]) == [67, 67]
    assert sorted(rows[:, 3]) == [1, 2]
    assert list(rows[:, 4]) == [1, 1]
    assert list(rows[:, 1]) == [1, 1] and list(rows[:, 2]) == [2, 2]
    # centroids at x_c + xi t: x_c = R_1 + gc/2 on the axis, xi = -R/2 and +R/2, t = +y
    gc = 67e-8
    for row in rows:
        assert row[5] == pytest.approx(RADIUS + gc / 2, rel=1e-9)
        assert row[6] == pytest.approx((-0.5 if row[3] == 1 else 0.5) * RADIUS, rel=1e-9)

    lmp.command("run 10")
    assert np.all(forces(lmp) == 0.0)
    bl = bond_local(lmp)
    assert bl[0, 5] == pytest.approx(77e-8, rel=1e-6)  # gs > 0: open


# ------------------------------------------------------------------------------------------------
# (b) shear to failure, without and with a compressive preload
# ------------------------------------------------------------------------------------------------


def test_shear_to_failure_without_normal_stress(lmp: Any) -> None:
    """Disc 2 moved along +y (the tangent t) at 0.01 m/s; c_b = 1.005 MPa, phi_b = 30 deg.

    Shear displacement u_s = k * 1e-8 m; each element carries tau = k_s u_s = 1e4 * k Pa.
    Without normal stress tau_c = c_b: failure at k > 100.5, i.e. step 101, both elements
    in shear (mode 2). At step 100 the shear force on disc 2 is
    -k_s * 2R * t * u_s = -1e12 * 2e-3 * 1e-6 = -2000 N (along +y, resisting).
    (Second-order effects of the rotating normal, u_s^2/(2 d) ~ 2.5e-10 m of opening, shift
    the failure by < 0.03 step.)  After failure the open faces carry nothing.
    """
    build(
        lmp,
        [(0.0, 0.0), (2 * RADIUS, 0.0)],
        [(1, 2)],
        bond_coeff=coeff(ten=1e9, coh=1.005e6, fa=30.0),
    )
    lmp.commands_string(
        """
        group two id 2
        fix mv two move linear 0 0.01 0 units box
        run 100
        """
    )
    f = forces(lmp)
    assert f[1, 1] == pytest.approx(-KS * WIDTH * 100e-8, rel=1e-5)
    assert f[0, 1] == pytest.approx(KS * WIDTH * 100e-8, rel=1e-5)
    assert counts(lmp)[0] == 2
    lmp.command("run 1")
    rows = crack_rows(lmp)
    assert list(rows[:, 0]) == [101, 101]
    assert list(rows[:, 4]) == [2, 2]
    assert counts(lmp) == [0, 0, 2, 1, 0, 1]
    assert np.allclose(forces(lmp), 0.0, atol=1e-12)


def test_shear_to_failure_with_compressive_preload(lmp: Any) -> None:
    """As above, after first pushing disc 2 by delta_n = 2e-7 m (20 steps at -0.01 m/s).

    Normal stress sigma = -k_n delta_n = -3e5 Pa, so
    tau_c = c_b - sigma tan(phi_b) = 1.005e6 + 3e5 * tan(30 deg) = 1.178205e6 Pa.
    Shear failure at k_s * k * 1e-8 > tau_c, i.e. k > 117.82: the 118th shear step, which is
    timestep 20 + 118 = 138. Just before (shear step 117) the normal force on disc 2 is
    +k_n * 2R * t * delta_n = +600 N and the shear force -1e12 * 2e-3 * 1.17e-6 = -2340 N.
    """
    build(
        lmp,
        [(0.0, 0.0), (2 * RADIUS, 0.0)],
        [(1, 2)],
        bond_coeff=coeff(ten=1e9, coh=1.005e6, fa=30.0),
    )
    lmp.commands_string(
        """
        group two id 2
        fix push two move linear -0.01 0 0 units box
        run 20
        unfix push
        fix mv two move linear 0 0.01 0 units box
        run 117
        """
    )
    bl = bond_local(lmp)  # fn, fs in the contact frame (the normal has turned by u_s/d)
    assert bl[0, 2] == pytest.approx(KN * WIDTH * 2e-7, rel=5e-3)
    assert bl[0, 3] == pytest.approx(-KS * WIDTH * 117e-8, rel=1e-6)
    assert counts(lmp)[0] == 2
    lmp.command("run 1")
    rows = crack_rows(lmp)
    assert list(rows[:, 0]) == [138, 138]
    assert list(rows[:, 4]) == [2, 2]
    assert counts(lmp)[:3] == [0, 0, 2]


# ------------------------------------------------------------------------------------------------
# (c) bending: progressive failure from the tensile edge
# ------------------------------------------------------------------------------------------------


def test_bending_breaks_elements_one_at_a_time(lmp: Any) -> None:
    """Disc 2 spun about its own centre at omega = 10 rad/s (dt = 1e-6: 1e-5 rad per step),
    disc 1 held, nr = 4, sigma_b = 1 MPa, huge cohesion (no shear failure).

    Centroids xi_e = -0.75, -0.25, 0.25, 0.75 mm; g(xi) = gs - theta xi with gs = 0, so the
    elements at xi < 0 open: sigma_e = k_n theta |xi_e|.
    - element 1 (xi = -0.75 mm) fails when 1.5e12 * theta * 7.5e-4 > 1e6: theta > 8.889e-4,
      step 89;
    - element 2 (xi = -0.25 mm) fails when theta > 2.667e-3, step 267;
    - elements 3, 4 are in compression and never fail; the joint stays partly bonded.
    At step 50 (theta = 5e-4, all bonded): moment on disc 2 about x_c
    M = -k_n theta t 2R^3/3 = -1.5e12 * 5e-4 * 2e-9/3 = -0.5 N m; the spin also shears the
    interface, u_s = -r_j theta = -5e-7 m, so fs = +k_s 2R t |u_s| = +1000 N, and the torque on
    disc 2 is M - r_j fs = -0.5 - 1e-3 * 1000 = -1.5 N m (resisting the spin); the torque on
    disc 1 is -M - r_i fs = 0.5 - 1.0 = -0.5 N m.
    """
    period = 2 * math.pi / 10.0
    build(lmp, [(0.0, 0.0), (2 * RADIUS, 0.0)], [(1, 2)], style="nr 4", bond_coeff=coeff(coh=1e12))
    lmp.commands_string(
        f"""
        group two id 2
        fix rot two move rotate {2 * RADIUS!r} 0 0 0 0 1 {period!r}
        run 50
        """
    )
    bl = bond_local(lmp)
    assert bl[0, 6] == pytest.approx(5e-4, rel=1e-9)  # theta_b
    assert bl[0, 4] == pytest.approx(-0.5, rel=1e-9)  # moment
    assert bl[0, 3] == pytest.approx(1000.0, rel=1e-9)  # fs
    assert abs(bl[0, 2]) < 1e-6  # fn
    tq = torques(lmp)
    assert tq[1, 2] == pytest.approx(-1.5, rel=1e-9)
    assert tq[0, 2] == pytest.approx(-0.5, rel=1e-9)

    lmp.command("run 100")  # step 150: element 1 gone
    assert counts(lmp) == [3, 1, 0, 1, 0, 0]
    rows = crack_rows(lmp)
    assert rows[:, [0, 3, 4]].tolist() == [[89, 1, 1]]
    assert rows[0, 5] == pytest.approx(RADIUS, rel=1e-12)
    assert rows[0, 6] == pytest.approx(-0.75 * RADIUS, rel=1e-9)

    lmp.command("run 150")  # step 300: element 2 gone too, 3 and 4 still bonded
    assert counts(lmp) == [2, 2, 0, 1, 0, 0]
    rows = crack_rows(lmp)  # the crack list accumulates over runs
    assert rows[:, [0, 3, 4]].tolist() == [[89, 1, 1], [267, 2, 1]]


# ------------------------------------------------------------------------------------------------
# (d) sliding of an unbonded joint under compression
# ------------------------------------------------------------------------------------------------


def test_slit_joint_slides_at_coulomb_limit(lmp: Any) -> None:
    """Slit joint (bonded no, gap0 = 0), pushed by delta_n = 1e-7 m, then sheared.

    Normal force N = k_n * 2R * t * delta_n = 300 N (150 N per element); Coulomb cap
    mu N = 0.4 * 300 = 120 N. The shear force grows by k_s * 2R * t * 1e-8 = 20 N per step:
    after 3 shear steps fs = -60 N (elastic), after 20 steps it slides at fs = -mu N.
    A slit joint never had bonded elements, so it never counts a crack.
    """
    build(lmp, [(0.0, 0.0), (2 * RADIUS, 0.0)], [(1, 2)], bond_coeff=coeff(bonded="no"))
    lmp.commands_string(
        """
        group two id 2
        fix push two move linear -0.01 0 0 units box
        run 10
        unfix push
        fix mv two move linear 0 0.01 0 units box
        run 3
        """
    )
    bl = bond_local(lmp)
    assert bl[0, 1] == 0  # no bonded element
    # the turned normal opens the gap by u_s^2/(2d) = 2.25e-13 m: 2e-6 relative
    assert bl[0, 2] == pytest.approx(300.0, rel=1e-5)
    assert bl[0, 3] == pytest.approx(-60.0, rel=1e-6)
    lmp.command("run 17")
    bl = bond_local(lmp)
    fn, fs = bl[0, 2], bl[0, 3]
    assert fn == pytest.approx(300.0, rel=1e-3)
    assert fs == pytest.approx(-0.4 * fn, rel=1e-12)
    assert counts(lmp) == [0, 0, 0, 1, 0, 0]


# ------------------------------------------------------------------------------------------------
# (e) compression alone never breaks a joint
# ------------------------------------------------------------------------------------------------


def test_compression_never_breaks(lmp: Any) -> None:
    """Disc 2 pushed 1e-4 m into disc 1 (5 % of the centre distance; 100 steps at 1 m/s).

    The bonded elements carry sigma = -k_n delta = -1.5e8 Pa: no tension, no shear stress,
    so nothing fails; the force on disc 2 is +k_n * 2R * t * delta = +3e5 N.
    """
    build(lmp, [(0.0, 0.0), (2 * RADIUS, 0.0)], [(1, 2)])
    lmp.commands_string(
        """
        group two id 2
        fix push two move linear -1.0 0 0 units box
        run 100
        """
    )
    f = forces(lmp)
    assert f[1, 0] == pytest.approx(KN * WIDTH * 1e-4, rel=1e-9)
    assert counts(lmp) == [2, 0, 0, 1, 1, 0]
    assert crack_rows(lmp).shape[0] == 0


# ------------------------------------------------------------------------------------------------
# (f) the result does not depend on which atom stores the bond or on the atom order
# ------------------------------------------------------------------------------------------------


def _swap_run(order: str, bond: tuple[int, int]) -> dict[str, np.ndarray]:
    """Two free discs with general motion; returns the state of the left and right disc."""
    left, right = (0.0, 0.0), (2 * RADIUS + 1e-7, 1e-7)
    atoms = [left, right] if order == "lr" else [right, left]
    kin = {"left": (-0.3, 0.1, 400.0), "right": (0.2, -0.2, -300.0)}
    with open_lammps() as lmp:
        build(
            lmp, atoms, [bond], style="nr 3", bond_coeff=coeff(ten=5e5, coh=1e6, fa=20.0), dt=5e-8
        )
        names = ["left", "right"] if order == "lr" else ["right", "left"]
        for tag, name in enumerate(names, start=1):
            vx, vy, w = kin[name]
            lmp.command(f"set atom {tag} vx {vx} vy {vy} omega 0 0 {w}")
        lmp.commands_string(
            """
            fix 1 all nve/sphere disc
            fix 2 all enforce2d
            run 1500
            """
        )
        out = {}
        for key in ("x", "v", "omega", "f", "torque"):
            arr = per_atom(lmp, key)
            if order == "rl":
                arr = arr[::-1]
            out[key] = arr
        out["counts"] = np.array(counts(lmp), dtype=float)
    return out


def test_swap_invariance() -> None:
    """Bond 1-2 vs 2-1 (the storing atom changes) must give bit-identical results, and
    creating the atoms in the other order (the lower ID is the other disc, the normal flips)
    must give the same forces to round-off. The motion breaks some elements on the way,
    so element states and shear forces are exercised too (checked by equal crack counts)."""
    a = _swap_run("lr", (1, 2))
    b = _swap_run("lr", (2, 1))
    c = _swap_run("rl", (1, 2))
    assert a["counts"][1] + a["counts"][2] > 0  # something failed
    for key in ("x", "v", "omega", "f", "torque", "counts"):
        assert np.array_equal(a[key], b[key]), key
    for key in ("x", "v", "omega", "f", "torque"):
        scale = np.max(np.abs(a[key])) + 1e-300
        assert np.allclose(a[key], c[key], rtol=1e-9, atol=1e-9 * scale), key
    assert np.array_equal(a["counts"], c["counts"])


# ------------------------------------------------------------------------------------------------
# (g) momentum balance of a bonded cluster
# ------------------------------------------------------------------------------------------------


def _angular_momentum(lmp: Any) -> tuple[float, np.ndarray, float]:
    n = lmp.extract_global("nlocal")
    x = np.array(lmp.numpy.extract_atom("x")[:n])
    v = np.array(lmp.numpy.extract_atom("v")[:n])
    w = np.array(lmp.numpy.extract_atom("omega")[:n])
    m = np.array(lmp.numpy.extract_atom("rmass")[:n])
    r = np.array(lmp.numpy.extract_atom("radius")[:n])
    orbital = m * (x[:, 0] * v[:, 1] - x[:, 1] * v[:, 0])
    spin = 0.5 * m * r**2 * w[:, 2]
    scale = float(np.sum(np.abs(orbital)) + np.sum(np.abs(spin)))
    return float(np.sum(orbital) + np.sum(spin)), (m[:, None] * v).sum(axis=0), scale


def test_cluster_conserves_momentum_and_angular_momentum(lmp: Any) -> None:
    """Seven touching discs (a hexagon around a centre disc, 12 joints) with random velocities
    and spins, no damping. Every joint applies F_i = -F_j, and T_i + T_j = -(r_i + r_j) fs =
    -d fs balances the couple d fs of the pair forces, so velocity Verlet conserves the total
    linear momentum and the total angular momentum sum m (x v_y - y v_x) + I omega with
    I = m r^2 / 2 (fix nve/sphere disc) to round-off, whatever breaks."""
    pts = [(0.0, 0.0)] + [
        (2 * RADIUS * math.cos(k * math.pi / 3), 2 * RADIUS * math.sin(k * math.pi / 3))
        for k in range(6)
    ]
    bonds = [(1, k) for k in range(2, 8)] + [(k, k + 1) for k in range(2, 7)] + [(7, 2)]
    build(lmp, pts, bonds, style="nr 3", bond_coeff=coeff(ten=2e6, coh=4e6, fa=25.0), dt=5e-8)
    rng = np.random.default_rng(7)
    for tag in range(1, 8):
        vx, vy = rng.normal(0.0, 0.05, 2)
        w = rng.normal(0.0, 50.0)
        lmp.command(f"set atom {tag} vx {float(vx)!r} vy {float(vy)!r} omega 0 0 {float(w)!r}")
    lmp.commands_string(
        """
        fix 1 all nve/sphere disc
        fix 2 all enforce2d
        run 0
        """
    )
    l0, p0, scale = _angular_momentum(lmp)
    lmp.command("run 3000")
    l1, p1, _ = _angular_momentum(lmp)
    f = forces(lmp)
    assert np.max(np.abs(f)) > 1.0  # the joints do work
    assert np.all(np.abs(f.sum(axis=0)) <= 1e-12 * np.max(np.abs(f)) * len(f))
    assert abs(l1 - l0) <= 1e-10 * scale
    pscale = MASS * 0.05 * 7
    assert np.all(np.abs(p1 - p0) <= 1e-12 * pscale)
    c = counts(lmp)
    assert c[3] == 12


# ------------------------------------------------------------------------------------------------
# (h) axial oscillation of a free bonded pair
# ------------------------------------------------------------------------------------------------


def test_axial_oscillation_period_and_amplitude(lmp: Any) -> None:
    """Two free discs, v = -/+ 0.01 m/s along the axis, no damping, strengths huge.

    The joint is a linear spring k = k_n * 2R * t = 3e9 N/m between the masses (reduced mass
    m/2 = 4.1626e-3 kg): period T = 2 pi sqrt(m_red/k) = 7.401e-6 s. With dt = 1e-8 s (740
    steps a period) Verlet's period error is ~(omega dt)^2/24 ~ 3e-6. The kinetic energy
    oscillates between 0 and m v^2 = 8.3252e-7 J, and its peaks stay put (no damping, energy 0
    from the bond).
    """
    build(
        lmp,
        [(0.0, 0.0), (2 * RADIUS, 0.0)],
        [(1, 2)],
        bond_coeff=coeff(ten=1e12, coh=1e12),
        dt=1e-8,
    )
    lmp.commands_string(
        """
        velocity all set 0 0 0
        set atom 1 vx -0.01
        set atom 2 vx 0.01
        variable sep equal x[2]-x[1]-0.002
        compute kec all ke
        variable kin equal c_kec
        fix 1 all nve/sphere disc
        fix 2 all enforce2d
        fix rec all vector 1 v_sep v_kin
        run 3700
        """
    )
    n = 3700
    rec = np.array(
        [
            [lmp.extract_fix("rec", STYLE_GLOBAL, TYPE_ARRAY, i, j) for j in range(2)]
            for i in range(n)
        ]
    )
    sep, kin = rec[:, 0], rec[:, 1]
    dt = 1e-8
    t = dt * np.arange(1, n + 1)
    # downward zero crossings of the separation (it starts opening from 0)
    idx = np.where((sep[:-1] > 0) & (sep[1:] <= 0))[0]
    tc = t[idx] + dt * sep[idx] / (sep[idx] - sep[idx + 1])
    period = np.mean(np.diff(tc))
    expected = 2 * math.pi * math.sqrt((MASS / 2) / (KN * WIDTH))
    assert len(tc) >= 4
    assert period == pytest.approx(expected, rel=1e-4)
    ke_max = MASS * 0.01**2
    first, last = kin[: n // 5].max(), kin[-n // 5 :].max()
    assert first == pytest.approx(ke_max, rel=1e-3)
    assert last == pytest.approx(first, rel=1e-4)
    amplitude = 0.02 / math.sqrt(KN * WIDTH / (MASS / 2))
    assert np.max(sep) == pytest.approx(amplitude, rel=1e-3)


# ------------------------------------------------------------------------------------------------
# (i) joints start stress-free whatever the initial overlap or gap
# ------------------------------------------------------------------------------------------------


def test_stress_free_start_overlapping_and_separated(lmp: Any) -> None:
    """Pair A overlaps by 0.1 mm (d = 1.9 mm), pair B stands 0.1 mm apart (d = 2.1 mm).

    The reference state is stored at the first force call, so both joints start with zero
    force (a disc-contact law would push pair A apart with k * 1e-4 m). Pulling the right
    discs by 10 steps of 1e-8 m then gives the same force in both pairs,
    -k_n * 2R * t * 1e-7 = -300 N, since k_n = E*/(R_i + R_j) uses the radii, not d.
    """
    y_b = 0.005
    build(lmp, [(0.0, 0.0), (1.9e-3, 0.0), (0.0, y_b), (2.1e-3, y_b)], [(1, 2), (3, 4)])
    lmp.command("run 10")
    assert np.all(forces(lmp) == 0.0)
    assert np.all(torques(lmp) == 0.0)
    assert counts(lmp) == [4, 0, 0, 2, 2, 0]
    lmp.commands_string(
        """
        group right id 2 4
        fix mv right move linear 0.01 0 0 units box
        run 10
        """
    )
    f = forces(lmp)
    assert f[1, 0] == pytest.approx(-300.0, rel=1e-6)
    assert f[3, 0] == pytest.approx(-300.0, rel=1e-6)


# ------------------------------------------------------------------------------------------------
# (k) a slid-out joint becomes a frictional disc contact
# ------------------------------------------------------------------------------------------------


def test_slid_joint_turns_into_disc_contact(lmp: Any) -> None:
    """Slit joint (bonded no) with rmul = 0.1 (interface width 2R = 0.2 mm) between discs
    overlapping by delta = 1 um; disc 2 orbits disc 1 rigidly (fix move rotate about the centre
    of disc 1) at omega = 1000 rad/s, so d stays d0 and the faces slide by
    du_s = omega r_i dt = 1000 * (1e-3 - 0.5e-6) * 1e-6 = 1.0e-6 m per step.
    After ~200 steps |u_s| > 2R = 2e-4 m with no bonded element: the joint becomes a linear disc
    contact, k_n = E* 2 min(R) t/(R_i + R_j) = 3e9 N/m, k_s = 2e9 N/m, friction 0.4. Its overlap
    stays delta, so F_n = 3e9 * 1e-6 = 3000 N, and the shear force (2000 N more per step)
    slides at -mu F_n = -1200 N; the disc contact carries no moment.
    """
    delta = 1.0e-6
    period = 2 * math.pi / 1000.0
    build(
        lmp,
        [(0.0, 0.0), (2 * RADIUS - delta, 0.0)],
        [(1, 2)],
        bond_coeff=coeff(rmul=0.1, bonded="no"),
    )
    lmp.commands_string(
        f"""
        group two id 2
        fix orbit two move rotate 0 0 0 0 0 1 {period!r}
        run 150
        """
    )
    bl = bond_local(lmp)
    assert bl[0, 8] == 0  # still a flat joint
    assert bl[0, 7] == pytest.approx(150 * 1000.0 * (RADIUS - delta / 2) * 1e-6, rel=1e-6)
    lmp.command("run 150")
    bl = bond_local(lmp)
    assert bl[0, 8] == 1  # disc contact
    assert bl[0, 2] == pytest.approx(EMOD * delta, rel=1e-6)
    assert bl[0, 3] == pytest.approx(-0.4 * EMOD * delta, rel=1e-6)
    assert bl[0, 4] == 0.0
    assert counts(lmp) == [0, 0, 0, 1, 0, 0]


# ------------------------------------------------------------------------------------------------
# (j) bad input
# ------------------------------------------------------------------------------------------------

GOOD_STYLE = "bond_style flatjoint nr 2"
GOOD_COEFF = coeff()


def _deck(
    style: str = GOOD_STYLE,
    bond_coeff: str = GOOD_COEFF,
    *,
    dimension: int = 2,
    atom_style: str = "bpm/sphere",
    comm: str = "comm_modify vel yes",
    newton: str = "newton on",
    special: str = "special_bonds lj 0 1 1 coul 0 1 1",
    integrate: str = "fix integrate all nve/sphere disc",
    planar: str = "fix planar all enforce2d",
    box_bonds: int = 4,
) -> str:
    box_z = "-0.001 0.001"
    radius = f"set type 1 diameter {2 * RADIUS}\nset type 1 density/disc {DENSITY}"
    if atom_style == "bond":
        radius = "mass 1 1.0"
    elif dimension == 3:
        radius = f"set type 1 diameter {2 * RADIUS}\nset type 1 density {DENSITY}"
    return f"""
    dimension {dimension}
    units si
    atom_style {atom_style}
    boundary f f p
    {newton}
    {comm}
    region box block -0.01 0.01 -0.01 0.01 {box_z}
    create_box 1 box bond/types 1 extra/bond/per/atom {box_bonds} extra/special/per/atom 8
    create_atoms 1 single 0 0 0
    create_atoms 1 single 0.002 0 0
    {radius}
    pair_style zero 0.003
    pair_coeff * *
    {style}
    {bond_coeff}
    {special}
    create_bonds single/bond 1 1 2
    {integrate}
    {planar}
    run 0
    """


BAD_INPUT = {
    "missing rmul": (
        _deck(bond_coeff=GOOD_COEFF.replace(" rmul 1.0", "")),
        ["missing required coefficient rmul"],
    ),
    "missing coh": (
        _deck(bond_coeff=GOOD_COEFF.replace(" coh 20000000.0", "")),
        ["missing required coefficient coh"],
    ),
    "negative emod": (_deck(bond_coeff=coeff(emod=-1.0)), ["emod = -1", "> 0"]),
    "zero kratio": (_deck(bond_coeff=coeff(kratio=0.0)), ["kratio = 0", "> 0"]),
    "negative ten": (_deck(bond_coeff=coeff(ten=-5.0)), ["ten = -5", ">= 0"]),
    "negative ten_sd": (_deck(bond_coeff=coeff(ten_sd=-1.0)), ["ten_sd = -1", ">= 0"]),
    "negative coh": (_deck(bond_coeff=coeff(coh=-2.0)), ["coh = -2", ">= 0"]),
    "negative coh_sd": (_deck(bond_coeff=coeff(coh_sd=-3.0)), ["coh_sd = -3", ">= 0"]),
    "negative fric": (_deck(bond_coeff=coeff(fric=-0.1)), ["fric = -0.1", ">= 0"]),
    "negative gap0": (_deck(bond_coeff=coeff(gap0=-1e-6, bonded="no")), ["gap0 = -1e-06"]),
    "rmul zero": (_deck(bond_coeff=coeff(rmul=0.0)), ["rmul = 0", "(0, 1]"]),
    "rmul above one": (_deck(bond_coeff=coeff(rmul=1.5)), ["rmul = 1.5", "(0, 1]"]),
    "fa 90": (_deck(bond_coeff=coeff(fa=90.0)), ["fa = 90", "[0, 90)"]),
    "fa negative": (_deck(bond_coeff=coeff(fa=-1.0)), ["fa = -1", "[0, 90)"]),
    "gap0 with bonded yes": (_deck(bond_coeff=coeff(gap0=1e-6)), ["gap0", "bonded no"]),
    "unknown coeff keyword": (
        _deck(bond_coeff=coeff(stiff=1.0)),
        ["Unknown bond_coeff flatjoint keyword: stiff"],
    ),
    "nr zero": (_deck(style="bond_style flatjoint nr 0"), ["nr", "= 0", ">= 1"]),
    "nr missing": (_deck(style="bond_style flatjoint seed 5"), ["requires the nr keyword"]),
    "unknown style keyword": (
        _deck(style="bond_style flatjoint nr 2 foo 1"),
        ["Unknown bond_style flatjoint keyword: foo"],
    ),
    "resmode 2": (_deck(style="bond_style flatjoint nr 2 resmode 2"), ["resmode = 2"]),
    "seed 0": (_deck(style="bond_style flatjoint nr 2 seed 0"), ["seed = 0"]),
    "3d": (_deck(dimension=3, integrate=""), ["2D only"]),
    "no radius": (
        _deck(atom_style="bond", integrate=""),
        ["radius, omega and torque", "bpm/sphere"],
    ),
    "no ghost velocity": (_deck(comm=""), ["comm_modify vel yes"]),
    "newton bond off": (_deck(newton="newton on off"), ["newton_bond on"]),
    "special lj": (_deck(special="special_bonds lj 0 0 0 coul 0 1 1"), ["special_bonds lj 0 1 1"]),
    "special coul": (_deck(special="special_bonds lj 0 1 1 coul 0 0 0"), ["coul weights x 1 1"]),
    "duplicate coeff keyword": (
        _deck(bond_coeff=GOOD_COEFF + " emod 4e9"),
        ["bond_coeff flatjoint: keyword emod is given twice"],
    ),
    "nr overflows an int": (
        _deck(style="bond_style flatjoint nr 2000000000"),
        ["nr (elements per joint) = 2000000000 is out of range", "<= 1073741817"],
    ),
    "nr overflows the per-atom state": (
        _deck(style="bond_style flatjoint nr 300000000"),
        [
            "nr = 300000000 is too large for 4 bond slots per atom",
            "2400000048 joint-state values per atom exceed",
        ],
    ),
    "no enforce2d": (_deck(planar=""), ["requires fix enforce2d in a 2d run"]),
    "fix nve": (
        _deck(integrate="fix integrate all nve"),
        ["requires fix nve/sphere disc", ("fix integrate (style nve) integrates positions only")],
    ),
    "nve/sphere without disc": (
        _deck(integrate="fix integrate all nve/sphere"),
        ["requires the disc keyword of fix nve/sphere", "use fix integrate all nve/sphere disc"],
    ),
    "nve/bpm/sphere without disc": (
        _deck(integrate="fix integrate all nve/bpm/sphere"),
        ["requires the disc keyword of fix nve/bpm/sphere"],
    ),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_bad_input_is_rejected(case: str) -> None:
    deck, fragments = BAD_INPUT[case]
    with open_lammps() as lmp, pytest.raises(Exception) as info:
        lmp.commands_string(deck)
    message = str(info.value)
    for fragment in fragments:
        assert fragment in message, (case, message)


def test_good_deck_runs() -> None:
    """The deck the error cases are derived from is itself accepted (so each case fails for
    the reason it names)."""
    with open_lammps() as lmp:
        lmp.commands_string(_deck())
        assert lmp.get_natoms() == 2


def test_run_checks_wait_for_the_run() -> None:
    """``create_bonds many`` initializes LAMMPS (it needs a neighbor list) before the deck has
    defined fix enforce2d and the integrator: the enforce2d and integrator checks run when a run
    starts, so this order is accepted."""
    deck = _deck().replace(
        "create_bonds single/bond 1 1 2", "create_bonds many all all 1 0.0019 0.0021"
    )
    with open_lammps() as lmp:
        lmp.commands_string(deck)
        assert lmp.extract_global("nbonds") == 1


@pytest.mark.parametrize(
    "integrate",
    [
        "fix integrate all nve/bpm/sphere disc",
        "fix integrate two nve/sphere disc",
        "fix integrate two move linear 0 0 0 units box",
    ],
)
def test_disc_integrators_are_accepted(integrate: str) -> None:
    """nve/bpm/sphere disc is a disc integrator too; one jointed disc integrated and the other
    moved (or only moved) is fine."""
    deck = _deck(integrate="group two id 2\n" + integrate)
    with open_lammps() as lmp:
        lmp.commands_string(deck)
        assert lmp.get_natoms() == 2


def _state_after_run0(integrate: str) -> dict[str, np.ndarray]:
    deck = _deck(integrate=integrate).replace(
        "run 0",
        "set atom 1 vx 0.1 vy -0.2 omega 0 0 30\nset atom 2 vx -0.3 omega 0 0 -50\n"
        "displace_atoms all move 0 0 0\nrun 0",
    )
    with open_lammps() as lmp:
        lmp.commands_string(
            deck.replace("create_atoms 1 single 0.002 0 0", "create_atoms 1 single 0.0019 0.0001 0")
        )
        lmp.commands_string("set atom 2 x 0.00201 y 0.0002\nrun 0")
        return {k: per_atom(lmp, k) for k in ("x", "v", "omega", "f", "torque")}


def test_integrator_probe_leaves_the_state_untouched() -> None:
    """The disc check probes fix nve/sphere disc with one final_integrate() call at the start
    of each run: velocities, spins, forces and torques after ``run 0`` are bitwise those of the
    same deck without any integrator (where nothing is probed); the joint is loaded (disc 2
    moved after installation), so the forces are not zero."""
    probed = _state_after_run0("fix integrate all nve/sphere disc")
    plain = _state_after_run0("")
    assert np.any(probed["f"] != 0.0)
    assert np.any(probed["omega"] != 0.0)
    for key in plain:
        assert np.array_equal(probed[key], plain[key]), key


# ------------------------------------------------------------------------------------------------
# drawn strengths are reported through compute bond/local (b9 sigma_b, b10 c_b)
# ------------------------------------------------------------------------------------------------


def _strengths(seed: int, ten_sd: float, coh_sd: float) -> np.ndarray:
    """sigma_b, c_b of the 3 joints of a row of 4 discs, read after installation (run 0)."""
    with open_lammps() as lmp:
        build(
            lmp,
            [(k * 2 * RADIUS, 0.0) for k in range(4)],
            [(1, 2), (2, 3), (3, 4)],
            style=f"nr 2 seed {seed}",
            bond_coeff=coeff(ten_sd=ten_sd, coh_sd=coh_sd),
        )
        lmp.commands_string("compute st all bond/local b9 b10\nrun 0")
        rows = lmp.numpy.extract_compute("st", STYLE_LOCAL, TYPE_ARRAY)
        return np.atleast_2d(np.asarray(rows, dtype=float)).copy()


def test_drawn_strengths_are_reported() -> None:
    """Without scatter every joint has exactly ten = 1 MPa and coh = 20 MPa; with scatter the
    values are reproducible for one seed, differ for another, and are never negative."""
    exact = _strengths(1, 0.0, 0.0)
    assert exact.tolist() == [[1.0e6, 2.0e7]] * 3
    a = _strengths(5, 0.5e6, 1.0e7)
    b = _strengths(5, 0.5e6, 1.0e7)
    c = _strengths(6, 0.5e6, 1.0e7)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)
    assert (a >= 0).all() and (c >= 0).all()
    assert len({tuple(r) for r in a}) == 3  # each joint its own draw
