"""Unconfined compression test (paper Sect. 3.2-3.3, Table 1, Sect. 5.2): its deck parameters
(:class:`UCSParams`: the platen seating), its measurement and its run."""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fjcal import measure
from fjcal.config import Loading, Micro, _param
from fjcal.lab.common import finish, peak_index, ramp_end_index, run_test
from fjcal.lab.deck import DeckBase, ServoParams
from fjcal.lab.progress import Progress
from fjcal.lab.results import UCSResult
from fjcal.lammps_input import num
from fjcal.specimen.files import Specimen

__all__ = ["UCSParams", "drop_impossible_poisson", "impossible_ucs", "measure_ucs", "run_ucs"]

log = logging.getLogger(__name__)

_ELASTIC_FRACTION = 0.5  # E and nu over 0..50 % of the peak (Table 1)
_NU_RANGE = (-1.0, 1.0)  # Poisson's ratio of an isotropic elastic 2D medium: -1 < nu < 1


@dataclass(frozen=True, kw_only=True)
class UCSParams(ServoParams):
    """UCS deck parameters: the common ones (:class:`~fjcal.lab.deck.DeckParams`) and the
    platen seating stress; the servo seats the platens at it before loading."""

    TEST: ClassVar[str] = "ucs"

    seating_stress: float = _param(
        1.0e5, "float", "Pa, platen stress before loading (FISHTank ct_Pc)", gt=0
    )

    def test_context(self, base: DeckBase) -> dict[str, Any]:
        return {
            **self.servo_context(base),
            "seating_stress": num(self.seating_stress),
            "settle_tol": num(base.loading.servo_tolerance * self.seating_stress),
        }


def measure_ucs(
    series: Mapping[str, NDArray[np.float64]], ipk: int | None = None, *, ci_start: int = 0
) -> dict[str, Any]:
    """Macro-properties of a UCS time series (pure).

    Parameters
    ----------
    series
        Columns of ``timeseries.csv``: ``axial_strain`` and ``axial_stress`` (platens),
        ``axial_strain_region``, ``lateral_strain``, ``volumetric_strain`` (measurement region),
        ``cracks_tensile``, ``cracks_shear``; compression positive.
    ipk
        Sample of the peak (default: the largest axial stress).
    ci_start
        First sample searched for sigma_ci_ratio (its baseline and its perturbation): the samples
        of the loading-speed ramp are left out, their strain increments are too small for a
        meaningful strain ratio.

    Returns
    -------
    dict
        UCSResult fields (E, nu, ..., shear_crack_share). sigma_cd is NaN when the volumetric
        strain does not reverse before the peak, and so is sigma_ci (lateral-strain response up
        to sigma_cd); sigma_ci_ratio is NaN when |delta eps_ratio| shows no perturbation.

    Raises
    ------
    fjcal.measure.MeasureError
        The elastic constants cannot be measured (too few samples before the peak).
    """
    sa = np.asarray(series["axial_stress"], dtype=float)
    ea = np.asarray(series["axial_strain"], dtype=float)
    ea_r = np.asarray(series["axial_strain_region"], dtype=float)
    el = np.asarray(series["lateral_strain"], dtype=float)
    ev = np.asarray(series["volumetric_strain"], dtype=float)
    ct = np.asarray(series["cracks_tensile"], dtype=float)
    cs = np.asarray(series["cracks_shear"], dtype=float)
    if ipk is None:
        ipk = int(np.argmax(sa))
    # the measure functions look at the samples up to the (first) maximum: cut there
    n = ipk + 1
    s, e, er, l_, v = sa[:n], ea[:n], ea_r[:n], el[:n], ev[:n]
    f = _ELASTIC_FRACTION
    out: dict[str, Any] = {
        "sigma_c": float(sa[ipk]),
        "peak_strain": float(ea[ipk]),
        "E": measure.average_modulus(e, s, f),
        "nu": measure.average_poisson(er, l_, s, f),
        "E_secant": measure.secant_modulus(e, s, f),
        "nu_secant": measure.secant_poisson(er, l_, s, f),
    }
    try:
        out["E_tangent"] = measure.tangent_modulus(e, s, f)
        out["nu_tangent"] = measure.tangent_poisson(er, l_, s, f)
    except measure.MeasureError as exc:
        log.info("UCS tangent moduli not measured: %s", exc)
        out["E_tangent"] = out["nu_tangent"] = math.nan
    try:
        k0 = min(max(int(ci_start), 0), max(n - 3, 0))
        out["sigma_ci_ratio"] = measure.crack_initiation_stress(s[k0:], er[k0:], l_[k0:])
    except measure.MeasureError as exc:
        log.info("UCS first strain-ratio event not measured: %s", exc)
        out["sigma_ci_ratio"] = math.nan
    out["sigma_ci_cracks"] = measure.crack_onset_stress(s, ct[:n] + cs[:n]) if n >= 2 else math.nan
    out["sigma_cd"] = measure.crack_damage_stress(s, v) if n >= 3 else math.nan
    # sigma_ci: end of the linear lateral-strain response up to sigma_cd (Nicksiar & Martin
    # 2012), the onset of systematic cracking the paper reports (0.46 sigma_c); the first
    # |delta eps_ratio| event (sigma_ci_ratio) fires on any single event of a quasi-static run
    # (a start-of-loading transient, a disc meeting a platen, the first crack burst): 0.11
    # sigma_c over 10 Rewan packings at R = 20, LSR 0.50 (bench/nu_sigci.py)
    try:
        out["sigma_ci"] = (
            measure.crack_initiation_lsr(s, l_, out["sigma_cd"]) if n >= 3 else math.nan
        )
    except measure.MeasureError as exc:
        log.info("UCS crack-initiation stress not measured: %s", exc)
        out["sigma_ci"] = math.nan
    ct_pk, cs_pk = int(round(ct[ipk])), int(round(cs[ipk]))
    out["cracks_tensile"], out["cracks_shear"] = ct_pk, cs_pk
    out["shear_crack_share"] = cs_pk / (ct_pk + cs_pk) if ct_pk + cs_pk else math.nan
    out["cracks_tensile_end"] = int(round(ct[-1]))
    out["cracks_shear_end"] = int(round(cs[-1]))
    return out


