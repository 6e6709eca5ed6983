"""Command-line interface: ``fjcal pack | test | calibrate | report``.

Every command validates its inputs first (a bad case file stops with the key, the value and
what is allowed, before anything runs), logs progress to the terminal and writes its results
into the output directory as it goes.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from fjcal import __version__
from fjcal.config import CALIBRATION_METHODS, CaseError

log = logging.getLogger("fjcal")

EXIT_OK = 0
EXIT_FAILED = 1  # the run completed but did not reach its goal (no peak, not converged)
EXIT_INPUT = 2  # bad input: nothing was run


def _int_at_least(minimum: int):
    """argparse type: an integer >= ``minimum``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{value} must be >= {minimum}")
        return value

    return parse


_positive_int = _int_at_least(1)
_nonnegative_int = _int_at_least(0)


def _tolerance(text: str) -> float:
    """argparse type: a ``calibration.tolerance`` (its range is the case schema's)."""
    from fjcal.config import CalibrationSettings

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    try:
        CalibrationSettings(tolerance=value)
    except CaseError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fjcal",
        description="Flat-jointed bonded-particle model of rock for LAMMPS: pack specimens, run "
        "lab tests, calibrate micro-properties.",
    )
    parser.add_argument("--version", action="version", version=f"fjcal {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    parser.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("pack", help="grain-scaling packing and flat-joint installation")
    p.add_argument("case", type=Path, help="case file (YAML)")
    p.add_argument("--out", type=Path, required=True, help="specimen directory to write")
    p.add_argument("--resolution", type=_positive_int, help="override packing.resolution")
    p.add_argument("--seed", type=_nonnegative_int, help="override the case seed")

    from fjcal.lab import TESTS

    t = sub.add_parser("test", help="run one lab test on a packed specimen")
    t.add_argument("test", choices=tuple(TESTS))
    t.add_argument("specimen", type=Path, help="specimen directory written by `fjcal pack`")
    t.add_argument(
        "--micro",
        type=Path,
        required=True,
        help="micro-properties: a case file, a calibrated micro.yaml, or a bare mapping",
    )
    t.add_argument("--out", type=Path, required=True, help="run directory to write")
    t.add_argument(
        "--case",
        type=Path,
        help="case file whose loading settings and targets to use (default: --micro when it is "
        "a case file, else the defaults)",
    )
    t.add_argument("--sigma3", type=float, action="append", help="triaxial: confining stress (Pa); repeat for stages")
    t.add_argument("--step-strain", type=float, help="override loading.step_strain")
    t.add_argument("--seed", type=_nonnegative_int, help="override the seed")

    c = sub.add_parser("calibrate", help="calibrate micro-properties to the case targets")
    c.add_argument("case", type=Path, help="case file (YAML) with targets")
    c.add_argument("--out", type=Path, required=True, help="run directory")
    c.add_argument("--tolerance", type=_tolerance, help="relative tolerance per pair (default: case)")
    c.add_argument("--method", choices=CALIBRATION_METHODS, help="root finder (default: case)")
    c.add_argument("--resume", action="store_true", help="continue a calibration in --out")
    c.add_argument(
        "--start",
        type=Path,
        metavar="MICRO_OR_CASE.yaml",
        help="warm start: begin every pair from these micro-properties (e.g. the micro.yaml of "
        "a quick calibration) instead of the paper's iteration-1 values",
    )
    c.add_argument("--resolution", type=_positive_int, help="override packing.resolution")
    c.add_argument("--seed", type=_nonnegative_int, help="override the case seed")
    c.add_argument(
        "--parallel",
        choices=("auto", "serial", "mpi"),
        default="auto",
        help="spread tests over MPI ranks (auto: when started by mpiexec/srun)",
    )
    c.add_argument(
        "--ranks-per-test",
        type=_positive_int,
        metavar="K",
        help="MPI ranks per lab test, one LAMMPS decomposed over them (must divide the number "
        "of ranks; default: the case's parallel.ranks_per_test, 1)",
    )

    r = sub.add_parser("report", help="(re)write the report of a calibration run")
    r.add_argument("run", type=Path, help="calibration run directory")

    f = sub.add_parser(
        "import-fishtank",
        help="write a case file from the parameter files of a FISHTank flat-jointed material",
    )
    f.add_argument(
        "files", type=Path, nargs="+", metavar="FILE",
        help="FISHTank parameter files (mpParams, mvParams, ctParams, ttParams), read in order",
    )
    f.add_argument("--out", type=Path, required=True, help="case file to write (YAML)")
    f.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    f.add_argument("--name", help="case name (default: cm_matName)")
    return parser


def _configure_logging(verbose: bool, quiet: bool, rank: int = 0) -> None:
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    if rank != 0:
        level = logging.WARNING
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s" if verbose else "%(asctime)s %(message)s",
        datefmt="%H:%M:%S",
    )


