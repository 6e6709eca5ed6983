"""Root finders side by side: the same calibration with bisect, secant, brent and illinois.

Runs ``fjcal.calibrate`` once per method on one case (the quick Rewan preset by default), each in
its own run directory under OUT, on the same specimen (packed once, copied), and prints a table:
converged or not, lab evaluations, outer passes, lab wall time, elapsed time and the signed
errors. Bisection (the paper's method) is the reference; the ratios are against it. A report,
not a test:

    python bench/compare_methods.py --out runs/methods [--case inputs/rewan-quick.yaml]
        [--methods bisect secant] [--tolerance 0.05] [--start micro.yaml]

Every finished calibration is kept (OUT/<method>/calibration.json); a method whose run directory
already holds a finished calibration is read back, not rerun, so the benchmark can be resumed.
Results also go to OUT/methods.json.
"""

from __future__ import annotations

import argparse
import json
import logging
import shutil
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjcal.calibrate import METHODS, calibrate
from fjcal.calibrate.lammps_lab import LammpsLab
from fjcal.config import load_case, load_micro

log = logging.getLogger("bench.methods")

KEYS = ("E", "nu", "sigma_t", "sigma_c", "ratio", "phi")


def run_method(case, method: str, out: Path, specimen: Path, tolerance, start) -> dict:
    done = out / "calibration.json"
    if done.is_file():
        log.info("%s: reading the finished calibration in %s", method, out)
        summary = json.loads(done.read_text())
        summary.setdefault("elapsed", float("nan"))
        return summary
    if out.exists():
        shutil.rmtree(out)  # an unfinished run: start it again from the shared specimen
    out.mkdir(parents=True)
    shutil.copytree(specimen, out / "specimen")
    lab = LammpsLab(case, out)
    lab.prepare()  # checks the copied specimen
    t0 = time.perf_counter()
    result = calibrate(case, lab, out, method=method, tolerance=tolerance, start=start)
    summary = result.to_dict()
    summary["elapsed"] = time.perf_counter() - t0
    done.write_text(json.dumps(summary, indent=1, default=str))
    return summary


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=Path, default=ROOT / "inputs" / "rewan-quick.yaml")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--methods", nargs="+", choices=METHODS, default=list(METHODS))
    p.add_argument("--tolerance", type=float, help="override calibration.tolerance")
    p.add_argument("--start", type=Path, help="warm start micro-properties for every method")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")

    case = load_case(args.case)
    start = load_micro(args.start) if args.start else None
    args.out.mkdir(parents=True, exist_ok=True)
    specimen = args.out / "specimen"
    if not (specimen / "specimen.json").is_file():
        from fjcal.specimen import pack

        pack(case.packing, specimen, seed=case.seed, micro=case.micro)

    rows = {}
    for method in args.methods:
        rows[method] = run_method(case, method, args.out / method, specimen, args.tolerance, start)
        (args.out / "methods.json").write_text(json.dumps(rows, indent=1, default=str))

    ref = rows.get("bisect")
    print(
        f"\n{case.name}: R = {case.packing.resolution}, step strain "
        f"{case.loading.step_strain:g}, tolerance "
        f"{100 * (args.tolerance or case.calibration.tolerance):.1f} %"
        + (f", warm start {args.start}" if start else "")
    )
    print(
        f"{'method':9s} {'conv':5s} {'evals':>5s} {'passes':>6s} {'lab s':>7s} {'elapsed s':>9s}"
        f" {'evals/bisect':>12s} {'lab/bisect':>10s}  errors (%)"
    )
    for method, s in rows.items():
        passes = max((p["pass"] for p in s.get("pairs", [])), default=0)
        ratio_e = s["iterations"] / ref["iterations"] if ref else float("nan")
        ratio_t = s["wall_time"] / ref["wall_time"] if ref else float("nan")
        errs = " ".join(f"{k} {100 * s['errors'][k]:+.2f}" for k in KEYS if k in s["errors"])
        print(
            f"{method:9s} {s['converged']!s:5s} {s['iterations']:5d} {passes:6d} "
            f"{s['wall_time']:7.0f} {s['elapsed']:9.0f} {ratio_e:12.2f} {ratio_t:10.2f}  {errs}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
