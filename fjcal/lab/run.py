"""Running a lab deck in-process and reading what it wrote.

:func:`run_deck` renders the deck of a test (:mod:`fjcal.lab.deck`) into its run directory, runs
exactly that file with LAMMPS on a communicator, and reads the deck's outputs back:
``status.yaml`` (:func:`read_status`) and ``timeseries.csv`` (:func:`read_timeseries`), as a
:class:`DeckOutcome`. :func:`failure_reason` says in one line why a run gave no result. A LAMMPS
error (:class:`fjcal.session.LammpsError`) is an outcome (``status = "error"``), not an exception.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import re
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from numpy.typing import NDArray

from fjcal.config import Loading, Micro
from fjcal.lab.deck import DeckParams, LabError, build_context, render_template
from fjcal.lab.progress import Progress, ProgressWatcher, expected_peak_strain
from fjcal.parallel import barrier, is_root
from fjcal.session import LammpsError, open_lammps
from fjcal.specimen.files import Specimen

__all__ = [
    "SERIES_FILE",
    "STATUS_FILE",
    "DeckOutcome",
    "failure_reason",
    "read_status",
    "read_timeseries",
    "run_deck",
]

log = logging.getLogger(__name__)

STATUS_FILE = "status.yaml"
SERIES_FILE = "timeseries.csv"

_OUTPUTS = (
    STATUS_FILE,
    SERIES_FILE,
    "result.json",
    "seating.csv",
    "confinement.csv",
    "cracks.dump",
    "final.dump",
    "joints.dump",
    "gauge_reference.dump",
)
"""Files a deck run writes; removed before a new run in the same directory."""

_UNSTABLE_HINTS = re.compile(
    r"non-numeric|out of range|lost atoms|bond atoms|missing|too many|\bnan\b|\binf\b"
)
"""Words of a LAMMPS error that mean the run blew up (whole words for nan and inf: every
LAMMPS error says "For more information")."""


@dataclass(frozen=True)
class DeckOutcome:
    """What one deck run produced.

    Attributes
    ----------
    status
        The deck's status (``peak``, ``no_peak``, ``unstable``, ``wall_limit``,
        ``not_seated``) or ``error`` when LAMMPS stopped with an error.
    info
        ``status.yaml`` as a mapping (empty if the deck did not get there).
    series
        ``timeseries.csv`` columns (empty if none was written).
    error
        LAMMPS's message when ``status == "error"``.
    wall_time
        Seconds spent in LAMMPS.
    deck
        The deck file that ran.
    """

    status: str
    info: Mapping[str, Any]
    series: Mapping[str, NDArray[np.float64]]
    error: str
    wall_time: float
    deck: Path


def read_status(path: str | os.PathLike[str]) -> dict[str, Any]:
    """``status.yaml`` of a deck: ``key: value`` lines; numbers (``nan`` included) as floats."""
    data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    if not isinstance(data, dict):
        raise LabError(f"{path}: not a mapping of key: value lines")
    out: dict[str, Any] = {}
    for key, raw in data.items():
        value = raw
        if isinstance(raw, str):
            with contextlib.suppress(ValueError):
                value = float(raw)
        out[str(key)] = value
    return out


def read_timeseries(path: str | os.PathLike[str]) -> dict[str, NDArray[np.float64]]:
    """Columns of a deck's ``timeseries.csv`` (header line, comma-separated numbers)."""
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    if not lines:
        return {}
    names = [n.strip() for n in lines[0].split(",")]
    rows = [ln.split(",") for ln in lines[1:] if ln.strip()]
    rows = [r for r in rows if len(r) == len(names)]
    data = np.array([[float(v) for v in r] for r in rows], dtype=float).reshape(-1, len(names))
    return {name: data[:, k].copy() for k, name in enumerate(names)}


