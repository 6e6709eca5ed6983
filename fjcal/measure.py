"""Macro-property measurement on lab-test time series: pure numpy/scipy functions, no LAMMPS.

Everything here takes plain arrays (one sample per row of a test's time series) and returns plain
floats, small tuples or frozen dataclasses. Units are whatever the caller passes (SI in fjcal: Pa
and dimensionless strain); the Hoek-Brown and Mohr-Coulomb fits are unit-homogeneous.

Sign conventions (rock-mechanics "state" convention, compression positive)
--------------------------------------------------------------------------
* Axial stress and axial strain are **positive in compression** (shortening) in compression tests.
* Lateral strain uses the same convention, so lateral *extension* (bulging) is **negative**.
  Poisson's ratio is ``nu = -eps_lateral / eps_axial`` and comes out positive for a normal material.
* The 2D "volumetric" strain is the areal strain ``eps_v = eps_a + eps_l`` (positive: compaction).
  The crack-damage stress is the reversal of ``eps_v`` (maximum compaction) before the peak.
* Moduli and fractions of the peak are taken relative to the **first sample**: the initial strain
  and stress are subtracted (a confined test should pass the deviator stress ``sigma1 - sigma3``).
  Returned threshold stresses are values of the series as passed (not shifted).
* :func:`displacement_gradient` and :func:`strain_from_gradient` are continuum mechanics, tension
  positive (``u = cur - ref``); :func:`axial_lateral_strain` converts to compression-positive.
* The Hoek-Brown symbol ``sigma_ci`` is the intact UCS of the fitted envelope (Hoek's notation), not
  the crack-initiation stress; crack thresholds are named ``crack_initiation_*``/``crack_damage_*``.

Methods follow Tsang, Clark & Karlovsek (2023) Table 1 and Sect. 5.2, ISRM suggested methods for the
elastic constants, Hoek (1983)/Hoek & Brown (1997) for the intact Hoek-Brown regression, and Hoek,
Carranza-Torres & Corkum (2002) for the equivalent Mohr-Coulomb parameters.

The lab decks compute some quantities themselves while they run (the stop rule, the measurement-
region strains); :func:`post_peak_reached`, :func:`volumetric_strain_2d`,
:func:`displacement_gradient`, :func:`strain_from_gradient` and :func:`axial_lateral_strain` are
their statement in Python, and the LAMMPS tests check the decks against them.

One job (pure measurement) in one file of about 750 lines: every function validates its series
through the same private helpers and follows the sign conventions above.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "HoekBrownFit",
    "MeasureError",
    "MohrCoulombFit",
    "average_modulus",
    "average_poisson",
    "axial_lateral_strain",
    "crack_damage_stress",
    "crack_initiation_lsr",
    "crack_initiation_stress",
    "crack_onset_stress",
    "displacement_gradient",
    "hoek_brown_fit",
    "hoek_brown_phi",
    "hoek_brown_sigma1",
    "mc_k",
    "mc_phi",
    "mohr_coulomb_fit",
    "peak",
    "post_peak_reached",
    "secant_modulus",
    "secant_poisson",
    "strain_from_gradient",
    "strain_ratio_change",
    "tangent_modulus",
    "tangent_poisson",
    "volumetric_strain_2d",
]

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
MAD_TO_SIGMA = 1.4826  # median absolute deviation -> standard deviation for normal noise


class MeasureError(ValueError):
    """Input series or parameters cannot give the requested measurement."""


# --------------------------------------------------------------------------------------------------
# validation helpers


def _series(name: str, x: ArrayLike, min_len: int = 2) -> FloatArray:
    """Return ``x`` as a finite 1-D float array with at least ``min_len`` samples."""
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise MeasureError(f"{name}: must be a 1-D series, got shape {a.shape}")
    if a.size < min_len:
        raise MeasureError(f"{name}: has {a.size} samples, need at least {min_len}")
    if not np.all(np.isfinite(a)):
        bad = int(np.flatnonzero(~np.isfinite(a))[0])
        raise MeasureError(f"{name}[{bad}] = {a[bad]}: all samples must be finite")
    return a


def _same_length(**arrays: FloatArray) -> None:
    lengths = {k: v.size for k, v in arrays.items()}
    if len(set(lengths.values())) != 1:
        raise MeasureError(f"series must have equal lengths, got {lengths}")


def _fraction(name: str, value: float, upper_inclusive: bool = True) -> float:
    ok = 0.0 < value <= 1.0 if upper_inclusive else 0.0 < value < 1.0
    if not (math.isfinite(value) and ok):
        rng = "(0, 1]" if upper_inclusive else "(0, 1)"
        raise MeasureError(f"{name} = {value}: must be in {rng} (fraction of peak stress)")
    return float(value)


def _rise(stress: FloatArray) -> tuple[FloatArray, int, float]:
    """Stress relative to its first sample, index of the peak, and the peak rise (> 0)."""
    s = stress - stress[0]
    ipk = int(np.argmax(s))
    if s[ipk] <= 0.0:
        raise MeasureError(
            f"stress never rises above its first sample ({stress[0]:.6g}); "
            "compression-positive stress expected"
        )
    return s, ipk, float(s[ipk])


def _first_crossing(s: FloatArray, level: float) -> float:
    """Fractional index where ``s`` (with ``s[0] < level <= max(s)``) first reaches ``level``."""
    i = int(np.argmax(s >= level))
    if i == 0:
        return 0.0
    return (i - 1) + (level - s[i - 1]) / (s[i] - s[i - 1])


def _at(x: FloatArray, f: float) -> float:
    """Linear interpolation of ``x`` at fractional index ``f``."""
    i = min(int(math.floor(f)), x.size - 2)
    t = f - i
    return float((1.0 - t) * x[i] + t * x[i + 1])


def _window_mask(s: FloatArray, ipk: int, lo: float, hi: float) -> NDArray[np.bool_]:
    """Samples up to the peak with ``lo <= s <= hi``."""
    idx = np.arange(s.size)
    return (idx <= ipk) & (s >= lo) & (s <= hi)


def _window(at: float, window: float) -> tuple[float, float]:
    _fraction("at", at, upper_inclusive=False)
    if not (
        math.isfinite(window) and window > 0.0 and at - window / 2 >= 0.0 and at + window / 2 <= 1.0
    ):
        raise MeasureError(
            f"window = {window}: must be > 0 with at +/- window/2 inside [0, 1] (at = {at})"
        )
    return at - window / 2, at + window / 2


# --------------------------------------------------------------------------------------------------
# peak and stop criterion


def peak(stress: ArrayLike) -> tuple[int, float]:
    """Index and value of the maximum of ``stress`` (first occurrence).

    Parameters
    ----------
    stress : array_like
        Compression-positive stress series (Pa).

    Returns
    -------
    (int, float)
        Sample index of the peak and the peak stress.
    """
    s = _series("stress", stress, min_len=1)
    i = int(np.argmax(s))
    return i, float(s[i])


def post_peak_reached(stress: ArrayLike, drop: float) -> bool:
    """True once the stress has fallen ``drop`` (fraction) below its peak after the peak.

    Parameters
    ----------
    stress : array_like
        Stress series so far (compression positive; the peak must be > 0).
    drop : float
        Fractional drop in (0, 1); e.g. 0.2 stops at 80 % of peak on the softening branch.
    """
    s = _series("stress", stress, min_len=1)
    drop = _fraction("drop", drop, upper_inclusive=False)
    i, pk = int(np.argmax(s)), float(np.max(s))
    if pk <= 0.0:
        return False
    return bool(np.any(s[i + 1 :] <= (1.0 - drop) * pk))


# --------------------------------------------------------------------------------------------------
# elastic constants


def secant_modulus(strain: ArrayLike, stress: ArrayLike, fraction: float = 0.5) -> float:
    """Secant modulus from the first sample to where stress first reaches ``fraction`` of peak.

    The strain at the crossing is linearly interpolated between samples (ISRM ``E_s50``).

    Parameters
    ----------
    strain, stress : array_like
        Compression-positive axial strain (-) and stress (Pa); initial values are subtracted.
    fraction : float
        Fraction of the peak stress rise, in (0, 1].

    Returns
    -------
    float
        Secant modulus (Pa).
    """
    e, sig = _series("strain", strain), _series("stress", stress)
    _same_length(strain=e, stress=sig)
    fraction = _fraction("fraction", fraction)
    s, _, pk = _rise(sig)
    level = fraction * pk
    e_at = _at(e - e[0], _first_crossing(s, level))
    if e_at <= 0.0:
        raise MeasureError(
            f"axial strain at {fraction:.0%} of peak = {e_at:.6g}: must be > 0 "
            "(compression-positive strain expected)"
        )
    return level / e_at


def secant_poisson(
    axial_strain: ArrayLike, lateral_strain: ArrayLike, stress: ArrayLike, fraction: float = 0.5
) -> float:
    """Secant Poisson's ratio ``-eps_l/eps_a`` where stress first reaches ``fraction`` of peak.

    Parameters
    ----------
    axial_strain, lateral_strain : array_like
        Compression-positive strains (lateral extension negative); initial values subtracted.
    stress : array_like
        Compression-positive axial stress (Pa) locating the crossing.
    fraction : float
        Fraction of the peak stress rise, in (0, 1].
    """
    ea, el = _series("axial_strain", axial_strain), _series("lateral_strain", lateral_strain)
    sig = _series("stress", stress)
    _same_length(axial_strain=ea, lateral_strain=el, stress=sig)
    fraction = _fraction("fraction", fraction)
    s, _, pk = _rise(sig)
    f = _first_crossing(s, fraction * pk)
    a_at, l_at = _at(ea - ea[0], f), _at(el - el[0], f)
    if a_at <= 0.0:
        raise MeasureError(f"axial strain at {fraction:.0%} of peak = {a_at:.6g}: must be > 0")
    return -l_at / a_at


def _average_mask(sig: FloatArray, fraction: float) -> tuple[FloatArray, NDArray[np.bool_]]:
    s, ipk, pk = _rise(sig)
    return s, _window_mask(s, ipk, -np.inf, fraction * pk)


def _slope_through_origin(x: FloatArray, y: FloatArray, what: str) -> float:
    sxx = float(np.dot(x, x))
    if sxx <= 0.0:
        raise MeasureError(f"{what}: no strain increment in the fitting range; refine sampling")
    return float(np.dot(x, y)) / sxx


def average_modulus(strain: ArrayLike, stress: ArrayLike, fraction: float = 0.5) -> float:
    """Least-squares slope through the origin of stress on strain over 0..``fraction`` of peak.

    Uses every sample up to the peak whose stress rise is <= ``fraction * peak`` (Tsang et al. 2023
    Table 1, "average axial stress / average axial strain over 0 to 50 % of peak"): ``E = sum(e s) /
    sum(e^2)`` with the first sample as origin. Equal to the secant and tangent moduli for a linear
    response; less sensitive to sampling noise than the secant.

    Returns
    -------
    float
        Modulus (Pa).
    """
    e, sig = _series("strain", strain), _series("stress", stress)
    _same_length(strain=e, stress=sig)
    fraction = _fraction("fraction", fraction)
    s, mask = _average_mask(sig, fraction)
    return _slope_through_origin((e - e[0])[mask], s[mask], "average_modulus")


def average_poisson(
    axial_strain: ArrayLike, lateral_strain: ArrayLike, stress: ArrayLike, fraction: float = 0.5
) -> float:
    """Least-squares ``-d eps_l/d eps_a`` through the origin, :func:`average_modulus` range."""
    ea, el = _series("axial_strain", axial_strain), _series("lateral_strain", lateral_strain)
    sig = _series("stress", stress)
    _same_length(axial_strain=ea, lateral_strain=el, stress=sig)
    fraction = _fraction("fraction", fraction)
    _, mask = _average_mask(sig, fraction)
    return -_slope_through_origin((ea - ea[0])[mask], (el - el[0])[mask], "average_poisson")


def _local_slope(x: FloatArray, y: FloatArray, what: str) -> float:
    if x.size < 2 or np.ptp(x) <= 0.0:
        raise MeasureError(
            f"{what}: {x.size} sample(s) with distinct strain in the tangent window, need >= 2; "
            "refine sampling or widen the window"
        )
    return float(np.polyfit(x, y, 1)[0])


def tangent_modulus(
    strain: ArrayLike, stress: ArrayLike, at: float = 0.5, window: float = 0.1
) -> float:
    """Tangent modulus: slope of a straight-line fit around stress = ``at`` * peak (ISRM ``E_t50``).

    Fits ``stress = E strain + b`` to the pre-peak samples whose stress rise lies in
    ``[(at - window/2), (at + window/2)] * peak``.

    Returns
    -------
    float
        Modulus (Pa).
    """
    e, sig = _series("strain", strain), _series("stress", stress)
    _same_length(strain=e, stress=sig)
    lo, hi = _window(at, window)
    s, ipk, pk = _rise(sig)
    m = _window_mask(s, ipk, lo * pk, hi * pk)
    return _local_slope(e[m], s[m], "tangent_modulus")


def tangent_poisson(
    axial_strain: ArrayLike,
    lateral_strain: ArrayLike,
    stress: ArrayLike,
    at: float = 0.5,
    window: float = 0.1,
) -> float:
    """Tangent Poisson's ratio ``-d eps_l/d eps_a`` fitted in the :func:`tangent_modulus` window."""
    ea, el = _series("axial_strain", axial_strain), _series("lateral_strain", lateral_strain)
    sig = _series("stress", stress)
    _same_length(axial_strain=ea, lateral_strain=el, stress=sig)
    lo, hi = _window(at, window)
    s, ipk, pk = _rise(sig)
    m = _window_mask(s, ipk, lo * pk, hi * pk)
    return -_local_slope(ea[m], el[m], "tangent_poisson")


