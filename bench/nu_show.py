"""Print the nu / E estimators of UCS runs (bench/nu_estimators.analyse_ucs) as a table.

    python bench/nu_show.py [--all] RUN[:peak_Pa] ...

Rows: the package's time series (box80) and, with traj.dump, circ3, all, outer (--all: every
region and the platen-strain variant, plus the crack counts). A run's optional peak replaces its
own (runs stopped early, or without breakage, measured against the Table 5 run's peak).
"""

import argparse
import json
import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from nu_estimators import WINDOWS, analyse_ucs, crack_stats

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("runs", nargs="+")
p.add_argument("--all", action="store_true")
args = p.parse_args()
keys = list(WINDOWS)
print(f"{'run':24s} {'estimator':16s}" + "".join(f"{k:>8s}" for k in keys))
for arg in args.runs:
    run, _, pk = arg.partition(":")
    a = analyse_ucs(Path(run), peak=float(pk) if pk else None, with_moving=args.all)
    rows = {"series": a["series"]["nu"]}
    if args.all:
        rows["series_platen_ea"] = a["series"]["nu_platen_axial"]
        rows.update(a.get("frames", {}))
    else:
        rows.update(
            {k: v for k, v in a.get("frames", {}).items() if k in ("circ3", "all", "outer")}
        )
    for i, (name, d) in enumerate(rows.items()):
        label = Path(run).name if i == 0 else ""
        print(f"{label:24s} {'nu ' + name:16s}" + "".join(f"{d[k]:8.4f}" for k in keys))
    for name in ("E", "E_region"):
        print(
            f"{'':24s} {name + ' (GPa)':16s}"
            + "".join(f"{a['series'][name][k] / 1e9:8.3f}" for k in keys)
        )
    print(
        f"{'':24s} non-affine / affine displacement rms at 50 %: "
        f"{a.get('nonaffine_rms_over_affine_rms', math.nan):.3f}"
    )
    if args.all:
        print(json.dumps(crack_stats(Path(run))))
