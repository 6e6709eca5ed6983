"""One calibration run: its state, and the two moves the sequence is made of.

:class:`Calibrator` holds the run (settings, targets, the record, the :class:`Evaluator`, the
current micro-properties, the pairs searched so far) and does:

* :meth:`Calibrator.commit`: one evaluation's :class:`~fjcal.calibrate.results.Step` becomes its
  ``record.jsonl`` line (unless replayed), the provisional ``calibration.json`` (the same
  :meth:`~fjcal.calibrate.results.CalibrationResult.to_dict` as the final one), the
  :class:`~fjcal.calibrate.results.Progress` callback and the log line;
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

from fjcal.calibrate.evaluations import Evaluation, Evaluator, Lab
from fjcal.calibrate.pairs import INNER, PAIR_RANGE, PairSpec, State, diagnose
from fjcal.calibrate.record import CalibrationRecord
from fjcal.calibrate.results import (
    CalibrationResult,
    PairResult,
    Progress,
    Stage,
    Step,
    relative_errors,
)
from fjcal.calibrate.rules import RULES
from fjcal.calibrate.solvers import RootResult, make_solver
from fjcal.config import CalibrationSettings, Case, Micro

__all__ = ["Calibrator", "Eta", "SequenceStop"]

logger = logging.getLogger("fjcal.calibrate")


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
        self.evaluate = Evaluator(lab, self.record, case.seed, self.targets)
        self.eta = Eta(self.method, settings.outer_iterations)
        self.base = case.micro.replace(fric=math.tan(math.radians(case.targets.phi_j)))
        self.latest: dict[str, float] = {}
        self.micro = self.base
        self.pairs: list[PairResult] = []
        # inner pairs that did not converge in a pass that was not the last: (pass, flag, msg)
        self.soft_failures: list[tuple[int, str, str]] = []

    def errors(self, macro: dict[str, float]) -> dict[str, float]:
        return relative_errors(macro, self.targets)

    def result(self, flag: str, message: str, macro: dict[str, float]) -> CalibrationResult:
        """The calibration's outcome as it stands, with ``flag`` and ``message``."""
        return CalibrationResult(
            micro=self.micro,
            macro=dict(macro),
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
        )

    def commit(self, ev: Evaluation, step: Step, notes: tuple[str, ...]) -> None:
        """Record the evaluation (unless replayed), update the summary, log the progress."""
        if ev.success:
            self.latest.update(ev.macro)
        if not ev.replayed:
            self.record.append(
                {
                    **step.record(),
                    **ev.line,
                    "timestamp": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
                    "notes": list(notes),
                }
            )
        running = f"running: {step.pair} pass {step.pass_index} iteration {step.iteration}"
        self.record.write_summary(
            self.result("running", running, self.latest).to_dict(provisional=True)
        )
        evals, wall = self.evaluate.evals, self.evaluate.wall
        info = step.progress(
            evaluations=evals,
            elapsed=wall,
            remaining=self.eta.remaining(step, evals, wall),
            cached=ev.cached,
        )
        status = "" if ev.success else f" FAILED ({ev.reason})"
        source = " [record]" if ev.replayed else " [cache]" if ev.cached else ""
        logger.log(
            logging.INFO if self.is_root else logging.DEBUG,
            "%s",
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
            if ev.success and value is not None:
                error = value / target - 1.0
                solver.tell(x, error)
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
        if math.isfinite(result.root):
            self.micro = micros.get(result.root, self.micro)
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
        """Stop the sequence, or (``soft``) keep the best value and go on with a warning."""
        message = diagnose(spec, result, target, scale, pass_index, stage)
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
