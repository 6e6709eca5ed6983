"""Multi-joint ``bond_style flatjoint`` models shared by ``test_flatjoint_parallel.py``.

Imported by the test for the serial runs, and run as a script by it under ``mpiexec -n 2``
for the parallel ones, so that both runs execute the very same deck::

    mpiexec -n 2 python tests/mpi_flatjoint_run.py specimen OUT.npz
    mpiexec -n 2 python tests/mpi_flatjoint_run.py strength OUT.npz --seed 8127

(``fjcal`` must be importable and the plugin findable, e.g. ``PYTHONPATH=.`` and
``FJCAL_PLUGIN=...`` in a source tree.)

Two models:

- *specimen*: a jittered hexagonal lattice of discs (radii 0.8-1 mm), every lattice
  neighbour pair joined by a flat joint with scattered strengths, pulled apart and sheared by
  its top and bottom rows (``fix move``), other contacts by ``pair_style granular``, Cundall
  local damping. The first elements break near step 700, 52 by step 900.
- *strength*: 1000 isolated two-disc pairs, one flat joint (``nr 1``) each, with scattered
  tensile strength and cohesion. Run twice: the right discs move away from their partners
  along the joint normal (*tension*), or orbit them (*shear*), by a fixed length per step.
  The step at which a joint breaks brackets its drawn tensile strength or cohesion, see
  :func:`strength_bounds`.

The script writes, on rank 0, an ``.npz`` file with the per-atom state sorted by atom ID, the
compute flatjoint/cracks vector, all crack records (gathered over the ranks, sorted) and the
decomposition (atoms owned by each rank, joints whose two atoms are owned by different ranks).
SI units; discs of unit thickness.
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjcal.session import open_lammps, preload_mpi

log = logging.getLogger("tests.mpi_flatjoint_run")

# library constants (lammps.constants), repeated so that lammps is imported only after MPI
STYLE_GLOBAL, STYLE_LOCAL = 0, 2
TYPE_VECTOR, TYPE_ARRAY = 1, 2

DENSITY = 2650.0  # kg/m^3
SPACING = 2.0e-3  # lattice spacing a, m
R_MAX = 1.0e-3  # largest disc radius, m
R_MIN = 0.8e-3  # smallest disc radius, m
JITTER = 0.05e-3  # centre jitter, +/- m per coordinate

# specimen: micro-properties and loading
SPEC_COLS, SPEC_ROWS = 14, 24  # 336 discs
SPEC_SEED = 8127  # bond_style seed (strength scatter)
SPEC_LATTICE_SEED = 20240611
SPEC_EMOD = 3.0e9
SPEC_COEFF = (
    f"emod {SPEC_EMOD} kratio 1.5 ten 2.0e6 ten_sd 4.0e5 coh 4.0e6 coh_sd 8.0e5 "
    "fa 30.0 fric 0.5 rmul 1.0"
)
SPEC_NR = 2
SPEC_DT = 1.0e-7  # s; w_max dt = 0.32 for this lattice (Verlet is stable below 2)
SPEC_V_TOP = (0.02, 0.1)  # m/s, top rows
SPEC_V_BOTTOM = (0.0, -0.1)  # m/s, bottom rows
SPEC_DAMPING = 0.7
SPEC_STEPS = 900  # steps to run in the parallel comparison (52 cracks by then)

# strength pairs: one joint type, both strengths scattered
STR_RADIUS = 1.0e-3
STR_EMOD = 3.0e9
STR_KRATIO = 1.5
STR_KN = STR_EMOD / (2 * STR_RADIUS)  # k_n = E*/(R_i + R_j) = 1.5e12 Pa/m
STR_KS = STR_KN / STR_KRATIO  # 1.0e12 Pa/m
STR_TEN, STR_TEN_SD = 1.0e6, 3.0e5  # truncated at -3.3 sd: a plain normal to 4e-4
STR_COH, STR_COH_SD = 2.0e6, 2.0e6  # truncated at -1 sd: strongly truncated
STR_PAIRS = 1000
STR_STEPS = 3000
STR_DT = 1.0e-6  # s (nothing is integrated: only fix move acts)
# per-step opening (tension) and sliding (shear): after STR_STEPS steps the stress reaches
# mean + 5.8 sd (tension) and mean + 5 sd (shear); one step is 1/360 and 1/500 of the sd
STR_DX_TENSION = 1.2 * (STR_TEN + 5.0 * STR_TEN_SD) / STR_KN / STR_STEPS
STR_DX_SHEAR = (STR_COH + 5.0 * STR_COH_SD) / STR_KS / STR_STEPS
STR_PITCH = 6.0e-3  # distance between pairs, m
STR_PER_ROW = 40
STR_MODES = ("tension", "shear")


@dataclass(frozen=True)
class Lattice:
    """Discs and joints of a model: positions (N, 2) m, radii (N,) m, joints (M, 2) 1-based IDs."""

    xy: NDArray[np.float64]
    radius: NDArray[np.float64]
    bonds: NDArray[np.int64]

    @property
    def n_atoms(self) -> int:
        return len(self.xy)


def hex_lattice(cols: int, rows: int, seed: int) -> Lattice:
    """A jittered hexagonal lattice of ``cols`` x ``rows`` discs, all lattice neighbours joined.

    Spacing :data:`SPACING`, radii uniform in [:data:`R_MIN`, :data:`R_MAX`], centres jittered by
    up to :data:`JITTER`; the joints are the pairs at one lattice spacing in the unjittered
    lattice (3 per disc on average, 6 inside), so next-nearest neighbours (sqrt 3 a apart, at
    least 1.46 mm of gap) start out of contact. Half the joints, at random, list the higher
    atom ID first, so that they are stored by that atom (``read_data`` stores a bond with its
    first atom under ``newton_bond on``).
    """
    rng = np.random.default_rng(seed)
    ij = [(i, j) for j in range(rows) for i in range(cols)]
    base = np.array(
        [(SPACING * (i + 0.5 * (j % 2)), SPACING * j * math.sqrt(3.0) / 2.0) for i, j in ij]
    )
    bonds = []
    for a in range(len(base)):
        d = np.hypot(*(base[a + 1 :] - base[a]).T)
        for b in np.nonzero(d < 1.01 * SPACING)[0]:
            bonds.append((a + 1, a + 2 + int(b)))
    xy = base + rng.uniform(-JITTER, JITTER, size=base.shape)
    radius = rng.uniform(R_MIN, R_MAX, size=len(base))
    pairs = np.array(bonds, dtype=np.int64)
    swap = rng.random(len(pairs)) < 0.5
    pairs[swap] = pairs[swap][:, ::-1]
    return Lattice(xy, radius, pairs)


def write_data(path: Path, lattice: Lattice, margin: float) -> None:
    """LAMMPS data file (``atom_style bpm/sphere``) with a Bonds section; masses are set later
    with ``set density/disc`` (the density column is only a placeholder)."""
    lo = lattice.xy.min(axis=0) - margin
    hi = lattice.xy.max(axis=0) + margin
    lines = [
        "fjcal test lattice (tests/mpi_flatjoint_run.py)",
        "",
        f"{lattice.n_atoms} atoms",
        "1 atom types",
        f"{len(lattice.bonds)} bonds",
        "1 bond types",
        "",
        f"{float(lo[0])!r} {float(hi[0])!r} xlo xhi",
        f"{float(lo[1])!r} {float(hi[1])!r} ylo yhi",
        "-0.5 0.5 zlo zhi",
        "",
        "Atoms # bpm/sphere",
        "",
    ]
    for k, ((x, y), r) in enumerate(zip(lattice.xy, lattice.radius, strict=True), start=1):
        lines.append(f"{k} 1 1 {float(2 * r)!r} {DENSITY!r} {float(x)!r} {float(y)!r} 0.0")
    lines += ["", "Bonds", ""]
    lines += [f"{n} 1 {a} {b}" for n, (a, b) in enumerate(lattice.bonds, start=1)]
    path.write_text("\n".join(lines) + "\n")


# ------------------------------------------------------------------------------------------------
# specimen


def specimen_lattice() -> Lattice:
    return hex_lattice(SPEC_COLS, SPEC_ROWS, SPEC_LATTICE_SEED)


def specimen_groups(lattice: Lattice) -> tuple[list[int], list[int]]:
    """Atom IDs of the two top rows and of the two bottom rows (the moving platens)."""
    y = lattice.xy[:, 1]
    step = SPACING * math.sqrt(3.0) / 2.0
    top = np.nonzero(y > y.max() - 1.5 * step)[0] + 1
    bottom = np.nonzero(y < y.min() + 1.5 * step)[0] + 1
    return [int(i) for i in top], [int(i) for i in bottom]


def specimen_system(data: Path, lattice: Lattice) -> list[str]:
    """Commands that define the specimen; everything they set is stored in a restart file."""
    top, bottom = specimen_groups(lattice)
    return [
        "dimension 2",
        "units si",
        "atom_style bpm/sphere",
        "boundary f f p",
        "newton on",
        "processors * 1 1",  # ranks side by side: the horizontal cracks cross their boundary
        f"read_data {data}",
        f"set type 1 density/disc {DENSITY!r}",
        "special_bonds lj 0 1 1 coul 0 1 1",
        "pair_style granular",
        (
            f"pair_coeff * * hooke {SPEC_EMOD!r} 0.0 tangential linear_history "
            f"{SPEC_EMOD / 1.5!r} 0.0 0.5"
        ),
        f"bond_style flatjoint nr {SPEC_NR} seed {SPEC_SEED}",
        f"bond_coeff 1 {SPEC_COEFF}",
        "group top id " + " ".join(map(str, top)),
        "group bottom id " + " ".join(map(str, bottom)),
        "group inner subtract all top bottom",
        f"timestep {SPEC_DT!r}",
    ]


def specimen_settings() -> list[str]:
    """Commands that are not stored in a restart file: re-issued after ``read_restart``."""
    return [
        "atom_modify sort 0 0.0",
        f"comm_modify vel yes cutoff {4 * SPACING!r}",
        f"neighbor {0.1 * SPACING!r} bin",
        "neigh_modify delay 0 every 1 check yes",
        f"fix top top move linear {SPEC_V_TOP[0]!r} {SPEC_V_TOP[1]!r} 0.0 units box",
        f"fix bottom bottom move linear {SPEC_V_BOTTOM[0]!r} {SPEC_V_BOTTOM[1]!r} 0.0 units box",
        "fix integrate inner nve/sphere disc",
        "fix planar all enforce2d",
        f"fix damping inner damping/cundall {SPEC_DAMPING!r} {SPEC_DAMPING!r}",
        "compute cr all flatjoint/cracks",
        "compute pl all property/local batom1 batom2",
        "thermo_style custom step c_cr[1] c_cr[2] c_cr[3]",
        "thermo 0",
    ]


# ------------------------------------------------------------------------------------------------
# strength pairs


def strength_lattice() -> Lattice:
    """:data:`STR_PAIRS` isolated pairs of touching discs of radius :data:`STR_RADIUS`, joint
    normal along +x: pair k is atoms 2k + 1 (left) and 2k + 2 (right), joint (2k + 1, 2k + 2)."""
    xy = []
    for k in range(STR_PAIRS):
        x0 = STR_PITCH * (k % STR_PER_ROW)
        y0 = STR_PITCH * (k // STR_PER_ROW)
        xy += [(x0, y0), (x0 + 2 * STR_RADIUS, y0)]
    bonds = [(2 * k + 1, 2 * k + 2) for k in range(STR_PAIRS)]
    return Lattice(np.array(xy), np.full(2 * STR_PAIRS, STR_RADIUS), np.array(bonds, np.int64))


def strength_deck(data: Path, seed: int, mode: str) -> list[str]:
    """The pull-out deck. The left discs stay put (nothing is integrated); the right discs move

    - ``tension``: along the normal +x by :data:`STR_DX_TENSION` per step, so g_s(k) = k dx;
    - ``shear``: on a circle about their partner's centre (``fix move variable``, no spin), by
      :data:`STR_DX_SHEAR` of arc per step, so d = d_0, g_s = 0, theta_b = 0 and the relative
      velocity is along the tangent: u_s(k) = k dx exactly.
    """
    if mode not in STR_MODES:
        raise ValueError(f"mode = {mode!r}: must be one of {STR_MODES}")
    coeff = (
        f"emod {STR_EMOD!r} kratio {STR_KRATIO!r} ten {STR_TEN!r} ten_sd {STR_TEN_SD!r} "
        f"coh {STR_COH!r} coh_sd {STR_COH_SD!r} fa 0.0 fric 0.5 rmul 1.0"
    )
    right = " ".join(str(2 * k + 2) for k in range(STR_PAIRS))
    d = 2 * STR_RADIUS
    rate = STR_DX_SHEAR / (d * STR_DT)  # angular speed of the orbit, rad/s
    if mode == "tension":
        motion = [f"fix pull right move linear {STR_DX_TENSION / STR_DT!r} 0.0 0.0 units box"]
    else:
        motion = [
            f"variable ux equal {d!r}*(cos({rate!r}*time)-1.0)",
            f"variable uy equal {d!r}*sin({rate!r}*time)",
            f"variable vx equal -{d * rate!r}*sin({rate!r}*time)",
            f"variable vy equal {d * rate!r}*cos({rate!r}*time)",
            "fix pull right move variable v_ux v_uy NULL v_vx v_vy NULL units box",
        ]
    return [
        "dimension 2",
        "units si",
        "atom_style bpm/sphere",
        "boundary f f p",
        "newton on",
        f"comm_modify vel yes cutoff {2 * STR_PITCH!r}",
        f"read_data {data}",
        f"set type 1 density/disc {DENSITY!r}",
        "special_bonds lj 0 1 1 coul 0 1 1",
        f"pair_style zero {3 * STR_RADIUS!r}",
        "pair_coeff * *",
        f"bond_style flatjoint nr 1 seed {seed}",
        f"bond_coeff 1 {coeff}",
        f"group right id {right}",
        *motion,
        "fix planar all enforce2d",
        "compute cr all flatjoint/cracks",
        "compute pl all property/local batom1 batom2",
        f"timestep {STR_DT!r}",
        "thermo 0",
    ]


def break_steps(cracks: NDArray[np.float64], mode: str) -> NDArray[np.int64]:
    """Break step of each pair from the gathered crack rows (step, id_lo, id_hi, element, mode,
    x, y) of a :func:`strength_deck` run.

    Raises
    ------
    ValueError
        If a joint broke twice, in the other mode, or not at all.
    """
    expected = STR_MODES.index(mode) + 1  # 1 tension, 2 shear
    step = np.zeros(STR_PAIRS, dtype=np.int64)
    for row in cracks:
        pair = int(row[1]) // 2  # id_lo = 2k + 1
        if int(row[2]) != int(row[1]) + 1 or step[pair] != 0:
            raise ValueError(f"unexpected crack record {row.tolist()}")
        if int(row[4]) != expected:
            raise ValueError(f"pair {pair} broke in mode {int(row[4])}, expected {expected}")
        step[pair] = int(row[0])
    if np.any(step == 0):
        raise ValueError(f"{int(np.sum(step == 0))} joints did not break in {STR_STEPS} steps")
    return step


def strength_bounds(
    step: NDArray[np.int64], mode: str
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Bracket of each joint's strength from its break step, Pa.

    A joint breaks at the first step k whose element stress exceeds its strength: in tension
    sigma = k_n g_s = k_n k dx_t > sigma_b, in shear (fa = 0) tau = k_s u_s = k_s k dx_s > c_b,
    so the strength lies in [s (k - 1), s k) with s the stress increment of one step.
    """
    unit = STR_KN * STR_DX_TENSION if mode == "tension" else STR_KS * STR_DX_SHEAR
    return (step - 1) * unit, step * unit