# --------------------------------------------------------------------------------------------------
# crack thresholds (Tsang et al. 2023 Sect. 5.2)


def volumetric_strain_2d(axial_strain: ArrayLike, lateral_strain: ArrayLike) -> FloatArray:
    """2D volumetric (areal) strain ``eps_a + eps_l``, compression (compaction) positive."""
    ea, el = _series("axial_strain", axial_strain, 1), _series("lateral_strain", lateral_strain, 1)
    _same_length(axial_strain=ea, lateral_strain=el)
    return ea + el


def crack_damage_stress(axial_stress: ArrayLike, vol_strain: ArrayLike) -> float:
    """Crack-damage stress: axial stress at the volumetric-strain reversal before the peak.

    The reversal is the maximum of the (compaction-positive) volumetric strain over the samples up
    to the stress peak, refined to sub-sample position by a parabola through the maximum and its two
    neighbours; the stress is interpolated linearly at that position.

    Returns
    -------
    float
        sigma_cd (units of ``axial_stress``), or NaN when the volumetric strain still increases at
        the peak (no reversal before the peak) or never increases.
    """
    sig, ev = _series("axial_stress", axial_stress, 3), _series("vol_strain", vol_strain, 3)
    _same_length(axial_stress=sig, vol_strain=ev)
    _, ipk, _ = _rise(sig)
    i = int(np.argmax(ev[: ipk + 1]))
    if i == 0 or i >= ipk:
        log.debug("no volumetric-strain reversal before the peak (max at %d, peak at %d)", i, ipk)
        return math.nan
    y0, y1, y2 = ev[i - 1], ev[i], ev[i + 1]
    curv = y0 - 2.0 * y1 + y2
    shift = 0.0 if curv >= 0.0 else float(np.clip(0.5 * (y0 - y2) / curv, -0.5, 0.5))
    return _at(sig, i + shift)


