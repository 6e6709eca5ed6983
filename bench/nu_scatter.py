"""Packing-to-packing scatter of the macro-properties and of every nu estimator (issue 10/11).

    python bench/nu_scatter.py --runs RUNS --prefix r20_s --seeds 0 1 ... [--json OUT]

Reads RUNS/{prefix}{k}_ucs and RUNS/{prefix}{k}_ten (bench/nu_run.py), prints per property the
mean, sd, sd/mean, and the replicates N needed for a standard error of the mean below 3 % and
1.5 % of the mean, N = ceil((cv / tol)^2), with N from the 90 % upper confidence bound of the sd
(chi-square, n - 1 degrees of freedom) beside it. For nu the same for every estimator of
bench/nu_estimators.py on the same runs, the sd of its difference from the package's estimator,
and the covariance with it (the part of the variance two estimators share: the specimen's,
if their errors are independent).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np
from scipy import stats

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "bench"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from nu_estimators import analyse_ucs
from nu_sigci import detectors


def summary(v: np.ndarray) -> dict[str, float]:
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    n = len(v)
    m, sd = float(v.mean()), float(v.std(ddof=1)) if n > 1 else math.nan
    cv = abs(sd / m) if m else math.nan
    up = sd * math.sqrt((n - 1) / stats.chi2.ppf(0.10, n - 1)) if n > 1 else math.nan
    cvu = abs(up / m) if m else math.nan
    out = {"n": n, "mean": m, "sd": sd, "cv": cv, "sd_upper90": up}
    for tol in (0.03, 0.015):
        out[f"N_{tol}"] = math.ceil((cv / tol) ** 2) if math.isfinite(cv) else math.nan
        out[f"N_{tol}_upper"] = math.ceil((cvu / tol) ** 2) if math.isfinite(cvu) else math.nan
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=Path, required=True)
    p.add_argument("--prefix", default="r20_s")
    p.add_argument("--seeds", nargs="+", default=[str(k) for k in range(10)])
    p.add_argument("--suffix", default="_ucs")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    props = ("E", "nu", "sigma_c", "sigma_ci", "sigma_ci_cracks", "sigma_cd")
    table: dict[str, list[float]] = {k: [] for k in (*props, "sigma_t")}
    ratios: dict[str, list[float]] = {}
    est: dict[str, list[float]] = {}
    used = []
    for k in args.seeds:
        ucs = args.runs / f"{args.prefix}{k}{args.suffix}"
        if not (ucs / "result.json").is_file():
            continue
        r = json.loads((ucs / "result.json").read_text())
        if not r["success"]:
            print(f"{ucs}: failed ({r['reason']})")
            continue
        used.append(k)
        for q in props:
            table[q].append(r[q] if r[q] is not None else math.nan)
        ten = args.runs / f"{args.prefix}{k}_ten" / "result.json"
        table["sigma_t"].append(
            json.loads(ten.read_text())["sigma_t"] if ten.is_file() else math.nan
        )
        for name, v in detectors(ucs).items():
            ratios.setdefault(name, []).append(v)
        a = analyse_ucs(ucs)
        for win, v in a["series"]["nu"].items():
            est.setdefault(f"series.{win}", []).append(v)
        for win, v in a["series"]["E"].items():
            est.setdefault(f"E.{win}", []).append(v)
        for reg, d in a.get("frames", {}).items():
            for win, v in d.items():
                est.setdefault(f"{reg}.{win}", []).append(v)
        est.setdefault("nonaffine_ratio", []).append(
            a.get("nonaffine_rms_over_affine_rms", math.nan)
        )
    out = {"seeds": used, "properties": {}, "ratios": {}, "estimators": {}}
    print(f"packings used: {used}")
    print(
        f"{'property':16s} {'mean':>11s} {'sd':>11s} {'cv%':>7s} {'N3':>5s} {'N3u':>5s} "
        f"{'N1.5':>5s} {'N1.5u':>5s}"
    )
    for q, v in table.items():
        s = summary(np.array(v))
        out["properties"][q] = {**s, "values": v}
        print(
            f"{q:16s} {s['mean']:11.4g} {s['sd']:11.3g} {100 * s['cv']:7.2f} {s['N_0.03']:5} "
            f"{s['N_0.03_upper']:5} {s['N_0.015']:5} {s['N_0.015_upper']:5}"
        )
    print("\nsigma_ci / sigma_c detectors (mean, sd over packings):")
    for q, v in ratios.items():
        s = summary(np.array(v))
        out["ratios"][q] = {**s, "values": v}
        print(f"  {q:34s} {s['mean']:.3f}  {s['sd']:.3f}  (n {s['n']})")
    ref = np.array(est["series.o050"])
    print(
        "\nnu estimators (same runs): mean, sd, cv %, N(3 %), N(1.5 %), sd of difference "
        "from series.o050, cov with it / its var"
    )
    for q, values in est.items():
        v = np.array(values)
        s = summary(v)
        both = np.isfinite(v) & np.isfinite(ref)
        diff_sd = float(np.std(v[both] - ref[both], ddof=1)) if both.sum() > 2 else math.nan
        cov = float(np.cov(v[both], ref[both])[0, 1]) if both.sum() > 2 else math.nan
        s.update(
            {
                "sd_diff_pkg": diff_sd,
                "cov_pkg_over_var_pkg": cov / float(np.var(ref, ddof=1)),
                "values": v.tolist(),
            }
        )
        out["estimators"][q] = s
        if q.startswith("sub"):
            continue
        scale = 1e-9 if q.startswith("E.") else 1.0
        print(
            f"  {q:18s} {s['mean'] * scale:8.4f} {s['sd'] * scale:8.4f} {100 * s['cv']:6.2f} "
            f"{s['N_0.03']:4} {s['N_0.015']:4}   {diff_sd * scale:8.4f}  "
            f"{s['cov_pkg_over_var_pkg']:6.2f}"
        )
    # spatial variability inside a specimen: the 8 sub-boxes of box80
    for win in ("o050", "l0520"):
        subs = np.array([est[f"sub{i}{j}.{win}"] for i in range(2) for j in range(4)])
        within = subs.std(axis=0, ddof=1)
        out[f"sub_boxes_{win}"] = {
            "within_specimen_sd_mean": float(within.mean()),
            "sd_of_mean_if_independent": float(within.mean() / math.sqrt(8)),
        }
        print(
            f"\nsub-boxes (8 of 0.4 W x 0.2 H), window {win}: within-specimen sd "
            f"{within.mean():.4f}; / sqrt(8) = {within.mean() / math.sqrt(8):.4f}"
        )
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