# ------------------------------------------------------------------------------------------------
# state gathered over the ranks


def _local_rows(lmp: Any, compute: str, ncols: int) -> NDArray[np.float64]:
    rows = lmp.numpy.extract_compute(compute, STYLE_LOCAL, TYPE_ARRAY)
    if rows is None:
        return np.zeros((0, ncols))
    return np.asarray(rows, dtype=float).reshape(-1, ncols).copy()


def snapshot(lmp: Any, comm: Any) -> dict[str, NDArray[Any]]:
    """The state of the whole model, the same on every rank.

    Keys: ``id``, ``x``, ``v``, ``omega``, ``f``, ``torque`` (per atom, sorted by ID; x, v, f
    have columns x, y; omega and torque the z component), ``counts`` (compute flatjoint/cracks
    vector), ``cracks`` (all crack rows, sorted by step, IDs, element), ``owned`` (atoms per
    rank), ``cross`` (joints per rank whose partner atom is owned by another rank),
    ``cracks_per_rank`` (crack rows recorded by each rank), ``rank`` (owner of each atom).
    """
    n = lmp.extract_global("nlocal")
    ids = np.array(lmp.numpy.extract_atom("id")[:n], dtype=np.int64)
    local = {"id": ids}
    for name, cols in (
        ("x", [0, 1]),
        ("v", [0, 1]),
        ("f", [0, 1]),
        ("omega", [2]),
        ("torque", [2]),
    ):
        local[name] = np.array(lmp.numpy.extract_atom(name)[:n], dtype=float)[:, cols]
    joints = _local_rows(lmp, "pl", 2).astype(np.int64)
    mine = set(ids.tolist())
    cross = sum(1 for a, b in joints if a not in mine or b not in mine)
    cracks = _local_rows(lmp, "cr", 7)
    counts = np.array(lmp.numpy.extract_compute("cr", STYLE_GLOBAL, TYPE_VECTOR), dtype=float)

    parts = comm.allgather((local, cross, cracks))
    local_rank = [np.full(len(p[0]["id"]), rank, dtype=np.int64) for rank, p in enumerate(parts)]
    out: dict[str, NDArray[Any]] = {}
    all_ids = np.concatenate([p[0]["id"] for p in parts])
    order = np.argsort(all_ids, kind="stable")
    out["id"] = all_ids[order]
    for name in ("x", "v", "f", "omega", "torque"):
        values = np.concatenate([p[0][name] for p in parts])[order]
        out[name] = values[:, 0] if values.shape[1] == 1 else values
    rows = np.concatenate([p[2] for p in parts])
    if len(rows):
        rows = rows[np.lexsort((rows[:, 3], rows[:, 2], rows[:, 1], rows[:, 0]))]
    out["cracks"] = rows
    out["counts"] = counts.copy()
    out["rank"] = np.concatenate(local_rank)[order]
    out["owned"] = np.array([len(p[0]["id"]) for p in parts], dtype=np.int64)
    out["cross"] = np.array([p[1] for p in parts], dtype=np.int64)
    out["cracks_per_rank"] = np.array([len(p[2]) for p in parts], dtype=np.int64)
    return out