def strain_ratio_change(axial_strain: ArrayLike, lateral_strain: ArrayLike) -> FloatArray:
    """``|delta eps_ratio|`` per sample (Tsang et al. 2023 Sect. 5.2; Diederichs et al. 2004).

    The instantaneous ratio of increment ``k`` (samples k -> k+1) is
    ``r_k = -(eps_l[k+1] - eps_l[k]) / (eps_a[k+1] - eps_a[k])`` (Poisson's ratio in the elastic
    phase). The returned series has the length of the input; entry ``j >= 2`` is
    ``|r_{j-1} - r_{j-2}|`` (it uses samples j-2, j-1, j), entries 0 and 1 are NaN, and so is any
    entry touching an increment with zero axial strain change.
    """
    ea, el = _series("axial_strain", axial_strain, 3), _series("lateral_strain", lateral_strain, 3)
    _same_length(axial_strain=ea, lateral_strain=el)
    dea, del_ = np.diff(ea), np.diff(el)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(dea != 0.0, -del_ / np.where(dea != 0.0, dea, 1.0), np.nan)
    out = np.full(ea.size, np.nan)
    out[2:] = np.abs(np.diff(r))
    return out


def crack_initiation_stress(
    axial_stress: ArrayLike,
    axial_strain: ArrayLike,
    lateral_strain: ArrayLike,
    *,
    baseline_fraction: float = 0.3,
    k: float = 5.0,
    consecutive: int = 3,
    floor: float = 1e-6,
    min_baseline: int = 5,
    start_fraction: float = 0.05,
) -> float:
    """Crack-initiation stress at the first major perturbation of ``|delta eps_ratio|``.

    Definition (Tsang et al. 2023 take sigma_ci "at the first major perturbation in the plot of
    ``|delta eps_ratio|``"; this makes it reproducible):

    1. ``d = strain_ratio_change(axial_strain, lateral_strain)``.
    2. Baseline: samples before the peak with stress rise < ``baseline_fraction * peak`` (the early
       elastic part). ``med = median(d)``, ``spread = 1.4826 * median(|d - med|)`` (MAD scaled to a
       standard deviation for normal noise).
    3. Threshold ``med + k * max(spread, floor)``; ``floor`` (dimensionless change of the ratio)
       keeps noise-free data from triggering on round-off.
    4. sigma_ci is the stress at the first sample ``j`` (up to the peak) such that ``d`` exceeds the
       threshold at samples ``j .. j + consecutive - 1``. Resolution: one sample (``d[j]`` reflects
       the strain increments ending at ``j``).

    With ``k = 5`` and ``consecutive = 3`` a false alarm from stationary Gaussian ratio noise has a
    probability of order 1e-4 per sample for the first exceedance alone, and far less for three in a
    row, while a genuine change in cracking regime persists. If sigma_ci lies below
    ``baseline_fraction`` of the peak the baseline is contaminated and sigma_ci is over-estimated;
    lower ``baseline_fraction`` then. Samples below ``start_fraction`` of the peak (platen
    seating and the start of loading, where the strain ratio of tiny strains is noise) are
    left out of both the baseline and the search.

    Returns
    -------
    float
        sigma_ci (units of ``axial_stress``), NaN if no perturbation is found before the peak.

    Raises
    ------
    MeasureError
        Bad parameters, or fewer than ``min_baseline`` usable baseline samples (too coarse).
    """
    sig = _series("axial_stress", axial_stress, 3)
    d = strain_ratio_change(axial_strain, lateral_strain)
    _same_length(axial_stress=sig, axial_strain=d)
    baseline_fraction = _fraction("baseline_fraction", baseline_fraction, upper_inclusive=False)
    if not (math.isfinite(k) and k > 0.0):
        raise MeasureError(f"k = {k}: must be > 0 (threshold in robust standard deviations)")
    if int(consecutive) != consecutive or consecutive < 1:
        raise MeasureError(f"consecutive = {consecutive}: must be an integer >= 1 (samples)")
    if not (math.isfinite(floor) and floor >= 0.0):
        raise MeasureError(f"floor = {floor}: must be >= 0 (dimensionless change of strain ratio)")
    s, ipk, pk = _rise(sig)
    idx = np.arange(sig.size)
    if not (math.isfinite(start_fraction) and 0.0 <= start_fraction < baseline_fraction):
        raise MeasureError(f"start_fraction = {start_fraction}: must be in [0, baseline_fraction)")
    started = s >= start_fraction * pk
    base = d[(idx <= ipk) & started & (s < baseline_fraction * pk) & np.isfinite(d)]
    if base.size < min_baseline:
        raise MeasureError(
            f"crack_initiation_stress: {base.size} baseline samples below "
            f"{baseline_fraction:.0%} of peak, need >= {min_baseline}; sample the test more often"
        )
    med = float(np.median(base))
    spread = MAD_TO_SIGMA * float(np.median(np.abs(base - med)))
    threshold = med + k * max(spread, floor)
    above = np.where(np.isfinite(d), d, -np.inf) > threshold
    run = 0
    for j in range(2, ipk + 1):
        run = run + 1 if (above[j] and started[j]) else 0
        if run == consecutive:
            return float(sig[j - consecutive + 1])
    log.debug("no |delta eps_ratio| perturbation above %.3g before the peak", threshold)
    return math.nan


