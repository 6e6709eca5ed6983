"""Confined (servo triaxial) compression tests and the Hoek-Brown / Mohr-Coulomb fits.

One stage is one deck (:func:`run_triaxial_stage`, parameters :class:`TriaxialParams`: the
confining stress, the platen stress while confining, the lateral wall travel limit): pure in the
sense that its result depends only on its inputs, so :func:`run_triaxial` can hand the stages to
any ``map`` (an :class:`fjcal.parallel.Executor`) and get the same results in the same order.

Size: about 510 lines: one test, its stage deck, its measurement, the series over an
executor and the Hoek-Brown / Mohr-Coulomb fit of the series.
"""

from __future__ import annotations

import functools
import logging
import math
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import MISSING, dataclass, fields, replace
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np
from numpy.typing import NDArray

from fjcal import measure
from fjcal.config import Loading, Micro, _param
from fjcal.lab.common import RESULT_FILE, finish, peak_index, run_test
from fjcal.lab.deck import DeckBase, LabError, ServoParams, as_specimen
from fjcal.lab.progress import Progress
from fjcal.lab.results import TriaxialResult, TriaxialStageResult, UCSResult, write_result
from fjcal.lab.ucs import UCSParams, run_ucs
from fjcal.lammps_input import num
from fjcal.parallel import is_root, task_comm
from fjcal.specimen.files import Specimen

__all__ = [
    "TriaxialParams",
    "fit_triaxial",
    "impossible_stage",
    "measure_triaxial_stage",
    "run_triaxial",
    "run_triaxial_stage",
    "stage_cost",
    "stage_values",
    "triaxial_sigma3",
]

log = logging.getLogger(__name__)

_HB_S, _HB_A = 1.0, 0.5  # intact rock (Table 1)


@dataclass(frozen=True, kw_only=True)
class TriaxialParams(ServoParams):
    """Parameters of one confined stage: the common ones (:class:`~fjcal.lab.deck.DeckParams`),
    the confining stress ``sigma3`` (required), the least platen stress while confining, and the
    lateral wall travel that marks a servo runaway. Platens and walls are servo-controlled to
    ``max(sigma3, seating_stress)`` and ``sigma3`` before loading."""

    TEST: ClassVar[str] = "triaxial"
    FAST: ClassVar[bool] = True  # loading.fast_factor applies: only the peak enters the fit

    sigma3: float = _param(MISSING, "float", "Pa, confining stress", ge=0)
    seating_stress: float = _param(1.0e5, "float", "Pa, least platen stress while confining", gt=0)
    wall_limit_fraction: float = _param(
        0.5, "float", "largest lateral wall travel / specimen width", gt=0
    )

    def test_context(self, base: DeckBase) -> dict[str, Any]:
        ref = max(self.sigma3, self.seating_stress)
        return {
            **self.servo_context(base),
            "sigma3": num(self.sigma3),
            "platen_target": num(ref),
            "settle_tol": num(base.loading.servo_tolerance * ref),
            "servo_ref": num(ref),
            "wall_limit": num(self.wall_limit_fraction * base.width),
        }


def _for_ucs(params: Mapping[str, Any]) -> dict[str, Any]:
    """``params`` without those only a confined stage takes (``wall_limit_fraction``), for the
    UCS test that sets the confining stresses of a series."""
    stage_only = {f.name for f in fields(TriaxialParams)} - {f.name for f in fields(UCSParams)}
    return {k: v for k, v in params.items() if k not in stage_only}


class _Mapper(Protocol):
    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]: ...


