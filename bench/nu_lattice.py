"""A triangular-lattice specimen (equal touching discs, every neighbour pair flat-jointed).

On this lattice the affine field is the exact equilibrium of a uniform strain (every disc is a
centre of symmetry and the shear terms of its six joints sum to zero), so a UCS on it must give
the closed-form nu = (kappa - 1)/(3 kappa + 1) of a joint network with K_n/K_s = kappa and
E = a (a + b)/(3a + b), a = 2 sqrt(3) lambda E*, b = a / kappa (bench/nu_affine.py), apart from
the free edges and the platen contacts. A check of the whole chain (kernel, integration,
platens, measurement region), not a model of rock.

    python bench/nu_lattice.py TEMPLATE_SPECIMEN OUT --nx 20

The template specimen gives specimen.json's packing and the other keys; positions, radii,
joints, walls and counts are replaced.
"""

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from fjcal.specimen import (
    BOND_BONDED,
    FREE_FILE,
    SPECIMEN_FILE,
    VESSEL_FILE,
    JointSet,
    Walls,
    write_data_file,
)
from fjcal.specimen.files import _box

p = argparse.ArgumentParser()
p.add_argument("template", type=Path)
p.add_argument("out", type=Path)
p.add_argument("--nx", type=int, default=20)
a = p.parse_args()
info = json.loads((a.template / SPECIMEN_FILE).read_text())
W0 = info["walls"]["xhi"] - info["walls"]["xlo"]
r = W0 / (2 * a.nx + 1)
ny = round((2 * W0 - 2 * r) / (math.sqrt(3) * r)) + 1
pts, idx = [], {}
for j in range(ny):
    for i in range(a.nx):
        idx[(i, j)] = len(pts)
        pts.append((r + 2 * r * i + r * (j % 2), r + math.sqrt(3) * r * j))
x = np.array(pts)
pairs = []
for (i, j), k in idx.items():
    nb = [(i + 1, j)] + (
        [(i, j + 1), (i - 1, j + 1)] if j % 2 == 0 else [(i, j + 1), (i + 1, j + 1)]
    )
    pairs += [tuple(sorted((k, idx[q]))) for q in nb if q in idx]
pairs = np.array(sorted(pairs), dtype=np.int64)
walls = Walls(0.0, 2 * r * a.nx + r, 0.0, r + math.sqrt(3) * r * (ny - 1) + r)
js = JointSet(
    pairs=pairs,
    types=np.full(len(pairs), BOND_BONDED),
    gaps=np.zeros(len(pairs)),
    installation_gap=0.0,
)
a.out.mkdir(parents=True, exist_ok=True)
rad = np.full(len(x), r)
dens = info["packing"]["density"]
for name in (VESSEL_FILE, FREE_FILE):
    write_data_file(a.out / name, x, rad, dens, _box(walls), js, title="triangular lattice")
info.update(
    {
        "walls": walls.to_dict(),
        "n_particles": len(x),
        "n_joints": len(pairs),
        "n_bonded": len(pairs),
        "porosity": 1 - len(x) * math.pi * r * r / (walls.width * walls.height),
        "joint_coordination": 2 * len(pairs) / len(x),
        "bcn": 2 * info["packing"]["nr"] * len(pairs) / len(x),
        "d_avg": 2 * r,
        "note": "triangular lattice written by bench/nu_lattice.py",
    }
)
(a.out / SPECIMEN_FILE).write_text(json.dumps(info, indent=1))
print(f"{len(x)} discs ({a.nx} x {ny}), {len(pairs)} joints, r = {r:.4g} m, walls {walls}")
