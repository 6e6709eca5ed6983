"""Calibration record: append-only, crash-safe, and the evaluation cache used to resume.

Files in the run directory ``RUN``:

``record.jsonl``
    One JSON object per lab evaluation, appended and ``fsync``-ed before the calibration moves
    on, so ``kill -9`` loses at most the evaluation that was running. Keys: ``eval`` (0-based
    evaluation counter), ``pass``, ``stage``, ``pair``, ``iteration``, ``key``, ``tests``,
    ``micro``, ``macro`` (the ensemble means over the packings), ``errors`` (of the means),
    ``standard_errors`` (of the means; None for one packing), ``values`` (every packing's value
    of every property, in seed order), ``seed`` (the case seed), ``seeds`` (the packings),
    ``results`` (per test: ``key``, ``success``, ``reason``, ``macro``, ``run_dir``,
    ``wall_time``, ``cached``; with several packings the ensemble's, and every packing's entry
    with its ``seed`` under ``replicates``), ``success``, ``reason``, ``run_dir``,
    ``wall_time``, ``timestamp``, ``cached``, ``notes``, ``level`` and the pair's
    ``micro_name``/``micro_value``/``R``/``macro_name``/``macro_value``/``target``/``error``.
    Paths (``run_dir``) are relative to the run directory when they lie inside it.
``record.csv``
    The same lines flattened to fixed columns (regenerated from ``record.jsonl`` on resume).
``calibration.json``
    Summary, rewritten atomically after every evaluation (provisional) and at the end.

Resume. Evaluations are keyed by a stable hash of the micro-properties (rounded to 12
significant digits), the tests requested and the packings' seeds (:func:`evaluation_key`,
:func:`seed_key`); every test result on every packing is also keyed on its own, so a test already
run at the same micro-properties on the same packing is never run twice. With ``resume=True``
the calibration replays from the start: an evaluation whose (``eval``, ``key``) is in the record
is taken from it, whether it succeeded or failed (a resumed run takes the decisions the killed
one took); otherwise each requested test is looked up in the cache and only the missing ones go
to the lab. A failed test is never served from the per-test cache (another evaluation at the
same micro-properties runs it again). A truncated or corrupt last line (a kill in the middle of
a write) is dropped with a warning and the files are rewritten without it.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import math
import os
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = [
    "CSV_FIELDS",
    "MICRO_YAML",
    "RECORD_CSV",
    "RECORD_JSONL",
    "SUMMARY_JSON",
    "CalibrationRecord",
    "RecordError",
    "evaluation_key",
    "read_record",
    "round_sig",
    "seed_key",
    "write_json_atomic",
]

logger = logging.getLogger("fjcal.calibrate")

RECORD_JSONL = "record.jsonl"
RECORD_CSV = "record.csv"
SUMMARY_JSON = "calibration.json"
MICRO_YAML = "micro.yaml"

_MICRO_COLUMNS = ("emod", "kratio", "ten", "coh", "fa", "fric", "strength_cov")
_MACRO_COLUMNS = ("E", "nu", "sigma_t", "sigma_c", "ratio", "phi", "m_i", "sigma_ci", "sigma_cd")
_ERROR_COLUMNS = ("E", "nu", "sigma_t", "sigma_c", "ratio", "phi")
CSV_FIELDS: tuple[str, ...] = (
    "eval",
    "pass",
    "stage",
    "pair",
    "iteration",
    "tests",
    "cached",
    "success",
    "reason",
    "micro_name",
    "micro_value",
    "R",
    "macro_name",
    "macro_value",
    "target",
    "error",
    *(f"micro.{k}" for k in _MICRO_COLUMNS),
    *(f"macro.{k}" for k in _MACRO_COLUMNS),
    *(f"error.{k}" for k in _ERROR_COLUMNS),
    "run_dir",
    "wall_time",
    "timestamp",
    "key",
    "level",
    "seeds",
    *(f"se.{k}" for k in _ERROR_COLUMNS),
)
"""Columns of ``record.csv`` (fixed, so the file can be appended to)."""


class RecordError(ValueError):
    """A run directory that cannot be used (existing record without resume, unreadable file)."""


def round_sig(value: object, digits: int = 12) -> object:
    """``value`` as a canonical text with ``digits`` significant digits (numbers only).

    Integers and non-numbers are returned unchanged; ``-0.0`` becomes ``0``.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return value
    if isinstance(value, int):
        return value
    if value == 0.0:
        return "0"
    if not math.isfinite(value):
        return repr(value)
    return f"{value:.{digits - 1}e}"


