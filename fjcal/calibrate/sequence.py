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
sigma_c/|sigma_t| is out of tolerance, c_b is adjusted once more (pair ``coh``, stage ``final``).

The calibration ends on one evaluation of all targets (UCS, tension, triaxial) at the
micro-properties it reports: the last outer evaluation when nothing changed after it, else a
closing evaluation (pair ``verify``) after the final c_b adjustment or after an early stop (a pair
that cannot converge, a failed evaluation). Every number ``calibration.json`` shows
(``macro``, ``errors``) comes from that one evaluation (``macro_eval``). A pair that stops early
reports its best point (the state before it when its first evaluation failed), never a failed
trial; a failed outer evaluation ends the sequence (its phi_b has no value to go on from).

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

This module holds one level's sequence, :func:`calibrate_level`, and the loop, which reads as
the steps above (:func:`fjcal.calibrate.calibrate` in :mod:`fjcal.calibrate.calibration` chains
the levels and adds the held-out verification). The parts:
the pairs as data and the diagnosis of a pair that did not converge in
:mod:`fjcal.calibrate.pairs`; the run's state, one pair's search and the commit of an
evaluation (record line, provisional summary, progress, log) in
:mod:`fjcal.calibrate.calibrator`; one evaluation (record replay, cache, lab call) in
:mod:`fjcal.calibrate.evaluations`; the typed step and results in
:mod:`fjcal.calibrate.results`; the record files and resume in :mod:`fjcal.calibrate.record`;
the root finders in :mod:`fjcal.calibrate.solvers`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fjcal.calibrate.calibrator import Calibrator, SequenceStop
from fjcal.calibrate.evaluations import TESTS, Evaluation, Lab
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
from fjcal.calibrate.results import ERROR_KEYS, CalibrationResult, PairResult, Progress, Step
from fjcal.calibrate.solvers import RootResult, make_solver
from fjcal.config import Case, Micro

__all__ = ["calibrate_level"]

logger = logging.getLogger("fjcal.calibrate")


def calibrate_level(
    case: Case,
    lab: Lab,
    out: Path,
    *,
    resume: bool,
    progress: Callable[[Progress], None] | None,
    is_root: bool,
    start: Micro | None,
    level: tuple[int, int] = (1, 1),
    write_summary: Callable[[dict[str, Any]], None] | None = None,
) -> CalibrationResult:
    """Run the paper's sequence for one level: ``case`` (its packing, loading and calibration
    settings; ``case.calibration.levels`` is not read) on ``lab``, recorded in ``out``.

    The public entry point is :func:`fjcal.calibrate.calibrate`, which chains the levels and
    verifies the result; see there for the parameters. ``level`` is (this level, the number of
    levels), shown in the log and recorded in every line. ``write_summary`` receives the
    provisional ``calibration.json`` mapping after every evaluation (default: written to
    ``out``). Returns the level's result, ending on one evaluation of all targets at its
    micro-properties; nothing final is written here.
    """
    settings = case.calibration
    cal = Calibrator(
        case,
        lab,
        out,
        settings=settings,
        resume=resume,
        progress=progress,
        is_root=is_root,
        start=start,
        level=level,
    )
    if write_summary is not None:
        cal.write_summary = write_summary
    n = len(cal.seeds)
    logger.log(
        logging.INFO if is_root else logging.DEBUG,
        "calibrating %s: method %s, tolerance %.2f%%, up to %d outer passes, %d iterations per "
        "pair, %d packing%s (seeds %s)",
        case.name,
        settings.method,
        100 * settings.tolerance,
        settings.outer_iterations,
        settings.max_iterations,
        n,
        "s" if n != 1 else "",
        ", ".join(str(sd) for sd in cal.seeds),
    )
    try:
        passes = _sequence(cal)
    except SequenceStop as stop:
        logger.log(logging.ERROR if is_root else logging.DEBUG, "%s", stop.message)
        closing = _closing_evaluation(cal)
        flag, message = stop.flag, stop.message
        if not closing.success and closing.reason not in message:
            message += (
                f"; the evaluation of all targets at the reported micro-properties failed: "
                f"{closing.reason}"
            )
    else:
        closing = _closing_evaluation(cal)
        flag, message = _verdict(cal, closing, passes)
    for note in cal.noise_notes(closing):
        logger.log(logging.WARNING if is_root else logging.DEBUG, "at the end: %s", note)
    return cal.result(flag, message, closing)


def _sequence(cal: Calibrator) -> int:
    """The outer phi_b loop, the inner pairs and the final c_b adjustment; leaves the calibrated
    set in ``cal.micro`` and returns the number of outer passes (raises :class:`SequenceStop`
    when a pair cannot converge)."""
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
    state = _final_adjustment(cal, state, full, passes)
    cal.micro = state.micro(cal.base)
    return passes