def _load_case(path: Path, resolution: int | None, seed: int | None):
    from dataclasses import replace

    from fjcal.config import load_case

    case = load_case(path)
    if resolution is not None:
        case = replace(case, packing=replace(case.packing, resolution=resolution))
    if seed is not None:
        case = replace(case, seed=seed)
    _log_advisories(case.advisories())
    return case


def _log_advisories(advisories) -> None:
    """Advice on valid values the paper does not use (``Case.advisories``), once per command."""
    for level, text in advisories:
        log.log(level, "%s", text)


def cmd_pack(args: argparse.Namespace) -> int:
    from fjcal.specimen import pack

    case = _load_case(args.case, args.resolution, args.seed)
    start = time.perf_counter()
    specimen = pack(case.packing, args.out, seed=case.seed, micro=case.micro)
    log.info(
        "specimen %s: %d particles, %d joints, B_CN %.2f, porosity %.3f (%.0f s)",
        specimen.directory,
        specimen.n_particles,
        specimen.n_joints,
        specimen.bcn,
        specimen.porosity,
        time.perf_counter() - start,
    )
    return EXIT_OK


def _test_inputs(args: argparse.Namespace):
    from dataclasses import replace

    from fjcal.config import Case, case_from_dict, load_case, load_micro

    micro = load_micro(args.micro)
    case: Case | None = None
    if args.case is not None:
        case = load_case(args.case)
    else:
        try:
            case = load_case(args.micro)
        except CaseError:
            case = None
    if case is None:
        case = case_from_dict({"name": "test"})
    loading = case.loading
    if args.step_strain is not None:
        loading = replace(loading, step_strain=args.step_strain)
    _log_advisories(loading.advisories())
    seed = case.seed if args.seed is None else args.seed
    return case, micro, loading, seed


def cmd_test(args: argparse.Namespace) -> int:
    from fjcal import lab
    from fjcal.specimen import load_specimen

    case, micro, loading, seed = _test_inputs(args)
    specimen = load_specimen(args.specimen)
    options = {}
    if args.test == "triaxial":  # the confining stresses, or sigma_c to space them
        options = {"sigma3": tuple(args.sigma3) if args.sigma3 else None,
                   "sigma_c": case.targets.effective()["sigma_c"]}
    result = lab.TESTS[args.test].run(specimen, micro, loading, Path(args.out), seed=seed,
                                      **options)
    summary = {k: v for k, v in result.to_dict().items() if not isinstance(v, (dict, list))}
    log.info("%s: %s", args.test, json.dumps(summary, default=str))
    if result.run_dir is not None:
        from fjcal.plots import plot_run

        try:
            for png in plot_run(result.run_dir, result):
                log.info("plot %s", png)
        except Exception:  # the numbers are in result.json; a plot failure must not lose them
            log.exception("plotting %s failed", result.run_dir)
    if not result.success:
        log.error("%s test failed: %s", args.test, result.reason)
        return EXIT_FAILED
    return EXIT_OK


def _warm_start(path: Path | None, out: Path, *, resume: bool, write: bool):
    """The warm-start micro-properties of a calibration in ``out``, kept in ``out/start.yaml``
    so that ``--resume`` continues with the same start."""
    from fjcal.config import dump_micro, load_micro

    kept = out / "start.yaml"
    start = load_micro(path) if path is not None else None
    if resume and kept.is_file():
        before = load_micro(kept)
        if start is not None and start != before:
            raise CaseError(
                f"--start {path}: differs from the warm start this calibration began with "
                f"({kept}); resume without --start or use a new --out directory",
                key="start",
            )
        return before
    if start is not None and write and (resume or not (out / "record.jsonl").exists()):
        out.mkdir(parents=True, exist_ok=True)
        dump_micro(start, kept)
    return start


