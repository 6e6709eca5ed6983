"""Where a lab test's steps and seconds go: servo phase, speed ramp, loading to peak, post-peak,
and the time spent between the runs of the deck (samples, deck commands, set-up).

Runs the UCS, the direct tension test and the triaxial stages of a case (default
``inputs/rewan.yaml`` at its resolution and rate; the stages at the confining stresses a
calibration uses, 0 .. ``sigma3_max_ratio`` x the target sigma_c) on one core with the deck
parameter ``timing = 1``, and splits every test by the steps in its ``status.yaml`` and the
loop time of every ``run`` in its log:

* *servo*: UCS seating / triaxial confinement (tension: the free relaxation), steps 0 ..
  ``load_step0``;
* *ramp*: the loading-speed ramp, ``ramp_steps`` from ``load_step0``;
* *to peak*: the rest of the loading up to ``peak_step``;
* *post-peak*: ``peak_step`` .. the end (the stop rule);
* *between runs*: the test's wall time less the loop time of its runs (deck commands,
  the sample of every chunk, the set-up of every ``run``, start-up and final dumps), given per
  chunk of ``sample_every`` steps.

Printed, never asserted: a benchmark. A test already finished in OUT with the same inputs is
read back, not rerun. Wall times on a shared machine are not figures to quote; step counts
and shares of one run are::

    python bench/step_budget.py --out runs/budget [--tests ucs,tension,triaxial]
        [--specimen DIR] [--stages 0,4] [--set loading.KEY=VALUE] [--param KEY=VALUE]

``--stages`` picks stages by index (default all); ``--set`` overrides a loading key,
``--param`` passes a deck parameter (e.g. ``confine_rate=...``) to every test that takes it.
Writes ``OUT/budget.json``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjcal.config import Case, Loading, load_case

log = logging.getLogger("bench.budget")

PHASES = ("servo", "ramp", "to_peak", "post_peak")
_LOOP_RE = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps")


@dataclass(frozen=True)
class RunLog:
    """The ``run`` commands of a deck log: steps and loop time of each, in order."""

    steps: tuple[int, ...]
    loop: tuple[float, ...]

    @property
    def end_steps(self) -> list[int]:
        """The step counter after every run (the deck starts at step 0)."""
        out, total = [], 0
        for n in self.steps:
            total += n
            out.append(total)
        return out


def read_runs(log_file: Path) -> RunLog:
    """Steps and loop time of every ``run`` in a LAMMPS log."""
    steps, loop = [], []
    for line in log_file.read_text(encoding="utf-8", errors="replace").splitlines():
        m = _LOOP_RE.match(line)
        if m:
            loop.append(float(m.group(1)))
            steps.append(int(m.group(3)))
    return RunLog(tuple(steps), tuple(loop))


def phase_bounds(status: Mapping[str, Any], ramp_steps: int) -> dict[str, tuple[int, int]]:
    """Step intervals [a, b) of the phases of one test from its ``status.yaml``."""
    end = int(status["step"])
    load0 = int(status.get("load_step0", -1))
    if load0 < 0:  # ended in the servo phase
        return {
            "servo": (0, end),
            "ramp": (end, end),
            "to_peak": (end, end),
            "post_peak": (end, end),
        }
    peak = int(status.get("peak_step", end))
    ramp_end = min(load0 + ramp_steps, end)
    peak = min(max(peak, load0), end)
    return {
        "servo": (0, load0),
        "ramp": (load0, ramp_end),
        "to_peak": (ramp_end, max(peak, ramp_end)),
        "post_peak": (max(peak, ramp_end), end),
    }


def split_runs(runs: RunLog, bounds: Mapping[str, tuple[int, int]]) -> dict[str, dict[str, float]]:
    """Steps, loop seconds and runs per phase (a run straddling a boundary is split by steps)."""
    out = {name: {"steps": 0.0, "loop": 0.0, "runs": 0.0} for name in bounds}
    start = 0
    for n, t, end in zip(runs.steps, runs.loop, runs.end_steps, strict=True):
        for name, (a, b) in bounds.items():
            lo, hi = max(a, start), min(b, end)
            if n > 0 and hi > lo:
                share = (hi - lo) / n
                out[name]["steps"] += hi - lo
                out[name]["loop"] += t * share
                out[name]["runs"] += share
        start = end
    return out


def budget(result: Any, context: Mapping[str, Any], status: Mapping[str, Any]) -> dict[str, Any]:
    """The budget of one finished test (see the module docstring)."""
    run_dir = Path(result.run_dir)
    runs = read_runs(run_dir / "log.lammps")
    bounds = phase_bounds(status, int(context.get("ramp_steps", 0)))
    phases = split_runs(runs, bounds)
    loop = sum(runs.loop)
    chunks = sum(1 for n in runs.steps if n > 0)
    between = result.wall_time - loop
    return {
        "test": result.test,
        "sigma3": getattr(result, "sigma3", None),
        "success": result.success,
        "status": result.status,
        "steps": int(status["step"]),
        "wall": result.wall_time,
        "loop": loop,
        "between": between,
        "chunks": chunks,
        "between_per_chunk": between / chunks if chunks else math.nan,
        "loop_per_step": loop / max(sum(runs.steps), 1),
        "phases": phases,
        "peak": float(status.get("peak", math.nan)),
        "peak_strain": float(status.get("peak_strain", math.nan)),
    }


def _loading_with(loading: Loading, sets: Sequence[str]) -> Loading:
    names = {f.name: f for f in fields(Loading)}
    changes: dict[str, Any] = {}
    for item in sets:
        key, _, value = item.partition("=")
        key = key.removeprefix("loading.")
        if key not in names:
            raise SystemExit(f"--set {item}: unknown loading key (allowed: {', '.join(names)})")
        changes[key] = type(getattr(loading, key))(float(value))
    return replace(loading, **changes)


def _params(items: Sequence[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items:
        key, _, value = item.partition("=")
        try:
            out[key] = int(value)
        except ValueError:
            out[key] = float(value)
    return out


def _accepts(test: str, params: Mapping[str, Any]) -> dict[str, Any]:
    from fjcal.lab import TESTS

    known = {f.name for f in fields(TESTS[test].params)}
    return {k: v for k, v in params.items() if k in known}


def run_or_read(
    kind: str,
    spec: Any,
    case: Case,
    loading: Loading,
    out: Path,
    params: Mapping[str, Any],
    sigma3: float | None = None,
) -> Any:
    """One test with the timer breakdown (read back if it finished here with the same inputs)."""
    from fjcal.lab import run_tension, run_triaxial_stage, run_ucs
    from fjcal.lab.results import read_result

    done, kept = out / "result.json", out / "params.json"
    if done.is_file() and kept.is_file():
        old = read_result(done)
        same = json.loads(kept.read_text(encoding="utf-8")) == dict(params)
        if same and old.micro == case.micro and old.loading == loading and old.success:
            log.info("reading back %s", out)
            return old
    p = {**_accepts(kind, params), "timing": 1}
    start = time.perf_counter()
    if kind == "ucs":
        result = run_ucs(spec, case.micro, loading, out, seed=case.seed, **p)
    elif kind == "tension":
        result = run_tension(spec, case.micro, loading, out, seed=case.seed, **p)
    else:
        result = run_triaxial_stage(
            spec, case.micro, loading, float(sigma3), out, seed=case.seed, **p
        )
    (out / "params.json").write_text(json.dumps(dict(params)))
    log.info("%s in %s: %.1f s", kind, out, time.perf_counter() - start)
    return result


def table(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """The budget as text: steps and loop seconds per phase, between-run time."""
    head = (
        f"{'test':>16s} {'steps':>9s} | "
        + " | ".join(f"{p:>16s}" for p in PHASES)
        + f" | {'between runs':>22s} | {'wall s':>7s}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        name = r["test"] + (f" {r['sigma3'] / 1e6:.2f}" if r.get("sigma3") is not None else "")
        cells = []
        for p in PHASES:
            ph = r["phases"][p]
            share = ph["steps"] / max(r["steps"], 1)
            cells.append(f"{ph['steps'] / 1e3:8.0f}k {100 * share:5.1f}%")
        between = f"{r['between']:7.1f} s {1e3 * r['between_per_chunk']:6.2f} ms/ch"
        lines.append(
            f"{name:>16s} {r['steps']:9d} | "
            + " | ".join(f"{c:>16s}" for c in cells)
            + f" | {between:>22s} | {r['wall']:7.1f}"
        )
    lines.append(
        "(steps per phase and share of the test's steps; between runs: wall time "
        "less LAMMPS loop time, total and per chunk of sample_every steps)"
    )
    lines.append("loop time shares per phase:")
    for r in rows:
        name = r["test"] + (f" {r['sigma3'] / 1e6:.2f}" if r.get("sigma3") is not None else "")
        parts = [f"{p} {100 * r['phases'][p]['loop'] / r['wall']:5.1f}%" for p in PHASES]
        lines.append(
            f"  {name:>16s}: "
            + ", ".join(parts)
            + f", between runs {100 * r['between'] / r['wall']:5.1f}%  "
            f"({1e6 * r['loop_per_step']:.1f} us/step in the loop)"
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=Path, default=ROOT / "inputs" / "rewan.yaml")
    p.add_argument("--specimen", type=Path, help="specimen directory (default: pack into OUT)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--tests", default="ucs,tension,triaxial")
    p.add_argument("--stages", default="", help="comma-separated stage indices (default: all)")
    p.add_argument("--set", action="append", default=[], metavar="loading.KEY=VALUE")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("-v", "--verbose", action="store_true")
    args = p.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )

    from fjcal.lab import triaxial_sigma3
    from fjcal.lab.run import read_status
    from fjcal.specimen import load_specimen, pack

    case = load_case(args.case)
    loading = _loading_with(case.loading, args.set)
    params = _params(args.param)
    if args.specimen is not None:
        spec = load_specimen(args.specimen)
    elif (args.out / "specimen" / "specimen.json").is_file():
        spec = load_specimen(args.out / "specimen")
    else:
        spec = pack(case.packing, args.out / "specimen", seed=case.seed, micro=case.micro)
    tests = [t.strip() for t in args.tests.split(",") if t.strip()]
    s3 = triaxial_sigma3(case.targets.effective()["sigma_c"], loading)
    picked = [int(k) for k in args.stages.split(",") if k.strip()] or list(range(len(s3)))

    from fjcal.lab import deck_context

    rows = []
    jobs: list[tuple[str, float | None, Path]] = []
    for t in tests:
        if t == "triaxial":
            jobs += [("triaxial", s3[k], args.out / f"stage{k:02d}") for k in picked]
        else:
            jobs.append((t, None, args.out / t))
    for kind, sigma3, out in jobs:
        result = run_or_read(kind, spec, case, loading, out, params, sigma3)
        extra = {"sigma3": sigma3} if sigma3 is not None else {}
        ctx = deck_context(kind, spec, case.micro, loading, out, **extra, **_accepts(kind, params))
        rows.append(budget(result, ctx, read_status(out / "status.yaml")))
        rows[-1]["macro"] = (
            {k: v for k, v in result.macro().items() if isinstance(v, (int, float))}
            if result.success
            else {}
        )
        (args.out / "budget.json").write_text(json.dumps(rows, indent=1, default=str))
    print(
        f"case {case.name}: {spec.n_particles} discs, {spec.n_joints} joints, step_strain "
        f"{loading.step_strain:.3g}, timestep_factor {loading.timestep_factor:g}, "
        f"sample_every {loading.sample_every}, load {os.getloadavg()[0]:.1f}"
    )
    print("\n".join(table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