def run_deck(
    params: DeckParams,
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    out_dir: str | os.PathLike[str],
    *,
    comm: Any = None,
    progress: Progress | None = None,
) -> tuple[DeckOutcome, dict[str, Any]]:
    """Render the deck of ``params.TEST`` into ``out_dir/<test>.lmp``, run it in-process, read
    its outputs.

    Only rank 0 of ``comm`` writes the deck; every rank runs it with LAMMPS on ``comm``
    (``None``: MPI_COMM_WORLD) and reads the outputs. With ``progress``, rank 0 logs a progress
    line every ``progress.interval`` seconds while the deck runs
    (:class:`~fjcal.lab.progress.ProgressWatcher`).

    Returns
    -------
    (DeckOutcome, dict)
        The outcome and the deck context (the numbers the deck was rendered with).
    """
    run_dir = Path(out_dir).resolve()
    context = build_context(params, specimen, micro, loading, run_dir)
    test = params.TEST
    text = render_template(test, context)
    deck = run_dir / context["deck_name"]
    if is_root(comm):
        run_dir.mkdir(parents=True, exist_ok=True)
        for name in _OUTPUTS:
            (run_dir / name).unlink(missing_ok=True)
        deck.write_text(text, encoding="utf-8")
    barrier(comm)

    error = ""
    start = time.perf_counter()
    watch = contextlib.nullcontext()
    if progress is not None and progress.interval > 0 and is_root(comm):
        sigma3 = float(getattr(params, "sigma3", 0.0))
        label = test if test != "triaxial" else f"triaxial stage sigma3 = {sigma3:.4g} Pa"
        watch = ProgressWatcher(
            run_dir / SERIES_FILE,
            label=label,
            interval=progress.interval,
            expected=expected_peak_strain(test, progress.targets, sigma3),
            max_strain=loading.max_strain,
            drop=loading.drop_for(test),
        )
    try:
        with watch, open_lammps(comm=comm, log_file=run_dir / "log.lammps") as lmp:
            lmp.file(str(deck))
    except LammpsError as exc:
        error = str(exc)
        log.warning("%s deck %s stopped with a LAMMPS error: %s", test, deck, error)
    wall_time = time.perf_counter() - start
    barrier(comm)

    status_path, series_path = run_dir / STATUS_FILE, run_dir / SERIES_FILE
    info: dict[str, Any] = {}
    if not error and status_path.is_file():
        info = read_status(status_path)
    series = read_timeseries(series_path) if series_path.is_file() else {}
    status = "error" if error else str(info.get("status", "error"))
    if not error and not info:
        error = f"the deck ended without writing {STATUS_FILE}"
    outcome = DeckOutcome(
        status=status, info=info, series=series, error=error, wall_time=wall_time, deck=deck
    )
    return outcome, context


def failure_reason(outcome: DeckOutcome, context: Mapping[str, Any]) -> str:
    """Why a deck run did not give a result ("" when it ended at a peak)."""
    if outcome.status == "peak":
        return ""
    info = outcome.info
    if outcome.status == "error":
        text = outcome.error
        kind = "unstable" if _UNSTABLE_HINTS.search(text.lower()) else "LAMMPS error"
        return f"{kind}: {text}"
    if outcome.status == "no_peak":
        return (
            f"no peak: the stress never fell {float(context['drop']):.0%} below its maximum "
            f"({float(info.get('peak', math.nan)):.6g} Pa) by axial strain "
            f"{float(context['max_strain']):g}"
        )
    if outcome.status == "unstable":
        return (
            f"unstable at step {info.get('step')}: kinetic energy "
            f"{float(info.get('kinetic_energy', math.nan)):.4g} J/m (limit "
            f"{float(context['ke_limit']):.4g}), a non-finite stress, or lost atoms"
        )
    if outcome.status == "wall_limit":
        return (
            f"wall limit at step {info.get('step')}: a lateral wall travelled more than "
            f"{float(context.get('wall_limit', math.nan)):.4g} m (servo runaway)"
        )
    if outcome.status == "not_seated":
        return (
            f"servo did not settle within {context['settle_max_steps']} steps "
            f"(tolerance {float(context.get('settle_tol', math.nan)):.4g} Pa)"
        )
    return f"deck ended with status {outcome.status!r}"