def seed_key(seeds: Sequence[int]) -> int | list[int]:
    """The seed part of an evaluation key: the seed of one packing, the list of several (so the
    key of a one-packing evaluation is the key it always had)."""
    return int(seeds[0]) if len(seeds) == 1 else [int(s) for s in seeds]


def evaluation_key(
    micro: Mapping[str, Any], tests: Iterable[str], seed: int | Sequence[int] | None = None
) -> str:
    """Stable hash of (micro-properties to 12 significant digits, tests requested, seed or
    seeds).

    The order of ``tests`` does not matter. Returns 20 hex digits of a SHA-256.
    """
    payload = {
        "micro": {k: round_sig(micro[k]) for k in sorted(micro)},
        "tests": sorted(set(tests)),
        "seed": seed,
    }
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:20]


def read_record(path: str | Path) -> list[dict[str, Any]]:
    """Read ``record.jsonl``; a truncated or corrupt line is skipped with a warning.

    Returns
    -------
    list of dict
        The valid lines in file order (empty if the file does not exist).
    """
    file = Path(path)
    if not file.exists():
        return []
    entries: list[dict[str, Any]] = []
    raw = file.read_bytes().split(b"\n")
    for number, line in enumerate(raw, start=1):
        if not line.strip():
            continue
        last = all(not rest.strip() for rest in raw[number:])
        try:
            entry = json.loads(line.decode("utf-8"))
            if not isinstance(entry, dict) or "eval" not in entry or "key" not in entry:
                raise ValueError("not a record line (no 'eval'/'key')")
        except (UnicodeDecodeError, ValueError) as exc:
            where = "truncated last line" if last else "corrupt line"
            logger.warning("%s: %s %d ignored (%s)", file, where, number, exc)
            continue
        entries.append(entry)
    return entries


def _fsync_write(path: Path, text: str, mode: str) -> None:
    with path.open(mode, encoding="utf-8", newline="") as stream:
        stream.write(text)
        stream.flush()
        os.fsync(stream.fileno())


def write_json_atomic(path: str | Path, data: Mapping[str, Any]) -> Path:
    """Write ``data`` as indented JSON through a temporary file, fsync and rename."""
    file = Path(path)
    tmp = file.with_name(file.name + ".tmp")
    _fsync_write(tmp, json.dumps(data, indent=2, sort_keys=False, default=str) + "\n", "w")
    tmp.replace(file)
    return file


