"""One UCS test at the paper's resolution and rate: wall time, steps, LAMMPS timer breakdown.

The specimen of the case (default ``inputs/rewan.yaml``: R = 20, about 900 discs and 2,270 flat
joints) is packed once into a cache folder and reused. The UCS runs in this process on one
core, exactly as ``fjcal.lab.run_ucs`` runs it in a calibration, with the deck parameter
``timing = 1`` so that every run of the deck writes LAMMPS's timer breakdown to its log; the
breakdowns are summed over the whole test. Printed, never asserted: this is a benchmark.

    python bench/bench_ucs.py                  # one UCS at the case's rate (paper: 1.1e-8)
    python bench/bench_ucs.py --rate-check     # + UCS and direct tension at half that rate:
                                               #   change of E, nu, sigma_c and sigma_t
    python bench/bench_ucs.py --rate-check --rate-samples 3   # means of 3 runs per rate
    python bench/bench_ucs.py --factors 0.2,0.4,0.6,0.8   # UCS at several timestep factors

Options: --case FILE, --cache DIR (default: $FJCAL_BENCH_CACHE or ~/.cache/fjcal-bench),
--step-strain X, --timestep-factor F and --fast-factor K (override the case's loading; K = 4:
the fast start of loading.fast_factor), --fresh (repack),
--no-timing (no breakdown: the runs exactly as a calibration runs them), -v (progress).
Needs the FLATJOINT plugin (FJCAL_PLUGIN or an installed build).

The paper (Tsang et al. 2023, Sect. 5.3) reports "a typical runtime of 8 min per iteration" of
the calibration on an Intel i7-4770K at R = 20 and the quasi-static rate; one iteration runs
several lab tests (a UCS, a direct tension test or a triaxial series, depending on the
micro-macro pair). The ratio printed is one UCS here over those 8 minutes.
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
from dataclasses import dataclass, replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import contextlib

from fjcal.config import Case, Loading, load_case
from fjcal.lab import TensionResult, UCSResult, run_tension, run_ucs
from fjcal.specimen import Specimen, load_specimen, pack

log = logging.getLogger("bench.ucs")

PAPER_ITERATION = 8.0 * 60.0  # s, "a typical runtime of 8 min per iteration" (Sect. 5.3)
SECTIONS = ("Pair", "Bond", "Neigh", "Comm", "Output", "Modify", "Other")
RATE_TOLERANCE = 0.02  # halving the rate must change E, nu, sigma_c, sigma_t by less than this

_LOOP_RE = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps")
_SECTION_RE = re.compile(r"^(" + "|".join(SECTIONS) + r")\s*\|")


@dataclass(frozen=True)
class Timing:
    """LAMMPS's timer breakdown summed over every run of a deck log.

    Attributes
    ----------
    loop
        Sum of the runs' loop times, s.
    steps
        Steps in those runs.
    runs
        Runs counted.
    sections
        Section -> seconds (average over ranks), for the runs that printed a breakdown.
    """

    loop: float
    steps: int
    runs: int
    sections: Mapping[str, float]


def read_timing(log_file: Path) -> Timing:
    """Sum the ``Loop time`` lines and the timer breakdown tables of a LAMMPS log."""
    loop, steps, runs = 0.0, 0, 0
    sections = dict.fromkeys(SECTIONS, 0.0)
    for line in log_file.read_text(encoding="utf-8", errors="replace").splitlines():
        m = _LOOP_RE.match(line)
        if m:
            loop += float(m.group(1))
            steps += int(m.group(3))
            runs += 1
            continue
        m = _SECTION_RE.match(line)
        if m:
            # "Section | min time | avg time | max time | ..." (Other: avg only, same column)
            with contextlib.suppress(ValueError):
                sections[m.group(1)] += float(line.split("|")[2])
    return Timing(loop=loop, steps=steps, runs=runs, sections=sections)


def cached_specimen(case: Case, cache: Path, fresh: bool) -> Specimen:
    """The case's specimen, packed once into ``cache`` (repacked if the packing changed)."""
    folder = cache / f"specimen-{case.name}-{case.seed}"
    info = folder / "specimen.json"
    if info.is_file() and not fresh:
        stored = json.loads(info.read_text(encoding="utf-8")).get("packing", {})
        if stored == json.loads(json.dumps(case.packing.to_dict())):
            log.info("specimen from the cache: %s", folder)
            return load_specimen(folder)
        log.info("cached specimen in %s has another packing: repacking", folder)
    start = time.perf_counter()
    spec = pack(case.packing, folder, seed=case.seed, micro=case.micro)
    log.info(
        "packed %d discs, %d joints in %.1f s",
        spec.n_particles,
        spec.n_joints,
        time.perf_counter() - start,
    )
    return spec


@dataclass(frozen=True)
class Run:
    """A lab-test result and the CPU time (s) this process spent on it."""

    result: UCSResult | TensionResult
    cpu: float


