"""Typed outcomes of a calibration: one evaluation's :class:`Step`, the :class:`Progress` passed
to callbacks, each pair's :class:`PairResult` and the :class:`CalibrationResult`.

A :class:`Step` is what the sequence knows about one lab evaluation (pass, stage, pair,
iteration, micro-property and ratio R, macro-property, target, error); the ``record.jsonl``
line (:meth:`Step.record`), the :class:`Progress` (:meth:`Step.progress`) and the log line
(:meth:`Progress.log_line`) are built from it. :meth:`CalibrationResult.to_dict` is the
``calibration.json`` mapping, also for the provisional summary rewritten after every
evaluation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from fjcal.calibrate.solvers import RootResult
from fjcal.config import Micro

__all__ = [
    "ERROR_KEYS",
    "CalibrationResult",
    "PairResult",
    "Progress",
    "Stage",
    "Step",
    "relative_errors",
]

ERROR_KEYS: tuple[str, ...] = ("E", "nu", "sigma_t", "sigma_c", "ratio", "phi")
"""Target macro-properties whose signed relative errors are reported."""

Stage = Literal["inner", "outer", "final", "verify"]
"""Where in the sequence an evaluation belongs: an inner pair, the outer phi_b pass, the final
c_b adjustment, or the verification at the final micro-properties."""


def relative_errors(macro: Mapping[str, float], targets: Mapping[str, float]) -> dict[str, float]:
    """Signed relative errors ``macro / target - 1`` of the :data:`ERROR_KEYS` in ``macro``."""
    return {k: macro[k] / targets[k] - 1.0 for k in ERROR_KEYS if k in macro}


def _fmt_duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    seconds = max(0.0, seconds)
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


@dataclass(frozen=True)
class Progress:
    """One evaluation, as passed to the ``progress`` callback.

    ``elapsed`` is the summed wall time of the evaluations so far (recorded times included
    on resume), s; ``remaining`` a rough estimate from the mean time per evaluation and the
    typical number of evaluations per pair of the method, s.
    """

    pass_index: int
    stage: str
    pair: str
    iteration: int
    micro_name: str
    micro_value: float
    macro_name: str
    macro_value: float
    target: float
    error: float
    evaluations: int
    elapsed: float
    remaining: float
    cached: bool

    def log_line(self, *, status: str = "", source: str = "") -> str:
        """The progress log line; ``status`` and ``source`` are appended after the error."""
        return (
            f"pass {self.pass_index} {self.stage} {self.pair} it {self.iteration}: "
            f"{self.micro_name} = {self.micro_value:.5g} -> {self.macro_name} = "
            f"{self.macro_value:.5g} (target {self.target:.5g}, error "
            f"{100.0 * self.error:+.2f}%){status}{source} | elapsed "
            f"{_fmt_duration(self.elapsed)}, ~{_fmt_duration(self.remaining)} remaining"
        )


@dataclass(frozen=True)
class Step:
    """One evaluation of the sequence: where it belongs and what it measured.

    ``R`` is the micro/macro ratio the solver asked for (``micro_value`` = R times the target
    of the pair's macro-property); ``macro_value`` is None when the evaluation did not give it,
    and ``error`` (``macro_value / target - 1``) is then NaN.
    """

    pass_index: int
    stage: Stage
    pair: str
    iteration: int
    micro_name: str
    micro_value: float
    R: float  # the paper's symbol and the record key
    macro_name: str
    macro_value: float | None
    target: float
    error: float

    def record(self) -> dict[str, Any]:
        """The step's keys of a ``record.jsonl`` line."""
        return {
            "pass": self.pass_index,
            "stage": self.stage,
            "pair": self.pair,
            "iteration": self.iteration,
            "micro_name": self.micro_name,
            "micro_value": self.micro_value,
            "R": self.R,
            "macro_name": self.macro_name,
            "macro_value": self.macro_value,
            "target": self.target,
            "error": self.error,
        }

    def progress(
        self, *, evaluations: int, elapsed: float, remaining: float, cached: bool
    ) -> Progress:
        """The :class:`Progress` of this step with the run's counters."""
        return Progress(
            pass_index=self.pass_index,
            stage=self.stage,
            pair=self.pair,
            iteration=self.iteration,
            micro_name=self.micro_name,
            micro_value=self.micro_value,
            macro_name=self.macro_name,
            macro_value=math.nan if self.macro_value is None else self.macro_value,
            target=self.target,
            error=self.error,
            evaluations=evaluations,
            elapsed=elapsed,
            remaining=remaining,
            cached=cached,
        )


@dataclass(frozen=True)
class PairResult:
    """The root search of one pair in one pass."""

    pair: str
    pass_index: int
    stage: str
    micro_name: str
    macro_name: str
    target: float
    micro_value: float
    result: RootResult


@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of :func:`fjcal.calibrate.calibrate`.

    Attributes
    ----------
    micro
        Calibrated micro-properties (the best reached when not converged).
    macro
        Macro-properties measured at ``micro`` (latest known values when not converged).
    errors
        Signed relative error of each of E, nu, sigma_t, sigma_c, ratio, phi.
    converged
        All errors within ``tolerance``.
    flag
        ``"converged"``, a pair's solver flag (``"maxiter"``, ``"failed"``, ``"no_root"``,
        ``"stalled"``) or ``"out_of_tolerance"``; ``"running"`` in the provisional summary.
    message
        What happened, naming the pair and the likely cause when not converged.
    iterations
        Lab evaluations of the sequence (cached ones included, so a resumed run reports the
        same number).
    pairs
        Root searches in order.
    wall_time
        Sum of the evaluations' wall times, s (recorded ones included).
    method, tolerance, seed
        Settings used.
    targets
        Effective targets (E, nu, sigma_t, sigma_c, phi, ratio, phi_j).
    lab_calls
        ``Lab.run`` calls made by this process (0 for a fully replayed resume).
    start
        The warm-start micro-properties, or None (the paper's iteration-1 values).
    """

    micro: Micro
    macro: dict[str, float]
    errors: dict[str, float]
    converged: bool
    flag: str
    message: str
    iterations: int
    pairs: tuple[PairResult, ...]
    wall_time: float
    method: str
    tolerance: float
    seed: int
    targets: dict[str, float] = field(default_factory=dict)
    lab_calls: int = 0
    start: Micro | None = None

    def to_dict(self, *, provisional: bool = False) -> dict[str, Any]:
        """The ``calibration.json`` mapping.

        ``provisional``: the summary rewritten after every evaluation of a running calibration,
        which leaves out ``start`` and ``pairs``.
        """
        summary: dict[str, Any] = {
            "converged": self.converged,
            "errors": dict(self.errors),
            "iterations": self.iterations,
            "wall_time": self.wall_time,
            "method": self.method,
            "tolerance": self.tolerance,
            "micro": self.micro.to_dict(),
            "macro": dict(self.macro),
            "targets": dict(self.targets),
            "seed": self.seed,
            "flag": self.flag,
            "message": self.message,
            "lab_calls": self.lab_calls,
        }
        if provisional:
            return summary
        summary["start"] = self.start.to_dict() if self.start is not None else None
        summary["pairs"] = [
            {
                "pair": p.pair,
                "pass": p.pass_index,
                "stage": p.stage,
                "micro_name": p.micro_name,
                "macro_name": p.macro_name,
                "target": p.target,
                "micro_value": p.micro_value,
                "R": p.result.root,
                "error": p.result.error,
                "flag": p.result.flag,
                "iterations": p.result.iterations,
                "message": p.result.message,
                "notes": list(p.result.notes),
            }
            for p in self.pairs
        ]
        return summary