def crack_onset_stress(
    axial_stress: ArrayLike, crack_count: ArrayLike, fraction: float = 0.01
) -> float:
    """Stress where the cumulative crack count first exceeds ``fraction`` of its value at the peak.

    The count is taken relative to its first sample: onset is the first sample with
    ``C - C[0] > fraction * (C[peak] - C[0])``. This is the bond-break analogue of the first
    acoustic-emission events (an onset of cracking, typically below sigma_ci).

    Returns
    -------
    float
        Stress at the onset, NaN if no cracks form before the peak.
    """
    sig, c = _series("axial_stress", axial_stress), _series("crack_count", crack_count)
    _same_length(axial_stress=sig, crack_count=c)
    fraction = _fraction("fraction", fraction, upper_inclusive=False)
    _, ipk, _ = _rise(sig)
    c = c - c[0]
    if c[ipk] <= 0.0:
        return math.nan
    j = int(np.argmax(c[: ipk + 1] > fraction * c[ipk]))
    return float(sig[j])


def crack_initiation_lsr(
    axial_stress: ArrayLike, lateral_strain: ArrayLike, sigma_cd: float
) -> float:
    """Crack initiation by the lateral-strain-response method (Nicksiar & Martin 2012).

    A reference line joins the first sample to the point where the stress first reaches
    ``sigma_cd`` on the axial-stress vs lateral-strain curve (interpolated). sigma_ci is the stress
    of the sample (up to that point) with the largest lateral-strain departure
    ``|eps_l - eps_l,ref(sigma)|`` from the line. Insensitive to the sign convention of the strain.

    Returns
    -------
    float
        sigma_ci (units of ``axial_stress``); NaN if ``sigma_cd`` is NaN.
    """
    if math.isnan(sigma_cd):
        return math.nan
    sig = _series("axial_stress", axial_stress, 3)
    el = _series("lateral_strain", lateral_strain, 3)
    _same_length(axial_stress=sig, lateral_strain=el)
    s, ipk, pk = _rise(sig)
    level = float(sigma_cd) - float(sig[0])
    if not (0.0 < level <= pk):
        raise MeasureError(
            f"sigma_cd = {sigma_cd}: must lie above the first stress sample ({sig[0]:.6g}) and at "
            f"most the peak ({sig[ipk]:.6g}), same units as axial_stress"
        )
    f = _first_crossing(s, level)
    e = el - el[0]
    e_cd = _at(e, f)
    n = int(math.floor(f)) + 1
    departure = np.abs(e[:n] - e_cd * s[:n] / level)
    return float(sig[int(np.argmax(departure))])


