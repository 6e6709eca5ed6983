"""Forward check against the paper: Table 5 micro-properties in, macro-properties beside Table 4.

Packs the Rewan specimen (Table 3, R = 20 by default), runs the UCS, direct tension and
triaxial tests with the paper's calibrated micro-properties (Table 5) at the paper's
quasi-static rate, and prints the macro-properties beside Table 4 and the damage thresholds
beside sigma_ci/sigma_c = 0.46 and sigma_cd/sigma_c = 0.83. With --rate-check it repeats the UCS
and tension tests at half the loading rate and prints the relative changes (the quasi-static
criterion: < 2 %). Also prints the wall time of each test (one core, or side by side under
mpiexec). A report, not a test:

    python bench/forward_rewan.py --out runs/forward [--resolution 20] [--rate-check]
    mpiexec -n 2 python bench/forward_rewan.py --out runs/forward --rate-check

Results go to OUT/forward.json as they are measured.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjcal.config import load_case  # noqa: E402
from fjcal.parallel import get_executor  # noqa: E402

log = logging.getLogger("bench.forward")

TABLE4 = {"nu": 0.190, "E": 9.70e9, "sigma_t": 3.00e6, "sigma_c": 32.40e6, "ratio": 10.80,
          "phi": 54.70}
PAPER_CI, PAPER_CD = 0.46, 0.83


def _task(args: tuple[str, str, str, float, float]):
    """(test, specimen_dir, out_dir, step_strain, sigma3) -> result; a serial LAMMPS per task."""
    from mpi4py import MPI

    from fjcal import lab
    from fjcal.specimen import load_specimen

    test, spec_dir, out_dir, step_strain, sigma3 = args
    case = load_case(ROOT / "inputs" / "rewan.yaml")
    loading = replace(case.loading, step_strain=step_strain)
    spec = load_specimen(spec_dir)
    comm = MPI.COMM_SELF
    if test == "ucs":
        return lab.run_ucs(spec, case.micro, loading, out_dir, seed=case.seed, comm=comm)
    if test == "tension":
        return lab.run_tension(spec, case.micro, loading, out_dir, seed=case.seed, comm=comm)
    return lab.run_triaxial_stage(spec, case.micro, loading, sigma3, out_dir, seed=case.seed,
                                  comm=comm)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/forward"))
    parser.add_argument("--resolution", type=int, default=20)
    parser.add_argument("--rate-check", action="store_true", help="also run at half the rate")
    parser.add_argument("--no-triaxial", action="store_true")
    parser.add_argument(
        "--sigma-c", type=float, default=TABLE4["sigma_c"],
        help="sigma_c (Pa) that sets sigma3_max = sigma3_max_ratio * sigma_c (default: Table 4's; "
        "give the specimen's own UCS to keep sigma3 <= 0.25 of it as Table 1 does)",
    )
    args = parser.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")

    from fjcal.lab import triaxial_sigma3
    from fjcal.lab.triaxial import assemble_triaxial
    from fjcal.specimen import pack

    executor = get_executor("auto")
    case = load_case(ROOT / "inputs" / "rewan.yaml")
    case = replace(case, packing=replace(case.packing, resolution=args.resolution))
    out = args.out.resolve()
    spec_dir = out / f"specimen-R{args.resolution}"
    if executor.is_root and not (spec_dir / "specimen.json").is_file():
        t0 = time.perf_counter()
        pack(case.packing, spec_dir, seed=case.seed, micro=case.micro)
        log.info("packed in %.1f s", time.perf_counter() - t0)
    executor.barrier()
    info = json.loads((spec_dir / "specimen.json").read_text())

    rate = case.loading.step_strain
    stages = triaxial_sigma3(args.sigma_c, case.loading)
    tasks = [("ucs", str(spec_dir), str(out / "ucs"), rate, 0.0),
             ("tension", str(spec_dir), str(out / "tension"), rate, 0.0)]
    if not args.no_triaxial:
        tasks += [("stage", str(spec_dir), str(out / "triaxial" / f"stage{k:02d}"), rate, s3)
                  for k, s3 in enumerate(stages)]
    if args.rate_check:
        tasks += [("ucs", str(spec_dir), str(out / "ucs-half-rate"), rate / 2, 0.0),
                  ("tension", str(spec_dir), str(out / "tension-half-rate"), rate / 2, 0.0)]
    t0 = time.perf_counter()
    results = executor.map(_task, tasks)
    wall = time.perf_counter() - t0
    if not executor.is_root:
        return

    ucs, ten = results[0], results[1]
    report: dict[str, object] = {
        "specimen": {k: info[k] for k in ("n_particles", "n_joints", "bcn", "porosity")},
        "resolution": args.resolution, "step_strain": rate, "ranks": executor.size,
        "wall_time_total": wall,
        "wall_time": {f"{t[0]}:{t[2].rsplit('/', 1)[-1]}": r.wall_time for t, r in zip(tasks, results)},
        "ucs": ucs.to_dict(inputs=False), "tension": ten.to_dict(inputs=False),
    }
    macro = {"E": ucs.E, "nu": ucs.nu, "sigma_c": ucs.sigma_c, "sigma_t": ten.sigma_t,
             "ratio": ucs.sigma_c / ten.sigma_t if ten.sigma_t else float("nan")}
    if not args.no_triaxial:
        n = len(stages)
        tri = assemble_triaxial(list(results[2:2 + n]), sigma_c=args.sigma_c,
                                sigma3_max=stages[-1], seed=case.seed, micro=case.micro,
                                loading=case.loading, run_dir=out / "triaxial", write=True)
        macro["phi"] = tri.phi
        macro["m_i"] = tri.m_i
        report["triaxial"] = tri.to_dict(inputs=False)
    report["macro"] = macro
    print(f"# Rewan forward check: R = {args.resolution}, {info['n_particles']} discs, "
          f"{info['n_joints']} joints, B_CN {info['bcn']:.2f}, porosity {info['porosity']:.3f}, "
          f"step strain {rate:g}, {executor.size} rank(s)")
    print(f"{'property':10s} {'Table 4':>12s} {'fjcal':>12s} {'diff':>8s}")
    for k, target in TABLE4.items():
        if k in macro:
            print(f"{k:10s} {target:12.4g} {macro[k]:12.4g} {macro[k] / target - 1:+8.1%}")
    if "m_i" in macro:
        print(f"{'m_i':10s} {'-':>12s} {macro['m_i']:12.4g}")
    ci = ucs.sigma_ci / ucs.sigma_c
    cd = ucs.sigma_cd / ucs.sigma_c
    print(f"sigma_ci/sigma_c {ci:.3f} (paper {PAPER_CI}), sigma_cd/sigma_c {cd:.3f} (paper {PAPER_CD})")
    report["damage"] = {"sigma_ci_ratio": ci, "sigma_cd_ratio": cd}
    if args.rate_check:
        hu, ht = results[-2], results[-1]
        changes = {"E": hu.E / ucs.E - 1, "nu": hu.nu / ucs.nu - 1,
                   "sigma_c": hu.sigma_c / ucs.sigma_c - 1, "sigma_t": ht.sigma_t / ten.sigma_t - 1}
        report["half_rate_change"] = changes
        print("half the loading rate changes: " + ", ".join(f"{k} {v:+.2%}" for k, v in changes.items()))
    for (test, _, path, _, _), r in zip(tasks, results):
        print(f"wall time {test:8s} {Path(path).name:18s} {r.wall_time:8.1f} s  steps {r.steps}"
              f"{'' if r.success else '  FAILED: ' + r.reason}")
    (out / "forward.json").write_text(json.dumps(report, indent=2, default=str))


if __name__ == "__main__":
    main()
