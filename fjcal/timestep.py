"""Critical timestep of a 2D disc assembly from its contact stiffnesses (pure numpy).

Standard DEM practice, as in PFC (doc/formulation.md Sect. 2.1): every body gets a translational
stiffness ``k_tr`` and a rotational stiffness ``k_rot`` summed over its contacts, and

    t_crit = min over bodies of min( sqrt(m / k_tr), sqrt(I / k_rot) ),   I = m r^2 / 2 (disc).

Flat joint between discs i and j (2D, thickness t; Potyondy's ``deformability emod krat``)::

    kn = E* / (R_i + R_j)       ks = kn / kappa*          (stress per length, Pa/m)
    R  = rmul * min(R_i, R_j)   A = 2 R t                 (interface half-length and area)
    k_tr  += (kn + ks) A                                   (N/m, conservative)
    k_rot += kn t (2R)^3 / 12 + ks A r_i^2                 (N m/rad: bending + shear lever arm)

with the lever arm ``r_i = R_i + g/2`` (contact plane in the middle of the gap
``g = d - R_i - R_j``) when positions are given, else ``r_i = R_i``. A linear contact adds its
``kn`` and ``ks`` (force per length) to ``k_tr`` and ``ks r_i^2`` to ``k_rot``. Walls are
frictionless: a wall contact adds its normal stiffness to ``k_tr`` only.

Functions return :class:`BodyStiffness` (per-body sums, addable) or :class:`TimestepLimits`
(per-body limits); :func:`critical_timestep` and :func:`linear_critical_timestep` are the
one-call versions; rotation usually controls t_crit. The lab tests run at
``loading.timestep_factor`` x t_crit, 0.5 by default: on the Rewan R = 20 specimen unloaded
undamped runs stay stable up to 1.0, and UCS results agree within scatter for factors 0.19-0.76
(strength biased low from 0.8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BodyStiffness",
    "TimestepError",
    "TimestepLimits",
    "critical_timestep",
    "flatjoint_stiffness",
    "linear_critical_timestep",
    "linear_stiffness",
    "timestep_limits",
    "wall_stiffness",
]

FloatArray = NDArray[np.float64]


class TimestepError(ValueError):
    """Invalid input to a timestep calculation (names the argument, value and allowed range)."""


@dataclass(frozen=True)
class BodyStiffness:
    """Per-body contact stiffness sums.

    Attributes
    ----------
    translational
        ``k_tr`` per body, N/m (per unit thickness in 2D with t = 1 m).
    rotational
        ``k_rot`` per body, N m/rad.
    """

    translational: FloatArray
    rotational: FloatArray

    def __add__(self, other: BodyStiffness) -> BodyStiffness:
        if self.translational.shape != other.translational.shape:
            raise TimestepError(
                f"cannot add stiffnesses of {self.translational.size} and "
                f"{other.translational.size} bodies"
            )
        return BodyStiffness(
            self.translational + other.translational, self.rotational + other.rotational
        )


@dataclass(frozen=True)
class TimestepLimits:
    """Per-body stable-timestep limits, s (``inf`` where a body has no stiffness).

    Attributes
    ----------
    translational
        ``sqrt(m / k_tr)`` per body.
    rotational
        ``sqrt(I / k_rot)`` per body, ``I = m r^2 / 2``.
    """

    translational: FloatArray
    rotational: FloatArray

    @property
    def critical(self) -> float:
        """``min`` over bodies and both limits, s (``inf`` if nothing is in contact)."""
        both = np.concatenate([self.translational, self.rotational])
        return float(both.min()) if both.size else float("inf")


# --------------------------------------------------------------------------------------------
# Input checks


def _bodies(radius: ArrayLike, mass: ArrayLike) -> tuple[FloatArray, FloatArray]:
    r = np.asarray(radius, dtype=float).reshape(-1)
    m = np.asarray(mass, dtype=float).reshape(-1)
    if r.shape != m.shape:
        raise TimestepError(f"radius and mass must have the same length ({r.size} != {m.size})")
    if r.size and not (np.all(np.isfinite(r)) and r.min() > 0):
        raise TimestepError(f"radius: min = {r.min()!r}: every radius must be > 0 (m)")
    if m.size and not (np.all(np.isfinite(m)) and m.min() > 0):
        raise TimestepError(f"mass: min = {m.min()!r}: every mass must be > 0 (kg)")
    return r, m


def _pairs(pairs: ArrayLike, n: int, name: str) -> NDArray[np.int64]:
    p = np.asarray(pairs)
    if p.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise TimestepError(f"{name}: shape {p.shape}: must be (n, 2) body indices (i, j)")
    if not np.issubdtype(p.dtype, np.integer):
        raise TimestepError(f"{name}: dtype {p.dtype}: must hold integer body indices")
    p = p.astype(np.int64)
    if p.min() < 0 or p.max() >= n:
        raise TimestepError(
            f"{name}: indices span [{p.min()}, {p.max()}]: must be in [0, {n - 1}] (0-based)"
        )
    if np.any(p[:, 0] == p[:, 1]):
        raise TimestepError(f"{name}: a pair joins a body to itself")
    return p


def _positive(name: str, value: float, units: str) -> float:
    x = float(value)
    if not (np.isfinite(x) and x > 0):
        raise TimestepError(f"{name} = {value!r}: must be > 0 ({units})")
    return x


def _per_pair(name: str, value: ArrayLike, npairs: int, units: str) -> FloatArray:
    v = np.asarray(value, dtype=float)
    if v.ndim == 0:
        v = np.full(npairs, float(v))
    v = v.reshape(-1)
    if v.size != npairs:
        raise TimestepError(f"{name}: {v.size} values for {npairs} contacts")
    if v.size and not (np.all(np.isfinite(v)) and v.min() >= 0):
        raise TimestepError(f"{name}: min = {v.min()!r}: must be >= 0 ({units})")
    return v


def _lever_arms(
    r: FloatArray, p: NDArray[np.int64], positions: ArrayLike | None
) -> tuple[FloatArray, FloatArray]:
    """Lever arms (r_i, r_j) of each pair: ``R + g/2`` with positions, else the radii."""
    ri, rj = r[p[:, 0]], r[p[:, 1]]
    if positions is None:
        return ri, rj
    x = np.asarray(positions, dtype=float)
    if x.ndim != 2 or x.shape[0] != r.size or x.shape[1] < 2:
        raise TimestepError(
            f"positions: shape {x.shape}: must be ({r.size}, 2) or ({r.size}, 3) (m)"
        )
    d = np.hypot(*(x[p[:, 1], :2] - x[p[:, 0], :2]).T)
    half_gap = 0.5 * (d - ri - rj)
    return ri + half_gap, rj + half_gap


def _accumulate(
    n: int, p: NDArray[np.int64], k_tr: FloatArray, k_rot_i: FloatArray, k_rot_j: FloatArray
) -> BodyStiffness:
    tr = np.zeros(n)
    rot = np.zeros(n)
    np.add.at(tr, p[:, 0], k_tr)
    np.add.at(tr, p[:, 1], k_tr)
    np.add.at(rot, p[:, 0], k_rot_i)
    np.add.at(rot, p[:, 1], k_rot_j)
    return BodyStiffness(tr, rot)


# --------------------------------------------------------------------------------------------
# Stiffness sums


def flatjoint_stiffness(
    radius: ArrayLike,
    joints: ArrayLike,
    emod: float,
    kratio: float,
    rmul: float,
    *,
    thickness: float = 1.0,
    positions: ArrayLike | None = None,
) -> BodyStiffness:
    """Per-body stiffness sums of flat joints (doc/formulation.md Sects. 1.3, 2.1).

    Parameters
    ----------
    radius
        Disc radii, m, shape (n,).
    joints
        Joined body pairs (i, j), 0-based indices, shape (m, 2).
    emod
        Flat-joint effective modulus E*, Pa.
    kratio
        Normal-to-shear stiffness ratio kappa* = kn/ks.
    rmul
        Radius multiplier lambda in (0, 1].
    thickness
        Out-of-plane thickness t, m.
    positions
        Disc centres, m, shape (n, 2|3); used for the lever arms ``R + g/2`` (else ``R``).
    """
    r = np.asarray(radius, dtype=float).reshape(-1)
    _bodies(r, np.ones_like(r))
    p = _pairs(joints, r.size, "joints")
    e = _positive("emod", emod, "Pa, effective modulus")
    kap = _positive("kratio", kratio, "kn/ks, dimensionless")
    lam = _positive("rmul", rmul, "radius multiplier")
    if lam > 1.0:
        raise TimestepError(f"rmul = {rmul!r}: must be in (0, 1] (radius multiplier)")
    t = _positive("thickness", thickness, "m")
    ri, rj = r[p[:, 0]], r[p[:, 1]]
    kn = e / (ri + rj)  # Pa/m
    ks = kn / kap
    half = lam * np.minimum(ri, rj)
    area = 2.0 * half * t
    k_tr = (kn + ks) * area
    bend = kn * t * (2.0 * half) ** 3 / 12.0
    arm_i, arm_j = _lever_arms(r, p, positions)
    return _accumulate(r.size, p, k_tr, bend + ks * area * arm_i**2, bend + ks * area * arm_j**2)


def linear_stiffness(
    radius: ArrayLike,
    contacts: ArrayLike,
    kn: ArrayLike,
    ks: ArrayLike = 0.0,
    *,
    positions: ArrayLike | None = None,
) -> BodyStiffness:
    """Per-body stiffness sums of linear disc-disc contacts.

    Parameters
    ----------
    radius
        Disc radii, m, shape (n,).
    contacts
        Contact pairs (i, j), 0-based, shape (m, 2).
    kn, ks
        Normal and shear stiffness per contact, N/m: a scalar or shape (m,).
    positions
        Disc centres for the lever arms ``R + g/2`` (else ``R``).
    """
    r = np.asarray(radius, dtype=float).reshape(-1)
    _bodies(r, np.ones_like(r))
    p = _pairs(contacts, r.size, "contacts")
    kn_c = _per_pair("kn", kn, len(p), "N/m")
    ks_c = _per_pair("ks", ks, len(p), "N/m")
    arm_i, arm_j = _lever_arms(r, p, positions)
    return _accumulate(r.size, p, kn_c + ks_c, ks_c * arm_i**2, ks_c * arm_j**2)


def wall_stiffness(
    n_bodies: int, wall_kn: float, wall_bodies: ArrayLike | None = None, *, walls_per_body: int = 1
) -> BodyStiffness:
    """Stiffness of frictionless wall contacts: ``wall_kn`` added to ``k_tr``.

    Parameters
    ----------
    n_bodies
        Number of bodies.
    wall_kn
        Normal stiffness of one disc-wall contact, N/m (PFC: ``2 E* t``).
    wall_bodies
        Indices (or a boolean mask) of the bodies touching a wall; ``None`` (conservative)
        gives every body ``walls_per_body`` wall contacts.
    walls_per_body
        Wall contacts per listed body (2 for a corner disc).
    """
    kw = _positive("wall_kn", wall_kn, "N/m")
    tr = np.zeros(int(n_bodies))
    if wall_bodies is None:
        tr[:] = kw * walls_per_body
    else:
        sel = np.asarray(wall_bodies)
        if sel.dtype == bool:
            if sel.shape != tr.shape:
                raise TimestepError(f"wall_bodies: mask of {sel.size} for {tr.size} bodies")
            tr[sel] = kw * walls_per_body
        else:
            if sel.size and not np.issubdtype(sel.dtype, np.integer):
                raise TimestepError(f"wall_bodies: dtype {sel.dtype}: must be indices or a mask")
            idx = sel.reshape(-1).astype(np.int64)
            if idx.size and (idx.min() < 0 or idx.max() >= tr.size):
                raise TimestepError(
                    f"wall_bodies: indices span [{idx.min()}, {idx.max()}]: must be in "
                    f"[0, {tr.size - 1}] (0-based)"
                )
            np.add.at(tr, idx, kw * walls_per_body)
    return BodyStiffness(tr, np.zeros_like(tr))


# --------------------------------------------------------------------------------------------
# Limits


def timestep_limits(radius: ArrayLike, mass: ArrayLike, stiffness: BodyStiffness) -> TimestepLimits:
    """Per-body limits ``sqrt(m/k_tr)`` and ``sqrt(I/k_rot)`` with ``I = m r^2 / 2``."""
    r, m = _bodies(radius, mass)
    if stiffness.translational.shape != r.shape:
        raise TimestepError(
            f"stiffness of {stiffness.translational.size} bodies for {r.size} radii"
        )
    inertia = 0.5 * m * r**2
    with np.errstate(divide="ignore"):
        t_tr = np.sqrt(m / stiffness.translational)
        t_rot = np.sqrt(inertia / stiffness.rotational)
    return TimestepLimits(t_tr, t_rot)


def critical_timestep(
    radius: ArrayLike,
    mass: ArrayLike,
    joints: ArrayLike,
    emod: float,
    kratio: float,
    rmul: float,
    wall_kn: float | None = None,
    *,
    thickness: float = 1.0,
    positions: ArrayLike | None = None,
    wall_bodies: ArrayLike | None = None,
) -> float:
    """Critical timestep of a flat-jointed assembly, s (doc/formulation.md Sect. 2.1).

    Parameters
    ----------
    radius, mass
        Per-disc radius (m) and mass (kg, ``rho pi r^2 t``).
    joints
        Flat-jointed pairs (i, j), 0-based, shape (m, 2).
    emod, kratio, rmul
        Flat-joint E* (Pa), kn/ks and lambda.
    wall_kn
        If given, frictionless wall contacts of this normal stiffness (N/m) are added to the
        bodies in ``wall_bodies`` (default: every body, conservative).
    thickness
        Out-of-plane thickness t, m.
    positions
        Disc centres; lever arms ``R + g/2`` instead of ``R``.
    wall_bodies
        Which bodies touch a wall (indices or mask).

    Returns
    -------
    float
        ``min`` over bodies of ``min(sqrt(m/k_tr), sqrt(I/k_rot))``; ``inf`` if no contact.
    """
    r, m = _bodies(radius, mass)
    k = flatjoint_stiffness(r, joints, emod, kratio, rmul, thickness=thickness, positions=positions)
    if wall_kn is not None:
        k = k + wall_stiffness(r.size, wall_kn, wall_bodies)
    return timestep_limits(r, m, k).critical


def linear_critical_timestep(
    radius: ArrayLike,
    mass: ArrayLike,
    contacts: ArrayLike,
    kn: ArrayLike,
    ks: ArrayLike = 0.0,
    wall_kn: float | None = None,
    *,
    positions: ArrayLike | None = None,
    wall_bodies: ArrayLike | None = None,
) -> float:
    """Critical timestep of an assembly of linear contacts (e.g. the packing contacts), s.

    Parameters
    ----------
    radius, mass
        Per-disc radius (m) and mass (kg).
    contacts
        Contact pairs (i, j), 0-based, shape (m, 2).
    kn, ks
        Normal and shear stiffness per contact (N/m), scalars or shape (m,).
    wall_kn
        Normal stiffness of frictionless wall contacts (N/m) added to ``wall_bodies``
        (default every body).
    positions, wall_bodies
        As in :func:`critical_timestep`.
    """
    r, m = _bodies(radius, mass)
    k = linear_stiffness(r, contacts, kn, ks, positions=positions)
    if wall_kn is not None:
        k = k + wall_stiffness(r.size, wall_kn, wall_bodies)
    return timestep_limits(r, m, k).critical