def cmd_calibrate(args: argparse.Namespace, executor) -> int:
    from fjcal.calibrate import calibrate
    from fjcal.calibrate.lammps_lab import LammpsLab
    from fjcal.report import write_calibration_report

    case = _load_case(args.case, args.resolution, args.seed)
    executor, case = _ranks_per_test(executor, case, args.ranks_per_test)
    out = Path(args.out)
    start = _warm_start(args.start, out, resume=args.resume, write=executor.is_root)
    lab = LammpsLab(case, out, executor=executor, resume=args.resume)
    lab.prepare()
    result = calibrate(
        case, lab, out, method=args.method, tolerance=args.tolerance, resume=args.resume,
        is_root=executor.is_root, start=start,
    )
    write_calibration_report(result, lab, out, is_root=executor.is_root)
    if executor.is_root:
        errors = ", ".join(f"{k} {v:+.2%}" for k, v in result.errors.items())
        log.info(
            "calibration %s after %d lab evaluations in %.0f s: %s",
            "converged" if result.converged else f"NOT converged ({result.flag})",
            result.iterations,
            result.wall_time,
            errors,
        )
        log.info("micro-properties: %s; report: %s", out / "micro.yaml", out / "report.md")
        if not result.converged:
            log.error("%s", result.message)
    return EXIT_OK if result.converged else EXIT_FAILED


def _ranks_per_test(executor, case, override: int | None):
    """The executor with the case's (or ``--ranks-per-test``'s) ranks per lab test, and the
    case with that value."""
    from dataclasses import replace

    from fjcal.parallel import with_ranks_per_task

    k = case.parallel.ranks_per_test if override is None else override
    try:
        executor = with_ranks_per_task(executor, k)
    except ValueError:
        key = "parallel.ranks_per_test" if override is None else "--ranks-per-test"
        raise CaseError(
            f"{key} = {k}: must divide the number of MPI ranks ({executor.size}, MPI ranks per "
            f"lab test); run under mpiexec -n N with N a multiple of {k}", key=key) from None
    return executor, replace(case, parallel=replace(case.parallel, ranks_per_test=k))


def cmd_report(args: argparse.Namespace) -> int:
    from fjcal.report import rewrite_report

    path = rewrite_report(Path(args.run))
    log.info("report written to %s", path)
    return EXIT_OK


def cmd_import_fishtank(args: argparse.Namespace) -> int:
    from fjcal.fishtank import import_fishtank

    imported = import_fishtank(args.files, args.out, force=args.force, name=args.name)
    for note in imported.unknown:
        log.warning("not understood (left out of the case): %s", note.line())
    for note in imported.not_reproduced:
        log.warning("not reproduced by fjcal: %s", note.line())
    if imported.skipped:
        log.warning("%d statements not run (PFC commands, calls of FISHTank functions): listed "
                    "in the header of %s", len(imported.skipped), args.out)
    log.info("wrote %s (case %s; %d values converted with a change of convention, see its "
             "header)", args.out, imported.case.name, len(imported.converted))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from fjcal.parallel import get_executor

    executor = get_executor(getattr(args, "parallel", "serial") if args.command == "calibrate" else "serial")
    _configure_logging(args.verbose, args.quiet, executor.rank)
    try:
        if args.command == "pack":
            return cmd_pack(args)
        if args.command == "test":
            return cmd_test(args)
        if args.command == "calibrate":
            return cmd_calibrate(args, executor)
        if args.command == "import-fishtank":
            return cmd_import_fishtank(args)
        return cmd_report(args)
    except CaseError as exc:
        log.error("bad input: %s", exc)
        return EXIT_INPUT
    except FileNotFoundError as exc:
        log.error("%s", exc)
        return EXIT_INPUT
    except KeyboardInterrupt:
        log.error("interrupted; results written so far are kept (resume with --resume)")
        return 130


if __name__ == "__main__":
    sys.exit(main())
