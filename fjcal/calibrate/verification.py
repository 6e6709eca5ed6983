"""Held-out verification: the calibrated micro-properties on packings the calibration never saw.

A calibration fits the packings it ran on (``calibration.replicates``, seeds ``seed + k``). The
figure a user should quote is what the calibrated micro-properties give on other specimens of
the same material: after the calibration (converged or not, whenever its closing evaluation
measured every target at the reported micro-properties; a calibration that stopped on a failed
test skips it) :func:`verify_held_out` runs every test at the final micro-properties on
``calibration.verify_replicates`` further packings (seeds ``seed + 1000 + j``,
:meth:`fjcal.config.Case.verification_seeds`) at the final level's resolution and loading, in
one lab call (the LAMMPS lab spreads the (test, packing, stage) tasks over the MPI ranks), and
summarises each property over them: mean, sample standard deviation, count and error against
the target (:func:`fjcal.calibrate.ensemble.verification_statistics`). A packing whose test fails
is left out of that test's properties and named with its reason.

The evaluation is kept in ``verification.jsonl`` (one line, the record's format) in the run
directory, so a resumed calibration replays it instead of running it again.
"""

from __future__ import annotations

import datetime as _dt
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from fjcal.calibrate.ensemble import verification_statistics
from fjcal.calibrate.evaluations import TESTS, Evaluator, Lab, prepare
from fjcal.calibrate.record import CalibrationRecord
from fjcal.calibrate.results import ERROR_KEYS
from fjcal.config import Case, Micro

__all__ = ["VERIFICATION", "verify_held_out"]

logger = logging.getLogger("fjcal.calibrate")

VERIFICATION = "verification"
"""File stem of the verification record (``verification.jsonl``, ``verification.csv``)."""


def _failures(line: Mapping[str, Any], seeds: tuple[int, ...]) -> dict[str, str]:
    """``{seed: reason}`` of every packing with a failed test (reasons of one packing joined)."""
    out: dict[str, list[str]] = {}
    for test, entry in (line.get("results") or {}).items():
        per_seed = entry.get("replicates") or [{"seed": seeds[0], **entry}]
        for one in per_seed:
            if not one.get("success"):
                out.setdefault(str(one["seed"]), []).append(f"{test}: {one.get('reason', '')}")
    return {seed: "; ".join(reasons) for seed, reasons in out.items()}


def verify_held_out(
    case: Case,
    lab: Lab,
    run_dir: Path,
    micro: Micro,
    *,
    resume: bool,
    is_root: bool,
) -> tuple[dict[str, dict[str, Any]] | None, dict[str, Any] | None]:
    """Test ``micro`` on the held-out packings of ``case``.

    Parameters
    ----------
    case
        The final level's case (its packing, loading, targets and verification seeds).
    lab
        The final level's lab (it makes the held-out packings on ``prepare``).
    run_dir
        Where ``verification.jsonl`` is kept.
    micro
        The calibrated micro-properties.
    resume, is_root
        As for the calibration: replay a recorded verification; write files.

    Returns
    -------
    tuple
        ``(verification, run)``: ``{property: {mean, sd, n, error}}`` and how it was made
        (``seeds``, ``failed``, ``wall_time``, ``lab_calls``, ``record``); ``(None, None)`` when
        ``calibration.verify_replicates`` is 0.
    """
    seeds = case.verification_seeds()
    if not seeds:
        return None, None
    targets = case.targets.effective()
    logger.log(
        logging.INFO if is_root else logging.DEBUG,
        "held-out verification: every test at the calibrated micro-properties on %d packing%s "
        "the calibration never used (seeds %s)",
        len(seeds),
        "s" if len(seeds) != 1 else "",
        ", ".join(str(sd) for sd in seeds),
    )
    prepare(lab, seeds)
    record = CalibrationRecord(run_dir, resume=resume, write=is_root, name=VERIFICATION)
    evaluate = Evaluator(lab, record, seeds, targets)
    ev = evaluate(micro, TESTS)
    if not ev.replayed:
        stamp = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        record.append({"stage": "verification", **ev.line, "timestamp": stamp})
    stats = verification_statistics(ev.line.get("values") or {}, targets, ERROR_KEYS)
    run = {
        "seeds": list(seeds),
        "failed": _failures(ev.line, seeds),
        "wall_time": ev.wall_time,
        "lab_calls": evaluate.lab_calls,
        "record": record.path.name,
    }
    for key, st in stats.items():
        if st["n"]:
            sd = f", sd {st['sd']:.4g}" if st["sd"] is not None else ""
            logger.log(
                logging.INFO if is_root else logging.DEBUG,
                "held-out %s: mean %.4g (%d packing%s%s), error %+.2f%%",
                key,
                st["mean"],
                st["n"],
                "s" if st["n"] != 1 else "",
                sd,
                100.0 * st["error"],
            )
    for seed, reason in run["failed"].items():
        logger.log(
            logging.WARNING if is_root else logging.DEBUG,
            "held-out packing seed %s: %s",
            seed,
            reason,
        )
    return stats, run
