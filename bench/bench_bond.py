"""Bond throughput: ``bond_style flatjoint nr 2`` against LAMMPS's ``bond_style bpm/rotational``.

Both styles run on the same 2D assembly in the same process: a jittered hexagonal lattice of
discs (61 x 61 = 3,721 discs, about 11,000 bonds), set moving with small random velocities and
spins so that every bond is loaded but none breaks, integrated with ``fix nve/sphere disc``.
The figures of merit are the Bond part of LAMMPS's timer breakdown and the whole loop, as wall
time and as CPU time (``timer full``, one CPU clock read per timer section and step: well under
2 % of a flatjoint step), their ratios and the time per bond-step. Printed, never asserted: this
is a benchmark, not a test.

On a machine that other jobs share, wall times measure the load as much as the code: compare the
CPU-time figures, and the ratios of styles measured in the same run. OpenMP threads that spin
while they wait fight the other jobs for the cores: there, run with OMP_WAIT_POLICY=passive.

    python bench/bench_bond.py                 # one core, both styles, ratios
    python bench/bench_bond.py --threads 2     # also flatjoint/omp on 1 and on 2 OpenMP threads
    mpiexec -n 2 python bench/bench_bond.py    # the same on two ranks (scaling)

Options: --side N (lattice side), --steps N, --repeat N (best of), --threads N.
"""

from __future__ import annotations

import argparse
import logging
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

# numpy's OpenBLAS threads spin after a call and would take a core from LAMMPS
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from fjcal.session import open_lammps, preload_mpi

log = logging.getLogger("bench.bond")

RADIUS = 1.0e-3  # m
DENSITY = 2650.0  # kg/m^3 (discs of unit thickness)
EMOD = 10.0e9  # Pa


@dataclass(frozen=True)
class Timing:
    """One run: seconds of the Bond section and of the whole loop, wall and CPU."""

    bond_wall: float
    bond_cpu: float
    loop_wall: float
    loop_cpu: float


def lattice(side: int, seed: int = 1) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int]]]:
    """Positions, radii and bonded pairs of a jittered hexagonal lattice of discs."""
    rng = np.random.default_rng(seed)
    a = 2.0 * RADIUS
    xy = []
    for j in range(side):
        for i in range(side):
            xy.append((i * a + (0.5 * a if j % 2 else 0.0), j * a * np.sqrt(3.0) / 2.0))
    xy = np.asarray(xy) + rng.uniform(-0.02 * a, 0.02 * a, size=(side * side, 2))
    radius = RADIUS * rng.uniform(0.97, 1.0, size=side * side)
    from scipy.spatial import cKDTree

    pairs = sorted(cKDTree(xy).query_pairs(1.1 * a))
    return xy, radius, pairs


def write_data(path: Path, xy: np.ndarray, radius: np.ndarray, pairs) -> None:
    lo = xy.min(axis=0) - 10 * RADIUS
    hi = xy.max(axis=0) + 10 * RADIUS
    lines = [
        "LAMMPS data file: jittered hex lattice for bench_bond.py",
        "",
        f"{len(xy)} atoms",
        "1 atom types",
        f"{len(pairs)} bonds",
        "1 bond types",
        "",
        f"{lo[0]:.10g} {hi[0]:.10g} xlo xhi",
        f"{lo[1]:.10g} {hi[1]:.10g} ylo yhi",
        "-0.5e-3 0.5e-3 zlo zhi",
        "",
        "Atoms # bpm/sphere",
        "",
    ]
    for k, ((x, y), r) in enumerate(zip(xy, radius, strict=True), start=1):
        density3 = DENSITY * np.pi * r * r / (4.0 / 3.0 * np.pi * r**3)  # mass = rho pi r^2 t
        lines.append(f"{k} 1 1 {2 * r:.12g} {density3:.12g} {x:.12g} {y:.12g} 0")
    lines += ["", "Bonds", ""]
    lines += [f"{n} 1 {i + 1} {j + 1}" for n, (i, j) in enumerate(pairs, start=1)]
    path.write_text("\n".join(lines) + "\n")


def deck(data: Path, style: str, steps: int, seed: int, threads: int = 1) -> list[str]:
    """The benchmark deck; ``style`` is flatjoint, flatjoint/omp (on ``threads`` OpenMP
    threads) or bpm/rotational."""
    kn = EMOD / (2 * RADIUS)  # flat-joint per-area stiffness
    if style.startswith("flatjoint"):
        bond = [
            f"bond_style {style} nr 2 seed 1",
            f"bond_coeff 1 emod {EMOD} kratio 2.0 ten 1e12 coh 1e12 fa 30 fric 0.5 rmul 0.58",
        ]
    else:
        # same interface stiffnesses as the flat joint (k_n 2R t, k_s 2R t, k_bend); strengths huge
        width = 2 * 0.58 * RADIUS
        kr = kn * width
        ks = kr / 2.0
        kb = kn * width**3 / 12.0
        bond = [
            "bond_style bpm/rotational break no smooth no",
            f"bond_coeff 1 {kr} {ks} {kb} {kb} 1e30 1e30 1e30 1e30 0 0 0 0",
        ]
    package = [f"package omp {threads}"] if style.endswith("/omp") else []
    return [
        "units si",
        "dimension 2",
        "boundary f f p",
        "atom_style bpm/sphere",
        "newton on",
        *package,
        "comm_modify vel yes cutoff 0.01",
        f"read_data {data} extra/special/per/atom 12",
        "special_bonds lj 0 1 1 coul 0 1 1",
        "pair_style zero 0.003",
        "pair_coeff * *",
        *bond,
        "fix integ all nve/sphere disc",
        "fix 2d all enforce2d",
        f"velocity all create 1e-3 {seed} dist gaussian loop geom",
        "timestep 5e-8",
        "thermo 0",
        "timer full",
        f"run {steps}",
    ]


