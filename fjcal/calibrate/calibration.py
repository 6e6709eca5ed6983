"""A calibration: its levels, the held-out verification and the run directory's summary.

:func:`calibrate` is the public entry point. It runs the paper's sequence
(:func:`fjcal.calibrate.sequence.calibrate_level`) once per level of ``calibration.levels``
(one level, the case itself, without them), each level starting from the previous level's
micro-properties (the first from ``start`` or the paper's iteration-1 values), then tests the
final micro-properties on the held-out packings (:mod:`fjcal.calibrate.verification`) and writes
the summary ``calibration.json`` and ``micro.yaml``.

Run directory (``RUN``)::

    case.yaml                            the case it runs (case file + overrides; resume checks it)
    calibration.json  micro.yaml         the calibration's summary and result (written last)
    verification.jsonl/.csv              the held-out verification's evaluation
    record.jsonl/.csv  specimen/  specimens/<seed>/  evals/     one level: in RUN itself
    level-<i>/                           with calibration.levels: one folder per level, each
                                         holding what RUN holds for one level, and its own
                                         calibration.json and micro.yaml

``specimen/`` is the case seed's packing (replicate 0, the one ``fjcal test`` reproduces),
``specimens/<seed>/`` every other packing of the level (replicates, held-out packings).

``resume``: a case other than the recorded ``case.yaml`` is refused before anything is touched;
a finished calibration (``calibration.json`` not provisional) is returned as it is,
running nothing and writing nothing; a finished level is read back from its folder; the level
that was running, and the verification, replay their records.
"""

from __future__ import annotations

import dataclasses
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fjcal.calibrate.evaluations import CalibrationError, Lab, prepare
from fjcal.calibrate.record import (
    MICRO_YAML,
    RECORD_JSONL,
    SUMMARY_JSON,
    RecordError,
    write_json_atomic,
)
from fjcal.calibrate.results import CalibrationResult, Progress
from fjcal.calibrate.sequence import calibrate_level
from fjcal.calibrate.verification import verify_held_out
from fjcal.config import Case, CaseError, Micro, case_from_dict, dump_micro

__all__ = [
    "CASE_YAML",
    "LabFactory",
    "Level",
    "calibrate",
    "check_case",
    "level_plan",
    "read_finished",
]

logger = logging.getLogger("fjcal.calibrate")

CASE_YAML = "case.yaml"
"""The resolved case kept in the run directory (:func:`check_case`)."""

LabFactory = Callable[[Case, Path], Lab]
"""Makes the lab of one level: ``factory(level_case, level_dir)``."""


@dataclass(frozen=True)
class Level:
    """One level of a calibration: its number (from 1), the case it calibrates (the level's
    resolution, loading, tolerance and replicates; no levels of its own) and its folder."""

    index: int
    count: int
    case: Case
    dir: Path

    def describe(self) -> dict[str, Any]:
        """The level's settings as ``calibration.json`` lists them."""
        return {
            "level": self.index,
            "dir": "." if self.count == 1 else self.dir.name,
            "resolution": self.case.packing.resolution,
            "step_strain": self.case.loading.step_strain,
            "tolerance": self.case.calibration.tolerance,
            "replicates": list(self.case.replicate_seeds()),
        }


def level_plan(case: Case, out: str | Path) -> list[Level]:
    """The levels of ``case`` in order, with their cases and folders: ``out`` itself without
    ``calibration.levels``, else ``out/level-<i>``."""
    run = Path(out)
    levels = case.calibration.levels
    if not levels:
        return [Level(1, 1, case, run)]
    n = len(levels)
    return [
        Level(i, n, case.level_case(lv), run / f"level-{i}") for i, lv in enumerate(levels, start=1)
    ]