# --------------------------------------------------------------------------------------------------
# Hoek-Brown and Mohr-Coulomb


@dataclass(frozen=True)
class HoekBrownFit:
    """Intact Hoek-Brown envelope ``sigma1 = sigma3 + sigma_ci sqrt(m_i sigma3/sigma_ci + 1)``.

    ``sigma_ci`` is the envelope's UCS (Pa); ``r2`` the coefficient of determination of
    ``(sigma1 - sigma3)^2`` against ``sigma3`` (of the regression line, or of the fitted envelope
    for ``method = "least_squares"``); ``n`` the number of tests; ``method`` how it was fitted
    (:func:`hoek_brown_fit`).
    """

    sigma_ci: float
    m_i: float
    r2: float
    n: int
    method: str = "regression"


@dataclass(frozen=True)
class MohrCoulombFit:
    """Linear envelope ``sigma1 = ucs + k sigma3``; ``phi_deg`` in degrees, ``c``, ``ucs`` in Pa."""

    phi_deg: float
    c: float
    k: float
    ucs: float
    r2: float
    n: int


def _principal_pairs(
    sigma3: ArrayLike, sigma1: ArrayLike, min_n: int, what: str
) -> tuple[FloatArray, FloatArray]:
    s3 = np.asarray(sigma3, dtype=float).ravel()
    s1 = np.asarray(sigma1, dtype=float).ravel()
    if s3.size != s1.size:
        raise MeasureError(f"{what}: sigma3 has {s3.size} values, sigma1 {s1.size}; must match")
    if s3.size < min_n:
        raise MeasureError(f"{what}: {s3.size} test(s) given, need at least {min_n}")
    for name, a in (("sigma3", s3), ("sigma1", s1)):
        if not np.all(np.isfinite(a)):
            bad = int(np.flatnonzero(~np.isfinite(a))[0])
            raise MeasureError(f"{what}: {name}[{bad}] = {a[bad]}: must be finite (Pa)")
    bad = np.flatnonzero(s1 <= s3)
    if bad.size:
        i = int(bad[0])
        raise MeasureError(
            f"{what}: sigma1[{i}] = {s1[i]:.6g} <= sigma3[{i}] = {s3[i]:.6g}: "
            "each test needs sigma1 > sigma3 (compression positive, Pa)"
        )
    if np.ptp(s3) <= 0.0:
        raise MeasureError(f"{what}: all sigma3 equal ({s3[0]:.6g}); need >= 2 distinct values")
    return s3, s1