def _flat(entry: Mapping[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {k: entry.get(k, "") for k in CSV_FIELDS if "." not in k}
    row["tests"] = " ".join(entry.get("tests", ()))
    row["seeds"] = " ".join(str(sd) for sd in entry.get("seeds", ()))
    ses = entry.get("standard_errors") or {}
    for col in _ERROR_COLUMNS:
        row[f"se.{col}"] = ses.get(col)
    for group, cols in (
        ("micro", _MICRO_COLUMNS),
        ("macro", _MACRO_COLUMNS),
        ("errors", _ERROR_COLUMNS),
    ):
        values = entry.get(group) or {}
        prefix = "error" if group == "errors" else group
        for col in cols:
            v = values.get(col, "")
            row[f"{prefix}.{col}"] = "" if v is None else v
    return {k: ("" if v is None else v) for k, v in row.items()}


def _csv_text(entries: Iterable[Mapping[str, Any]], *, header: bool) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(CSV_FIELDS), lineterminator="\n")
    if header:
        writer.writeheader()
    for entry in entries:
        writer.writerow(_flat(entry))
    return buf.getvalue()


class CalibrationRecord:
    """The record files of one calibration run and the evaluation cache built from them.

    Parameters
    ----------
    run_dir
        Run directory (created if missing when ``write``).
    resume
        Read an existing record and serve its evaluations from the cache. Without it an
        existing non-empty ``record.jsonl`` is an error (nothing is overwritten).
    write
        Write files (False on non-root MPI ranks: the cache is kept in memory only).
    name
        File stem: ``record`` (``record.jsonl``, ``record.csv``); the held-out verification
        keeps its evaluation in ``verification.jsonl``/``.csv``.

    Raises
    ------
    RecordError
        If ``record.jsonl`` exists and is not empty while ``resume`` is False.
    """

    def __init__(
        self,
        run_dir: str | Path,
        *,
        resume: bool = False,
        write: bool = True,
        name: str = "record",
    ) -> None:
        self.run_dir = Path(run_dir)
        self.write = write
        self.path = self.run_dir / f"{name}.jsonl"
        self.csv_path = self.run_dir / f"{name}.csv"
        self.entries: list[dict[str, Any]] = []
        self._by_eval: dict[tuple[int, str], dict[str, Any]] = {}
        self._tests: dict[str, dict[str, Any]] = {}
        if write:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        if resume:
            self.entries = read_record(self.path)
            for entry in self.entries:
                self._index(entry)
            if write:
                self._rewrite_if_needed()
            logger.info("resuming from %s: %d recorded evaluations", self.path, len(self.entries))
        elif self.path.exists() and self.path.stat().st_size > 0:
            raise RecordError(
                f"{self.path}: a calibration record already exists; resume it (resume=True, "
                "--resume) or choose another output directory"
            )
        elif write:
            _fsync_write(self.path, "", "w")
            _fsync_write(self.csv_path, _csv_text((), header=True), "w")

    def _index(self, entry: dict[str, Any]) -> None:
        self._by_eval[(int(entry["eval"]), str(entry["key"]))] = entry
        for result in (entry.get("results") or {}).values():
            if not isinstance(result, dict):
                continue
            for one in result.get("replicates") or (result,):  # every packing's own entry
                if isinstance(one, dict) and one.get("success") and one.get("key"):
                    self._tests[str(one["key"])] = {k: v for k, v in one.items() if k != "seed"}

    def _rewrite_if_needed(self) -> None:
        """Rewrite both files from the valid entries when the files are not clean."""
        text = "".join(json.dumps(e, default=str) + "\n" for e in self.entries)
        current = (
            self.path.read_text(encoding="utf-8", errors="replace") if self.path.exists() else None
        )
        if current != text:
            tmp = self.path.with_name(self.path.name + ".tmp")
            _fsync_write(tmp, text, "w")
            tmp.replace(self.path)
        tmp = self.csv_path.with_name(self.csv_path.name + ".tmp")
        _fsync_write(tmp, _csv_text(self.entries, header=True), "w")
        tmp.replace(self.csv_path)

    def replay(self, index: int, key: str) -> dict[str, Any] | None:
        """The recorded line (successful or failed) of evaluation ``index`` with ``key``."""
        return self._by_eval.get((index, key))

    def cached_test(self, key: str) -> dict[str, Any] | None:
        """A successful recorded test result with this per-test ``key``, if any."""
        return self._tests.get(key)

    def append(self, entry: dict[str, Any]) -> None:
        """Add one evaluation line (JSON lines and CSV, flushed and fsync-ed)."""
        self.entries.append(entry)
        self._index(entry)
        if not self.write:
            return
        _fsync_write(self.path, json.dumps(entry, default=str) + "\n", "a")
        _fsync_write(self.csv_path, _csv_text((entry,), header=False), "a")

    def write_summary(self, summary: Mapping[str, Any]) -> Path | None:
        """Write ``calibration.json`` atomically (no-op when not writing)."""
        if not self.write:
            return None
        return write_json_atomic(self.run_dir / SUMMARY_JSON, summary)
