"""Progress of a running lab deck: a watcher thread that tails ``timeseries.csv``.

A deck loops inside LAMMPS for minutes (a UCS test at R = 20 and the paper's rate takes
80-120 s, a triaxial stage up to 15 min) and appends one row to ``timeseries.csv`` per sample as
it runs. :class:`ProgressWatcher` reads the rows added since its last look every
``Progress.interval`` seconds in a daemon thread (LAMMPS runs in C with the GIL released, so
the thread costs the run nothing but those reads) and logs one line: axial strain reached and
expected, stress, its peak so far, cracks, the rate and an ETA. Nothing runs on LAMMPS's hot
path, and nothing at all unless the caller asks (``progress=Progress(...)``: ``fjcal test``
does; a calibration, whose tests run side by side, does not).

The expected strain at the peak comes from the targets when the caller gives them
(:func:`expected_peak_strain`), else the ETA is to the strain limit ``loading.max_strain``, a
bound.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["Progress", "ProgressWatcher", "expected_peak_strain"]

log = logging.getLogger("fjcal.progress")


@dataclass(frozen=True)
class Progress:
    """What a test's progress lines need.

    Attributes
    ----------
    interval
        Seconds between progress lines (> 0).
    targets
        :class:`fjcal.config.Targets` for the expected strain at the peak (None: unknown).
    """

    interval: float = 15.0
    targets: Any = None


def expected_peak_strain(test: str, targets: Any, sigma3: float = 0.0) -> float:
    """A linear-elastic estimate of the axial strain at the peak, from the targets.

    UCS: ``sigma_c / E``; tension: ``sigma_t / E``; a triaxial stage: the Mohr-Coulomb peak
    ``sigma_c + sigma3 (1 + sin phi)/(1 - sin phi)`` over E (sigma3 itself strains nothing
    axially once seated). NaN without targets. Only the ETA of the progress lines uses it.
    """
    if targets is None:
        return math.nan
    t = targets.effective()
    if test == "tension":
        return t["sigma_t"] / t["E"]
    if test == "triaxial" and sigma3 > 0.0:
        s = math.sin(math.radians(t["phi"]))
        return (t["sigma_c"] + sigma3 * (1.0 + s) / (1.0 - s) - sigma3) / t["E"]
    return t["sigma_c"] / t["E"]


def _eng(value: float) -> str:
    return "nan" if not math.isfinite(value) else f"{value:.4g}"


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds) or seconds < 0:
        return "?"
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.1f} h"


class ProgressWatcher:
    """Logs the progress of one deck run every ``interval`` seconds while it runs.

    Parameters
    ----------
    series
        The deck's ``timeseries.csv`` (it need not exist yet).
    label
        What runs, e.g. ``"ucs"`` or ``"triaxial sigma3 = 2e+06 Pa"`` (starts every line).
    interval
        Seconds between lines.
    expected
        Expected axial strain at the peak (NaN: unknown).
    max_strain
        The deck's strain limit (``loading.max_strain``).
    drop
        The deck's stop rule: the fraction of the peak stress lost before it stops.
    """

    def __init__(
        self,
        series: Path,
        *,
        label: str,
        interval: float,
        expected: float,
        max_strain: float,
        drop: float,
    ) -> None:
        self.series = Path(series)
        self.label = label
        self.interval = float(interval)
        self.expected = float(expected)
        self.max_strain = float(max_strain)
        self.drop = float(drop)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._offset = 0
        self._names: list[str] = []
        self._last: dict[str, float] = {}
        self._peak = -math.inf
        self._peak_strain = math.nan
        self._polls: list[tuple[float, float, float]] = []  # (time, strain, drop) per poll
        self._start = time.monotonic()
        self.lines = 0

    # ------------------------------------------------------------------ reading

    def poll(self) -> bool:
        """Read the rows added since the last poll; True when there is a sample."""
        try:
            with self.series.open("rb") as stream:
                stream.seek(self._offset)
                chunk = stream.read()
        except OSError:
            return False
        end = chunk.rfind(b"\n")
        if end < 0:
            return bool(self._last)
        self._offset += end + 1
        for line in chunk[: end + 1].decode("utf-8", "replace").splitlines():
            fields = [f.strip() for f in line.split(",")]
            if not self._names:
                self._names = fields
                continue
            if len(fields) != len(self._names):
                continue
            try:
                row = {n: float(v) for n, v in zip(self._names, fields, strict=True)}
            except ValueError:
                continue
            self._take(row)
        if self._last:
            self._polls = [
                *self._polls[-1:],
                (time.monotonic(), self._last["_strain"], self._drop_now()),
            ]
        return bool(self._last)

    def _drop_now(self) -> float:
        stress = self._last.get("_stress", math.nan) if self._last else math.nan
        return (self._peak - stress) / self._peak if self._peak > 0 else 0.0

    def _take(self, row: dict[str, float]) -> None:
        stress = row.get("deviator_stress", row.get("axial_stress", math.nan))
        strain = row.get("axial_strain", math.nan)
        if math.isfinite(stress) and stress > self._peak:
            self._peak, self._peak_strain = stress, strain
        self._last = {**row, "_stress": stress, "_strain": strain}

    # ------------------------------------------------------------------ reporting

    def line(self) -> str:
        """The progress line for what has been read so far."""
        if not self._last:
            return (
                f"{self.label}: setting up and seating (servo), "
                f"{_duration(time.monotonic() - self._start)} so far"
            )
        row = self._last
        strain, stress = row["_strain"], row["_stress"]
        elapsed = time.monotonic() - self._start
        expected = (
            f"expected peak near {_eng(self.expected)} from the targets"
            if math.isfinite(self.expected)
            else f"limit {_eng(self.max_strain)}"
        )
        text = (
            f"{self.label}: step {row.get('step', math.nan):.0f}, axial strain "
            f"{_eng(strain)} ({expected}), stress {_eng(stress)} Pa (peak so far "
            f"{_eng(self._peak)} Pa at {_eng(self._peak_strain)}), cracks "
            f"{row.get('cracks_tensile', 0):.0f} tensile + {row.get('cracks_shear', 0):.0f} "
            f"shear"
        )
        drop = self._drop_now()
        rate = drop_rate = math.nan
        if len(self._polls) == 2:  # rates between the last two looks
            (t0, e0, d0), (t1, e1, d1) = self._polls
            if t1 > t0:
                rate, drop_rate = (e1 - e0) / (t1 - t0), (d1 - d0) / (t1 - t0)
        if drop > 0.02:  # past the peak: the stop rule is the goal
            text += f", {drop:.0%} below the peak (stops at {self.drop:.0%})"
            if drop_rate > 0 and drop < self.drop:
                text += f", ETA {_duration((self.drop - drop) / drop_rate)}"
        elif rate > 0:
            if math.isfinite(self.expected) and strain < self.expected:
                text += f", ETA {_duration((self.expected - strain) / rate)} to the expected peak"
            else:
                text += (
                    f", at most {_duration((self.max_strain - strain) / rate)} to the strain limit"
                )
        return f"{text}; {_duration(elapsed)} so far"

    def _loop(self) -> None:
        while not self._stop.wait(self.interval):
            try:
                self.poll()
                log.info("%s", self.line())
                self.lines += 1
            except Exception:  # progress is a courtesy: never disturb the run
                log.debug("progress of %s failed", self.series, exc_info=True)
                return

    def __enter__(self) -> ProgressWatcher:
        self._start = time.monotonic()
        self._thread = threading.Thread(target=self._loop, name="fjcal-progress", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