def _closing_evaluation(cal: Calibrator) -> Evaluation:
    """One evaluation of all targets at the reported micro-properties ``cal.micro``: the last
    one made there (a converged sequence ends on one, and a failed outer evaluation is one), or
    a new one (stage ``verify``) after an early stop. The summary's numbers all come from it."""
    last = cal.last_full
    if last is not None and last.micro == cal.micro:
        return last
    t = cal.targets
    fa = PAIRS["fa"]
    ev = cal.evaluate(cal.micro, TESTS)
    phi = ev.macro.get("phi")
    cal.commit(
        ev,
        Step(
            pass_index=cal.pass_index,
            stage="verify",
            pair="verify",
            iteration=1,
            micro_name=fa.micro_name,
            micro_value=cal.micro.fa,
            R=cal.micro.fa / t["phi"],
            macro_name=fa.macro_name,
            macro_value=phi,
            target=t["phi"],
            error=(phi / t["phi"] - 1.0) if phi is not None else math.nan,
        ),
        (),
    )
    return ev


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
        cal.pass_index = k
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
                fa_solver.tell(x_fa, e_phi, se=cal.relative_se(full, "phi"))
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
        if math.isnan(e_phi):
            # a failed outer evaluation ends the sequence: its phi_b gives no value to go on from
            # (another pass would start from phi_b = nan)
            if fa_solver.flag == "failed":
                _fa_pair(cal, fa_solver.result(), k)
            raise SequenceStop(
                "failed",
                f"pair {fa.label} (fa, pass {k}, outer): the evaluation at the calibrated set "
                f"failed: {full.reason or 'no phi in the triaxial result'}",
            )

    # a pair that did not converge in the last pass run stops the calibration with its reason
    last = [(flag, msg) for p, flag, msg in cal.soft_failures if p == k]
    if last:
        raise SequenceStop(last[0][0], last[0][1])

    r_fa = fa_solver.result()
    _fa_pair(cal, r_fa, k)
    if r_fa.flag == "noise_limited":
        # the state of the last pass is kept: its inner pairs were calibrated at its phi_b and
        # it has an evaluation of all targets; its phi is as good as the noise can tell
        message = diagnose(fa, r_fa, t["phi"], t["phi"], k, "outer")
        logger.log(logging.WARNING if cal.is_root else logging.DEBUG, "%s", message)
        cal.noise_limited.append((k, "phi", message))
    elif not r_fa.converged:
        raise SequenceStop(r_fa.flag, diagnose(fa, r_fa, t["phi"], t["phi"], k, "outer"))
    assert full is not None
    return state, full, k


def _fa_pair(cal: Calibrator, r_fa: RootResult, k: int) -> None:
    """Keep the outer phi_b search's result among the pairs."""
    fa = PAIRS["fa"]
    phi = cal.targets["phi"]
    cal.pairs.append(
        PairResult(
            pair="fa",
            pass_index=k,
            stage="outer",
            micro_name=fa.micro_name,
            macro_name=fa.macro_name,
            target=phi,
            micro_value=r_fa.root * phi,
            result=r_fa,
        )
    )


def _final_adjustment(cal: Calibrator, state: State, full: Evaluation, k: int) -> State:
    """When sigma_c or sigma_c/|sigma_t| drifted out of tolerance at the last outer evaluation
    ``full``, adjust c_b once more (the closing evaluation then verifies every target, phi
    included, at the final micro-properties). Returns the state."""
    t = cal.targets
    errors = cal.errors(full.macro)
    if not (abs(errors.get("sigma_c", 0.0)) > cal.tol or abs(errors.get("ratio", 0.0)) > cal.tol):
        return state
    aim = t["sigma_c"] * math.sqrt(1.0 + errors.get("sigma_t", 0.0))
    return cal.run_pair(
        PAIRS["coh"],
        state,
        pass_index=k,
        stage="final",
        x1=state.coh / t["sigma_c"],
        target=aim,
        tol=0.5 * cal.tol,
        tests=("ucs", "tension"),
    )


def _with_se(cal: Calibrator, ev: Evaluation, key: str, error: float) -> str:
    """``key +x.xx%`` with its standard error when known."""
    rel = cal.relative_se(ev, key)
    return f"{key} {error:+.2%}" + (f" (SE {rel:.2%})" if rel is not None else "")


def _verdict(cal: Calibrator, ev: Evaluation, k: int) -> tuple[str, str]:
    """Flag and message of a sequence that ran to its end after ``k`` outer passes, from the
    closing evaluation ``ev`` at the final micro-properties."""
    errors = cal.errors(ev.macro)
    bad = {key: v for key, v in errors.items() if abs(v) > cal.tol}
    missing = [key for key in ERROR_KEYS if key not in errors]
    if missing:
        why = f": {ev.reason}" if ev.reason else ""
        return "failed", f"no final value for {', '.join(missing)}{why}"
    noisy = {
        key
        for key in bad
        if (cal.relative_se(ev, key) or 0.0) > 0.5 * cal.tol
        or any(p == k and name == key for p, name, _ in cal.noise_limited)
    }
    if noisy:
        listing = ", ".join(_with_se(cal, ev, key, bad[key]) for key in bad)
        return (
            "noise_limited",
            (
                f"after {k} outer passes, {listing} (tolerance {cal.tol:.2%}): the mean of "
                f"{len(cal.seeds)} packing{'s' if len(cal.seeds) != 1 else ''} cannot resolve "
                f"the tolerance on {', '.join(sorted(noisy))}; use more replicates "
                "(calibration.replicates) or a larger resolution (packing.resolution)"
            ),
        )
    if bad:
        listing = ", ".join(_with_se(cal, ev, key, v) for key, v in bad.items())
        return (
            "out_of_tolerance",
            (
                f"after {k} outer passes and the final c_b adjustment, {listing} "
                f"(tolerance {cal.tol:.2%}): interdependent pairs drifted; increase "
                "calibration.outer_iterations or the tolerance"
            ),
        )
    listing = ", ".join(_with_se(cal, ev, key, v) for key, v in errors.items())
    return (
        "converged",
        (
            f"all targets within {cal.tol:.2%} after {cal.evaluate.evals} evaluations in {k} "
            f"outer passes ({listing})"
        ),
    )