def run_one(
    test: str, spec: Specimen, case: Case, loading: Loading, run_dir: Path, timing: bool = True
) -> Run:
    """One lab test (with the timer breakdown of every run in its log if ``timing``)."""
    runner = run_ucs if test == "ucs" else run_tension
    cpu0 = time.process_time()
    result = runner(spec, case.micro, loading, run_dir, timing=int(timing))
    cpu = time.process_time() - cpu0
    if not result.success:
        log.warning("%s in %s failed: %s", test, run_dir, result.reason)
    return Run(result=result, cpu=cpu)


def timing_report(run: Run) -> list[str]:
    """Lines: wall and CPU time, steps, time per step, timer shares, the paper comparison."""
    result = run.result
    t = read_timing(Path(result.run_dir) / "log.lammps")
    timed = t.runs > 0 and sum(t.sections.values()) > 0.0
    wall = result.wall_time
    steps = max(result.steps, 1)
    total = sum(t.sections.values()) or math.nan
    lines = [
        f"{result.test}: {'ok' if result.success else 'FAILED: ' + result.reason}",
        (
            f"  wall time        {wall:9.1f} s   ({wall / 60.0:.2f} min; CPU time of this process "
            f"{run.cpu:.1f} s)"
        ),
        (
            f"  steps            {result.steps:9d}   (dt = {result.dt:.4g} s = "
            f"{result.dt / result.t_crit:.3g} t_crit)"
        ),
        (
            f"  per step         {1e3 * wall / steps:9.4f} ms (wall) / "
            f"{1e3 * t.loop / max(t.steps, 1):.4f} ms (LAMMPS loop)"
        ),
        (
            f"  between runs     {wall - t.loop:9.1f} s   ({t.runs} runs: deck commands, samples, "
            f"set-up and final dumps)"
        ),
        "  timer breakdown (sum over the runs):" if timed else "  (no timer breakdown)",
    ]
    for name in SECTIONS if timed else ():
        sec = t.sections[name]
        lines.append(
            f"    {name:7s} {sec:9.2f} s  {100.0 * sec / total:5.1f} %  "
            f"{1e6 * sec / max(t.steps, 1):8.2f} us/step"
        )
    if result.test == "ucs":
        lines.append(
            f"  paper: 8 min per calibration iteration (several tests); this UCS = "
            f"{wall / PAPER_ITERATION:.3f} of it ({PAPER_ITERATION / wall:.1f} UCS "
            f"per 8 min)"
        )
    return lines


def _change(a: float, b: float) -> float:
    return abs(b - a) / abs(a) if a else math.nan


def _mean_sd(values: Sequence[float]) -> tuple[float, float]:
    n = len(values)
    mean = sum(values) / n
    sd = math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1)) if n > 1 else math.nan
    return mean, sd


def rate_report(base: Sequence[Run], half: Sequence[Run]) -> list[str]:
    """Lines: each macro-property at the rate and at half the rate (means over the samples,
    the runs at slightly different timestep factors), the relative change of the means."""
    n = max(len([r for r in base if r.result.test == "ucs"]), 1)
    lines = [
        (f"rate check (halved loading rate, {n} sample(s) per rate; target: every change < 2 %):")
    ]
    worst = 0.0
    for test, names in (("ucs", ("E", "nu", "sigma_c")), ("tension", ("sigma_t",))):
        a_runs = [r.result for r in base if r.result.test == test]
        b_runs = [r.result for r in half if r.result.test == test]
        if not a_runs or not b_runs:
            continue
        if not all(r.success for r in a_runs + b_runs):
            lines.append(f"  {test}: a run failed, no comparison")
            worst = math.inf
            continue
        for name in names:
            ma, sa = _mean_sd([float(getattr(r, name)) for r in a_runs])
            mb, sb = _mean_sd([float(getattr(r, name)) for r in b_runs])
            ch = _change(ma, mb)
            worst = max(worst, ch) if math.isfinite(ch) else math.inf
            spread = (
                f"   (sd {100.0 * sa / abs(ma):.2f} % / {100.0 * sb / abs(mb):.2f} %)"
                if len(a_runs) > 1
                else ""
            )
            lines.append(
                f"  {name:8s} {ma:12.5g} -> {mb:12.5g}   change {100.0 * ch:6.2f} %"
                f"{spread}   ({test}: step_strain {a_runs[0].loading.step_strain:.3g}"
                f" -> {b_runs[0].loading.step_strain:.3g})"
            )
    verdict = "converged" if worst < RATE_TOLERANCE else "NOT converged"
    lines.append(f"  largest change {100.0 * worst:.2f} %: the rate is {verdict} to 2 %")
    if n == 1:
        lines.append(
            "  (one run per rate: a run can take another failure path, which moves "
            "sigma_c by ~1-3 %; --rate-samples 3 compares means)"
        )
    return lines