def measure_triaxial_stage(
    series: Mapping[str, NDArray[np.float64]], ipk: int | None = None, tolerance: float = 0.01
) -> dict[str, Any]:
    """Peak values and servo deviation of one confined test (pure).

    Uses the columns ``axial_stress`` (sigma1), ``lateral_stress`` (mean lateral wall stress),
    ``deviator_stress``, ``axial_strain``, ``servo_deviation``, ``cracks_tensile``,
    ``cracks_shear`` and, when present, ``servo_deviation_mean`` (the deviation of the wall
    stresses averaged between samples); ``ipk`` is the sample of the deviator peak (default:
    its maximum); ``tolerance`` is the servo tolerance for the share of samples within it.
    """
    q = np.asarray(series["deviator_stress"], dtype=float)
    if ipk is None:
        ipk = int(np.argmax(q))
    dev = np.asarray(series["servo_deviation"], dtype=float)
    mean_dev = np.asarray(
        series.get("servo_deviation_mean", np.full_like(dev, np.nan)), dtype=float
    )[1 : ipk + 1]  # sample 0 has no interval behind it
    return {
        "servo_max_deviation_mean": float(np.max(mean_dev)) if mean_dev.size else math.nan,
        "servo_within_tolerance": float(np.mean(dev[: ipk + 1] <= tolerance)),
        "sigma1": float(series["axial_stress"][ipk]),
        "sigma3_measured": float(series["lateral_stress"][ipk]),
        "deviator": float(q[ipk]),
        "peak_strain": float(series["axial_strain"][ipk]),
        "servo_max_deviation": float(np.max(dev[: ipk + 1])),
        "servo_max_deviation_end": float(np.max(dev)),
        "servo_mean_deviation": float(np.mean(dev[: ipk + 1])),
        "cracks_tensile": int(round(float(series["cracks_tensile"][ipk]))),
        "cracks_shear": int(round(float(series["cracks_shear"][ipk]))),
    }


def run_triaxial_stage(
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    sigma3: float,
    out_dir: str | os.PathLike[str],
    *,
    seed: int | None = None,
    comm: Any = None,
    progress: Progress | None = None,
    **params: Any,
) -> TriaxialStageResult:
    """One confined compression test at ``sigma3`` (Pa).

    Servo all four walls to the confinement (platens to ``max(sigma3, seating_stress)``),
    zero the strains, then converge the platens at the quasi-static rate while the lateral
    walls hold ``sigma3``, until the deviator stress has fallen
    ``loading.drop_for("triaxial")`` below its peak. Deck parameters: :class:`TriaxialParams`
    (``seating_stress``, ``wall_limit_fraction``, ...).

    The servo statistics (``servo_*``) are measured on confined stages only: at
    ``sigma3 = 0`` the lateral walls hold no stress to deviate from, and they stay NaN. A peak
    with ``sigma1`` not above the measured confinement is impossible and fails the stage.
    """
    run = run_test(
        TriaxialParams,
        specimen,
        micro,
        loading,
        out_dir,
        seed=seed,
        comm=comm,
        progress=progress,
        sigma3=sigma3,
        **params,
    )
    result = TriaxialStageResult(sigma3=float(sigma3), **run.base)
    if result.success:
        try:
            ipk = peak_index(run, np.asarray(run.series["deviator_stress"]))
            values = stage_values(run.series, ipk, float(sigma3), loading.servo_tolerance)
            impossible = impossible_stage(values)
            if impossible:
                result = replace(
                    result, success=False, reason=f"impossible measurement: {impossible}"
                )
            else:
                result = replace(result, **values)
        except (KeyError, IndexError, ValueError) as exc:
            result = replace(result, success=False, reason=f"measurement: {exc}")
    servo = ""
    if float(sigma3) > 0.0:
        servo = (
            f", servo deviation max {result.servo_max_deviation:.3g}, max of interval "
            f"means {result.servo_max_deviation_mean:.3g}, "
            f"{100 * result.servo_within_tolerance:.1f} % of samples within tolerance"
        )
    log.info(
        "triaxial stage sigma3 = %.4g Pa %s: sigma1 = %.4g Pa%s (%.1f s)",
        sigma3,
        "ok" if result.success else f"FAILED ({result.reason})",
        result.sigma1,
        servo,
        result.wall_time,
    )
    return finish(result, comm)


_SERVO_FIELDS = (
    "servo_max_deviation",
    "servo_max_deviation_end",
    "servo_mean_deviation",
    "servo_max_deviation_mean",
    "servo_within_tolerance",
)