def _regression(x: FloatArray, y: FloatArray) -> tuple[float, float, float]:
    """Hoek's sums: slope S_xy/S_xx, intercept, r^2 (NaN if y is constant)."""
    n = x.size
    sxy = float(np.sum(x * y) - np.sum(x) * np.sum(y) / n)
    sxx = float(np.sum(x * x) - np.sum(x) ** 2 / n)
    syy = float(np.sum(y * y) - np.sum(y) ** 2 / n)
    slope = sxy / sxx
    intercept = float(np.sum(y) / n - slope * np.sum(x) / n)
    r2 = sxy * sxy / (sxx * syy) if syy > 0.0 else math.nan
    return slope, intercept, r2


def hoek_brown_fit(sigma3: ArrayLike, sigma1: ArrayLike) -> HoekBrownFit:
    """Fit the intact Hoek-Brown criterion to triaxial peaks.

    With ``x = sigma3`` and ``y = (sigma1 - sigma3)^2`` the criterion is linear,
    ``y = m_i sigma_ci x + sigma_ci^2``, so (Hoek 1983; Hoek & Brown 1997; Tsang et al. Table 1)
    ``sigma_ci^2 = sum(y)/n - (S_xy/S_xx) sum(x)/n``, ``m_i = (S_xy/S_xx)/sigma_ci`` and
    ``r^2 = S_xy^2/(S_xx S_yy)``. Hoek advises >= 5 well-spaced sigma3 in ``0..0.5 sigma_ci``.

    When that regression's intercept ``sigma_ci^2`` is not positive (the peaks rise with
    sigma3 faster than an s = 1 envelope through the unconfined strength allows, e.g. sigma3
    up to half of sigma_c), the envelope is instead fitted by bounded least squares on
    ``sigma1`` itself (``sigma_ci, m_i > 0``), which weights every test alike rather than the
    high-sigma3 ones through ``y``; ``method`` says which fit was made.

    Parameters
    ----------
    sigma3, sigma1 : array_like
        Confining and peak axial stress of each test (compression positive, Pa), >= 3 tests.

    Raises
    ------
    MeasureError
        Fewer than 3 tests, non-finite values, sigma1 <= sigma3 or a single sigma3 value.
    """
    s3, s1 = _principal_pairs(sigma3, sigma1, 3, "hoek_brown_fit")
    y = (s1 - s3) ** 2
    slope, intercept, r2 = _regression(s3, y)
    if intercept > 0.0:
        sigma_ci = math.sqrt(intercept)
        return HoekBrownFit(sigma_ci=sigma_ci, m_i=slope / sigma_ci, r2=r2, n=int(s3.size))
    return _hoek_brown_least_squares(s3, s1, y)  # y >= 0, so here the slope is > 0


