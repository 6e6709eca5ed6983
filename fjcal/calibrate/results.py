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
    "noise_note",
    "relative_errors",
]

ERROR_KEYS: tuple[str, ...] = ("E", "nu", "sigma_t", "sigma_c", "ratio", "phi")
"""Target macro-properties whose signed relative errors are reported."""

Stage = Literal["inner", "outer", "final", "verify"]
"""Where in the sequence an evaluation belongs: an inner pair, the outer phi_b pass, the final
c_b adjustment, or the closing evaluation of all targets at the reported micro-properties."""


def relative_errors(macro: Mapping[str, float], targets: Mapping[str, float]) -> dict[str, float]:
    """Signed relative errors ``macro / target - 1`` of the :data:`ERROR_KEYS` in ``macro``."""
    return {k: macro[k] / targets[k] - 1.0 for k in ERROR_KEYS if k in macro}


def noise_note(key: str, relative_se: float, tolerance: float, packings: int) -> str:
    """The warning for a property whose standard error exceeds half the tolerance, naming the
    fix (it starts with ``key:``)."""
    return (
        f"{key}: standard error {relative_se:.2%} of the target (mean of {packings} "
        f"packing{'s' if packings != 1 else ''}) exceeds half the tolerance "
        f"({0.5 * tolerance:.2%}): the ensemble cannot resolve the tolerance on {key}; use more "
        "replicates (calibration.replicates; the standard error falls as 1/sqrt(N)) or a larger "
        "resolution (packing.resolution)"
    )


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
        Macro-properties of one evaluation of all targets at ``micro`` (``macro_eval``); a
        failed test's are missing.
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
        ``Lab.run`` calls of the whole calibration: the recorded ones of earlier (killed) runs
        and those of the run that produced this result.
    start
        The warm-start micro-properties, or None (the paper's iteration-1 values).
    lab_calls_this_run
        ``Lab.run`` calls made by the run (process) that produced this result (0 for a fully
        replayed resume).
    macro_eval
        The evaluation (``eval`` of its ``record.jsonl`` line) that ``macro``, ``errors`` and
        the standard errors come from: one evaluation of all targets at ``micro`` (None when
        no evaluation was made).
    standard_errors
        Standard error of each mean in ``macro`` (its units; None for one packing).
    failed_tests
        The tests that failed in evaluation ``macro_eval`` (empty when all succeeded, or when
        no evaluation was made): a property missing from ``macro`` is missing because its test
        failed there, or because that successful test could not measure it (an impossible nu).
    replicates
        Seeds of the packings every evaluation ran on (replicate 0 is ``seed``).
    verification
        The held-out verification, ``{property: {mean, sd, n, error}}`` over
        ``calibration.verify_replicates`` packings never used in the calibration, or None.
    verification_run
        How the verification was made: ``seeds``, ``failed`` (seed: reason), ``wall_time``,
        ``lab_calls``, or why it was ``skipped``; None when it is off.
    levels
        One summary per level of ``calibration.levels`` (a single level without them).
    already_finished
        The result was read back from a finished run directory by a resume that ran nothing
        (not part of :meth:`to_dict`).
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
    lab_calls_this_run: int = 0
    macro_eval: int | None = None
    standard_errors: dict[str, float | None] = field(default_factory=dict)
    failed_tests: tuple[str, ...] = ()
    replicates: tuple[int, ...] = ()
    verification: dict[str, dict[str, Any]] | None = None
    verification_run: dict[str, Any] | None = None
    levels: tuple[dict[str, Any], ...] = ()
    already_finished: bool = field(default=False, compare=False)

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
            "lab_calls_this_run": self.lab_calls_this_run,
            "macro_eval": self.macro_eval,
            "standard_errors": dict(self.standard_errors),
            "failed_tests": list(self.failed_tests),
            "replicates": list(self.replicates),
            "verification": self.verification,
            "verification_run": self.verification_run,
            "levels": [dict(level) for level in self.levels],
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

    @classmethod
    def from_dict(
        cls, summary: Mapping[str, Any], *, already_finished: bool = False
    ) -> CalibrationResult:
        """The result a final ``calibration.json`` mapping (:meth:`to_dict`) describes.

        The pairs' solver histories are not in the summary and come back empty;
        ``from_dict(r.to_dict()).to_dict() == r.to_dict()``.
        """
        start = summary.get("start")
        pairs = tuple(
            PairResult(
                pair=p["pair"],
                pass_index=p["pass"],
                stage=p["stage"],
                micro_name=p["micro_name"],
                macro_name=p["macro_name"],
                target=p["target"],
                micro_value=p["micro_value"],
                result=RootResult(
                    root=p["R"],
                    iterations=p["iterations"],
                    function_calls=p["iterations"],
                    converged=p["flag"] == "converged",
                    flag=p["flag"],
                    method=summary["method"],
                    history=(),
                    error=p["error"],
                    message=p["message"],
                    notes=tuple(p["notes"]),
                ),
            )
            for p in summary.get("pairs", ())
        )
        return cls(
            micro=Micro.from_dict(summary["micro"]),
            macro=dict(summary["macro"]),
            errors=dict(summary["errors"]),
            converged=bool(summary["converged"]),
            flag=summary["flag"],
            message=summary["message"],
            iterations=int(summary["iterations"]),
            pairs=pairs,
            wall_time=float(summary["wall_time"]),
            method=summary["method"],
            tolerance=float(summary["tolerance"]),
            seed=int(summary["seed"]),
            targets=dict(summary.get("targets") or {}),
            lab_calls=int(summary.get("lab_calls", 0)),
            start=Micro.from_dict(start) if isinstance(start, Mapping) else None,
            lab_calls_this_run=int(summary.get("lab_calls_this_run", 0)),
            macro_eval=summary.get("macro_eval"),
            standard_errors=dict(summary.get("standard_errors") or {}),
            failed_tests=tuple(summary.get("failed_tests") or ()),
            replicates=tuple(summary.get("replicates") or ()),
            verification=summary.get("verification"),
            verification_run=summary.get("verification_run"),
            levels=tuple(summary.get("levels") or ()),
            already_finished=already_finished,
        )
