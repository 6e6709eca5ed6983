"""One calibration run: its state, and the two moves the sequence is made of.

:class:`Calibrator` holds the run (settings, targets, the record, the :class:`Evaluator`, the
current micro-properties, the pairs searched so far) and does:

* :meth:`Calibrator.commit`: one evaluation's :class:`~fjcal.calibrate.results.Step` becomes its
  ``record.jsonl`` line (unless replayed), the provisional ``calibration.json`` (the same
  :meth:`~fjcal.calibrate.results.CalibrationResult.to_dict` as the final one, showing that
  evaluation), the :class:`~fjcal.calibrate.results.Progress` callback and the log line;
* :meth:`Calibrator.run_pair`: one pair's root search (:mod:`fjcal.calibrate.pairs`) with the
  run's method, from a given ``R``, returning the state with the pair's result. A pair that
  cannot converge raises :class:`SequenceStop` with its diagnosis, or in a soft pass is kept at
  its best value with a warning.

:class:`Eta` is the rough time-left estimate of the progress line.
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import logging
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fjcal.calibrate.evaluations import TESTS, Evaluation, Evaluator, Lab
from fjcal.calibrate.pairs import INNER, PAIR_RANGE, PairSpec, State, diagnose
from fjcal.calibrate.record import CalibrationRecord
from fjcal.calibrate.results import (
    ERROR_KEYS,
    CalibrationResult,
    PairResult,
    Progress,
    Stage,
    Step,
    noise_note,
    relative_errors,
)
from fjcal.calibrate.rules import RULES
from fjcal.calibrate.solvers import RootResult, make_solver
from fjcal.config import CalibrationSettings, Case, Micro

__all__ = ["Calibrator", "Eta", "SequenceStop"]

logger = logging.getLogger("fjcal.calibrate")


def _failed_tests(ev: Evaluation | None) -> tuple[str, ...]:
    """The tests that failed in ``ev`` (its record line's per-test results), in test order."""
    if ev is None or ev.success:
        return ()
    results = ev.line.get("results") or {}
    failed = tuple(t for t in ev.tests if not (results.get(t) or {}).get("success", False))
    return failed or tuple(ev.tests)  # a failed evaluation without per-test results: all


class SequenceStop(Exception):
    """A pair could not converge: ends the sequence (carries the pair's outcome)."""

    def __init__(self, flag: str, message: str) -> None:
        super().__init__(message)
        self.flag = flag
        self.message = message


@dataclasses.dataclass(frozen=True)
class Eta:
    """Rough time left: the mean time per evaluation times a count of evaluations left (each
    pair costs its method's ``typical_evaluations``; the first two passes are assumed)."""

    method: str
    outer_iterations: int

    def remaining(self, step: Step, evaluations: int, elapsed: float) -> float:
        """Seconds left after ``step``, ``evaluations`` evaluations and ``elapsed`` s."""
        return elapsed / max(evaluations, 1) * self._evaluations_left(step)

    def _evaluations_left(self, step: Step) -> float:
        per_pair = RULES[self.method].typical_evaluations
        if step.stage in ("final", "verify"):
            return 1.0 if step.stage == "final" else 0.0
        n_inner = len(INNER)
        if step.stage == "outer":
            left_in_pass = 0
        else:
            index = next(i for i, spec in enumerate(INNER) if spec.name == step.pair)
            left_in_pass = (n_inner - 1 - index) * per_pair
            left_in_pass += max(per_pair - step.iteration, 0) + 1
        more_passes = 1 if step.pass_index < min(2, self.outer_iterations) else 0
        return float(left_in_pass + more_passes * (n_inner * per_pair + 1) + 1)


class Calibrator:
    """State of one calibration run: settings, record, counters, current micro-properties."""

    def __init__(
        self,
        case: Case,
        lab: Lab,
        out_dir: Path,
        *,
        settings: CalibrationSettings,
        resume: bool,
        progress: Callable[[Progress], None] | None,
        is_root: bool,
        start: Micro | None = None,
        level: tuple[int, int] = (1, 1),
    ) -> None:
        self.case = case
        self.start = start
        self.settings = settings
        self.method = settings.method
        self.tol = settings.tolerance
        self.is_root = is_root
        self.progress = progress
        self.record = CalibrationRecord(out_dir, resume=resume, write=is_root)
        self.targets: dict[str, float] = {**case.targets.effective(), "phi_j": case.targets.phi_j}
        self.seeds = case.replicate_seeds()
        self.evaluate = Evaluator(lab, self.record, self.seeds, self.targets)
        self.level, self.levels = level
        self.eta = Eta(self.method, settings.outer_iterations)
        self.base = case.micro.replace(fric=math.tan(math.radians(case.targets.phi_j)))
        self.micro = self.base
        self.pass_index = 0
        # the last evaluation of all targets (its micro-properties may not be the current ones)
        self.last_full: Evaluation | None = None
        self.pairs: list[PairResult] = []
        # inner pairs that did not converge in a pass that was not the last: (pass, flag, msg)
        self.soft_failures: list[tuple[int, str, str]] = []
        # pairs whose search ended noise-limited: (pass, macro-property, message)
        self.noise_limited: list[tuple[int, str, str]] = []
        self._noisy: set[str] = set()  # properties already warned about
        self.write_summary: Callable[[dict[str, Any]], None] = self.record.write_summary

    def relative_se(self, ev: Evaluation, key: str, target: float | None = None) -> float | None:
        """The standard error of ``ev``'s mean of ``key`` relative to ``target`` (default: the
        property's target), or None when unknown (one packing)."""
        se = ev.standard_errors.get(key)
        if se is None or not math.isfinite(se):
            return None
        return se / (self.targets[key] if target is None else target)

    def noise_notes(self, ev: Evaluation) -> list[str]:
        """One line per target whose standard error in ``ev`` exceeds half the tolerance, naming
        the fix."""
        notes = []
        for key in ERROR_KEYS:
            rel = self.relative_se(ev, key) if key in ev.macro else None
            if rel is not None and rel > 0.5 * self.tol:
                notes.append(noise_note(key, rel, self.tol, len(self.seeds)))
        return notes

    def errors(self, macro: dict[str, float]) -> dict[str, float]:
        return relative_errors(macro, self.targets)

    def result(self, flag: str, message: str, ev: Evaluation | None) -> CalibrationResult:
        """The calibration's outcome with ``flag`` and ``message``: ``ev``'s micro-properties
        and macro-properties (one evaluation; the current micro-properties without one)."""
        macro = dict(ev.macro) if ev is not None else {}
        ses = dict(ev.standard_errors) if ev is not None else {}
        return CalibrationResult(
            micro=ev.micro if ev is not None else self.micro,
            macro=macro,
            errors=self.errors(macro),
            converged=flag == "converged",
            flag=flag,
            message=message,
            iterations=self.evaluate.evals,
            pairs=tuple(self.pairs),
            wall_time=self.evaluate.wall,
            method=self.method,
            tolerance=self.tol,
            seed=self.case.seed,
            targets=dict(self.targets),
            lab_calls=self.evaluate.lab_calls,
            start=self.start,
            lab_calls_this_run=self.evaluate.lab_calls_this_run,
            macro_eval=ev.index if ev is not None else None,
            standard_errors=ses,
            failed_tests=_failed_tests(ev),
            replicates=self.seeds,
        )

    def commit(self, ev: Evaluation, step: Step, notes: tuple[str, ...]) -> None:
        """Record the evaluation (unless replayed), update the summary, log the progress."""
        if set(TESTS) <= set(ev.tests):
            self.last_full = ev
        for note in self.noise_notes(ev):
            key = note.split(":", 1)[0]
            if key not in self._noisy:
                self._noisy.add(key)
                logger.log(logging.WARNING if self.is_root else logging.DEBUG, "%s", note)
        if not ev.replayed:
            self.record.append(
                {
                    **step.record(),
                    **ev.line,
                    "timestamp": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                    "notes": list(notes),
                    "level": self.level,
                }
            )
        running = f"running: {step.pair} pass {step.pass_index} iteration {step.iteration}"
        self.write_summary(self.result("running", running, ev).to_dict(provisional=True))
        evals, wall = self.evaluate.evals, self.evaluate.wall
        info = step.progress(
            evaluations=evals,
            elapsed=wall,
            remaining=self.eta.remaining(step, evals, wall),
            cached=ev.cached,
        )
        status = "" if ev.success else f" FAILED ({ev.reason})"
        source = " [record]" if ev.replayed else " [cache]" if ev.cached else ""
        where = f"level {self.level}/{self.levels} " if self.levels > 1 else ""
        logger.log(
            logging.INFO if self.is_root else logging.DEBUG,
            "%s%s",
            where,
            info.log_line(status=status, source=source),
        )
        if self.progress is not None:
            self.progress(info)

    def run_pair(
        self,
        spec: PairSpec,
        state: State,
        *,
        pass_index: int,
        stage: Stage,
        x1: float,
        first: bool = False,
        soft: bool = False,
        target: float | None = None,
        tol: float | None = None,
        tests: tuple[str, ...] | None = None,
    ) -> State:
        """Run one pair's root search from ``R = x1``; returns the state with its result.

        ``R`` scales the target of the pair's macro-property; the error is ``macro / target - 1``
        (``target``: default that target). The search stays within a factor
        :data:`~fjcal.calibrate.pairs.PAIR_RANGE` of ``x1``. ``first``: the first pass of a
        cold start (:attr:`PairSpec.apply_first`). With ``soft`` (an inner pair in an outer
        pass that is not the last), a pair that does not converge keeps its best value and the
        sequence goes on: the next outer pass, with a new phi_b, recalibrates it.
        """
        scale = self.targets[spec.macro_name]
        target = scale if target is None else target
        solver = make_solver(
            self.method,
            x1,
            direction=spec.direction,
            tol=tol or self.tol,
            max_iterations=self.settings.max_iterations,
            lower=x1 / PAIR_RANGE,
            upper=PAIR_RANGE * x1,
        )
        micros: dict[float, Micro] = {}
        notes_seen = 0
        iteration = 0
        while not solver.done:
            x = solver.ask()
            iteration += 1
            micro = spec.trial_state(state, x, scale).micro(self.base)
            micros[x] = micro
            self.micro = micro
            ev = self.evaluate(micro, tests or spec.tests)
            value = ev.macro.get(spec.macro_name)
            if ev.success and value is not None and math.isfinite(value):
                error = value / target - 1.0
                solver.tell(x, error, se=self.relative_se(ev, spec.macro_name, target))
            elif ev.success:  # the tests ran, the property is not measurable at this point
                error = math.nan
                solver.reject(
                    x,
                    f"the tests ran but gave no valid {spec.macro_name} (e.g. a "
                    "value outside its physical range, dropped as impossible)",
                )
            else:
                error = math.nan
                solver.fail(x, ev.reason or f"no {spec.macro_name} in the results")
            notes = solver.notes[notes_seen:]
            notes_seen = len(solver.notes)
            step = Step(
                pass_index=pass_index,
                stage=stage,
                pair=spec.name,
                iteration=iteration,
                micro_name=spec.micro_name,
                micro_value=x * scale,
                R=x,
                macro_name=spec.macro_name,
                macro_value=value,
                target=target,
                error=error,
            )
            self.commit(ev, step, notes)
        result = solver.result()
        self.pairs.append(
            PairResult(
                pair=spec.name,
                pass_index=pass_index,
                stage=stage,
                micro_name=spec.micro_name,
                macro_name=spec.macro_name,
                target=target,
                micro_value=result.root * scale,
                result=result,
            )
        )
        # the pair's best point; without one (its first evaluation failed) the state before it
        self.micro = micros.get(result.root, state.micro(self.base))
        if not result.converged:
            self._not_converged(spec, result, target, scale, pass_index, stage, soft)
        apply = spec.apply_first if first and spec.apply_first is not None else spec.apply
        return apply(state, result.root * scale)

    def _not_converged(
        self,
        spec: PairSpec,
        result: RootResult,
        target: float,
        scale: float,
        pass_index: int,
        stage: Stage,
        soft: bool,
    ) -> None:
        """Stop the sequence, or (``soft``) keep the best value and go on with a warning. A
        noise-limited pair keeps its best value and the sequence goes on in any pass (another
        pass cannot resolve it better; the verdict names it when its target stays out of
        tolerance)."""
        message = diagnose(spec, result, target, scale, pass_index, stage)
        if result.flag == "noise_limited":
            logger.log(
                logging.WARNING if self.is_root else logging.DEBUG,
                "%s; keeping the best value and going on",
                message,
            )
            self.noise_limited.append((pass_index, spec.macro_name, message))
            return
        if (
            soft
            and result.flag in ("no_root", "maxiter", "stalled")
            and math.isfinite(result.root)
            and math.isfinite(result.error)
        ):
            logger.warning(
                "%s; keeping the best value and going on to the next pair (the "
                "next outer pass recalibrates it)",
                message,
            )
            self.soft_failures.append((pass_index, result.flag, message))
            return
        raise SequenceStop(result.flag, message)