def stage_values(
    series: Mapping[str, NDArray[np.float64]], ipk: int, sigma3: float, tolerance: float
) -> dict[str, Any]:
    """:func:`measure_triaxial_stage` of a stage at ``sigma3``, with the servo statistics NaN
    at ``sigma3 = 0`` (pure): an unconfined stage's walls hold no stress to deviate from."""
    values = measure_triaxial_stage(series, ipk, tolerance)
    if not sigma3 > 0.0:
        values.update(dict.fromkeys(_SERVO_FIELDS, math.nan))
    return values


def impossible_stage(values: Mapping[str, Any]) -> str:
    """Why the stage measurement ``values`` cannot be, or ``""``: a peak deviator stress that
    is not > 0 (sigma1 not above the measured confinement)."""
    q = float(values.get("deviator", math.nan))
    if q > 0.0:
        return ""
    return (
        f"deviator stress at the peak = {q:.6g} Pa must be > 0 (sigma1 = "
        f"{float(values.get('sigma1', math.nan)):.6g} Pa, lateral stress "
        f"{float(values.get('sigma3_measured', math.nan)):.6g} Pa)"
    )


def stage_cost(sigma3: float, sigma3_max: float) -> float:
    """Relative run time of a confined stage for the MPI schedule (a UCS test = 1).

    A rough linear model; only the order it gives matters much: the higher the confinement,
    the more strain to the peak (at R = 20, sigma3 = 8 MPa took 5.3 M steps, a UCS test of the
    same specimen 0.6 M); a stage at sigma3_max = 0.25 sigma_c counts 3.
    """
    return 1.0 + 2.0 * sigma3 / sigma3_max if sigma3_max > 0.0 else 1.0


def triaxial_sigma3(sigma_c: float, loading: Loading) -> tuple[float, ...]:
    """The confining stresses of a series: ``n`` values evenly spaced over 0..ratio*sigma_c."""
    if not (math.isfinite(sigma_c) and sigma_c > 0.0):
        raise LabError(f"sigma_c = {sigma_c!r}: must be > 0 (Pa) to set sigma3_max")
    top = loading.sigma3_max_ratio * sigma_c
    return tuple(float(v) for v in np.linspace(0.0, top, loading.triaxial_stages))


def fit_triaxial(
    sigma3: Sequence[float], sigma1: Sequence[float], sigma3_max: float
) -> dict[str, float]:
    """Hoek-Brown fit with its equivalent phi (Table 1) and the Mohr-Coulomb fit beside it.

    Returns
    -------
    dict
        ``m_i``, ``sigma_ci_hb``, ``hb_r2``, ``hb_method``, ``phi`` (deg), ``c_hb`` (Pa),
        ``phi_mc`` (deg), ``c_mc`` (Pa), ``mc_r2``; the Hoek-Brown values are NaN with fewer than
        3 tests.

    Raises
    ------
    fjcal.measure.MeasureError
        The points do not define the envelopes.
    """
    out: dict[str, float] = {}
    mc = measure.mohr_coulomb_fit(sigma3, sigma1)
    out.update(phi_mc=mc.phi_deg, c_mc=mc.c, mc_r2=mc.r2)
    if len(sigma3) >= 3:
        hb = measure.hoek_brown_fit(sigma3, sigma1)
        phi, c = measure.hoek_brown_phi(hb.m_i, hb.sigma_ci, sigma3_max, _HB_S, _HB_A)
        out.update(
            m_i=hb.m_i, sigma_ci_hb=hb.sigma_ci, hb_r2=hb.r2, hb_method=hb.method, phi=phi, c_hb=c
        )
    else:
        out.update(
            m_i=math.nan,
            sigma_ci_hb=math.nan,
            hb_r2=math.nan,
            hb_method="",
            phi=math.nan,
            c_hb=math.nan,
        )
    return out