def sample_factors(factor: float, n: int) -> list[float]:
    """``n`` timestep factors around ``factor`` (steps of 4 %), the perturbations that give
    independent samples of the same physics; ``factor`` itself first."""
    offsets = sorted(range(n), key=lambda k: abs(k - (n - 1) / 2))
    return [min(factor * (1.0 + 0.04 * (k - (n - 1) // 2)), 1.0) for k in offsets]


def factor_report(runs: Sequence[Run]) -> list[str]:
    """Lines: one UCS per timestep factor, its steps, time and macro-properties."""
    lines = [
        "timestep factors (UCS at the same physical rate):",
        "  factor      steps   wall s        E (Pa)       nu   sigma_c (Pa)",
    ]
    for r in (run.result for run in runs):
        lines.append(
            f"  {r.dt / r.t_crit:6.2f} {r.steps:10d} {r.wall_time:8.1f} "
            f"{r.E:13.5g} {r.nu:8.4f} {r.sigma_c:14.5g}"
            + ("" if r.success else f"   FAILED: {r.reason}")
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--case", type=Path, default=ROOT / "inputs" / "rewan.yaml")
    default_cache = os.environ.get("FJCAL_BENCH_CACHE", str(Path.home() / ".cache" / "fjcal-bench"))
    parser.add_argument("--cache", type=Path, default=Path(default_cache))
    parser.add_argument("--step-strain", type=float, default=None)
    parser.add_argument("--timestep-factor", type=float, default=None)
    parser.add_argument(
        "--fast-factor",
        type=int,
        default=None,
        help="loading.fast_factor: the fast start until the first cracks",
    )
    parser.add_argument(
        "--rate-check",
        action="store_true",
        help="also UCS and tension at the rate and at half the rate",
    )
    parser.add_argument(
        "--rate-samples",
        type=int,
        default=1,
        help="runs per rate for --rate-check, at timestep factors 4 %% apart",
    )
    parser.add_argument(
        "--factors", default="", help="comma-separated timestep factors: a UCS at each"
    )
    parser.add_argument("--fresh", action="store_true", help="repack the specimen")
    parser.add_argument(
        "--no-timing",
        action="store_true",
        help="no per-run timer breakdown (post no), as a calibration runs",
    )
    parser.add_argument("-v", "--verbose", action="store_true")
    args = parser.parse_args(argv)
    if args.rate_samples < 1:
        parser.error(f"--rate-samples {args.rate_samples}: must be >= 1")
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s: %(message)s",
    )

    from fjcal.session import has_plugin

    if not has_plugin():
        parser.error("the FLATJOINT plugin is not built (set FJCAL_PLUGIN)")
    case = load_case(args.case)
    loading = case.loading
    if args.step_strain is not None:
        loading = replace(loading, step_strain=args.step_strain)
    if args.timestep_factor is not None:
        loading = replace(loading, timestep_factor=args.timestep_factor)
    if args.fast_factor is not None:
        loading = replace(loading, fast_factor=args.fast_factor)
    spec = cached_specimen(case, args.cache, args.fresh)
    runs = args.cache / "runs"
    out: list[str] = [
        (
            f"case {case.name} ({args.case}): {spec.n_particles} discs, {spec.n_joints} joints, "
            f"step_strain {loading.step_strain:.3g}, timestep_factor {loading.timestep_factor:g}, "
            f"sample_every {loading.sample_every}, fast_factor {loading.fast_factor}"
        )
    ]

    timing = not args.no_timing
    ucs = run_one("ucs", spec, case, loading, runs / "ucs", timing)
    out += timing_report(ucs)
    if ucs.result.success:
        r = ucs.result
        out.append(f"  E = {r.E:.5g} Pa, nu = {r.nu:.4f}, sigma_c = {r.sigma_c:.5g} Pa")

    if args.rate_check:
        base: list[Run] = [ucs]
        halved: list[Run] = []
        for k, f in enumerate(sample_factors(loading.timestep_factor, args.rate_samples)):
            at = replace(loading, timestep_factor=f)
            half = replace(at, step_strain=0.5 * loading.step_strain)
            tag = "" if k == 0 else f"-factor-{f:g}"
            if k > 0:
                base.append(run_one("ucs", spec, case, at, runs / f"ucs{tag}", timing))
            base.append(run_one("tension", spec, case, at, runs / f"tension{tag}", timing))
            if k == 0:
                out += timing_report(base[-1])
            halved.append(run_one("ucs", spec, case, half, runs / f"ucs-half-rate{tag}", timing))
            halved.append(
                run_one("tension", spec, case, half, runs / f"tension-half-rate{tag}", timing)
            )
            out.append(
                f"half rate (factor {f:g}): UCS {halved[-2].result.wall_time:.1f} s, "
                f"tension {halved[-1].result.wall_time:.1f} s"
            )
        out += rate_report(base, halved)

    if args.factors:
        results = []
        for f in (float(v) for v in args.factors.split(",") if v.strip()):
            lf = replace(loading, timestep_factor=f)
            results.append(run_one("ucs", spec, case, lf, runs / f"ucs-factor-{f:g}", timing))
        out += factor_report(results)

    print("\n".join(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