def _hoek_brown_least_squares(s3: FloatArray, s1: FloatArray, y: FloatArray) -> HoekBrownFit:
    """Bounded least-squares Hoek-Brown fit on sigma1 (parameters in logs, so both stay > 0)."""
    from scipy.optimize import least_squares

    scale = float(np.max(s1))
    x, t = s3 / scale, s1 / scale
    ci0 = float(np.min(s1 - s3)) / scale
    slope, _, _ = _regression(x, ((s1 - s3) / scale) ** 2)
    p0 = np.log([ci0, max(slope / ci0, 1e-6)])

    def residuals(p: FloatArray) -> FloatArray:
        ci, mi = np.exp(p)
        return x + np.sqrt(mi * ci * x + ci * ci) - t

    fit = least_squares(residuals, p0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    ci, mi = (float(v) for v in np.exp(fit.x))
    sigma_ci = ci * scale
    pred = mi * sigma_ci * s3 + sigma_ci**2
    ss_tot = float(np.sum((y - np.mean(y)) ** 2))
    r2 = 1.0 - float(np.sum((y - pred) ** 2)) / ss_tot if ss_tot > 0.0 else math.nan
    return HoekBrownFit(sigma_ci=sigma_ci, m_i=mi, r2=r2, n=int(s3.size), method="least_squares")


def hoek_brown_sigma1(
    sigma3: ArrayLike, sigma_ci: float, m_i: float, s: float = 1.0, a: float = 0.5
) -> float | FloatArray:
    """Generalised Hoek-Brown strength ``sigma3 + sigma_ci (m_i sigma3/sigma_ci + s)^a``.

    Returns a float for scalar ``sigma3``, else an array. NaN where the bracket is negative
    (beyond the tensile limit).
    """
    if not (math.isfinite(sigma_ci) and sigma_ci > 0.0):
        raise MeasureError(f"sigma_ci = {sigma_ci}: must be > 0 (Pa)")
    s3 = np.asarray(sigma3, dtype=float)
    with np.errstate(invalid="ignore"):
        out = s3 + sigma_ci * np.power(m_i * s3 / sigma_ci + s, a)
    return float(out) if out.ndim == 0 else out


def hoek_brown_phi(
    m_i: float, sigma_ci: float, sigma3_max: float, s: float = 1.0, a: float = 0.5
) -> tuple[float, float]:
    """Equivalent Mohr-Coulomb friction angle and cohesion (Hoek, Carranza-Torres & Corkum 2002).

    With ``sigma_3n = sigma3_max / sigma_ci`` and ``T = 6 a m (s + m sigma_3n)^(a-1)``:
    ``sin phi = T / (2(1+a)(2+a) + T)`` (Tsang et al. 2023 Table 1; m = m_i for intact rock) and
    ``c = sigma_ci [(1+2a)s + (1-a) m sigma_3n] (s + m sigma_3n)^(a-1) /
    [(1+a)(2+a) sqrt(1 + T/((1+a)(2+a)))]``.

    Parameters
    ----------
    m_i : float
        Hoek-Brown constant (m_b for a rock mass), > 0.
    sigma_ci : float
        Intact UCS (Pa), > 0.
    sigma3_max : float
        Upper limit of confinement for the fit (Pa), > 0; Tsang et al. use 0.25 sigma_ci.
    s, a : float
        Hoek-Brown constants; intact rock s = 1, a = 0.5.

    Returns
    -------
    (float, float)
        phi in degrees and c in the units of ``sigma_ci``.
    """
    for name, v in (("m_i", m_i), ("sigma_ci", sigma_ci), ("sigma3_max", sigma3_max)):
        if not (math.isfinite(v) and v > 0.0):
            unit = "(-)" if name == "m_i" else "(Pa)"
            raise MeasureError(f"{name} = {v}: must be > 0 {unit}")
    if not (math.isfinite(s) and 0.0 <= s <= 1.0):
        raise MeasureError(f"s = {s}: must be in [0, 1]")
    if not (math.isfinite(a) and 0.5 <= a < 1.0):
        raise MeasureError(f"a = {a}: must be in [0.5, 1)")
    s3n = sigma3_max / sigma_ci
    base = s + m_i * s3n
    t = 6.0 * a * m_i * base ** (a - 1.0)
    q = (1.0 + a) * (2.0 + a)
    phi = math.degrees(math.asin(t / (2.0 * q + t)))
    c = (
        sigma_ci
        * ((1.0 + 2.0 * a) * s + (1.0 - a) * m_i * s3n)
        * base ** (a - 1.0)
        / (q * math.sqrt(1.0 + t / q))
    )
    return phi, c


def mc_k(phi_deg: float) -> float:
    """Mohr-Coulomb passive ratio ``k = tan^2(45 deg + phi/2) = (1 + sin phi)/(1 - sin phi)``."""
    if not (math.isfinite(phi_deg) and -90.0 < phi_deg < 90.0):
        raise MeasureError(f"phi_deg = {phi_deg}: must be in (-90, 90) degrees")
    return math.tan(math.radians(45.0 + phi_deg / 2.0)) ** 2


def mc_phi(k: float) -> float:
    """Friction angle (degrees) from the envelope slope: ``sin phi = (k - 1)/(k + 1)``."""
    if not (math.isfinite(k) and k > 0.0):
        raise MeasureError(f"k = {k}: must be > 0 (slope of sigma1 on sigma3)")
    return math.degrees(math.asin((k - 1.0) / (k + 1.0)))


def mohr_coulomb_fit(sigma3: ArrayLike, sigma1: ArrayLike) -> MohrCoulombFit:
    """Linear least-squares Mohr-Coulomb envelope ``sigma1 = ucs + k sigma3``.

    ``phi`` from ``sin phi = (k-1)/(k+1)`` (i.e. ``k = tan^2(45 + phi/2)``) and
    ``c = ucs / (2 sqrt(k))``. The result depends on the sigma3 range: log it with the result.

    Raises
    ------
    MeasureError
        Fewer than 2 tests, non-finite values, sigma1 <= sigma3, a single sigma3 value, or a
        non-positive slope or intercept.
    """
    s3, s1 = _principal_pairs(sigma3, sigma1, 2, "mohr_coulomb_fit")
    k, ucs, r2 = _regression(s3, s1)
    if k <= 0.0 or ucs <= 0.0:
        raise MeasureError(
            f"mohr_coulomb_fit: slope k = {k:.6g}, intercept ucs = {ucs:.6g}: both must be > 0"
        )
    if s3.size == 2:
        r2 = 1.0
    return MohrCoulombFit(
        phi_deg=mc_phi(k), c=ucs / (2.0 * math.sqrt(k)), k=k, ucs=ucs, r2=r2, n=int(s3.size)
    )


# --------------------------------------------------------------------------------------------------
# strain from particle positions in a measurement region


def displacement_gradient(ref_xy: ArrayLike, cur_xy: ArrayLike) -> FloatArray:
    """Least-squares displacement gradient of a set of particles.

    Fits ``u = F X + c`` with ``u = cur - ref`` and ``X = ref`` (tension-positive continuum
    convention), centring positions for conditioning.

    Parameters
    ----------
    ref_xy, cur_xy : array_like, shape (N, 2)
        Reference and current particle centres (m), same particle order, N >= 3 not collinear.

    Returns
    -------
    ndarray, shape (2, 2)
        ``F[i, j] = d u_i / d X_j``.
    """
    ref = np.asarray(ref_xy, dtype=float)
    cur = np.asarray(cur_xy, dtype=float)
    if ref.ndim != 2 or ref.shape[1] != 2 or ref.shape != cur.shape:
        raise MeasureError(
            f"ref_xy {ref.shape} and cur_xy {cur.shape}: must both have shape (N, 2)"
        )
    if ref.shape[0] < 3:
        raise MeasureError(f"displacement_gradient: {ref.shape[0]} particles, need >= 3")
    if not (np.all(np.isfinite(ref)) and np.all(np.isfinite(cur))):
        raise MeasureError("displacement_gradient: positions must be finite")
    x = ref - ref.mean(axis=0)
    u = cur - ref
    u = u - u.mean(axis=0)
    sol, _, rank, _ = np.linalg.lstsq(x, u, rcond=None)
    if rank < 2:
        raise MeasureError("displacement_gradient: particles are collinear; need a 2D region")
    return np.ascontiguousarray(sol.T)


def strain_from_gradient(grad: ArrayLike) -> FloatArray:
    """Small-strain tensor ``(F + F^T)/2`` of a 2x2 displacement gradient (tension positive)."""
    g = np.asarray(grad, dtype=float)
    if g.shape != (2, 2):
        raise MeasureError(f"grad: shape {g.shape}, must be (2, 2)")
    return 0.5 * (g + g.T)


def axial_lateral_strain(grad: ArrayLike, axis: int = 1) -> tuple[float, float]:
    """Compression-positive (axial, lateral) strains from a displacement gradient.

    ``axis`` is the loading direction (0 = x, 1 = y); returns ``(-eps[axis, axis], -eps[o, o])``.
    """
    if axis not in (0, 1):
        raise MeasureError(f"axis = {axis}: must be 0 (x) or 1 (y)")
    eps = strain_from_gradient(grad)
    return float(-eps[axis, axis]), float(-eps[1 - axis, 1 - axis])
