"""How the cost of a UCS test grows with the resolution R and the elements per joint N_r, and the
quasi-static step strain each R needs: figures to plan big runs.

Two tables, both from UCS tests of the case (default ``inputs/rewan.yaml``, Table 5
micro-properties) on one core:

* **cost**: for every R in ``--resolutions`` and N_r in ``--nr``, one specimen (packed once into
  OUT, seed = the case's) and one UCS at the case's rate (deck parameter ``timing = 1``): discs,
  joints, steps, LAMMPS loop time per step (wall, and CPU: times the "% CPU use" of every run)
  and per element-step, wall and CPU time of the test. ``--max-strain`` stops each run at that
  platen strain (status ``no_peak``): enough for the time per step when a full run is too dear;
  the steps of a full run are then those of the same R at N_r = 2 if it ran to its peak here.
* **quasi-static step strain**: for every R in ``--rate-resolutions``, UCS tests on
  ``--rate-seeds`` packings (seed = case seed + k) at the step strains ``--step-strains`` (per
  t_crit, Eq 4; default: the case's times 4, 2, 1 and 1/2), the mean and standard deviation of
  sigma_c (and E) over the packings at each, and the change of the mean when the step strain is
  halved (paired by packing). The quasi-static step strain of R is the largest whose halving
  changes sigma_c by less than ``--tolerance`` (default 2 %).

Under ``mpiexec -n K`` every test runs on all K ranks (one LAMMPS decomposed over them; the
cost rows say how many), for the speed-up of ``--ranks-per-test K``. Printed and written to
``OUT/cost.json`` (``cost-npK.json``) and ``OUT/rates.json``; a report, never asserted. A test
already finished in OUT with the same inputs is read back, not rerun. Wall times on a shared
machine are not figures to quote (give the load); steps and the ratios of one run are::

    python bench/cost_growth.py --out runs/cost --resolutions 10 20 40 --nr 1 2 4 \\
        [--max-strain 0.002] [--rate-resolutions 10 20] [--rate-seeds 3] [--skip-cost]
    mpiexec -n 2 python bench/cost_growth.py --out runs/cost --resolutions 40 --nr 2 \\
        --max-strain 0.002 --rate-resolutions              # the same runs on 2 ranks
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import statistics
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjcal.config import Case, Loading, load_case

log = logging.getLogger("bench.cost")

_LOOP_RE = re.compile(r"^Loop time of (\S+) on (\d+) procs for (\d+) steps")
_CPU_RE = re.compile(r"^(\S+)% CPU use with")


def loop_time(log_file: Path) -> tuple[float, float, int]:
    """Sums over the runs of a LAMMPS log: loop (wall) time, its CPU time (the loop time times
    the run's "% CPU use") and the steps."""
    total, cpu, steps, last = 0.0, 0.0, 0, 0.0
    for line in log_file.read_text(encoding="utf-8", errors="replace").splitlines():
        m = _LOOP_RE.match(line)
        if m:
            last = float(m.group(1))
            total += last
            steps += int(m.group(3))
            continue
        m = _CPU_RE.match(line)
        if m:
            cpu += last * float(m.group(1)) / 100.0
    return total, cpu, steps


def specimen(case: Case, out: Path, resolution: int, nr: int, seed: int) -> Any:
    """The case's specimen at ``resolution`` and ``nr`` with ``seed``, packed once into OUT (by
    rank 0 under MPI)."""
    from fjcal.parallel import barrier, is_root
    from fjcal.specimen import load_specimen, pack

    folder = out / "specimens" / f"r{resolution}_nr{nr}_s{seed}"
    packing = replace(case.packing, resolution=resolution, nr=nr)
    info = folder / "specimen.json"
    fresh = True
    if info.is_file():
        stored = json.loads(info.read_text(encoding="utf-8"))
        fresh = not (
            stored.get("packing") == json.loads(json.dumps(packing.to_dict()))
            and stored.get("seed") == seed
        )
    if fresh and is_root():
        start = time.perf_counter()
        spec = pack(packing, folder, seed=seed, micro=case.micro)
        log.info(
            "packed R = %d, N_r = %d, seed %d: %d discs in %.0f s",
            resolution,
            nr,
            seed,
            spec.n_particles,
            time.perf_counter() - start,
        )
    barrier()
    return load_specimen(folder)


def ucs(case: Case, spec: Any, loading: Loading, run_dir: Path, timing: int = 0) -> dict[str, Any]:
    """One UCS (read back when it finished in ``run_dir`` from the same inputs); ``timing = 1``
    writes LAMMPS's timer breakdown, with the CPU share of every run, to the log."""
    from fjcal.lab import run_ucs
    from fjcal.lab.results import read_result

    done = run_dir / "result.json"
    cpu = math.nan
    result = None
    if done.is_file():
        old = read_result(done)
        if old.micro == case.micro and old.loading == loading:
            result = old
            kept = run_dir / "cpu.json"
            if kept.is_file():
                cpu = json.loads(kept.read_text(encoding="utf-8"))["cpu"]
    if result is None:
        from fjcal.parallel import is_root

        c0 = time.process_time()
        result = run_ucs(spec, case.micro, loading, run_dir, seed=case.seed, timing=timing)
        cpu = time.process_time() - c0
        if is_root():
            (run_dir / "cpu.json").write_text(json.dumps({"cpu": cpu}))
    loop, loop_cpu, steps = loop_time(run_dir / "log.lammps")
    return {
        "status": result.status,
        "success": result.success,
        "steps": result.steps,
        "wall": result.wall_time,
        "cpu": cpu,
        "loop": loop,
        "loop_cpu": loop_cpu,
        "loop_steps": steps,
        "sigma_c": result.sigma_c,
        "E": result.E,
        "nu": result.nu,
        "peak_strain": result.peak_strain,
        "dt": result.dt,
    }


def cost_table(
    case: Case,
    out: Path,
    resolutions: Sequence[int],
    nrs: Sequence[int],
    max_strain: float | None,
    ranks: int = 1,
) -> list[dict[str, Any]]:
    """The cost rows: one UCS per (R, N_r), on ``ranks`` MPI ranks (one LAMMPS decomposed
    over them)."""
    loading = case.loading if max_strain is None else replace(case.loading, max_strain=max_strain)
    rows = []
    for res in resolutions:
        for nr in nrs:
            spec = specimen(case, out, res, nr, case.seed)
            tag = f"cost/r{res}_nr{nr}" + ("" if max_strain is None else f"_to{max_strain:g}")
            tag += f"_np{ranks}" if ranks > 1 else ""
            row = ucs(case, spec, loading, out / tag, timing=1)
            row.update(
                resolution=res, nr=nr, discs=spec.n_particles, joints=spec.n_joints, ranks=ranks
            )
            rows.append(row)
            log.info(
                "R %d N_r %d: %d steps, %.1f us/step",
                res,
                nr,
                row["steps"],
                1e6 * row["loop"] / max(row["loop_steps"], 1),
            )
    return rows


def rate_table(
    case: Case,
    out: Path,
    resolutions: Sequence[int],
    seeds: int,
    step_strains: Sequence[float] | None,
) -> list[dict[str, Any]]:
    """The quasi-static rows: sigma_c over packings per (R, step strain)."""
    base = case.loading.step_strain
    strains = sorted(step_strains or (4 * base, 2 * base, base, base / 2), reverse=True)
    rows = []
    for res in resolutions:
        for s in strains:
            loading = replace(case.loading, step_strain=s)
            runs = []
            for k in range(seeds):
                spec = specimen(case, out, res, case.packing.nr, case.seed + k)
                runs.append(ucs(case, spec, loading, out / f"rate/r{res}_s{k}_e{s:.3g}"))
            rows.append({"resolution": res, "step_strain": s, "runs": runs})
    return rows


def _mean_sd(values: Sequence[float]) -> tuple[float, float]:
    values = [v for v in values if math.isfinite(v)]
    if not values:
        return math.nan, math.nan
    sd = statistics.stdev(values) if len(values) > 1 else math.nan
    return statistics.fmean(values), sd


def print_cost(rows: Sequence[dict[str, Any]]) -> list[str]:
    head = (
        "    R  N_r  ranks  discs  joints  elements     steps  status    us/step  "
        "CPU us/step  ns/elem-step    wall s     CPU s"
    )
    lines = ["UCS cost (one core; per step: LAMMPS loop time, wall and CPU):", head]
    full = {(r["resolution"], r["nr"]): r["steps"] for r in rows if r["status"] == "peak"}
    for r in rows:
        per_step = r["loop"] / max(r["loop_steps"], 1)
        cpu_step = r["loop_cpu"] / max(r["loop_steps"], 1)
        elements = r["joints"] * r["nr"]
        lines.append(
            f"  {r['resolution']:3d}  {r['nr']:3d}  {r.get('ranks', 1):5d}  {r['discs']:5d}  "
            f"{r['joints']:6d}  "
            f"{elements:8d}  {r['steps']:8d}  {r['status']:8s} {1e6 * per_step:9.1f}  "
            f"{1e6 * cpu_step:11.1f}  {1e9 * cpu_step / elements:12.2f}  {r['wall']:8.1f}  "
            f"{r['cpu']:8.1f}"
        )
    est = [r for r in rows if r["status"] != "peak" and (r["resolution"], 2) in full]
    for r in est:
        steps = full[r["resolution"], 2]
        per = r["loop_cpu"] / max(r["loop_steps"], 1)
        lines.append(
            f"  R {r['resolution']} N_r {r['nr']}: a full UCS ~ {steps} steps (N_r 2) x "
            f"{1e6 * per:.1f} us = {steps * per:.0f} s of loop CPU time"
        )
    return lines


def print_rates(rows: Sequence[dict[str, Any]], tolerance: float) -> list[str]:
    title = (
        f"quasi-static step strain (UCS, mean +- sd over packings; change of the mean "
        f"sigma_c when the step strain is halved, paired; tolerance {100 * tolerance:g} %):"
    )
    head = (
        "    R   step_strain   steps(mean)   sigma_c MPa (sd)      E GPa (sd)     "
        "halved: d sigma_c    (sd of pairs)"
    )
    lines = [title, head]
    by_r: dict[int, list[dict[str, Any]]] = {}
    for row in rows:
        by_r.setdefault(row["resolution"], []).append(row)
    for res, unsorted in by_r.items():
        rs = sorted(unsorted, key=lambda r: -r["step_strain"])
        quasi = None
        for j, row in enumerate(rs):
            ok = [x for x in row["runs"] if x["success"]]
            sc = _mean_sd([x["sigma_c"] for x in ok])
            e = _mean_sd([x["E"] for x in ok])
            steps = statistics.fmean([x["steps"] for x in row["runs"]])
            change = ""
            if j + 1 < len(rs):
                nxt = rs[j + 1]["runs"]
                pairs = [
                    (a["sigma_c"], b["sigma_c"])
                    for a, b in zip(row["runs"], nxt, strict=False)
                    if a["success"] and b["success"]
                ]
                d = [(b - a) / a for a, b in pairs]
                dm, dsd = _mean_sd(d)
                change = f"{100 * dm:+8.2f} %    ({100 * dsd:.2f} %)"
                if quasi is None and math.isfinite(dm) and abs(dm) < tolerance:
                    quasi = row["step_strain"]
            lines.append(
                f"  {res:3d}   {row['step_strain']:11.3g}   {steps:11.0f}   "
                f"{sc[0] / 1e6:7.3f} ({sc[1] / 1e6:5.3f})   {e[0] / 1e9:6.3f} "
                f"({e[1] / 1e9:5.3f})   {change}"
            )
        lines.append(
            f"  R = {res}: quasi-static step strain "
            + (f"{quasi:.3g}" if quasi is not None else "not reached in this range")
        )
    return lines


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", type=Path, default=ROOT / "inputs" / "rewan.yaml")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--resolutions", type=int, nargs="+", default=[10, 20, 40])
    p.add_argument("--nr", type=int, nargs="+", default=[1, 2, 4])
    p.add_argument("--max-strain", type=float, help="stop each cost run at this platen strain")
    p.add_argument("--skip-cost", action="store_true", help="only the quasi-static table")
    p.add_argument("--rate-resolutions", type=int, nargs="*", default=[10, 20])
    p.add_argument("--rate-seeds", type=int, default=3)
    p.add_argument("--step-strains", type=float, nargs="+")
    p.add_argument("--tolerance", type=float, default=0.02)
    p.add_argument("-v", "--verbose", action="store_true")
    args = p.parse_args(argv)
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(asctime)s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
    )
    from fjcal.parallel import get_executor

    executor = get_executor("auto")
    ranks, rank = executor.size, executor.rank  # under mpiexec -n K: every test on K ranks
    case = load_case(args.case)
    out: dict[str, Any] = {"case": str(args.case), "load": os.getloadavg(), "ranks": ranks}
    lines = [
        (
            f"case {case.name}: step_strain {case.loading.step_strain:.3g}, timestep_factor "
            f"{case.loading.timestep_factor:g}, sample_every {case.loading.sample_every}; "
            f"load {os.getloadavg()[0]:.1f}"
        )
    ]
    if not args.skip_cost:
        out["cost"] = cost_table(case, args.out, args.resolutions, args.nr, args.max_strain, ranks)
        name = "cost.json" if ranks == 1 else f"cost-np{ranks}.json"
        if rank == 0:
            (args.out / name).write_text(json.dumps(out, indent=1))
        lines += print_cost(out["cost"])
    if args.rate_resolutions:
        out["rates"] = rate_table(
            case, args.out, args.rate_resolutions, args.rate_seeds, args.step_strains
        )
        if rank == 0:
            (args.out / "rates.json").write_text(json.dumps(out, indent=1))
        lines += print_rates(out["rates"], args.tolerance)
    if rank == 0:
        print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