@dataclass(frozen=True)
class _StageTask:
    """One stage as a picklable callable of ``(index, sigma3)`` (for executors), run with
    LAMMPS on ``comm``."""

    specimen: Specimen
    micro: Micro
    loading: Loading
    out_dir: Path
    seed: int | None
    params: tuple[tuple[str, Any], ...]
    progress: Progress | None = None

    def __call__(self, item: tuple[int, float], comm: Any = None) -> TriaxialStageResult:
        k, sigma3 = item
        return run_triaxial_stage(
            self.specimen,
            self.micro,
            self.loading,
            sigma3,
            self.out_dir / f"stage{k:02d}",
            seed=self.seed,
            comm=comm,
            progress=self.progress,
            **dict(self.params),
        )


def run_triaxial(
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    out_dir: str | os.PathLike[str],
    *,
    seed: int | None = None,
    comm: Any = None,
    sigma3: Sequence[float] | None = None,
    sigma_c: float | None = None,
    sigma_c_source: str = "",
    ucs: UCSResult | None = None,
    executor: _Mapper | None = None,
    progress: Progress | None = None,
    **params: Any,
) -> TriaxialResult:
    """A series of confined tests and the Hoek-Brown phi and m_i (Table 1).

    Confining stresses: ``sigma3`` if given; otherwise ``loading.triaxial_stages`` values evenly
    spaced from 0 to ``loading.sigma3_max_ratio * sigma_c``, with ``sigma_c`` from ``ucs`` (a
    successful :class:`UCSResult`), else the ``sigma_c`` argument, else a UCS test run here
    (``out_dir/ucs``). Stage ``k`` runs in ``out_dir/stageKK``.

    Parameters
    ----------
    sigma_c_source
        Where the ``sigma_c`` argument came from (e.g. ``"--sigma-c"``, ``"targets.sigma_c of
        case.yaml"``), recorded as the result's ``sigma_c_source``; the other sources are
        recorded as ``"ucs result"`` and ``"UCS test run in OUT/ucs"``.
    executor
        Anything with ``map(fn, items)`` (e.g. :func:`fjcal.parallel.get_executor`); stages are
        independent. Each stage runs its LAMMPS on :func:`fjcal.parallel.task_comm` of the
        executor (with more than one rank: ``MPI.COMM_SELF``, or the rank group of an
        executor with several ranks per task). Default: the stages run here, one after the
        other, on ``comm``.
    progress
        Progress lines of every stage (and of the UCS test) while it runs.
    **params
        Deck parameters for every stage (``seating_stress``, ``wall_limit_fraction``, ...).

    Returns
    -------
    TriaxialResult
        ``success = False`` with a reason if a stage failed or the fit is impossible.
    """
    spec = as_specimen(specimen)
    out = Path(out_dir)
    seed = spec.seed if seed is None else int(seed)
    base: dict[str, Any] = {
        "seed": seed,
        "micro": micro,
        "loading": loading,
        "run_dir": out.resolve(),
    }
    if sigma3 is not None:
        s3 = tuple(float(v) for v in sigma3)
        if len(s3) < 2 or min(s3) < 0.0:
            raise LabError(f"sigma3 = {sigma3!r}: need >= 2 confining stresses >= 0 (Pa)")
        used_sigma_c = float(sigma_c) if sigma_c is not None else math.nan
        source = (sigma_c_source or "sigma_c argument") if sigma_c is not None else ""
        sigma3_max = max(s3)
    else:
        if ucs is not None and ucs.success:
            used_sigma_c, source = ucs.sigma_c, "ucs result"
        elif sigma_c is not None:
            used_sigma_c, source = float(sigma_c), sigma_c_source or "sigma_c argument"
        else:
            ucs = run_ucs(
                spec,
                micro,
                loading,
                out / "ucs",
                seed=seed,
                comm=comm,
                progress=progress,
                **_for_ucs(params),
            )
            if not ucs.success:
                return finish(
                    TriaxialResult(
                        success=False,
                        reason=f"UCS for sigma3_max failed: {ucs.reason}",
                        wall_time=ucs.wall_time,
                        **base,
                    ),
                    comm,
                )
            used_sigma_c, source = ucs.sigma_c, "UCS test run in ucs"
        s3 = triaxial_sigma3(used_sigma_c, loading)
        sigma3_max = s3[-1]
    if source:
        log.info("triaxial: sigma_c = %.6g Pa from %s", used_sigma_c, source)

    task = _StageTask(
        spec, micro, loading, out.resolve(), seed, tuple(sorted(params.items())), progress
    )
    items = list(enumerate(s3))
    if executor is None:
        stages = [
            run_triaxial_stage(
                spec,
                micro,
                loading,
                v,
                out / f"stage{k:02d}",
                seed=seed,
                comm=comm,
                progress=progress,
                **params,
            )
            for k, v in items
        ]
    else:
        costs = [stage_cost(v, sigma3_max) for _, v in items]  # longest first (fjcal.parallel)
        run = functools.partial(task, comm=task_comm(executor))
        stages = list(executor.map(run, items, costs))
    return assemble_triaxial(
        stages,
        sigma_c=used_sigma_c,
        sigma3_max=sigma3_max,
        seed=seed,
        micro=micro,
        loading=loading,
        run_dir=out.resolve(),
        write=is_root(comm),
        sigma_c_source=source,
    )


