"""Size of a packing before it runs: disc count, peak memory, and the particle limit.

:func:`estimate_packing` gives the disc count of the cloud, ``(1 - n_c) W H / (pi E[D^2] / 4)``
with the uniform diameters of Eqs 1-3 (the count grows as R^2 at a fixed vessel), and the peak
memory of ``fjcal pack`` for it; :func:`check_packing_size` refuses more than ``max_particles``
discs (default :data:`MAX_PARTICLES`) with a :class:`~fjcal.specimen.files.PackingInputError`
naming ``packing.resolution``. :func:`fjcal.specimen.pack` and ``fjcal calibrate`` check it
before anything runs; ``--max-particles`` raises the limit. Pure Python, no LAMMPS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fjcal.config import Packing
from fjcal.specimen.files import PackingInputError

__all__ = ["MAX_PARTICLES", "PackingEstimate", "check_packing_size", "estimate_packing"]

MAX_PARTICLES = 50_000
"""Default limit on the discs :func:`~fjcal.specimen.pack` accepts (R = 148 at H/W = 2,
n_c = 0.08, 55 times the paper's R = 20 specimen); raise it with ``max_particles`` or
``--max-particles``."""
# peak resident memory of a packing ~ base + per disc, fitted to a probe of the fjcal pack
# steps (cloud, packing LAMMPS, joints, relaxation LAMMPS with flat joints, nr = 2; 200 steps
# each) at R = 20, 40, 80, 160: 904-57 818 discs, 133, 144, 205, 489 MB; whole fjcal pack runs
# at R = 10, 20, 40 peaked at 131, 133, 139 MB, so the fit errs high at small R
_MEMORY_BASE = 130e6  # bytes
_MEMORY_PER_DISC = 6.5e3  # bytes


@dataclass(frozen=True)
class PackingEstimate:
    """Expected size of a packing, known before it runs (:func:`estimate_packing`).

    Attributes
    ----------
    n_particles
        Discs of the cloud, ``(1 - n_c) W H / (pi E[D^2] / 4)`` with the uniform diameters of
        Eqs 1-3 (the count :func:`~fjcal.specimen.pack` draws, to within sampling; calming
        deletes a few).
    memory
        Peak memory of ``fjcal pack`` for that count, bytes (a linear fit of measured runs;
        the lab tests of the specimen need about as much).
    """

    n_particles: int
    memory: float


def _discs_per_resolution_squared(packing: Packing) -> float:
    """Expected cloud discs divided by R^2 (the count grows as R^2 at fixed W, H, D_ratio)."""
    rho = packing.d_ratio
    # E[D^2] of diameters uniform in [D_min, D_max], D_min = 2 D_avg/(1 + rho), D_max = rho D_min
    mean_d2_per_davg2 = 4.0 * (1.0 + rho + rho * rho) / (3.0 * (1.0 + rho) ** 2)
    side = min(packing.width, packing.height)
    return (
        (1.0 - packing.cloud_porosity)
        * packing.width
        * packing.height
        / (0.25 * math.pi * mean_d2_per_davg2 * side * side)
    )


def estimate_packing(packing: Packing) -> PackingEstimate:
    """Disc count and peak memory of packing ``packing``, before anything runs."""
    n = round(_discs_per_resolution_squared(packing) * packing.resolution**2)
    return PackingEstimate(n_particles=n, memory=_MEMORY_BASE + _MEMORY_PER_DISC * n)


def check_packing_size(packing: Packing, max_particles: int = MAX_PARTICLES) -> PackingEstimate:
    """:func:`estimate_packing`, refused past ``max_particles`` discs.

    Raises
    ------
    PackingInputError
        Naming ``packing.resolution``, its value, the largest resolution within the limit for
        this vessel and how to raise the limit.
    """
    estimate = estimate_packing(packing)
    if estimate.n_particles > max_particles:
        r_max = max(
            0, math.floor(math.sqrt(max_particles / _discs_per_resolution_squared(packing)))
        )
        raise PackingInputError(
            f"packing.resolution = {packing.resolution!r}: about {estimate.n_particles:.3g} "
            f"discs in the {packing.width:g} m x {packing.height:g} m vessel (about "
            f"{estimate.memory / 1e9:.2g} GB of memory), above the limit of {max_particles} "
            f"discs: must be <= {r_max} (discs across the width) for this vessel, d_ratio and "
            "cloud_porosity, or raise the limit (fjcal pack/calibrate --max-particles N)",
            key="packing.resolution",
        )
    return estimate
