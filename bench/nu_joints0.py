"""Element stresses at the zeroing of the strains (joints0.dump of bench/nu_run.py) vs strength.

    python bench/nu_joints0.py RUN [--case inputs/rewan.yaml]

Per element: sigma = kn g(centroid) (tension positive), g = gs - theta xi, kn = E*/(R_i+R_j);
tau = |fs|/(nr A_e) (the joint's shear force shared by its elements, an approximation for
nr = 2 when the elements carry different shear); prints quantiles of sigma/sigma_b and of
tau/(c_b - sigma tan phi_b).
"""

import json
import math
import sys
from pathlib import Path

import numpy as np

run = Path(sys.argv[1])
diag = json.loads((run / "diag.json").read_text())
micro = diag["micro"]
spec = Path(diag["specimen"])
ref = np.loadtxt(run / "ref_all.dump", skiprows=9)
r = dict(zip(ref[:, 0].astype(int), ref[:, 3], strict=True))
txt = (run / "joints0.dump").read_text().split("ITEM: ENTRIES")[-1].split("\n", 1)[1]
j = np.array(txt.split(), dtype=float).reshape(-1, 10)
ri = np.array([r[int(a)] for a in j[:, 0]])
rj = np.array([r[int(b)] for b in j[:, 1]])
lam = diag["rmul"]
nr = 2
R = lam * np.minimum(ri, rj)
kn = micro["emod"] / (ri + rj)
gs, th, fs = j[:, 7], j[:, 8], j[:, 5]
L = 2 * R / nr
sig = np.stack([kn * (gs - th * (-R + (e + 0.5) * L)) for e in range(nr)], axis=1)
tau = np.abs(fs)[:, None] / (nr * L[:, None])
tanfa = math.tan(math.radians(micro["fa"]))
st = sig / micro["ten"]
ss = tau / (micro["coh"] - sig * tanfa)
q = [0.5, 0.9, 0.99, 1.0]
print(run, "joints", len(j), "bonded elements", int(j[:, 3].sum()))
print(
    "sigma/sigma_b quantiles",
    np.quantile(st, q).round(4),
    "mean fn/A (Pa)",
    (j[:, 4] / (2 * R)).mean(),
)
print("tau/tau_c quantiles", np.quantile(ss, q).round(4))