def assemble_triaxial(
    stages: Sequence[TriaxialStageResult],
    *,
    sigma_c: float,
    sigma3_max: float,
    seed: int,
    micro: Micro,
    loading: Loading,
    run_dir: str | os.PathLike[str] | None,
    write: bool = True,
    sigma_c_source: str = "",
) -> TriaxialResult:
    """The series result from its stage results: Hoek-Brown and Mohr-Coulomb fits (Table 1).

    Pure apart from writing ``run_dir/result.json`` when ``write``; used by
    :func:`run_triaxial` and by callers that ran the stages themselves (e.g. side by side with
    other tests on MPI ranks).
    """
    base: dict[str, Any] = {
        "seed": int(seed),
        "micro": micro,
        "loading": loading,
        "run_dir": Path(run_dir).resolve() if run_dir is not None else None,
    }
    wall = sum(st.wall_time for st in stages)
    result = TriaxialResult(
        success=True,
        reason="",
        wall_time=wall,
        sigma3=tuple(st.sigma3 for st in stages),
        sigma1=tuple(st.sigma1 for st in stages),
        sigma_c=float(sigma_c),
        sigma3_max=float(sigma3_max),
        sigma_c_source=sigma_c_source,
        stages=tuple(stages),
        steps=sum(st.steps for st in stages),
        dt=stages[0].dt if stages else math.nan,
        t_crit=stages[0].t_crit if stages else math.nan,
        status="peak",
        **base,
    )
    failed = [f"sigma3 = {st.sigma3:.4g} Pa: {st.reason}" for st in stages if not st.success]
    confined = [st for st in stages if st.success and st.sigma3 > 0.0]
    result = replace(
        result,
        servo_max_deviation=max((st.servo_max_deviation for st in confined), default=math.nan),
        servo_max_deviation_mean=max(
            (st.servo_max_deviation_mean for st in confined), default=math.nan
        ),
        servo_within_tolerance=min(
            (st.servo_within_tolerance for st in confined), default=math.nan
        ),
    )
    if failed:
        result = replace(
            result,
            success=False,
            status="stage_failed",
            reason=f"{len(failed)} of {len(stages)} stages failed: " + "; ".join(failed),
        )
    else:
        try:
            result = replace(result, **fit_triaxial(result.sigma3, result.sigma1, sigma3_max))
        except measure.MeasureError as exc:
            result = replace(result, success=False, status="fit_failed", reason=f"fit: {exc}")
    log.info(
        "triaxial %s: phi = %.4g deg, m_i = %.4g, phi_mc = %.4g deg (%d stages, %.1f s)",
        "ok" if result.success else f"FAILED ({result.reason})",
        result.phi,
        result.m_i,
        result.phi_mc,
        len(stages),
        wall,
    )
    if write and result.run_dir is not None:
        write_result(result, Path(result.run_dir) / RESULT_FILE)
    return result
