"""The lab boundary of the calibration and its evaluations (record replay, cache, lab call).

What a lab must do is the :class:`Lab` protocol: ``run(micro, tests, seeds)`` returns, for each
test, one :class:`Measured` result per packing seed (:class:`fjcal.lab.TestResult` is one; the
calibration reads only ``success``, ``reason``, ``macro()``, ``MACRO``, ``run_dir`` and
``wall_time``, and imports nothing of the lab). A lab may also have ``prepare(seeds)``, called
once with the seeds before they are used (the LAMMPS lab packs the specimens there).

An :class:`Evaluator` makes one evaluation of the sequence (micro-properties plus the tests it
needs, on the calibration's packings) and counts them. In order it tries: the record line of the
same evaluation number and key (a resumed run replays its record, failed evaluations included,
so that it takes the decisions the killed run took), then the per-(test, packing) cache (a
successful test already run at the same micro-properties on the same packing), and only then the
lab, for the missing tests, all packings in one call (the LAMMPS lab spreads the (test, packing,
stage) tasks over the MPI ranks). A crashed or failed test is a failed evaluation with its
reason, never a number. The macro-properties are the ensemble means over the packings with their
standard errors (:mod:`fjcal.calibrate.ensemble`). The result is an :class:`Evaluation` with the
evaluation's ``record.jsonl`` fields (see :mod:`fjcal.calibrate.record`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Protocol

from fjcal.calibrate.ensemble import ensemble
from fjcal.calibrate.record import CalibrationRecord, evaluation_key, seed_key
from fjcal.calibrate.results import relative_errors
from fjcal.config import Micro

__all__ = [
    "TESTS",
    "CalibrationError",
    "Evaluation",
    "Evaluator",
    "Lab",
    "Measured",
    "prepare",
]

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
    """Runs lab tests at given micro-properties on given packings.

    ``run(micro, tests, seeds)`` returns a mapping from each requested test (``"ucs"``,
    ``"tension"``, ``"triaxial"``) to its :class:`Measured` results, one per seed of ``seeds``
    in that order (the packing of each seed). It may run the tests concurrently. A lab that
    needs to make its packings first has ``prepare(seeds)`` too; the calibration calls it once
    with the seeds before their first use (see :func:`prepare`).
    """

    def run(
        self, micro: Micro, tests: tuple[str, ...], seeds: tuple[int, ...]
    ) -> Mapping[str, Sequence[Measured]]: ...


def prepare(lab: Lab, seeds: tuple[int, ...]) -> None:
    """Let ``lab`` make its packings of ``seeds`` (its ``prepare(seeds)``, when it has one)."""
    hook = getattr(lab, "prepare", None)
    if callable(hook):
        hook(seeds)


@dataclass(frozen=True)
class Evaluation:
    """One evaluation: macro-properties, outcome, and its ``record.jsonl`` fields (``line``).

    ``index`` is its ``eval`` number, ``micro`` and ``tests`` what was evaluated; ``macro`` the
    ensemble means and ``standard_errors`` their standard errors (None for one packing);
    ``cached``: no test went to the lab; ``replayed``: the whole evaluation came from the record
    (it is not recorded again).
    """

    index: int
    micro: Micro
    tests: tuple[str, ...]
    macro: dict[str, float]
    standard_errors: dict[str, float | None]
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


def _relative(path: object, root: Path) -> str | None:
    """``path`` as text, relative to ``root`` when it lies inside it (record paths are relative
    to the run directory, so a moved or copied run reads the same)."""
    if path is None:
        return None
    p = Path(str(path))
    try:
        return str(p.resolve().relative_to(root.resolve()))
    except ValueError:
        return str(p)


def _extract(test: str, res: Measured | None, root: Path) -> dict[str, Any]:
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
    wall = getattr(res, "wall_time", None)
    return {
        "success": success,
        "reason": reason,
        "macro": macro,
        "run_dir": _relative(getattr(res, "run_dir", None), root),
        "wall_time": float(wall) if _finite(wall) else None,
    }


def _per_seed(out: object, test: str, n: int) -> list[Measured | None]:
    """The lab's results of ``test``, one per seed (None where the lab gave none)."""
    got = out.get(test) if isinstance(out, Mapping) else None
    if isinstance(got, Sequence) and not isinstance(got, (str, bytes)) and len(got) == n:
        return list(got)
    return [None] * n


def _test_entry(
    test: str, values: Mapping[str, float], seeds: tuple[int, ...], per_seed: list[dict[str, Any]]
) -> dict[str, Any]:
    """The record entry of one test: the packing's own entry for one packing, else the
    ensemble's (all succeeded, reasons by seed, mean macro-properties) with every packing's
    entry under ``replicates``."""
    if len(seeds) == 1:
        return per_seed[0]
    failed = [(sd, e["reason"]) for sd, e in zip(seeds, per_seed, strict=True) if not e["success"]]
    walls = [e["wall_time"] for e in per_seed if e.get("wall_time") is not None]
    return {
        "key": evaluation_key(values, (test,), seed_key(seeds)),
        "success": not failed,
        "reason": "; ".join(f"seed {sd}: {reason}" for sd, reason in failed),
        "macro": ensemble([e["macro"] for e in per_seed]).macro,
        "run_dir": per_seed[0].get("run_dir"),
        "wall_time": math.fsum(walls) if walls else None,
        "cached": all(e.get("cached") for e in per_seed),
        "replicates": [{"seed": sd, **e} for sd, e in zip(seeds, per_seed, strict=True)],
    }


