"""Affine (Voigt) E and nu of fjcal specimens, checked against the closed form of a lattice.

Closed form (2D, isotropic set of joint directions, as in the triangular lattice): with
a = sum K_n d^2 / A and b = sum K_s d^2 / A (K_n, K_s the interface stiffnesses, N/m),
C11 = (3a + b)/8, C12 = (a - b)/8, so nu = (kappa - 1)/(3 kappa + 1) with kappa = K_n/K_s and
E = a (a + b)/(3a + b). For a triangular lattice of equal discs (d = 2R, 3 joints and area
2 sqrt(3) R^2 per disc, K_n = lambda E* t): a = 2 sqrt(3) lambda E*.

    python bench/nu_affine.py [SPECIMEN ...] [--rmul 0.58 1.0]

Prints the lattice check, then per specimen (vessel.data) E_y, nu_yx at each lambda, on the
whole specimen (area W H, every joint) and on the joints with both discs in the 0.8 W x 0.8 H box
(area of the box).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "bench"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from nu_estimators import affine_elastic

from fjcal.config import load_case
from fjcal.specimen import read_data_file


def lattice(nx: int, ny: int, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Periodic-like triangular lattice patch: positions, radii, joints, area per disc times n."""
    pts = []
    for j in range(ny):
        for i in range(nx):
            pts.append((2 * radius * (i + 0.5 * (j % 2)), math.sqrt(3) * radius * j))
    x = np.array(pts)
    idx = {(i, j): i + nx * j for j in range(ny) for i in range(nx)}
    joints = []
    for (i, j), k in idx.items():
        nbrs = [(i + 1, j)] + (
            [(i, j + 1), (i - 1, j + 1)] if j % 2 == 0 else [(i, j + 1), (i + 1, j + 1)]
        )
        joints += [(k, idx[q]) for q in nbrs if q in idx]
    return x, np.full(len(x), radius), np.array(joints), len(x) * 2 * math.sqrt(3) * radius**2


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("specimens", nargs="*", type=Path)
    p.add_argument("--case", type=Path, default=ROOT / "inputs" / "rewan.yaml")
    p.add_argument("--rmul", type=float, nargs="+", default=[0.58, 1.0])
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    micro = load_case(args.case).micro
    kap = micro.kratio

    # closed-form check on a large lattice (interior joints dominate)
    x, r, j, area = lattice(200, 200, 1e-3)
    out: dict = {"kratio": kap, "emod": micro.emod}
    for lam in args.rmul:
        a = 2 * math.sqrt(3) * lam * micro.emod
        b = a / kap
        exact = {"E": a * (a + b) / (3 * a + b), "nu": (kap - 1) / (3 * kap + 1)}
        num = affine_elastic(x, r, j, micro.emod, kap, lam, area)
        print(
            f"lattice lambda {lam}: closed form E {exact['E'] / 1e9:.4f} GPa nu {exact['nu']:.4f};"
            f" affine_elastic E_y {num['E_y'] / 1e9:.4f} nu_yx {num['nu_yx']:.4f} (finite patch)"
        )
        out[f"lattice_{lam}"] = {"closed_form": exact, "numeric": num}
    for spec in args.specimens:
        info = json.loads((spec / "specimen.json").read_text())
        st = read_data_file(spec / "vessel.data")
        w = info["walls"]
        W, H = w["xhi"] - w["xlo"], w["yhi"] - w["ylo"]
        joints = st["bonds"][:, 1:3]
        xc, yc = 0.5 * (w["xlo"] + w["xhi"]), 0.5 * (w["ylo"] + w["yhi"])
        inbox = (np.abs(st["x"][:, 0] - xc) <= 0.4 * W) & (np.abs(st["x"][:, 1] - yc) <= 0.4 * H)
        jb = joints[inbox[joints[:, 0]] & inbox[joints[:, 1]]]
        rec = {"porosity": info["porosity"], "joints_per_grain": info["joint_coordination"]}
        for lam in args.rmul:
            whole = affine_elastic(st["x"], st["r"], joints, micro.emod, kap, lam, W * H)
            box = affine_elastic(st["x"], st["r"], jb, micro.emod, kap, lam, 0.64 * W * H)
            rec[str(lam)] = {"whole": whole, "box80": box}
            print(
                f"{spec}: lambda {lam}: whole E_y {whole['E_y'] / 1e9:.3f} GPa nu_yx "
                f"{whole['nu_yx']:.4f} (E_x {whole['E_x'] / 1e9:.3f}, nu_xy {whole['nu_xy']:.4f});"
                f" box80 E_y {box['E_y'] / 1e9:.3f} nu_yx {box['nu_yx']:.4f}"
            )
        out[str(spec)] = rec
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
