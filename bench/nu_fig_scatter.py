"""Figure: the per-packing nu estimators and sigma_ci detectors (JSON of bench/nu_scatter.py).

python bench/nu_fig_scatter.py SCATTER.json OUT_PREFIX "title"
"""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

with Path(sys.argv[1]).open() as fh:
    d = json.load(fh)
prefix, title = sys.argv[2], sys.argv[3]
est = d["estimators"]
names = [
    "series.o050",
    "circ3.o050",
    "box90.o050",
    "all.o050",
    "outer.o050",
    "series.lr50",
    "series.s50",
    "series.l1050",
    "series.l0530",
    "series.l0520",
    "circ3.l0520",
    "all.l0520",
    "outer.l0520",
]
fig, ax = plt.subplots(figsize=(9, 4.3))
for k, n in enumerate(names):
    v = np.array(est[n]["values"], float)
    ax.plot(np.full(len(v), k) + np.linspace(-0.15, 0.15, len(v)), v, "o", ms=3.5)
    ax.errorbar(k + 0.3, v.mean(), yerr=v.std(ddof=1), fmt="k_", capsize=3)
    ax.text(k, 0.345, f"{100 * est[n]['cv']:.1f}%", ha="center", fontsize=7)
ax.axhline(0.19, color="r", ls=":", lw=0.8)
ax.set_xticks(range(len(names)))
ax.set_xticklabels(names, rotation=40, ha="right", fontsize=7)
ax.set_ylabel("nu")
ax.set_ylim(0.17, 0.36)
ax.grid(alpha=0.3)
ax.set_title(
    title + "  (numbers: sd/mean over packings; bar: mean +- sd; red: Table 4)", fontsize=8
)
fig.tight_layout()
fig.savefig(prefix + "_nu.png", dpi=130)

r = d["ratios"]
dets = ["pkg", "pkg_dec25", "pkg_dec100", "cracks1", "cracks5", "nu10", "lsr", "vis10", "sigma_cd"]
fig, ax = plt.subplots(figsize=(8, 4))
for k, n in enumerate(dets):
    v = np.array(r[n]["values"], float)
    ax.plot(np.full(len(v), k) + np.linspace(-0.15, 0.15, len(v)), v, "o", ms=3.5)
    ax.errorbar(k + 0.3, np.nanmean(v), yerr=np.nanstd(v, ddof=1), fmt="k_", capsize=3)
ax.axhline(0.46, color="r", ls=":", lw=0.8)
ax.axhline(0.83, color="r", ls=":", lw=0.8)
ax.set_xticks(range(len(dets)))
ax.set_xticklabels(dets, rotation=30, ha="right", fontsize=8)
ax.set_ylabel("threshold / sigma_c")
ax.set_ylim(0, 1)
ax.grid(alpha=0.3)
ax.set_title(title + "  (red: paper sigma_ci 0.46, sigma_cd 0.83)", fontsize=8)
fig.tight_layout()
fig.savefig(prefix + "_sigci.png", dpi=130)
