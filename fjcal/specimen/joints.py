"""Flat-joint installation on a packed state, and the bond coordination number (paper Sect. 3.1).

Every pair with gap ``g = d - R_i - R_j <= g_i`` gets a flat joint (:func:`install_joints`).
With a target ``bcn`` the installation gap ``g_i`` is the k-th smallest gap, with k the number of
joints that gives that bond coordination number; otherwise ``g_i = gap_ratio D_avg``. A seeded
permutation makes ``round(B n)`` joints bonded (bond type 1), ``round(F_g n)`` gapped (type 3) and
the rest slit (type 2), B = 1 - F_s - F_g.

Bond coordination number. B_CN is PFC's: the average number of *bonded flat-joint elements*
per grain, ``B_CN = 2 N_r n_bonded / N`` (:func:`bond_coordination`; FISHTank
``bcnMeasure``/``ft_bNumBond`` count every bonded element of every flat joint of a grain). This
is the definition behind the paper's Table 3 (B_CN = 10 with N_r = 2 and g_i/D_avg = 0.18;
Fig. 14b: B_CN grows with N_r for the same contacts). The plain number of joints per grain,
``2 n / N``, is reported as ``joint_coordination``.
"""

from __future__ import annotations

import logging

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from fjcal.config import Packing
from fjcal.specimen.files import BOND_BONDED, BOND_GAPPED, BOND_SLIT, JointSet, SpecimenError

__all__ = ["bond_coordination", "install_joints"]

log = logging.getLogger(__name__)


def bond_coordination(n_bonded: int, n_particles: int, nr: int) -> float:
    """PFC's bond coordination number: bonded flat-joint elements per grain.

    ``B_CN = 2 nr n_bonded / n_particles`` (each bonded joint has ``nr`` bonded elements and
    counts for both of its grains; FISHTank ``bcnMeasure``). Slit and gapped joints have no
    bonded elements.
    """
    if n_particles <= 0:
        raise SpecimenError(f"n_particles = {n_particles!r}: must be > 0")
    return 2.0 * nr * n_bonded / n_particles


def install_joints(
    x: NDArray[np.float64],
    r: NDArray[np.float64],
    packing: Packing,
    rng: np.random.Generator,
) -> JointSet:
    """Choose the flat-jointed pairs and their bond types (doc/formulation.md Sect. 1.8).

    Parameters
    ----------
    x
        Disc centres, m, shape (n, 2).
    r
        Disc radii, m, shape (n,).
    packing
        ``bcn`` (target B_CN, or ``None``), ``nr``, ``gap_ratio``, ``slit_fraction``,
        ``gapped_fraction`` and ``d_avg`` (Eq 1) are used.
    rng
        Generator of the bond-type permutation.

    Returns
    -------
    JointSet
        Every pair with gap ``<= g_i``. When ``bcn`` is given, ``g_i`` is the k-th smallest
        gap with ``k = round(bcn n / (2 N_r B))`` (B the bonded fraction), so that
        :func:`bond_coordination` matches ``bcn`` to within one joint; else
        ``g_i = gap_ratio D_avg``.

    Raises
    ------
    SpecimenError
        When the target B_CN cannot be reached within a gap of 5 D_avg.
    """
    x = np.asarray(x, dtype=float)[:, :2]
    r = np.asarray(r, dtype=float)
    n = len(r)
    d_avg = packing.d_avg
    tree = cKDTree(x)
    r_max = float(r.max())

    def gaps_within(limit: float) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        cand = tree.query_pairs(2.0 * r_max + max(limit, 0.0), output_type="ndarray")
        cand = np.sort(cand.astype(np.int64), axis=1) if len(cand) else np.zeros((0, 2), int)
        d = np.hypot(*(x[cand[:, 1]] - x[cand[:, 0]]).T) if len(cand) else np.zeros(0)
        gap = d - r[cand[:, 0]] - r[cand[:, 1]]
        keep = gap <= limit
        return cand[keep], gap[keep]

    if packing.bcn is None:
        g_i = packing.gap_ratio * d_avg
        pairs, gaps = gaps_within(g_i)
    else:
        bonded_fraction = 1.0 - packing.slit_fraction - packing.gapped_fraction
        k = max(1, int(round(packing.bcn * n / (2.0 * packing.nr * bonded_fraction))))
        limit = max(packing.gap_ratio, 0.25) * d_avg
        while True:
            pairs, gaps = gaps_within(limit)
            if len(gaps) >= k:
                break
            if limit >= 5.0 * d_avg:
                raise SpecimenError(
                    f"packing.bcn = {packing.bcn!r}: not reachable; only {len(gaps)} pairs "
                    f"lie within a gap of 5 D_avg of {n} discs ({k} joints needed)"
                )
            limit *= 2.0
        g_i = float(np.sort(gaps)[k - 1])
        keep = gaps <= g_i
        pairs, gaps = pairs[keep], gaps[keep]
        if g_i < 0.0:
            log.warning(
                "installation gap g_i = %.3g m < 0: B_CN = %g leaves some touching pairs unjoined",
                g_i,
                packing.bcn,
            )
    order = np.lexsort((pairs[:, 1], pairs[:, 0])) if len(pairs) else np.zeros(0, int)
    pairs, gaps = pairs[order], gaps[order]

    m = len(pairs)
    bonded_fraction = 1.0 - packing.slit_fraction - packing.gapped_fraction
    n_bonded = int(round(bonded_fraction * m))
    n_gapped = min(int(round(packing.gapped_fraction * m)), m - n_bonded)
    types = np.full(m, BOND_SLIT, dtype=np.int64)
    perm = rng.permutation(m)
    types[perm[:n_bonded]] = BOND_BONDED
    types[perm[n_bonded : n_bonded + n_gapped]] = BOND_GAPPED
    return JointSet(pairs=pairs, types=types, gaps=gaps, installation_gap=float(g_i))