def _flat(data: Any, prefix: str = "") -> dict[str, Any]:
    """Nested mappings as dotted keys (lists stay values)."""
    if not isinstance(data, dict):
        return {prefix: data}
    out: dict[str, Any] = {}
    for key, value in data.items():
        out.update(_flat(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def check_case(case: Case, out: str | Path, *, resume: bool, is_root: bool = True) -> None:
    """Keep the resolved case with the run, and refuse a resume with another one.

    A fresh calibration writes ``out/case.yaml`` (the case file with the command-line
    overrides: what the calibration runs). A resume compares ``case`` with it, every key but
    the name (packing, micro-properties, targets, loading, method, tolerance, levels,
    replicates, seed ...), and raises before anything is touched when they differ. A run
    directory from before ``case.yaml`` existed gets one, with a warning.

    Raises
    ------
    CaseError
        ``resume`` with a case that differs from the recorded one; the message lists the keys
        with both values.
    """
    import yaml

    path = Path(out) / CASE_YAML
    now = case.to_dict()
    if resume and path.is_file():
        try:
            recorded = case_from_dict(yaml.safe_load(path.read_text(encoding="utf-8"))).to_dict()
        except (CaseError, OSError, yaml.YAMLError) as exc:
            raise CaseError(
                f"{path}: cannot read the recorded case ({exc}); resume is not safe", key="--resume"
            ) from None
        there, here = _flat({**recorded, "name": None}), _flat({**now, "name": None})
        diff = sorted(k for k in set(there) | set(here) if there.get(k) != here.get(k))
        if diff:
            shown = "; ".join(f"{k}: {there.get(k)!r} there, {here.get(k)!r} now" for k in diff[:6])
            more = f" and {len(diff) - 6} more" if len(diff) > 6 else ""
            raise CaseError(
                f"--resume {out}: the case differs from the one this calibration began with "
                f"({path}): {shown}{more}; resume with the same case file and options, or "
                "calibrate into a new directory",
                key=diff[0],
            )
        return
    if resume and (Path(out) / SUMMARY_JSON).is_file():
        logger.warning(
            "%s: no %s (a run from an older fjcal); the case cannot be checked and is recorded now",
            out,
            CASE_YAML,
        )
    if is_root and (not resume or not path.is_file()):
        write_case(
            case,
            path,
            "The case this calibration runs (case file + command-line "
            "overrides); --resume refuses another.",
        )


def write_case(case: Case, path: Path, note: str) -> Path:
    """Write ``case`` as a case file (no YAML aliases) with a one-line ``note`` on top."""
    import yaml

    class _Plain(yaml.SafeDumper):
        def ignore_aliases(self, data: Any) -> bool:
            return True

    path.parent.mkdir(parents=True, exist_ok=True)
    text = yaml.dump(case.to_dict(), Dumper=_Plain, sort_keys=False, default_flow_style=False)
    path.write_text(f"# {note}\n{text}", encoding="utf-8")
    return path


def read_finished(out: str | Path) -> CalibrationResult | None:
    """The result in ``out/calibration.json`` when the calibration there has finished (its flag
    is not ``running``), else None."""
    path = Path(out) / SUMMARY_JSON
    if not path.is_file():
        return None
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or summary.get("flag", "running") == "running":
        return None
    return CalibrationResult.from_dict(summary, already_finished=True)


def _overrides(case: Case, method: str | None, tolerance: float | None) -> Case:
    """``case`` with the method and tolerance overrides, checked by the case schema."""
    changes: dict[str, object] = {}
    if method:
        changes["method"] = method
    if tolerance is not None:
        changes["tolerance"] = float(tolerance)
    if not changes:
        return case
    try:
        return dataclasses.replace(
            case, calibration=dataclasses.replace(case.calibration, **changes)
        )
    except CaseError as exc:
        raise CalibrationError(str(exc)) from None


def _lab(lab: Lab | LabFactory, level: Level) -> Lab:
    """The lab of ``level``: ``lab`` itself, or what the factory makes for the level."""
    if hasattr(lab, "run"):
        return lab  # type: ignore[return-value]
    return lab(level.case, level.dir)  # type: ignore[operator]


def calibrate(
    case: Case,
    lab: Lab | LabFactory,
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
        ``tan(phi_j)``) and calibration settings (``replicates``, ``verify_replicates``,
        ``levels``).
    lab
        Runs the lab tests (:class:`~fjcal.calibrate.evaluations.Lab`), or a factory
        ``lab(level_case, level_dir)`` that makes the lab of each level (the LAMMPS lab packs
        each level's specimens in its folder). A lab given as such serves every level (right
        for labs whose results depend on the micro-properties and seeds only).
    out_dir
        Run directory (see the module docstring).
    method, tolerance
        Override ``case.calibration.method`` / ``.tolerance`` (checked as the case file's).
    resume
        Continue the calibration in ``out_dir``: recorded evaluations are not run again; a
        finished calibration is returned as it is (``already_finished``), nothing run or
        written.
    progress
        Called with a :class:`~fjcal.calibrate.results.Progress` after every evaluation.
    is_root
        Write files and log at INFO (False on non-root MPI ranks).
    start
        Warm start: the first pass of the first level starts every pair from these
        micro-properties (emod, kratio, ten, coh, fa; its fric and strength_cov are not used)
        instead of the paper's iteration-1 values.

    Returns
    -------
    CalibrationResult
        The final level's result (``converged`` False, with ``flag`` and ``message``, when a
        pair cannot converge), with the summed counters of all levels, ``levels`` and the
        held-out ``verification``. The report and the final UCS at the calibrated
        micro-properties: :func:`fjcal.report.write_calibration_report`.

    Raises
    ------
    CalibrationError
        Unknown method or tolerance out of range.
    fjcal.calibrate.record.RecordError
        ``out_dir`` already holds a calibration and ``resume`` is False.
    fjcal.config.CaseError
        ``resume`` with another case than the one recorded in ``out_dir/case.yaml``
        (:func:`check_case`); nothing is touched.
    """
    case = _overrides(case, method, tolerance)
    out = Path(out_dir)
    record = out / RECORD_JSONL
    if not resume and (
        (out / SUMMARY_JSON).is_file() or (record.is_file() and record.stat().st_size > 0)
    ):
        raise RecordError(
            f"{out}: a calibration already exists here; resume it (resume=True, --resume) or "
            "choose another output directory"
        )
    check_case(case, out, resume=resume, is_root=is_root)
    if resume:
        finished = read_finished(out)
        if finished is not None:
            logger.log(
                logging.INFO if is_root else logging.DEBUG,
                "%s: the calibration already finished (flag %s, %d evaluations); nothing to "
                "do (calibrate into a new directory to run it again)",
                out,
                finished.flag,
                finished.iterations,
            )
            return finished
    levels = level_plan(case, out)
    results: list[CalibrationResult] = []
    this_run = 0
    level_start = start
    final_lab: Lab | None = None
    for level in levels:
        if is_root:
            level.dir.mkdir(parents=True, exist_ok=True)
        done = read_finished(level.dir) if resume and level.count > 1 else None
        if done is not None:
            logger.log(
                logging.INFO if is_root else logging.DEBUG,
                "level %d of %d finished before (flag %s): %s",
                level.index,
                level.count,
                done.flag,
                level.dir,
            )
        else:
            if level.count > 1:
                logger.log(
                    logging.INFO if is_root else logging.DEBUG,
                    "level %d of %d in %s: R = %d, step strain %.3g, tolerance %.2f%%, %d "
                    "packing%s",
                    level.index,
                    level.count,
                    level.dir,
                    level.case.packing.resolution,
                    level.case.loading.step_strain,
                    100 * level.case.calibration.tolerance,
                    level.case.calibration.replicates,
                    "s" if level.case.calibration.replicates != 1 else "",
                )
            level_lab = _lab(lab, level)
            prepare(level_lab, level.case.replicate_seeds())
            done = calibrate_level(
                level.case,
                level_lab,
                level.dir,
                resume=resume,
                progress=progress,
                is_root=is_root,
                start=level_start,
                level=(level.index, level.count),
                write_summary=_summary_sink(level, out, levels, results, is_root),
            )
            this_run += done.lab_calls_this_run
            final_lab = level_lab
            if is_root and level.count > 1:  # the level's own result and case, in its folder
                dump_micro(done.micro, level.dir / MICRO_YAML)
                write_case(
                    level.case,
                    level.dir / CASE_YAML,
                    f"Level {level.index} of {level.count} of {out / CASE_YAML}: the "
                    "case this level ran (fjcal test reads it beside micro.yaml).",
                )
                write_json_atomic(level.dir / SUMMARY_JSON, done.to_dict())
        results.append(done)
        level_start = done.micro
        if level.index < level.count and not done.converged:
            logger.log(
                logging.WARNING if is_root else logging.DEBUG,
                "level %d of %d did not converge (flag %s); level %d starts from its best "
                "micro-properties",
                level.index,
                level.count,
                done.flag,
                level.index + 1,
            )
    final = results[-1]
    summaries = tuple(
        {**level.describe(), **_level_outcome(r)} for level, r in zip(levels, results, strict=True)
    )
    if is_root and levels[-1].case.verification_seeds():
        running = dataclasses.replace(
            final, converged=False, flag="running", message="running: held-out verification"
        )
        write_json_atomic(out / SUMMARY_JSON, running.to_dict(provisional=True))
    verification, verification_run = _verification(
        final,
        levels[-1],
        lab if final_lab is None else final_lab,
        out,
        resume=resume,
        is_root=is_root,
    )
    result = dataclasses.replace(
        final,
        iterations=sum(r.iterations for r in results),
        wall_time=sum(r.wall_time for r in results),
        lab_calls=sum(r.lab_calls for r in results),
        lab_calls_this_run=this_run,
        start=start,
        levels=summaries,
        verification=verification,
        verification_run=verification_run,
    )
    if is_root:
        dump_micro(result.micro, out / MICRO_YAML)
        write_json_atomic(out / SUMMARY_JSON, result.to_dict())
    return result


def _summary_sink(
    level: Level, out: Path, levels: list[Level], done: list[CalibrationResult], is_root: bool
) -> Callable[[dict[str, Any]], None] | None:
    """Where a level's provisional summaries go: its own folder (``RUN`` for one level) and,
    with several levels, ``RUN/calibration.json`` too, with the levels so far."""
    if level.count == 1:
        return None

    def write(summary: dict[str, Any]) -> None:
        if not is_root:
            return
        write_json_atomic(level.dir / SUMMARY_JSON, summary)
        so_far = [
            {**lv.describe(), **_level_outcome(r)} for lv, r in zip(levels, done, strict=False)
        ]
        so_far.append({**level.describe(), "flag": "running"})
        message = f"level {level.index} of {level.count}: {summary.get('message', '')}"
        write_json_atomic(out / SUMMARY_JSON, {**summary, "message": message, "levels": so_far})

    return write


def _level_outcome(result: CalibrationResult) -> dict[str, Any]:
    """What ``calibration.json`` lists of a level's outcome."""
    return {
        "converged": result.converged,
        "flag": result.flag,
        "message": result.message,
        "iterations": result.iterations,
        "wall_time": result.wall_time,
        "lab_calls": result.lab_calls,
        "errors": dict(result.errors),
        "standard_errors": {k: result.standard_errors.get(k) for k in result.errors},
        "micro": result.micro.to_dict(),
    }


def _verification(
    final: CalibrationResult,
    level: Level,
    lab: Lab | LabFactory,
    out: Path,
    *,
    resume: bool,
    is_root: bool,
) -> tuple[dict[str, Any] | None, dict[str, Any] | None]:
    """The held-out verification of the final micro-properties, or why it was skipped."""
    seeds = list(level.case.verification_seeds())
    if not seeds:
        return None, None
    # a test that failed at the calibrated micro-properties would fail on the held-out packings
    # too; a property a successful test left out (an impossible nu is dropped, the UCS stands:
    # fjcal.lab.results.UCSResult.MACRO_EXTRA) they may well measure, so it does not skip them
    why = ""
    if final.macro_eval is None:
        why = "no evaluation was made at the calibrated micro-properties"
    elif final.failed_tests:
        why = (
            f"the {', '.join(final.failed_tests)} test failed at the calibrated "
            f"micro-properties (evaluation {final.macro_eval}, flag {final.flag}); the held-out "
            "packings would fail it too"
        )
    if why:
        logger.log(
            logging.INFO if is_root else logging.DEBUG, "held-out verification skipped: %s", why
        )
        return None, {"seeds": seeds, "skipped": why}
    try:
        stats, run = verify_held_out(
            level.case, _lab(lab, level), out, final.micro, resume=resume, is_root=is_root
        )
    except Exception as exc:  # the calibration's result is kept: say why, do not lose it
        why = f"{type(exc).__name__}: {exc}"
        logger.exception("held-out verification failed: %s", why)
        return None, {"seeds": seeds, "error": why}
    return stats, run