# ------------------------------------------------------------------------------------------------
# runs


def run_specimen(lmp: Any, comm: Any, workdir: Path, steps: int) -> dict[str, NDArray[Any]]:
    """Build the specimen in ``lmp``, run ``steps`` steps and return :func:`snapshot`."""
    lattice = specimen_lattice()
    data = workdir / "specimen.data"
    if comm.Get_rank() == 0:
        write_data(data, lattice, margin=10 * SPACING)
    comm.Barrier()
    lmp.commands_list(specimen_system(data, lattice) + specimen_settings())
    lmp.command(f"run {steps}")
    return snapshot(lmp, comm)


def run_strength(
    lmp: Any, comm: Any, workdir: Path, seed: int, mode: str
) -> dict[str, NDArray[Any]]:
    """Build the strength pairs in ``lmp``, load them in ``mode`` and return :func:`snapshot`."""
    data = workdir / "pairs.data"
    if comm.Get_rank() == 0 and not data.exists():
        write_data(data, strength_lattice(), margin=2 * STR_PITCH)
    comm.Barrier()
    lmp.commands_list(strength_deck(data, seed, mode))
    lmp.command(f"run {STR_STEPS}")
    return snapshot(lmp, comm)


def main(argv: list[str] | None = None) -> int:
    """Run one case on MPI_COMM_WORLD and write its :func:`snapshot` (rank 0)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("case", choices=["specimen", "strength"])
    parser.add_argument("output", type=Path, help=".npz file written by rank 0")
    parser.add_argument("--seed", type=int, default=SPEC_SEED, help="strength: bond_style seed")
    parser.add_argument("--steps", type=int, default=SPEC_STEPS, help="specimen: steps to run")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")

    preload_mpi()
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    workdir = args.output.resolve().parent
    result: dict[str, NDArray[Any]] = {}
    if args.case == "specimen":
        with open_lammps(comm=comm) as lmp:
            result = run_specimen(lmp, comm, workdir, args.steps)
    else:
        for mode in STR_MODES:
            with open_lammps(comm=comm) as lmp:
                part = run_strength(lmp, comm, workdir, args.seed, mode)
            result.update({f"{mode}_{key}": value for key, value in part.items()})
    result["nprocs"] = np.array(comm.Get_size())
    if comm.Get_rank() == 0:
        np.savez(args.output, **result)
        log.info("wrote %s (%d ranks)", args.output, comm.Get_size())
    return 0


if __name__ == "__main__":
    sys.exit(main())
