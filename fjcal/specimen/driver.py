"""The LAMMPS side of the packing: the packing deck, a thin driver of one LAMMPS instance, and
the numpy contact mechanics that steers the grain-scaling loop.

The Python side drives LAMMPS with short ``run N pre no post no`` chunks (:class:`_Run`) and
evaluates the frictionless contact mechanics itself (:func:`_mechanics`, numpy/scipy), since the
per-atom force array LAMMPS exposes is already scaled by the local damping. The deck is
``pack.lmp.j2`` (grain scaling with ``joints = false``, relaxation with the flat joints with
``joints = true``), rendered through :mod:`fjcal.lammps_input`. LAMMPS runs serially with atom
sorting off, so the same seed gives the same specimen.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from fjcal.lammps_input import num, render
from fjcal.specimen.files import THICKNESS, PackingError, SpecimenFileError, Walls

log = logging.getLogger(__name__)

TEMPLATE = "pack.lmp.j2"

# settings of both packing decks, grain scaling and relaxation (FISHTank's where it has one)
_DAMPING = 0.7  # Cundall local damping (cm_localDampFac)
_TIMESTEP_FACTOR = 0.2  # dt = factor * t_crit
_SKIN_FRACTION = 0.1  # neighbour skin, fraction of D_avg


# --------------------------------------------------------------------------------------------
# Contact mechanics of the frictionless packing (numpy)


@dataclass(frozen=True)
class _Mechanics:
    """Contact state of a frictionless linear packing in a rigid rectangular vessel."""

    sigma_xx: float  # Pa, compression positive, from the lateral walls
    sigma_yy: float  # Pa, compression positive, from the bottom and top walls
    aratio: float  # mean unbalanced force / mean applied (contact) force
    max_overlap_ratio: float  # max overlap / diameter over all contacts and pieces
    stiffness_sum: float  # sum_b sum_c r_cb kn (R_b + R_o), N m (FISHTank _GSgetAlpha)
    n_contacts: int
    n_wall_contacts: int
    pairs: NDArray[np.int64]  # overlapping pairs
    wall_sums: tuple[float, ...]  # total normal force on the xlo, xhi, ylo, yhi walls, N

    @property
    def sigma_m(self) -> float:
        """Mean wall stress, Pa (compression positive)."""
        return 0.5 * (self.sigma_xx + self.sigma_yy)


def _mechanics(
    x: NDArray[np.float64], r: NDArray[np.float64], kn: float, wall_kn: float, walls: Walls
) -> _Mechanics:
    n = len(r)
    tree = cKDTree(x)
    cand = tree.query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(cand):
        dv = x[cand[:, 1]] - x[cand[:, 0]]
        d = np.hypot(dv[:, 0], dv[:, 1])
        overlap = r[cand[:, 0]] + r[cand[:, 1]] - d
        touch = overlap > 0.0
    else:
        dv = np.zeros((0, 2))
        d = overlap = np.zeros(0)
        touch = np.zeros(0, dtype=bool)
    pairs = cand[touch].astype(np.int64)
    dv, d, overlap = dv[touch], d[touch], overlap[touch]
    f = kn * overlap
    fvec = (f / d)[:, None] * dv  # force on j (pushes j away from i)
    total = np.zeros((n, 2))
    np.add.at(total, pairs[:, 1], fvec)
    np.add.at(total, pairs[:, 0], -fvec)
    applied = np.zeros(n)
    np.add.at(applied, pairs[:, 0], f)
    np.add.at(applied, pairs[:, 1], f)
    stiff = float(np.sum(kn * (r[pairs[:, 0]] + r[pairs[:, 1]]) * d))
    ratio = (
        float(np.max(overlap / (2.0 * np.minimum(r[pairs[:, 0]], r[pairs[:, 1]]))))
        if len(pairs)
        else 0.0
    )

    # walls: overlap = R - distance from the centre to the wall plane
    wall_force = np.zeros((n, 2))
    wall_sums = []
    n_wall = 0
    for axis, lo, hi in ((0, walls.xlo, walls.xhi), (1, walls.ylo, walls.yhi)):
        for plane, sign in ((lo, 1.0), (hi, -1.0)):
            dist = sign * (x[:, axis] - plane)
            dw = r - dist
            hit = dw > 0.0
            fw = wall_kn * dw[hit]
            wall_force[hit, axis] += sign * fw
            applied[hit] += fw
            wall_sums.append(float(fw.sum()))
            stiff += float(np.sum(wall_kn * r[hit] * dist[hit]))
            ratio = max(ratio, float(np.max(dw[hit] / (2.0 * r[hit])))) if hit.any() else ratio
            n_wall += int(hit.sum())
    total += wall_force
    sigma_xx = 0.5 * (wall_sums[0] + wall_sums[1]) / (walls.height * THICKNESS)
    sigma_yy = 0.5 * (wall_sums[2] + wall_sums[3]) / (walls.width * THICKNESS)
    mean_applied = float(applied.mean()) if n else 0.0
    unbalanced = float(np.hypot(total[:, 0], total[:, 1]).mean()) if n else 0.0
    aratio = unbalanced / mean_applied if mean_applied > 0.0 else math.inf
    return _Mechanics(
        sigma_xx=sigma_xx,
        sigma_yy=sigma_yy,
        aratio=aratio,
        max_overlap_ratio=ratio,
        stiffness_sum=stiff,
        n_contacts=len(pairs),
        n_wall_contacts=n_wall,
        pairs=pairs,
        wall_sums=tuple(wall_sums),
    )


# --------------------------------------------------------------------------------------------
# LAMMPS driving


def _render(**variables: Any) -> str:
    """The packing deck ``pack.lmp.j2`` rendered with ``variables``.

    Raises
    ------
    SpecimenFileError
        No template folder holds it (see :func:`fjcal.lammps_input.template_dir`).
    """
    try:
        return render(TEMPLATE, variables)
    except FileNotFoundError as exc:
        raise SpecimenFileError(str(exc)) from None


def _wall_specs(walls: Walls) -> list[dict[str, str]]:
    return [
        {"name": "wall_xlo", "plane": f"xplane {num(walls.xlo)} NULL"},
        {"name": "wall_xhi", "plane": f"xplane NULL {num(walls.xhi)}"},
        {"name": "wall_ylo", "plane": f"yplane {num(walls.ylo)} NULL"},
        {"name": "wall_yhi", "plane": f"yplane NULL {num(walls.yhi)}"},
    ]


def _serial_comm() -> Any:
    """``MPI.COMM_SELF`` when mpi4py is importable (packing is serial), else ``None``."""
    try:
        from mpi4py import MPI
    except ImportError:
        return None
    return MPI.COMM_SELF


class _Run:
    """Thin driver of one LAMMPS instance: short runs and numpy access to the discs."""

    def __init__(self, lmp: Any, density: float) -> None:
        self.lmp = lmp
        self.density = density
        self.steps = 0
        self._set_up = False

    def run(self, n: int, *, setup: bool = False) -> None:
        pre = "yes" if (setup or not self._set_up) else "no"
        self.lmp.command(f"run {int(n)} pre {pre} post no")
        self._set_up = True
        self.steps += int(n)

    def timestep(self, dt: float) -> None:
        self.lmp.command(f"timestep {num(dt)}")

    def ids(self) -> NDArray[np.int64]:
        return np.array(self.lmp.numpy.extract_atom("id"), dtype=np.int64)

    def state(self) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """(atom IDs, positions (n, 2), radii), sorted by atom ID."""
        ids = self.ids()
        order = np.argsort(ids)
        x = np.array(self.lmp.numpy.extract_atom("x"), dtype=float)[:, :2]
        r = np.array(self.lmp.numpy.extract_atom("radius"), dtype=float)
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r))):
            raise PackingError("non-finite positions or radii: the run became unstable")
        return ids[order], x[order], r[order]

    def zero_velocities(self) -> None:
        self.lmp.numpy.extract_atom("v")[:] = 0.0
        self.lmp.numpy.extract_atom("omega")[:] = 0.0

    def scale_radii(self, factor: float) -> None:
        radius = self.lmp.numpy.extract_atom("radius")
        rmass = self.lmp.numpy.extract_atom("rmass")
        radius *= factor
        rmass[:] = self.density * math.pi * radius**2 * THICKNESS

    def delete(self, ids: Sequence[int]) -> None:
        self.lmp.command("group fjcal_escaped id " + " ".join(str(int(i)) for i in ids))
        self.lmp.command("delete_atoms group fjcal_escaped")
        self.lmp.command("group fjcal_escaped delete")
        self._set_up = False

    def unfix(self, name: str) -> None:
        self.lmp.command(f"unfix {name}")
        self._set_up = False  # the fix lists changed: the next run needs its set-up

    def wall_force_sums(self) -> list[float]:
        """|sum of wall-normal force| of each vessel wall, as LAMMPS computed it, N."""
        from lammps import LMP_STYLE_ATOM, LMP_TYPE_ARRAY

        sums = []
        for name, col in (("wall_xlo", 1), ("wall_xhi", 1), ("wall_ylo", 2), ("wall_yhi", 2)):
            arr = self.lmp.numpy.extract_fix(name, LMP_STYLE_ATOM, LMP_TYPE_ARRAY)
            sums.append(abs(float(np.asarray(arr)[:, col].sum())))
        return sums

    def unbalanced_forces(self) -> NDArray[np.float64]:
        """Total force on each disc before damping (``fix unbalanced store/force``), N."""
        from lammps import LMP_STYLE_ATOM, LMP_TYPE_ARRAY

        arr = self.lmp.numpy.extract_fix("unbalanced", LMP_STYLE_ATOM, LMP_TYPE_ARRAY)
        return np.array(arr, dtype=float)[:, :2]
