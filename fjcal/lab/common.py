"""Shared run logic of the lab tests: run the deck, turn its outcome into result fields.

:func:`run_test` validates a test's parameters (its :class:`~fjcal.lab.deck.DeckParams` class),
runs the deck (:func:`fjcal.lab.run.run_deck`) and collects the fields every result shares;
the test modules measure the rest from the time series.
"""

from __future__ import annotations

import logging
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjcal.config import Loading, Micro
from fjcal.lab.deck import DeckParams, as_specimen
from fjcal.lab.progress import Progress
from fjcal.lab.results import TestResult, write_result
from fjcal.lab.run import DeckOutcome, failure_reason, run_deck
from fjcal.parallel import is_root
from fjcal.specimen.files import Specimen

__all__ = ["RESULT_FILE", "TestRun", "finish", "peak_index", "ramp_end_index", "run_test"]

log = logging.getLogger(__name__)

RESULT_FILE = "result.json"


@dataclass(frozen=True)
class TestRun:
    """A deck run with the fields every result shares."""

    __test__ = False  # not a pytest test class

    outcome: DeckOutcome
    context: Mapping[str, Any]
    base: Mapping[str, Any]  # TestResult fields: success/reason still from the deck only

    @property
    def series(self) -> Mapping[str, NDArray[np.float64]]:
        return self.outcome.series


def run_test(
    test: type[DeckParams],
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    out_dir: str | os.PathLike[str],
    *,
    seed: int | None,
    comm: Any = None,
    progress: Progress | None = None,
    **params: Any,
) -> TestRun:
    """Run the deck of ``test`` (a parameter class such as ``UCSParams``) with ``params`` and
    collect the shared result fields (``progress``: progress lines while it runs, see
    :func:`fjcal.lab.run.run_deck`).

    Raises
    ------
    LabError
        A parameter is unknown, missing or out of range (nothing is run).
    """
    spec = as_specimen(specimen)
    seed = spec.seed if seed is None else int(seed)
    outcome, context = run_deck(
        test.parse({**params, "seed": seed}),
        spec,
        micro,
        loading,
        out_dir,
        comm=comm,
        progress=progress,
    )
    reason = failure_reason(outcome, context)
    base = {
        "success": not reason,
        "reason": reason,
        "seed": seed,
        "micro": micro,
        "loading": loading,
        "run_dir": Path(context["run_dir"]),
        "wall_time": outcome.wall_time,
        "steps": int(outcome.info.get("step", 0) or 0),
        "dt": float(context["dt"]),
        "t_crit": float(context["t_crit"]),
        "status": outcome.status,
    }
    if reason:
        log.warning("%s test in %s failed: %s", test.TEST, context["run_dir"], reason)
    return TestRun(outcome=outcome, context=context, base=base)


def peak_index(run: TestRun, stress: NDArray[np.float64]) -> int:
    """Sample of the deck's peak (``peak_step``), else of the largest stress."""
    steps = run.series.get("step")
    peak_step = run.outcome.info.get("peak_step")
    if steps is not None and peak_step is not None and np.isfinite(peak_step):
        hit = np.flatnonzero(steps == float(peak_step))
        if hit.size:
            return int(hit[0])
    return int(np.argmax(stress))


def ramp_end_index(run: TestRun) -> int:
    """First sample after the loading-speed ramp (0 if unknown)."""
    steps = run.series.get("step")
    start = run.outcome.info.get("load_step0")
    if steps is None or start is None or not np.isfinite(start) or start < 0:
        return 0
    end = float(start) + float(run.context.get("ramp_steps", 0))
    return int(np.searchsorted(steps, end))


def finish(result: TestResult, comm: Any = None) -> TestResult:
    """Write ``result.json`` into the run directory (rank 0) and return the result."""
    if result.run_dir is not None and is_root(comm):
        write_result(result, Path(result.run_dir) / RESULT_FILE)
    return result


def finite_or_nan(value: float) -> float:
    """``value`` as float, NaN if it is not finite."""
    v = float(value)
    return v if math.isfinite(v) else math.nan
