"""Figure: stress-strain, volumetric strain and cracks of UCS runs (timeseries.csv).

python bench/nu_fig_curves.py OUT.png "title" RUN[:label] ...
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from nu_estimators import read_series

out, title = sys.argv[1], sys.argv[2]
fig, ax = plt.subplots(1, 3, figsize=(13, 4))
for arg in sys.argv[3:]:
    run, _, label = arg.partition(":")
    s = read_series(Path(run) / "timeseries.csv")
    sa = s["axial_stress"] / 1e6
    ipk = int(np.argmax(sa))
    n = min(len(sa), int(ipk * 1.15) + 1)
    (line,) = ax[0].plot(1e3 * s["axial_strain"][:n], sa[:n], lw=0.8, label=label or run)
    ax[0].plot(1e3 * s["lateral_strain"][:n], sa[:n], lw=0.8, color=line.get_color(), ls="--")
    ax[1].plot(1e3 * s["volumetric_strain"][: ipk + 1], sa[: ipk + 1] / sa[ipk], lw=0.8)
    ax[2].plot(
        sa[: ipk + 1] / sa[ipk], (s["cracks_tensile"] + s["cracks_shear"])[: ipk + 1], lw=0.8
    )
ax[0].set_xlabel("axial (solid) / lateral (dashed) strain x 1e3")
ax[0].set_ylabel("axial stress (MPa)")
ax[1].set_xlabel("volumetric strain (box80) x 1e3, up to the peak")
ax[1].set_ylabel("stress / peak")
ax[2].set_xlabel("stress / peak")
ax[2].set_ylabel("element failures")
for a in ax:
    a.grid(alpha=0.3)
ax[0].legend(fontsize=7)
fig.suptitle(title, fontsize=9)
fig.tight_layout()
fig.savefig(out, dpi=120)