def timing(log_text: str) -> Timing:
    """Bond and loop times, wall and CPU, from the last run's ``timer full`` breakdown."""
    text = log_text[log_text.rindex("Loop time of") :]
    loop = re.search(r"^Loop time of ([0-9.eE+-]+)", text, re.MULTILINE)
    cpu = re.search(r"^([0-9.]+)% CPU use", text, re.MULTILINE)
    # Section |  min time  |  avg time  |  max time  |%varavg|  %CPU | %total
    bond = re.search(
        r"^Bond\s*\|[^|]*\|\s*([0-9.eE+-]+)\s*\|[^|]*\|[^|]*\|\s*([0-9.]+)", text, re.MULTILINE
    )
    if not (loop and cpu and bond):
        raise RuntimeError("no loop time, CPU use or Bond row in the timing breakdown")
    loop_wall = float(loop.group(1))
    bond_wall = float(bond.group(1))
    return Timing(
        bond_wall,
        bond_wall * float(bond.group(2)) / 100.0,
        loop_wall,
        loop_wall * float(cpu.group(1)) / 100.0,
    )


def measure(
    data: Path, style: str, steps: int, workdir: Path, comm, threads: int = 1
) -> tuple[Timing, int]:
    logfile = workdir / f"log.{style.replace('/', '-')}.{comm.Get_size()}.{threads}"
    with open_lammps(comm=comm, log_file=logfile) as lmp:
        lmp.commands_list(deck(data, style, steps, seed=12345, threads=threads))
        nbonds = int(lmp.extract_global("nbonds"))
    return timing(logfile.read_text()), nbonds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--side", type=int, default=61)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument(
        "--threads",
        type=int,
        default=1,
        help="also run flatjoint/omp on 1 and on this many OpenMP threads",
    )
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(message)s")

    preload_mpi()
    from mpi4py import MPI

    comm = MPI.COMM_WORLD
    rank, size = comm.Get_rank(), comm.Get_size()
    runs: list[tuple[str, int]] = [("flatjoint", 1), ("bpm/rotational", 1)]
    if args.threads > 1:
        runs += [("flatjoint/omp", 1), ("flatjoint/omp", args.threads)]
    with tempfile.TemporaryDirectory(prefix="fjcal-bench-") as tmp:
        workdir = Path(comm.bcast(tmp if rank == 0 else None, root=0))
        data = workdir / "lattice.data"
        if rank == 0:
            xy, radius, pairs = lattice(args.side)
            write_data(data, xy, radius, pairs)
        comm.Barrier()
        results: dict[tuple[str, int], list[Timing]] = {run: [] for run in runs}
        nbonds = 0
        for _ in range(args.repeat):
            for style, threads in runs:
                t, nbonds = measure(data, style, args.steps, workdir, comm, threads)
                results[(style, threads)].append(t)
    if rank != 0:
        return
    natoms = args.side * args.side
    bond_steps = nbonds * args.steps / size  # per rank
    print(
        f"# {natoms} discs, {nbonds} bonds, {args.steps} steps, {size} rank(s), "
        f"best of {args.repeat} by loop wall time; CPU = wall x LAMMPS's %CPU"
    )
    best = {run: min(ts, key=lambda t: t.loop_wall) for run, ts in results.items()}
    for (style, threads), t in best.items():
        print(
            f"{style:15s} {threads} thr  bond {t.bond_wall:7.3f} s wall {t.bond_cpu:7.3f} s cpu"
            f"  loop {t.loop_wall:7.3f} s wall {t.loop_cpu:7.3f} s cpu"
            f"  {1e9 * t.bond_wall / bond_steps:6.1f} ns/bond-step wall"
            f" {1e9 * t.bond_cpu / bond_steps:6.1f} cpu"
        )
    fj, bpm = best[("flatjoint", 1)], best[("bpm/rotational", 1)]
    print(
        f"ratio bpm/rotational / flatjoint, Bond time:  wall {bpm.bond_wall / fj.bond_wall:.2f}"
        f"  cpu {bpm.bond_cpu / fj.bond_cpu:.2f}"
    )
    print(
        f"ratio bpm/rotational / flatjoint, whole loop: wall {bpm.loop_wall / fj.loop_wall:.2f}"
        f"  cpu {bpm.loop_cpu / fj.loop_cpu:.2f}"
    )
    if args.threads > 1:
        one, many = best[("flatjoint/omp", 1)], best[("flatjoint/omp", args.threads)]
        print(
            f"flatjoint/omp {args.threads} threads vs 1: Bond wall speed-up "
            f"{one.bond_wall / many.bond_wall:.2f}, loop wall speed-up "
            f"{one.loop_wall / many.loop_wall:.2f}"
        )


if __name__ == "__main__":
    main()
