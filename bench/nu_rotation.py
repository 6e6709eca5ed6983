"""Joint kinematics of runs (jtraj.dump of bench/nu_run.py): relative rotations and energy shares.

    python bench/nu_rotation.py RUN ...

At the last joint frame: rms relative rotation theta_b over the axial strain (platen), and the
elastic energy of all bonded joints split into normal (fn^2 / 2 K_n), shear (fs^2 / 2 K_s) and
bending (M^2 / 2 K_b) parts, K_n = kn 2R t, K_s = K_n / kappa, K_b = kn t (2R)^3 / 12.
"""

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from nu_estimators import read_local_dump, read_series

for arg in sys.argv[1:]:
    run = Path(arg)
    diag = json.loads((run / "diag.json").read_text())
    micro, lam = diag["micro"], diag["rmul"]
    ref = np.loadtxt(run / "ref_all.dump", skiprows=9)
    rad = dict(zip(ref[:, 0].astype(int), ref[:, 3], strict=True))
    steps, frames = read_local_dump(run / "jtraj.dump")
    s = read_series(run / "timeseries.csv")
    j, st = frames[-1], steps[-1]
    ea = float(np.interp(st, s["step"], s["axial_strain"]))
    ri = np.array([rad[int(a)] for a in j[:, 0]])
    rj = np.array([rad[int(b)] for b in j[:, 1]])
    R = lam * np.minimum(ri, rj)
    kn = micro["emod"] / (ri + rj)
    Kn, Kb = kn * 2 * R, kn * (2 * R) ** 3 / 12
    Ks = Kn / micro["kratio"]
    ok = j[:, 2] == 2  # fully bonded joints
    en, es, eb = (
        (0.5 * j[ok, 3] ** 2 / Kn[ok]).sum(),
        (0.5 * j[ok, 4] ** 2 / Ks[ok]).sum(),
        (0.5 * j[ok, 5] ** 2 / Kb[ok]).sum(),
    )
    tot = en + es + eb
    th = j[ok, 7]
    print(
        f"{run.name}: step {st} axial strain {ea:.3e}: "
        f"rms theta_b / eps_a {np.sqrt((th**2).mean()) / ea:.3f}; "
        f"energy shares normal {en / tot:.3f} shear {es / tot:.3f} bending {eb / tot:.3f}; "
        f"rms us / (eps_a d) {np.sqrt((j[ok, 8] ** 2).mean()) / ea / (ri + rj)[ok].mean():.3f}"
    )
