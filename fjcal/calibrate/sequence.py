"""The paper's calibration sequence (Tsang et al. 2023, Sect. 4.2, Fig. 8, Table 2).

Outer loop over the bond friction angle ``fa`` (phi_b <-> phi, triaxial series). In every outer
pass the inner pairs (:data:`fjcal.calibrate.pairs.INNER`) are calibrated in series, in this
order:

(a) ``ratio``  c_b/sigma_b <-> sigma_c/|sigma_t| at sigma_b = ``calibration.initial_ten``
    (UCS + direct tension);
(b) ``kratio`` kn/ks <-> nu (UCS);
(c) ``emod``   E_c <-> E (UCS);
(d) ``ten``    sigma_b <-> |sigma_t| (direct tension), c_b = (calibrated ratio) * sigma_b;
(e) ``coh``    c_b <-> sigma_c (UCS) at fixed sigma_b;

then UCS, tension and the triaxial series run at the resulting micro-properties (pair ``fa``,
stage ``outer``) and give phi for the outer solver. After the outer loop, if sigma_c or
sigma_c/|sigma_t| is out of tolerance, c_b is adjusted once more (pair ``coh``, stage ``final``)
and the triaxial series is repeated at the final micro-properties (pair ``verify``).

Every pair works on the micro/macro ratio ``R = micro / target macro`` (Table 5). In the first
pass iteration 1 uses ``R = 1`` (``emod = E``, ``ten = sigma_t``, ``coh = sigma_c``,
``c_b/sigma_b = sigma_c/|sigma_t|``, ``fa = phi``) except ``kn/ks = 1``; later passes start from
the value calibrated in the previous pass, so a pair still within tolerance costs one
evaluation. Before their own pair has run, micro-properties take their iteration-1 values;
pairs (b) and (c) of the first pass run at sigma_b = ``initial_ten``, c_b = ratio * sigma_b.

A warm start (``start``: micro-properties from an earlier calibration, typically a quick one at
a lower resolution or a faster rate) replaces those iteration-1 values: every pair of the first
pass then starts from the start's ratio R as later passes do (the c_b/sigma_b pair from the
start's c_b/sigma_b, still at sigma_b = ``initial_ten``), and phi_b from the start's phi_b.
The solvers and the sequence are otherwise unchanged.
``fric = tan(phi_j)`` and ``strength_cov`` are fixed.

The final c_b adjustment aims sigma_c at ``T_c sqrt(1 + e_t)`` (``e_t``: the sigma_t error at
that point) with half the tolerance, which splits the sigma_t error evenly between the sigma_c
and the sigma_c/|sigma_t| errors; it is a design choice of this implementation (the paper only
says c_b is adjusted again).

This module holds :func:`calibrate` and the loop, which reads as the steps above. The parts:
the pairs as data and the diagnosis of a pair that did not converge in
:mod:`fjcal.calibrate.pairs`; the run's state, one pair's search and the commit of an
evaluation (record line, provisional summary, progress, log) in
:mod:`fjcal.calibrate.calibrator`; one evaluation (record replay, cache, lab call) in
:mod:`fjcal.calibrate.evaluations`; the typed step and results in
:mod:`fjcal.calibrate.results`; the record files and resume in :mod:`fjcal.calibrate.record`;
the root finders in :mod:`fjcal.calibrate.solvers`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable
from pathlib import Path

from fjcal.calibrate.calibrator import Calibrator, SequenceStop
from fjcal.calibrate.evaluations import CalibrationError, Evaluation, Lab
from fjcal.calibrate.pairs import (
    INNER,
    PAIRS,
    PHI_B_MAX,
    State,
    cold_state,
    diagnose,
    paper_start,
    warm_state,
)
from fjcal.calibrate.record import MICRO_YAML
from fjcal.calibrate.results import ERROR_KEYS, CalibrationResult, PairResult, Progress, Step
from fjcal.calibrate.solvers import make_solver
from fjcal.config import CalibrationSettings, Case, CaseError, Micro, dump_micro

__all__ = ["calibrate"]

logger = logging.getLogger("fjcal.calibrate")


def _settings(case: Case, method: str | None, tolerance: float | None) -> CalibrationSettings:
    """``case.calibration`` with the overrides, checked by the case schema."""
    changes: dict[str, object] = {}
    if method:
        changes["method"] = method
    if tolerance is not None:
        changes["tolerance"] = float(tolerance)
    try:
        return dataclasses.replace(case.calibration, **changes)
    except CaseError as exc:
        raise CalibrationError(str(exc)) from None


def calibrate(
    case: Case,
    lab: Lab,
    out_dir: str | Path,
    *,
    method: str | None = None,
    tolerance: float | None = None,
    resume: bool = False,
    progress: Callable[[Progress], None] | None = None,
    is_root: bool = True,
    start: Micro | None = None,
) -> CalibrationResult:
    """Calibrate the micro-properties of ``case`` to its targets with the paper's sequence.

    Parameters
    ----------
    case
        The material: targets, fixed micro-properties (``strength_cov``; ``fric`` is set to
        ``tan(phi_j)``) and calibration settings.
    lab
        Runs the lab tests (:class:`~fjcal.calibrate.evaluations.Lab`).
    out_dir
        Run directory: ``record.jsonl``, ``record.csv``, ``calibration.json``, ``micro.yaml``.
    method, tolerance
        Override ``case.calibration.method`` / ``.tolerance`` (checked as the case file's).
    resume
        Replay the existing record: recorded evaluations are not run again.
    progress
        Called with a :class:`~fjcal.calibrate.results.Progress` after every evaluation.
    is_root
        Write files and log at INFO (False on non-root MPI ranks).
    start
        Warm start: the first pass starts every pair from these micro-properties (emod, kratio,
        ten, coh, fa; its fric and strength_cov are not used) instead of the paper's
        iteration-1 values.

    Returns
    -------
    CalibrationResult
        ``converged`` False (with ``flag`` and ``message``) when a pair cannot converge. The
        report and the final UCS at the calibrated micro-properties:
        :func:`fjcal.report.write_calibration_report`.

    Raises
    ------
    CalibrationError
        Unknown method or tolerance out of range.
    fjcal.calibrate.record.RecordError
        ``out_dir`` already holds a record and ``resume`` is False.
    """
    settings = _settings(case, method, tolerance)
    out = Path(out_dir)
    cal = Calibrator(
        case,
        lab,
        out,
        settings=settings,
        resume=resume,
        progress=progress,
        is_root=is_root,
        start=start,
    )
    logger.log(
        logging.INFO if is_root else logging.DEBUG,
        "calibrating %s: method %s, tolerance %.2f%%, up to %d outer passes, %d iterations per "
        "pair",
        case.name,
        settings.method,
        100 * settings.tolerance,
        settings.outer_iterations,
        settings.max_iterations,
    )
    try:
        flag, message, macro = _sequence(cal)
    except SequenceStop as stop:
        flag, message, macro = stop.flag, stop.message, dict(cal.latest)
        logger.log(logging.ERROR if is_root else logging.DEBUG, "%s", message)
    result = cal.result(flag, message, macro)
    if is_root:
        cal.record.write_summary(result.to_dict())
        dump_micro(result.micro, out / MICRO_YAML)
    return result


def _sequence(cal: Calibrator) -> tuple[str, str, dict[str, float]]:
    """The outer phi_b loop, the inner pairs, the final c_b adjustment and the verification."""
    s = cal.settings
    if cal.start is None:
        state = cold_state(cal.targets, s.initial_ten)
    else:
        state = warm_state(cal.start, s.initial_ten)
        if cal.is_root:
            logger.info(
                "warm start: emod %.4g Pa, kn/ks %.4g, sigma_b %.4g Pa, c_b %.4g Pa, "
                "phi_b %.4g deg",
                state.emod,
                state.kratio,
                state.ten,
                state.coh,
                state.fa,
            )
    state, full, passes = _outer_passes(cal, state)
    state, macro = _final_adjustment(cal, state, dict(full.macro), passes)
    cal.micro = state.micro(cal.base)
    return _verdict(cal, macro, passes)


def _outer_passes(cal: Calibrator, state: State) -> tuple[State, Evaluation, int]:
    """Outer passes until phi_b converged: the inner pairs in order, then UCS, tension and the
    triaxial series at the calibrated set give phi for the phi_b solver. Returns the state,
    the last outer evaluation and the number of passes; raises :class:`SequenceStop` when phi_b
    or an inner pair of the last pass did not converge."""
    t = cal.targets
    s = cal.settings
    paper = paper_start(t, s.initial_ten)
    fa = PAIRS["fa"]
    fa_solver = make_solver(
        cal.method,
        state.fa / t["phi"],
        direction=fa.direction,
        tol=cal.tol,
        max_iterations=s.outer_iterations,
        upper=PHI_B_MAX / t["phi"],
    )
    full: Evaluation | None = None
    k = 0
    fa_notes = 0
    while True:
        # an outer pass whose inner pairs did not all converge is followed by another one (with
        # the same phi_b once phi has converged), as long as passes remain
        retry = k > 0 and k < s.outer_iterations and any(p == k for p, _, _ in cal.soft_failures)
        if fa_solver.done and not retry:
            break
        k += 1
        x_fa = fa_solver.ask() if not fa_solver.done else fa_solver.result().root
        state = fa.apply(state, x_fa * t["phi"])
        first = k == 1 and cal.start is None  # the paper's iteration-1 values
        for spec in INNER:
            x1 = getattr(paper if first else state, spec.name) / t[spec.macro_name]
            state = cal.run_pair(
                spec,
                state,
                pass_index=k,
                stage="inner",
                x1=x1,
                first=first,
                soft=k < s.outer_iterations,
            )

        # outer: UCS + tension + triaxial at the calibrated set -> phi for the fa solver
        cal.micro = state.micro(cal.base)
        full = cal.evaluate(cal.micro, fa.tests)
        phi = full.macro.get("phi")
        if full.success and phi is not None:
            e_phi = phi / t["phi"] - 1.0
            if not fa_solver.done:
                fa_solver.tell(x_fa, e_phi)
        else:
            e_phi = math.nan
            if not fa_solver.done:
                fa_solver.fail(x_fa, full.reason or "no phi in the triaxial result")
        cal.commit(
            full,
            Step(
                pass_index=k,
                stage="outer",
                pair="fa",
                iteration=k,
                micro_name=fa.micro_name,
                micro_value=state.fa,
                R=x_fa,
                macro_name=fa.macro_name,
                macro_value=phi,
                target=t["phi"],
                error=e_phi,
            ),
            fa_solver.notes[fa_notes:],
        )
        fa_notes = len(fa_solver.notes)

    # a pair that did not converge in the last pass run stops the calibration with its reason
    last = [(flag, msg) for p, flag, msg in cal.soft_failures if p == k]
    if last:
        raise SequenceStop(last[0][0], last[0][1])

    r_fa = fa_solver.result()
    cal.pairs.append(
        PairResult(
            pair="fa",
            pass_index=k,
            stage="outer",
            micro_name=fa.micro_name,
            macro_name=fa.macro_name,
            target=t["phi"],
            micro_value=r_fa.root * t["phi"],
            result=r_fa,
        )
    )
    if not r_fa.converged:
        raise SequenceStop(r_fa.flag, diagnose(fa, r_fa, t["phi"], t["phi"], k, "outer"))
    assert full is not None
    return state, full, k


def _final_adjustment(
    cal: Calibrator, state: State, macro: dict[str, float], k: int
) -> tuple[State, dict[str, float]]:
    """When sigma_c or sigma_c/|sigma_t| drifted out of tolerance, adjust c_b once more and
    verify phi at the final micro-properties. Returns the state and the final
    macro-properties."""
    t = cal.targets
    errors = cal.errors(macro)
    if not (abs(errors.get("sigma_c", 0.0)) > cal.tol or abs(errors.get("ratio", 0.0)) > cal.tol):
        return state, macro
    aim = t["sigma_c"] * math.sqrt(1.0 + errors.get("sigma_t", 0.0))
    coh_before = state.coh
    state = cal.run_pair(
        PAIRS["coh"],
        state,
        pass_index=k,
        stage="final",
        x1=state.coh / t["sigma_c"],
        target=aim,
        tol=0.5 * cal.tol,
        tests=("ucs", "tension"),
    )
    cal.micro = state.micro(cal.base)
    if state.coh == coh_before:
        return state, macro
    fa = PAIRS["fa"]
    check = cal.evaluate(cal.micro, fa.tests)
    phi = check.macro.get("phi")
    cal.commit(
        check,
        Step(
            pass_index=k,
            stage="verify",
            pair="verify",
            iteration=1,
            micro_name=fa.micro_name,
            micro_value=state.fa,
            R=state.fa / t["phi"],
            macro_name=fa.macro_name,
            macro_value=phi,
            target=t["phi"],
            error=(phi / t["phi"] - 1.0) if phi is not None else math.nan,
        ),
        (),
    )
    if not check.success:
        raise SequenceStop(
            "failed", f"verification run at the final micro-properties failed: {check.reason}"
        )
    return state, dict(check.macro)


def _verdict(cal: Calibrator, macro: dict[str, float], k: int) -> tuple[str, str, dict[str, float]]:
    """Flag and message of a sequence that ran to its end after ``k`` outer passes."""
    errors = cal.errors(macro)
    bad = {key: v for key, v in errors.items() if abs(v) > cal.tol}
    missing = [key for key in ERROR_KEYS if key not in errors]
    if missing:
        return ("failed", f"no final value for {', '.join(missing)}", macro)
    if bad:
        listing = ", ".join(f"{key} {v:+.2%}" for key, v in bad.items())
        return (
            "out_of_tolerance",
            (
                f"after {k} outer passes and the final c_b adjustment, {listing} "
                f"(tolerance {cal.tol:.2%}): interdependent pairs drifted; increase "
                "calibration.outer_iterations or the tolerance"
            ),
            macro,
        )
    listing = ", ".join(f"{key} {v:+.2%}" for key, v in errors.items())
    return (
        "converged",
        (
            f"all targets within {cal.tol:.2%} after {cal.evaluate.evals} evaluations in {k} "
            f"outer passes ({listing})"
        ),
        macro,
    )
