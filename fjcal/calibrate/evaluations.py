"""The lab boundary of the calibration and its evaluations (record replay, cache, lab call).

What a lab must do is the :class:`Lab` protocol: ``run(micro, tests)`` returns a
:class:`Measured` result per test (:class:`fjcal.lab.TestResult` is one; the calibration reads
only ``success``, ``reason``, ``macro()``, ``MACRO``, ``run_dir`` and ``wall_time``, and imports
nothing of the lab).

An :class:`Evaluator` makes one evaluation of the sequence (micro-properties plus the tests it
needs) and counts them. In order it tries: the record line of the same evaluation number and key
(a resumed run replays its record), then the per-test cache (a test already run at the same
micro-properties), and only then the lab, for the missing tests. A crashed or failed test is a
failed evaluation with its reason, never a number. The result is an :class:`Evaluation` with
the evaluation's ``record.jsonl`` fields (see :mod:`fjcal.calibrate.record`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol

from fjcal.calibrate.record import CalibrationRecord, evaluation_key
from fjcal.calibrate.results import relative_errors
from fjcal.config import Micro

__all__ = ["TESTS", "CalibrationError", "Evaluation", "Evaluator", "Lab", "Measured"]

logger = logging.getLogger("fjcal.calibrate")

TESTS: tuple[str, ...] = ("ucs", "tension", "triaxial")
"""Lab tests a :class:`Lab` must run."""


class CalibrationError(ValueError):
    """Invalid calibration argument (method, tolerance, test name)."""


class Measured(Protocol):
    """What the calibration reads from a lab result (:class:`fjcal.lab.TestResult` is one).

    ``macro()`` gives the finite macro-properties by record name (UCS ``E``, ``nu``,
    ``sigma_c``, ``sigma_ci``, ...; tension ``sigma_t``; triaxial ``phi``, ``m_i``, ...);
    ``MACRO`` names those a successful result must have. ``run_dir`` and ``wall_time`` may be
    None.
    """

    MACRO: ClassVar[tuple[str, ...]]
    success: bool
    reason: str
    run_dir: Path | None
    wall_time: float | None

    def macro(self) -> dict[str, float]: ...


class Lab(Protocol):
    """Runs lab tests at given micro-properties.

    ``run(micro, tests)`` returns a mapping from each requested test (``"ucs"``,
    ``"tension"``, ``"triaxial"``) to a :class:`Measured` result. It may run the tests
    concurrently.
    """

    def run(self, micro: Micro, tests: tuple[str, ...]) -> Mapping[str, Measured]: ...


@dataclass(frozen=True)
class Evaluation:
    """One evaluation: macro-properties, outcome, and its ``record.jsonl`` fields (``line``).

    ``cached``: no test went to the lab; ``replayed``: the whole evaluation came from the
    record (it is not recorded again).
    """

    macro: dict[str, float]
    success: bool
    reason: str
    wall_time: float
    run_dir: str | None
    cached: bool
    line: dict[str, Any]
    replayed: bool


def _finite(value: object) -> bool:
    return (
        isinstance(value, (int, float))
        and not isinstance(value, bool)
        and math.isfinite(float(value))
    )


def _micro_values(micro: Micro) -> dict[str, float]:
    return {f.name: getattr(micro, f.name) for f in dataclasses.fields(micro)}


def _extract(test: str, res: Measured | None) -> dict[str, Any]:
    """Per-test record entry (success, reason, macro, run_dir, wall_time) from a lab result."""
    if res is None:
        success, reason, macro = False, f"the lab returned no {test} result", {}
    else:
        success, reason, macro = bool(res.success), str(res.reason or ""), res.macro()
    if success:
        assert res is not None
        missing = [n for n in res.MACRO if n not in macro]
        if missing:
            success = False
            reason = f"{test} result has no finite {', '.join(missing)}"
    elif not reason:
        reason = f"{test} test failed (no reason given)"
    run_dir = getattr(res, "run_dir", None)
    wall = getattr(res, "wall_time", None)
    return {
        "success": success,
        "reason": reason,
        "macro": macro,
        "run_dir": str(run_dir) if run_dir is not None else None,
        "wall_time": float(wall) if _finite(wall) else None,
    }


class Evaluator:
    """Evaluations of one calibration run, numbered in order, with their counters.

    Parameters
    ----------
    lab
        The lab the missing tests go to.
    record
        The run's record (replay and per-test cache).
    seed
        The case seed (part of every evaluation key).
    targets
        The effective targets (for the errors in the record line).
    """

    def __init__(
        self, lab: Lab, record: CalibrationRecord, seed: int, targets: Mapping[str, float]
    ) -> None:
        self.lab = lab
        self.record = record
        self.seed = seed
        self.targets = targets
        self.evals = 0
        """Evaluations so far (replayed and cached ones included)."""
        self.lab_calls = 0
        """``Lab.run`` calls made by this process."""
        self.wall = 0.0
        """Summed wall time of the evaluations, s (recorded times included)."""

    def __call__(self, micro: Micro, tests: tuple[str, ...]) -> Evaluation:
        """Macro-properties at ``micro`` from the record, the cache, or the lab."""
        for t in tests:
            if t not in TESTS:
                raise CalibrationError(f"test = {t!r}: unknown lab test (allowed: {TESTS})")
        values = _micro_values(micro)
        seed = self.seed
        key = evaluation_key(values, tests, seed)
        index = self.evals
        self.evals += 1
        line = self.record.replay(index, key)
        if line is not None:
            wall = float(line.get("wall_time") or 0.0)
            self.wall += wall
            return Evaluation(
                macro=dict(line.get("macro") or {}),
                success=True,
                reason="",
                wall_time=wall,
                run_dir=line.get("run_dir"),
                cached=True,
                line=line,
                replayed=True,
            )
        results: dict[str, dict[str, Any]] = {}
        missing: list[str] = []
        for t in tests:
            hit = self.record.cached_test(evaluation_key(values, (t,), seed))
            if hit is not None:
                results[t] = {**hit, "cached": True}
            else:
                missing.append(t)
        wall = 0.0
        if missing:
            t0 = time.monotonic()
            self.lab_calls += 1
            try:
                out = self.lab.run(micro, tuple(missing))
            except Exception as exc:  # a crashed run is a failed evaluation, never a number
                logger.exception("lab run failed for tests %s", missing)
                out = None
                crash = f"lab raised {type(exc).__name__}: {exc}"
            else:
                crash = ""
            wall = time.monotonic() - t0
            for t in missing:
                tkey = evaluation_key(values, (t,), seed)
                if out is None:
                    entry = {
                        "success": False,
                        "reason": crash,
                        "macro": {},
                        "run_dir": None,
                        "wall_time": None,
                    }
                else:
                    entry = _extract(t, out.get(t) if isinstance(out, Mapping) else None)
                results[t] = {"key": tkey, **entry, "cached": False}
        self.wall += wall
        macro: dict[str, float] = {}
        for t in tests:
            macro.update(results[t]["macro"])
        if "sigma_c" in macro and "sigma_t" in macro and macro["sigma_t"] > 0:
            macro["ratio"] = macro["sigma_c"] / macro["sigma_t"]
        failed = [f"{t}: {results[t]['reason']}" for t in tests if not results[t]["success"]]
        run_dirs = [results[t].get("run_dir") for t in tests if results[t].get("run_dir")]
        line = {
            "eval": index,
            "key": key,
            "tests": list(tests),
            "micro": values,
            "macro": macro,
            "errors": relative_errors(macro, self.targets),
            "results": results,
            "success": not failed,
            "reason": "; ".join(failed),
            "run_dir": run_dirs[0] if run_dirs else None,
            "wall_time": wall,
            "cached": not missing,
            "seed": seed,
        }
        return Evaluation(
            macro=macro,
            success=not failed,
            reason=line["reason"],
            wall_time=wall,
            run_dir=line["run_dir"],
            cached=not missing,
            line=line,
            replayed=False,
        )
