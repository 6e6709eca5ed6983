"""Figure: elastic nu against kn/ks, DEM (rotations free / frozen) vs the affine estimate.

    python bench/nu_fig_kappa.py RUNS OUT.png

R = 10 packing r10_s0 (case seed), Table 5 micro-properties with sigma_b, c_b x 1000 (no
element breaks), lambda 0.58, paper's rate; nu = box80 slope over 5-20 % of the Table 5 run's
peak (17.05 MPa); affine: bench/nu_estimators.affine_elastic on the same specimen (box80 joints)
and the closed form (kappa - 1)/(3 kappa + 1) of an isotropic network; lattice: bench/nu_lattice.py.
"""

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from nu_estimators import affine_elastic, analyse_ucs

from fjcal.specimen import read_data_file

runs, out = Path(sys.argv[1]), Path(sys.argv[2])
PK = 17053429.0
ks = [1.5, 2.0, 2.84, 4.0]
name = {1.5: "_k1.5", 2.0: "_k2.0", 2.84: "", 4.0: "_k4.0"}
free = [
    analyse_ucs(runs / f"r10_s0_strong{name[k]}", peak=PK, with_moving=False)["series"]["nu"][
        "l0520"
    ]
    for k in ks
]
frz = [
    analyse_ucs(runs / f"r10_s0_frzstrong{name[k]}", peak=PK, with_moving=False)["series"]["nu"][
        "l0520"
    ]
    for k in ks
]
spec = json.loads((runs / "r10_s0_strong" / "diag.json").read_text())["specimen"]
st = read_data_file(Path(spec) / "vessel.data")
info = json.loads((Path(spec) / "specimen.json").read_text())
w = info["walls"]
W, H = w["xhi"] - w["xlo"], w["yhi"] - w["ylo"]
x = st["x"]
inb = (np.abs(x[:, 0] - W / 2) <= 0.4 * W) & (np.abs(x[:, 1] - H / 2) <= 0.4 * H)
j = st["bonds"][:, 1:3]
jb = j[inb[j[:, 0]] & inb[j[:, 1]]]
kk = np.linspace(1.2, 4.5, 50)
aff_box = [affine_elastic(x, st["r"], jb, 10.2e9, k, 0.58, 0.64 * W * H)["nu_yx"] for k in kk]
iso = (kk - 1) / (3 * kk + 1)
lat = analyse_ucs(runs / "lat20_strong", with_moving=False)["series"]["nu"]["l0520"]
fig, ax = plt.subplots(figsize=(6, 4.3))
ax.plot(kk, iso, "k-", lw=1, label="closed form, isotropic network (kappa-1)/(3 kappa+1)")
ax.plot(kk, aff_box, "k--", lw=1, label="affine, this packing (box80 joints)")
ax.plot(ks, free, "o-", label="DEM, rotations free")
ax.plot(ks, frz, "s-", label="DEM, rotations frozen")
ax.plot([2.84], [lat], "k*", ms=10, label="DEM, triangular lattice (free)")
ax.axhline(0.19, color="r", lw=0.8, ls=":", label="Table 4 nu = 0.190 (PFC)")
ax.set_xlabel("kn/ks (kappa*)")
ax.set_ylabel("elastic nu (box80, 5-20 % of peak)")
ax.set_title("R = 10, 1 packing (seed 20230607), lambda 0.58, rate 1.1e-8, no breakage", fontsize=8)
ax.grid(alpha=0.3)
ax.legend(fontsize=7)
fig.tight_layout()
fig.savefig(out, dpi=130)
for k, a, b in zip(ks, free, frz, strict=True):
    print(
        f"kappa {k}: free {a:.4f} frozen {b:.4f} affine-box {np.interp(k, kk, aff_box):.4f} "
        f"iso {(k - 1) / (3 * k + 1):.4f}"
    )
print("lattice", lat)