def impossible_ucs(values: Mapping[str, Any]) -> str:
    """Why the UCS measurement ``values`` (of :func:`measure_ucs`) fails the test, or ``""``:
    E or sigma_c not > 0 (no specimen has them). The test is failed with this reason and none
    of its values is reported."""
    problems = []
    for name in ("E", "sigma_c"):
        value = float(values.get(name, math.nan))
        if not value > 0.0:
            problems.append(f"{name} = {value:.6g} Pa must be > 0")
    return "; ".join(problems)


def drop_impossible_poisson(values: Mapping[str, Any]) -> tuple[dict[str, Any], str]:
    """``values`` with every Poisson's ratio (``nu``, ``nu_secant``, ``nu_tangent``) outside
    ``-1 < nu < 1`` set to NaN, and a note saying which and why (``""`` when none).

    The specimen is a 2D disc assembly, a plane medium: isotropic elasticity needs a positive
    2D bulk modulus ``E / (2 (1 - nu))`` and shear modulus ``E / (2 (1 + nu))``, so
    ``-1 < nu < 1`` (the 3D bound ``nu <= 0.5`` does not apply in 2D: a coarse assembly that
    cracks in shear from the start, e.g. at a calibration's first iteration c_b/sigma_b = 1,
    measures 0.5-0.9). A ratio outside means the lateral strain of the measurement region did
    not come from elastic deformation (too few discs in it, nu of 2-4 at R = 8, or a specimen
    failing in shear before 50 % of its peak). The platen measurements, E and sigma_c, stand:
    the test succeeds without nu, which no solver then sees (a calibration pair on nu fails on
    it; the others go on).
    """
    out = dict(values)
    lo, hi = _NU_RANGE
    dropped = []
    for name in ("nu", "nu_secant", "nu_tangent"):
        value = float(out.get(name, math.nan))
        if math.isfinite(value) and not lo < value < hi:
            dropped.append(f"{name} = {value:.4g}")
            out[name] = math.nan
    if not dropped:
        return out, ""
    return out, (
        f"{', '.join(dropped)} outside {lo:g} < nu < {hi:g} of an isotropic elastic 2D "
        "medium, not reported (too few discs in the measurement region, or failing "
        "before 50 % of the peak?)"
    )


def run_ucs(
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    out_dir: str | os.PathLike[str],
    *,
    seed: int | None = None,
    comm: Any = None,
    progress: Progress | None = None,
    **params: Any,
) -> UCSResult:
    """Run an unconfined compression test and measure E, nu, sigma_c and the damage thresholds.

    Starts from the vessel state with the lateral walls removed, seats the platens at
    ``seating_stress`` (default 100 kPa), zeroes the strains and converges the platens at the
    quasi-static rate of Eqs 4-5 until the axial stress has fallen ``loading.post_peak_drop``
    below its peak (the deck ``out_dir/ucs.lmp``; outputs and ``result.json`` in ``out_dir``).

    Parameters
    ----------
    specimen
        The specimen (or its directory).
    micro, loading
        Micro-properties and loading settings.
    out_dir
        Run directory (created).
    seed
        Recorded seed and flat-joint strength seed (default: the specimen's).
    comm
        mpi4py communicator for LAMMPS (None: MPI_COMM_WORLD).
    **params
        Deck parameters: :class:`UCSParams` (e.g. ``seating_stress``).

    Returns
    -------
    UCSResult
        ``success = False`` with a reason if the run found no peak, went unstable, the
        measurements could not be made or are impossible (:func:`impossible_ucs`); an
        impossible Poisson's ratio is NaN with the reason in ``invalid``
        (:func:`drop_impossible_poisson`).
    """
    run = run_test(
        UCSParams,
        specimen,
        micro,
        loading,
        out_dir,
        seed=seed,
        comm=comm,
        progress=progress,
        **params,
    )
    result = UCSResult(**run.base)
    if result.success:
        try:
            ipk = peak_index(run, np.asarray(run.series["axial_stress"]))
            values = measure_ucs(run.series, ipk, ci_start=ramp_end_index(run))
            impossible = impossible_ucs(values)
            if impossible:
                result = replace(
                    result, success=False, reason=f"impossible measurement: {impossible}"
                )
            else:
                values, invalid = drop_impossible_poisson(values)
                result = replace(result, invalid=invalid, **values)
                if invalid:  # in result.json; every evaluation may have one: not a warning
                    log.info("UCS in %s: %s", result.run_dir, invalid)
        except (KeyError, measure.MeasureError) as exc:
            result = replace(result, success=False, reason=f"measurement: {exc}")
    log.info(
        "UCS %s: E = %.4g Pa, nu = %.4g, sigma_c = %.4g Pa (%.1f s)",
        "ok" if result.success else f"FAILED ({result.reason})",
        result.E,
        result.nu,
        result.sigma_c,
        result.wall_time,
    )
    return finish(result, comm)
