"""Does the specimen width matter? UCS and direct tension at one resolution, widths and seeds.

The paper gives no specimen width (Table 3 fixes H/W = 2 and R = W/D_avg). At a fixed R the
flat-joint model has no length scale of its own (stiffnesses and strengths are per unit
area, the loading rate is a strain per step), so the macro-properties should not depend on
the width; what remains is the specimen-to-specimen scatter of a random packing. This
benchmark packs the case's specimen at each width (H = 2 W) with each seed, runs the UCS and
direct tension tests at the case's loading (the paper's rate for rewan.yaml), and prints the
mean and standard deviation per width, the largest difference between width means relative
to the pooled mean, and a one-way ANOVA p-value per property (a small p would point to a width
effect). A report, not a test:

    python bench/size_study.py --out runs/size [--widths 0.038 0.054 0.076] [--seeds 1 2 3]
    mpiexec -n 2 python bench/size_study.py --out runs/size

Results are written to OUT/size.json as they come; a finished test is read back, not rerun.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjcal.config import load_case, load_micro
from fjcal.parallel import get_executor

log = logging.getLogger("bench.size")
PROPS = ("E", "nu", "sigma_c", "sigma_t")


def _task(args: tuple[str, str, str, str, str]) -> dict:
    """(test, case, micro file or "", specimen dir, out dir) -> the measured values."""
    from mpi4py import MPI

    from fjcal import lab
    from fjcal.lab.results import read_result
    from fjcal.specimen import load_specimen

    test, case_file, micro_file, spec_dir, out_dir = args
    case = load_case(case_file)
    micro = load_micro(micro_file) if micro_file else case.micro
    done = Path(out_dir) / "result.json"
    result = None
    if done.is_file():
        result = read_result(done)
        if result.micro != micro or result.loading != case.loading or not result.success:
            result = None
    if result is None:
        spec = load_specimen(spec_dir)
        run = lab.run_ucs if test == "ucs" else lab.run_tension
        result = run(spec, micro, case.loading, out_dir, seed=case.seed, comm=MPI.COMM_SELF)
    if not result.success:
        return {"test": test, "success": False, "reason": result.reason}
    keys = ("E", "nu", "sigma_c") if test == "ucs" else ("sigma_t",)
    return {
        "test": test,
        "success": True,
        "wall_time": result.wall_time,
        **{k: getattr(result, k) for k in keys},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=Path, default=ROOT / "inputs" / "rewan.yaml")
    p.add_argument("--micro", type=Path, help="micro-properties (default: the case's)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--widths", type=float, nargs="+", default=[0.038, 0.054, 0.076])
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")

    from fjcal.specimen import pack

    executor = get_executor("auto")
    case = load_case(args.case)
    micro = load_micro(args.micro) if args.micro else case.micro
    out = args.out.resolve()
    specs: dict[tuple[float, int], Path] = {}
    for w in args.widths:
        for seed in args.seeds:
            d = out / f"W{1000 * w:g}mm-seed{seed}"
            specs[(w, seed)] = d
    # packing is cheap next to the tests: the root packs, the others wait
    if executor.is_root:
        for (w, seed), d in specs.items():
            if not (d / "specimen" / "specimen.json").is_file():
                packing = replace(case.packing, width=w, height=2.0 * w)
                pack(packing, d / "specimen", seed=seed, micro=micro)
    executor.barrier()

    # a case file per specimen so that every task reads its seed from one place
    tasks, index = [], []
    for (w, seed), d in specs.items():
        case_file = d / "case.yaml"
        if executor.is_root and not case_file.is_file():
            import yaml

            data = case.to_dict()
            data["seed"] = seed
            data["packing"] = {**data["packing"], "width": w, "height": 2.0 * w}
            case_file.write_text(yaml.safe_dump(data, sort_keys=False))
        for test in ("ucs", "tension"):
            tasks.append(
                (test, str(case_file), str(args.micro or ""), str(d / "specimen"), str(d / test))
            )
            index.append((w, seed))
    executor.barrier()
    costs = [1.0 if t[0] == "ucs" else 0.5 for t in tasks]
    results = executor.map(_task, tasks, costs)
    if not executor.is_root:
        return 0

    rows: dict[str, dict] = {}
    for (w, seed), res in zip(index, results, strict=True):
        row = rows.setdefault(f"{w:g}/{seed}", {"width": w, "seed": seed})
        if not res["success"]:
            row["failed"] = res["reason"]
            continue
        row.update({k: res[k] for k in PROPS if k in res})
        info = json.loads((specs[(w, seed)] / "specimen" / "specimen.json").read_text())
        row.update({k: info[k] for k in ("n_particles", "n_joints", "bcn", "porosity")})
    (out / "size.json").write_text(json.dumps(rows, indent=1))

    from scipy import stats

    print(
        f"\n{case.name}: R = {case.packing.resolution}, step strain "
        f"{case.loading.step_strain:g}, widths {args.widths} m (H = 2W), seeds {args.seeds}"
    )
    print(f"{'W (mm)':>7s} {'discs':>6s} " + " ".join(f"{k:>18s}" for k in PROPS))
    groups: dict[str, list[list[float]]] = {k: [] for k in PROPS}
    for w in args.widths:
        vals = [r for r in rows.values() if r["width"] == w and "failed" not in r]
        cells = []
        for k in PROPS:
            xs = [r[k] for r in vals]
            groups[k].append(xs)
            mean = sum(xs) / len(xs)
            sd = math.sqrt(sum((x - mean) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else 0
            cells.append(f"{mean:11.4g} +-{100 * sd / mean:4.1f}%")
        discs = sum(r["n_particles"] for r in vals) / max(len(vals), 1)
        print(f"{1000 * w:7.0f} {discs:6.0f} " + " ".join(f"{c:>18s}" for c in cells))
    for k in PROPS:
        means = [sum(g) / len(g) for g in groups[k] if g]
        pooled = sum(means) / len(means)
        spread = (max(means) - min(means)) / pooled
        p_value = (
            stats.f_oneway(*groups[k]).pvalue if all(len(g) > 1 for g in groups[k]) else math.nan
        )
        print(
            f"{k:8s} largest difference of width means {100 * spread:5.2f} % of the mean; "
            f"ANOVA p = {p_value:.2f}"
        )
        rows[f"summary:{k}"] = {"spread": spread, "p_value": p_value}
    failed = [key for key, r in rows.items() if "failed" in r]
    if failed:
        print(f"failed: {failed}")
    (out / "size.json").write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
