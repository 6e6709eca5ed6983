"""``fix flatjoint/wall`` (frictionless plane wall: held, moved, servo) against hand-worked values.

Every test runs a tiny 2D LAMMPS model through the Python API with the compiled plugin
(``FJCAL_PLUGIN`` or the installed package); the module is skipped when the plugin is missing.
The discs are not integrated (no fix nve), so they stay where they are put and every number
follows from the wall law alone.

Common numbers (SI, unit thickness): disc radius r = 1 mm; wall stiffness kn = 1e9 N/m;
dt = 1e-6 s. A disc whose centre is 0.9 mm from the face overlaps it by 0.1 mm and is pushed
back with kn * 1e-4 = 1e5 N.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest

from fjcal.session import open_lammps

pytestmark = [
    pytest.mark.lammps,
    pytest.mark.requires_plugin,
]

STYLE_GLOBAL, TYPE_VECTOR = 0, 1  # lammps.constants, repeated (lammps imported after MPI)

RADIUS = 1.0e-3
KN = 1.0e9
DT = 1.0e-6

HEADER = f"""
dimension 2
units si
atom_style sphere
atom_modify map array
boundary f f p
region box block -0.05 0.05 -0.05 0.05 -0.001 0.001
create_box 1 box
timestep {DT!r}
"""


@pytest.fixture
def lmp() -> Iterator[Any]:
    with open_lammps() as instance:
        yield instance


def discs(lmp: Any, *centres: tuple[float, float]) -> None:
    cmds = [HEADER] + [f"create_atoms 1 single {x!r} {y!r} 0.0" for x, y in centres]
    cmds += [f"set type 1 diameter {2 * RADIUS!r}", "set type 1 density/disc 2650.0"]
    lmp.commands_string("\n".join(cmds))


def wall(lmp: Any, name: str) -> list[float]:
    """Global vector of wall ``name``: contacts, force, stress, position, displacement, speed."""
    return [lmp.extract_fix(name, STYLE_GLOBAL, TYPE_VECTOR, k) for k in range(6)]


def force(lmp: Any, atom_id: int) -> tuple[float, float]:
    f = lmp.numpy.extract_atom("f")
    i = lmp.extract_global("nlocal")
    ids = list(lmp.numpy.extract_atom("id")[:i])
    row = f[ids.index(atom_id)]
    return float(row[0]), float(row[1])


@pytest.mark.parametrize(
    ("face", "centre", "push"),
    [
        ("yhi", (0.0, 0.0101 - 0.0009), (0.0, -1.0)),
        ("ylo", (0.0, -0.0101 + 0.0009), (0.0, 1.0)),
        ("xhi", (0.0101 - 0.0009, 0.0), (-1.0, 0.0)),
        ("xlo", (-0.0101 + 0.0009, 0.0), (1.0, 0.0)),
    ],
)
def test_held_wall_pushes_back_by_kn_times_overlap(
    lmp: Any, face: str, centre: tuple[float, float], push: tuple[float, float]
) -> None:
    """Face at +-10.1 mm, disc centre 0.9 mm inside it: overlap 0.1 mm, force 1e5 N into the
    specimen; a second disc 1.1 mm from the face does not touch it. Stress = force / length
    with length 0.02 m: 5e6 Pa."""
    far = tuple(
        c + 0.0002 * u for c, u in zip(centre, push, strict=True)
    )  # 0.2 mm farther in: 1.1 mm
    discs(lmp, centre, far)
    pos = 0.0101 if face[1] == "h" else -0.0101
    lmp.commands_string(f"fix w all flatjoint/wall {face} {pos!r} {KN!r} length 0.02\nrun 0")
    n, f, s, p, d, v = wall(lmp, "w")
    assert n == 1.0
    assert f == pytest.approx(KN * 1e-4, rel=1e-9)
    assert s == pytest.approx(KN * 1e-4 / 0.02, rel=1e-9)
    assert (p, d, v) == (pos, 0.0, 0.0)
    fx, fy = force(lmp, 1)
    assert fx == pytest.approx(push[0] * KN * 1e-4, rel=1e-9, abs=1e-9)
    assert fy == pytest.approx(push[1] * KN * 1e-4, rel=1e-9, abs=1e-9)
    assert force(lmp, 2) == (0.0, 0.0)
    lmp.command("run 10")  # held: nothing moves
    assert wall(lmp, "w")[3:] == [pos, 0.0, 0.0]


def test_move_ramps_the_speed_then_keeps_it(lmp: Any) -> None:
    """move v = -0.5 m/s over R = 4 steps: speeds -0.125, -0.25, -0.375, -0.5, -0.5, ... so after
    k steps the outward displacement is -0.5 dt (k(k+1)/8) for k < 4 and -0.5 dt (k - 1.5)
    after: -0.5e-6 * 0.75 = -3.75e-7 m at k = 2, -0.5e-6 * 8.5 = -4.25e-6 m at k = 10."""
    discs(lmp, (0.0, 0.0))
    lmp.commands_string(f"fix w all flatjoint/wall yhi 0.02 {KN!r} move -0.5 4\nrun 2")
    _, _, _, p, d, v = wall(lmp, "w")
    assert d == pytest.approx(-3.75e-7, rel=1e-12)
    assert p == pytest.approx(0.02 - 3.75e-7, rel=1e-14)
    assert v == pytest.approx(-0.25, rel=1e-14)
    lmp.command("run 8")
    _, _, _, p, d, v = wall(lmp, "w")
    assert d == pytest.approx(-4.25e-6, rel=1e-12)
    assert v == -0.5
    # a lower wall moving "outward" goes towards -y
    lmp.commands_string(
        f"fix b all flatjoint/wall ylo -0.02 {KN!r}\nfix_modify b move 1.0 0\nrun 3"
    )
    assert wall(lmp, "b")[3] == pytest.approx(-0.02 - 3 * DT, rel=1e-12)
    assert wall(lmp, "b")[4] == pytest.approx(3 * DT, rel=1e-12)


def test_servo_halves_the_stress_error_every_step(lmp: Any) -> None:
    """One fixed disc, overlap delta0 = 0.1 mm (F = 1e5 N), target 2e6 Pa on L = 0.02 m
    (4e4 N, delta* = 4e-5 m). PFC servo: v = 0.5 (F - target L) / (kn dt), so the wall
    steps out by 0.5 (delta - delta*): the error halves every step, delta_k - delta* =
    6e-5 / 2^k, while |v| stays under vlimit = 100 m/s (first step: 30 m/s)."""
    discs(lmp, (0.0, 0.0))
    lmp.commands_string(f"fix w all flatjoint/wall yhi 0.0009 {KN!r} length 0.02 servo 2.0e6 100.0")
    for k in range(1, 6):
        lmp.command("run 1")
        _, _, _, p, _, v = wall(lmp, "w")
        delta = RADIUS - p
        assert delta - 4e-5 == pytest.approx(6e-5 / 2**k, rel=1e-6)
        assert v == pytest.approx(0.5 * 6e-5 / 2 ** (k - 1) / DT, rel=1e-6)
    # the force after the last step (delta_5 read before the move): 1e9 (4e-5 + 6e-5/32)
    assert wall(lmp, "w")[1] == pytest.approx(KN * (4e-5 + 6e-5 / 16), rel=1e-6)


def test_stress_sum_takes_one_term_per_step(lmp: Any) -> None:
    """Elements 7 and 8: the stress summed over MD steps and their count (run setups not
    counted). In the error-halving servo above the force of step k is read at the position
    after k - 1 moves: F_k = kn (4e-5 + 6e-5 / 2^(k-1)), so over 5 steps the sum of F_k / L is
    5e10 (5 * 4e-5 + 6e-5 * 1.9375) = 1.58125e7 Pa; two runs add up, the window mean is the
    difference quotient."""
    discs(lmp, (0.0, 0.0))
    lmp.commands_string(
        f"fix w all flatjoint/wall yhi 0.0009 {KN!r} length 0.02 servo 2.0e6 100.0\nrun 0"
    )
    read = lambda: [lmp.extract_fix("w", STYLE_GLOBAL, TYPE_VECTOR, k) for k in (6, 7)]  # noqa: E731
    assert read() == [0.0, 0.0]
    lmp.command("run 2")
    s2, n2 = read()
    lmp.command("run 3")
    s5, n5 = read()
    assert (n2, n5) == (2.0, 5.0)
    assert s5 == pytest.approx(KN / 0.02 * (5 * 4e-5 + 6e-5 * 1.9375), rel=1e-9)
    # steps 3..5: positions after 2, 3, 4 moves
    window = KN / 0.02 * (3 * 4e-5 + 6e-5 * (1 / 4 + 1 / 8 + 1 / 16)) / 3
    assert (s5 - s2) / (n5 - n2) == pytest.approx(window, rel=1e-9)


def test_servo_speed_limit_and_closing_without_contact(lmp: Any) -> None:
    """vlimit = 1 m/s: the wall 0.1 mm off the disc (no contact) closes at 1 m/s, 1e-6 m per
    step; a wall with too much stress backs off at 1 m/s, not at 0.5 (F - target L)/(kn dt)."""
    discs(lmp, (0.0, 0.0))
    lmp.commands_string(f"""
        fix up all flatjoint/wall yhi 0.0011 {KN!r} length 0.02 servo 1.0e5 1.0
        fix lo all flatjoint/wall ylo -0.0009 {KN!r} length 0.02 servo 1.0e5 1.0
        run 5
    """)
    n, f, _, p, d, v = wall(lmp, "up")
    assert (n, f) == (0.0, 0.0)
    assert (d, v) == (pytest.approx(-5e-6, rel=1e-12), -1.0)
    assert p == pytest.approx(0.0011 - 5e-6, rel=1e-12)
    n, f, _, p, d, v = wall(lmp, "lo")
    assert n == 1.0 and f > 0.0
    assert (d, v) == (pytest.approx(5e-6, rel=1e-12), 1.0)


def test_length_between_two_walls(lmp: Any) -> None:
    """Platen stress over the distance between two lateral walls: 0.03 - (-0.01) = 0.04 m."""
    discs(lmp, (0.0, 0.0))
    lmp.commands_string(f"""
        fix left all flatjoint/wall xlo -0.01 {KN!r}
        fix right all flatjoint/wall xhi 0.03 {KN!r}
        fix top all flatjoint/wall yhi 0.0009 {KN!r} length left right
        run 0
    """)
    _, f, s, _, _, _ = wall(lmp, "top")
    assert f == pytest.approx(1e5, rel=1e-9)
    assert s == pytest.approx(1e5 / 0.04, rel=1e-9)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ("zhi 0.0 1e9", "face must be xlo, xhi, ylo or yhi"),
        ("yhi 0.0 -1e9", "kn must be > 0"),
        ("yhi 0.0 1e9 bogus 1", "unknown keyword bogus"),
        ("yhi 0.0 1e9 servo 1e5 0.0", "vlimit must be > 0"),
        ("yhi 0.0 1e9 move 1.0 -3", "ramp must be >= 0"),
        ("yhi 0.0 1e9 length 0.0", "length must be > 0"),
    ],
)
def test_bad_arguments_are_rejected(lmp: Any, args: str, message: str) -> None:
    discs(lmp, (0.0, 0.0))
    with pytest.raises(Exception, match=message):
        lmp.command(f"fix w all flatjoint/wall {args}")


def test_length_fix_must_be_a_wall(lmp: Any) -> None:
    discs(lmp, (0.0, 0.0))
    lmp.commands_string(f"fix nve all nve\nfix w all flatjoint/wall yhi 0.01 {KN!r} length nve nve")
    with pytest.raises(Exception, match="not a flatjoint/wall fix"):
        lmp.command("run 0")


def test_length_of_one_wall_twice_is_rejected(lmp: Any) -> None:
    """``length w w``: the distance from a face to itself is always 0, so the stress would be
    infinite; refused when the run starts, naming the fix."""
    discs(lmp, (0.0, 0.0))
    lmp.command(f"fix w all flatjoint/wall yhi 0.01 {KN!r} length w w")
    with pytest.raises(Exception, match="length w w names one wall twice"):
        lmp.command("run 0")


def test_zero_length_between_two_walls_is_rejected(lmp: Any) -> None:
    """Two lateral walls with their faces at the same x: the length between them is 0, and
    the platen between them refuses to divide its force by it."""
    discs(lmp, (0.0, 0.0))
    lmp.commands_string(f"""
        fix left all flatjoint/wall xlo 0.005 {KN!r}
        fix right all flatjoint/wall xhi 0.005 {KN!r}
        fix top all flatjoint/wall yhi 0.0009 {KN!r} length left right
    """)
    with pytest.raises(Exception, match="wall length between fixes left and right is 0"):
        lmp.command("run 0")