class Evaluator:
    """Evaluations of one calibration run, numbered in order, with their counters.

    Parameters
    ----------
    lab
        The lab the missing tests go to.
    record
        The run's record (replay and per-test cache).
    seeds
        The packings every evaluation runs on (replicate 0 is the case seed); part of every
        evaluation key.
    targets
        The effective targets (for the errors in the record line).
    """

    def __init__(
        self,
        lab: Lab,
        record: CalibrationRecord,
        seeds: tuple[int, ...],
        targets: Mapping[str, float],
    ) -> None:
        self.lab = lab
        self.record = record
        self.seeds = tuple(int(sd) for sd in seeds)
        self.targets = targets
        self.evals = 0
        """Evaluations so far (replayed and cached ones included)."""
        self.lab_calls = 0
        """``Lab.run`` calls of the calibration: the replayed evaluations' and this process's."""
        self.lab_calls_this_run = 0
        """``Lab.run`` calls made by this process."""
        self.wall = 0.0
        """Summed wall time of the evaluations, s (recorded times included)."""

    def __call__(self, micro: Micro, tests: tuple[str, ...]) -> Evaluation:
        """Macro-properties at ``micro`` (ensemble means) from the record, the cache, or the lab."""
        for t in tests:
            if t not in TESTS:
                raise CalibrationError(f"test = {t!r}: unknown lab test (allowed: {TESTS})")
        values = _micro_values(micro)
        seeds = self.seeds
        key = evaluation_key(values, tests, seed_key(seeds))
        index = self.evals
        self.evals += 1
        line = self.record.replay(index, key)
        if line is not None:
            wall = float(line.get("wall_time") or 0.0)
            self.wall += wall
            if not line.get("cached"):
                self.lab_calls += 1
            return Evaluation(
                index=index,
                micro=micro,
                tests=tests,
                macro=dict(line.get("macro") or {}),
                standard_errors=dict(line.get("standard_errors") or {}),
                success=bool(line.get("success")),
                reason=str(line.get("reason") or ""),
                wall_time=wall,
                run_dir=line.get("run_dir"),
                cached=True,
                line=line,
                replayed=True,
            )
        per_seed: dict[str, list[dict[str, Any] | None]] = {t: [None] * len(seeds) for t in tests}
        missing: list[str] = []
        for t in tests:
            for i, sd in enumerate(seeds):
                hit = self.record.cached_test(evaluation_key(values, (t,), sd))
                if hit is not None:
                    per_seed[t][i] = {**hit, "cached": True}
            if any(e is None for e in per_seed[t]):
                missing.append(t)
        wall = 0.0
        if missing:
            t0 = time.monotonic()
            self.lab_calls += 1
            self.lab_calls_this_run += 1
            try:
                out = self.lab.run(micro, tuple(missing), seeds)
            except Exception as exc:  # a crashed run is a failed evaluation, never a number
                logger.exception("lab run failed for tests %s", missing)
                out = None
                crash = f"lab raised {type(exc).__name__}: {exc}"
            else:
                crash = ""
            wall = time.monotonic() - t0
            for t in missing:
                results = _per_seed(out, t, len(seeds))
                for i, sd in enumerate(seeds):
                    if per_seed[t][i] is not None:
                        continue
                    if out is None:
                        entry = {
                            "success": False,
                            "reason": crash,
                            "macro": {},
                            "run_dir": None,
                            "wall_time": None,
                        }
                    else:
                        entry = _extract(t, results[i], self.record.run_dir)
                    tkey = evaluation_key(values, (t,), sd)
                    per_seed[t][i] = {"key": tkey, **entry, "cached": False}
        self.wall += wall
        entries = {t: [e for e in per_seed[t] if e is not None] for t in tests}
        results = {t: _test_entry(t, values, seeds, entries[t]) for t in tests}
        packings: list[dict[str, float]] = [{} for _ in seeds]
        for t in tests:
            for i, e in enumerate(entries[t]):
                packings[i].update(e["macro"])
        ens = ensemble(packings)
        failed = [f"{t}: {results[t]['reason']}" for t in tests if not results[t]["success"]]
        run_dirs = [results[t].get("run_dir") for t in tests if results[t].get("run_dir")]
        line = {
            "eval": index,
            "key": key,
            "tests": list(tests),
            "micro": values,
            "macro": ens.macro,
            "errors": relative_errors(ens.macro, self.targets),
            "results": results,
            "success": not failed,
            "reason": "; ".join(failed),
            "run_dir": run_dirs[0] if run_dirs else None,
            "wall_time": wall,
            "cached": not missing,
            "seed": seeds[0],
            "seeds": list(seeds),
            "standard_errors": ens.standard_errors,
            "values": ens.values,
        }
        return Evaluation(
            index=index,
            micro=micro,
            tests=tests,
            macro=ens.macro,
            standard_errors=ens.standard_errors,
            success=not failed,
            reason=line["reason"],
            wall_time=wall,
            run_dir=line["run_dir"],
            cached=not missing,
            line=line,
            replayed=False,
        )
