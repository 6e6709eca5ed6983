"""Does grain scaling converge for every seed? Packs one case at one resolution over many seeds.

Each seed is packed without flat-joint relaxation (the grain-scaling loop is what can fail)
into a temporary directory; the script prints one line per seed (iterations, LAMMPS steps,
porosity, discs, sigma_m, wall time, or the error) and a summary: failed fraction, iterations,
porosity mean and standard deviation. A report, not a test (one core, serial):

    python bench/pack_seeds.py inputs/rewan-quick.yaml --resolution 10 --seeds 100 150
    python bench/pack_seeds.py inputs/rewan.yaml --resolution 20 --seeds 100 110 --out r20.jsonl

``--seeds A B`` packs seeds A, A+1, ..., B-1. With ``--out`` each seed's line is appended to
a JSON-lines file as it finishes. Before the fix of issue 9, 3 of seeds 100-149 failed at
R = 10 (102, 121, 144); wall times depend on the machine's load.
"""

from __future__ import annotations

import argparse
import json
import logging
import statistics
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjcal.config import load_case


def pack_seed(packing, seed: int) -> dict:
    """One packing: its figures, or the error that stopped it."""
    from fjcal.specimen import PackingError, SpecimenError, pack

    start = time.perf_counter()
    row: dict = {"seed": seed, "resolution": packing.resolution}
    with tempfile.TemporaryDirectory(prefix="fjcal-seeds-") as tmp:
        try:
            spec = pack(packing, Path(tmp) / "s", seed=seed)
        except (PackingError, SpecimenError) as exc:
            row["error"] = str(exc)
        else:
            row.update(
                iterations=spec.iterations,
                steps=spec.info["steps"],
                porosity=spec.porosity,
                n_particles=spec.n_particles,
                sigma_m=spec.sigma_m,
                bcn=spec.bcn,
                radius_scale=spec.info["radius_scale"],
            )
    row["time"] = time.perf_counter() - start
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("case", type=Path)
    parser.add_argument("--resolution", type=int, help="override packing.resolution")
    parser.add_argument("--seeds", type=int, nargs=2, default=(100, 150), metavar=("A", "B"))
    parser.add_argument("--out", type=Path, help="append one JSON line per seed")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(message)s")

    packing = load_case(args.case).packing
    if args.resolution is not None:
        packing = replace(packing, resolution=args.resolution)
    rows = []
    for seed in range(*args.seeds):
        row = pack_seed(packing, seed)
        rows.append(row)
        if args.out is not None:
            with args.out.open("a", encoding="utf-8") as fh:
                fh.write(json.dumps(row) + "\n")
        if "error" in row:
            print(f"seed {seed}: FAILED after {row['time']:.1f} s: {row['error']}")
        else:
            print(
                f"seed {seed}: {row['iterations']} iterations, {row['steps']} steps, "
                f"porosity {row['porosity']:.4f}, {row['n_particles']} discs, "
                f"sigma_m {row['sigma_m']:.5g} Pa, {row['time']:.1f} s"
            )
    good = [r for r in rows if "error" not in r]
    print(
        f"R = {packing.resolution}: {len(rows) - len(good)} of {len(rows)} seeds failed; "
        f"total {sum(r['time'] for r in rows):.0f} s"
    )
    if len(good) >= 2:
        por = [r["porosity"] for r in good]
        its = [r["iterations"] for r in good]
        print(
            f"porosity {statistics.mean(por):.4f} +- {statistics.stdev(por):.4f}, "
            f"iterations mean {statistics.mean(its):.1f} max {max(its)}"
        )
    return 1 if len(good) < len(rows) else 0


if __name__ == "__main__":
    sys.exit(main())
