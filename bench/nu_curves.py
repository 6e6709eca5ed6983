"""Incremental nu and cumulative cracks against stress / peak for runs (a figure and a table).

    python bench/nu_curves.py OUT.png "title" RUN[:label[:peak_Pa]] ...

Incremental nu: -d el / d ea of the box80 strains (timeseries.csv) over stress bins of 5 % of the
peak (least squares per bin); cracks: element failures since the start of loading (per element).
A label's optional peak replaces the run's own (for runs stopped early).
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import itertools

from nu_estimators import read_series

out, title = Path(sys.argv[1]), sys.argv[2]
fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
edges = np.arange(0.0, 1.0001, 0.05)
for arg in sys.argv[3:]:
    parts = arg.split(":")
    run, label = Path(parts[0]), parts[1] if len(parts) > 1 else parts[0]
    s = read_series(run / "timeseries.csv")
    sa = s["axial_stress"] - s["axial_stress"][0]
    pk = float(parts[2]) - s["axial_stress"][0] if len(parts) > 2 else sa.max()
    ipk = len(sa) - 1 if sa.max() < pk else int(np.argmax(sa >= pk))
    f = sa[: ipk + 1] / pk
    ea, el = s["axial_strain_region"][: ipk + 1], s["lateral_strain"][: ipk + 1]
    mids, nus = [], []
    for lo, hi in itertools.pairwise(edges):
        m = (f >= lo) & (f < hi)
        if m.sum() >= 4:
            mids.append(0.5 * (lo + hi))
            nus.append(-np.polyfit(ea[m], el[m], 1)[0])
    print(
        label,
        f"{nus[0]:.4f}" if nus else "",
        " ".join(f"{m:.3f}:{n:.3f}" for m, n in zip(mids, nus, strict=True)),
    )
    a1.plot(mids, nus, "o-", ms=3, label=label)
    c = (s["cracks_tensile"] + s["cracks_shear"])[: ipk + 1]
    a2.semilogy(f, np.maximum(c, 0.5), label=label)
a1.set_xlabel("axial stress / peak")
a1.set_ylabel("incremental nu (box80, 5 % bins)")
a1.set_ylim(0.1, 0.8)
a1.grid(alpha=0.3)
a1.legend(fontsize=7)
a2.set_xlabel("axial stress / peak")
a2.set_ylabel("element failures since loading (0 shown as 0.5)")
a2.grid(alpha=0.3)
fig.suptitle(title, fontsize=9)
fig.tight_layout()
fig.savefig(out, dpi=120)
