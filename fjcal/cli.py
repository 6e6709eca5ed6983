"""Command-line interface: ``fjcal pack | test | calibrate | report | import-fishtank``.

Every command validates its inputs first (a bad case file stops with the key, the value and
what is allowed, before anything runs), then holds its output folder (:mod:`fjcal.outdir`: one
writer at a time; ``pack`` and ``test`` refuse a folder that already holds files unless
``--force``), logs progress to the terminal and writes its results into the output folder as
it goes.

The error contract (:func:`main`): whatever goes wrong ends in one line naming the problem and
the file or key, and the exit code says what kind of problem it was: 2 for input that was
refused (nothing was run; the ``ValueError`` family: case, micro, specimen, record and lab
input errors, a busy or non-empty ``--out``; a missing file), 1 for a run that did not reach
its goal or failed (LAMMPS errors, packing failures, out of memory, I/O errors while running).
No traceback unless ``--verbose``.

Size: about 840 lines, over the house's ~500: one argparse parser (every flag with its unit
and range), the one-line error contract and thin commands that only glue the package together
(no physics, no solver code). A split per command would scatter the one parser and the shared
claim, case and advisory helpers; if it grows, the next cut is one module per command.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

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


_PROGRESS_SECONDS = 15.0
"""Default interval of the progress lines of ``fjcal test`` (:mod:`fjcal.lab.progress`)."""


def _seconds(text: str) -> float:
    """argparse type: a finite number of seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number (seconds)") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text} must be a finite number of seconds >= 0")
    return value


def _stress(*, positive: bool):
    """argparse type: a finite stress in Pa, >= 0 (or > 0 when ``positive``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number (Pa)") from None
        if not math.isfinite(value) or value < 0.0 or (positive and value == 0.0):
            bound = "> 0" if positive else ">= 0"
            raise argparse.ArgumentTypeError(f"{text} must be a finite stress {bound} (Pa)")
        return value

    return parse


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


def _replicates(text: str) -> int:
    """argparse type: a ``calibration.replicates`` (its range is the case schema's)."""
    from fjcal.config import CalibrationSettings

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    try:
        CalibrationSettings(replicates=value)
    except CaseError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


_MAX_PARTICLES_HELP = (
    "refuse a packing expected to hold more discs (default: fjcal.specimen.MAX_PARTICLES = "
    "50000; the estimate and the refusal come before anything runs)"
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="fjcal",
        description="Flat-jointed bonded-particle model of rock for LAMMPS: pack specimens, run "
        "lab tests, calibrate micro-properties.",
    )
    parser.add_argument("--version", action="version", version=f"fjcal {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging and tracebacks")
    parser.add_argument("-q", "--quiet", action="store_true", help="warnings and errors only")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("pack", help="grain-scaling packing and flat-joint installation")
    p.add_argument("case", type=Path, help="case file (YAML)")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="specimen directory to write (new or empty, unless --force)",
    )
    p.add_argument(
        "--force",
        action="store_true",
        help="write into an --out that already holds files (same names overwritten)",
    )
    p.add_argument("--resolution", type=_positive_int, help="override packing.resolution")
    p.add_argument("--seed", type=_nonnegative_int, help="override the case seed")
    p.add_argument("--max-particles", type=_positive_int, help=_MAX_PARTICLES_HELP)

    from fjcal.lab import TESTS

    t = sub.add_parser(
        "test",
        help="run one lab test on a packed specimen",
        description="Run one lab test on a packed specimen. To check a calibration, run "
        "`fjcal test ucs RUN/specimen --micro RUN/micro.yaml --out CHECK` (with "
        "calibration.levels: RUN/level-N/specimen and RUN/level-N/micro.yaml of the last "
        "level N): the loading settings and targets come from the case.yaml found beside "
        "--micro and the seed is the specimen's, so the test runs exactly as the calibration's "
        "tests did.",
    )
    t.add_argument("test", choices=tuple(TESTS))
    t.add_argument("specimen", type=Path, help="specimen directory written by `fjcal pack`")
    t.add_argument(
        "--micro",
        type=Path,
        required=True,
        help="micro-properties: a case file, a calibration's micro.yaml, or a mapping of micro "
        "keys (anything else, e.g. specimen.json, is refused)",
    )
    t.add_argument(
        "--out",
        type=Path,
        required=True,
        help="run directory to write (new or empty, unless --force)",
    )
    t.add_argument(
        "--force",
        action="store_true",
        help="write into an --out that already holds files (same names overwritten)",
    )
    t.add_argument(
        "--case",
        type=Path,
        help="case file whose loading settings and targets to use (default: --micro when it "
        "is a case file, else a case.yaml beside --micro or beside the specimen directory, as "
        "a calibration writes it; without any, the built-in loading defaults, with a warning)",
    )
    t.add_argument(
        "--sigma3",
        type=_stress(positive=False),
        action="append",
        help="triaxial: confining stress (Pa, >= 0); repeat for each stage (>= 2)",
    )
    t.add_argument(
        "--sigma-c",
        type=_stress(positive=True),
        dest="sigma_c",
        help="triaxial without --sigma3: the UCS (Pa) that spaces the stages over "
        "0..loading.sigma3_max_ratio*sigma_c (default: targets.sigma_c of the case file when "
        "it gives targets, else a UCS test run first in OUT/ucs)",
    )
    t.add_argument("--step-strain", type=float, help="override loading.step_strain")
    t.add_argument(
        "--seed",
        type=_nonnegative_int,
        help="override the seed (default: the specimen's, as in a calibration)",
    )
    t.add_argument(
        "--progress",
        type=_seconds,
        default=_PROGRESS_SECONDS,
        metavar="SECONDS",
        help="seconds between progress lines while the test runs (strain, stress, "
        f"cracks, ETA; default {_PROGRESS_SECONDS:g}; 0: none)",
    )

    c = sub.add_parser("calibrate", help="calibrate micro-properties to the case targets")
    c.add_argument("case", type=Path, help="case file (YAML) with targets")
    c.add_argument("--out", type=Path, required=True, help="run directory")
    c.add_argument(
        "--tolerance", type=_tolerance, help="relative tolerance per pair (default: case)"
    )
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
    c.add_argument("--max-particles", type=_positive_int, help=_MAX_PARTICLES_HELP)
    c.add_argument(
        "--replicates",
        type=_replicates,
        metavar="N",
        help="override calibration.replicates: every evaluation runs its tests on N packings "
        "(seeds seed, seed + 1, ...) and compares their mean with the targets",
    )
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
        "files",
        type=Path,
        nargs="+",
        metavar="FILE",
        help="FISHTank parameter files (mpParams, mvParams, ctParams, ttParams), read in order",
    )
    f.add_argument("--out", type=Path, required=True, help="case file to write (YAML)")
    f.add_argument("--force", action="store_true", help="overwrite an existing --out file")
    f.add_argument("--name", help="case name (default: cm_matName)")
    for command in sub.choices.values():  # also after the command: `fjcal test ... -v`
        command.add_argument(
            "-v",
            "--verbose",
            action="store_true",
            default=argparse.SUPPRESS,
            help="debug logging and tracebacks",
        )
        command.add_argument(
            "-q",
            "--quiet",
            action="store_true",
            default=argparse.SUPPRESS,
            help="warnings and errors only",
        )
    return parser


class _Formatter(logging.Formatter):
    """Log lines for the terminal: ``HH:MM:SS message``, ``warning:``/``error:`` before the
    message of those levels, and an exception on the same line as ``(Type: message)``; with
    ``--verbose`` the level, the logger and full tracebacks."""

    _PREFIX: ClassVar[dict[int, str]] = {
        logging.WARNING: "warning: ",
        logging.ERROR: "error: ",
        logging.CRITICAL: "error: ",
    }

    def __init__(self, verbose: bool) -> None:
        fmt = (
            "%(asctime)s %(levelname)s %(name)s: %(message)s"
            if verbose
            else "%(asctime)s %(message)s"
        )
        super().__init__(fmt, datefmt="%H:%M:%S")
        self.verbose = verbose

    def format(self, record: logging.LogRecord) -> str:
        if self.verbose:
            return super().format(record)
        message = record.getMessage()
        if record.exc_info and record.exc_info[1] is not None:
            exc = record.exc_info[1]
            message += f" ({type(exc).__name__}: {_one_line(str(exc))})"
        prefix = self._PREFIX.get(record.levelno, "")
        return f"{self.formatTime(record, self.datefmt)} {prefix}{message}"


def _configure_logging(verbose: bool, quiet: bool, rank: int = 0) -> None:
    level = logging.DEBUG if verbose else logging.WARNING if quiet else logging.INFO
    if rank != 0:
        level = logging.WARNING
    root = logging.getLogger()
    for old in [h for h in root.handlers if getattr(h, "fjcal_cli", False)]:
        root.removeHandler(old)  # a previous main() in this process (tests) wrote elsewhere
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_Formatter(verbose))
    handler.fjcal_cli = True  # type: ignore[attr-defined]
    root.addHandler(handler)
    root.setLevel(level)


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _claim(args: argparse.Namespace, folder: Path, *, new: bool, executor: Any = None) -> None:
    """Hold the output ``folder`` until the command returns (:func:`fjcal.outdir.claim_output`;
    :func:`main` releases it). ``new``: refuse a folder that holds files unless ``--force``."""
    from fjcal.outdir import claim_output, command_line

    stack: contextlib.ExitStack = args.outputs
    stack.enter_context(
        claim_output(
            folder,
            command=command_line(args.argv),
            new=new,
            force=bool(getattr(args, "force", False)),
            executor=executor,
        )
    )


def _load_case(path: Path, resolution: int | None, seed: int | None, *, levels: bool = True):
    """The case file with ``--resolution`` and ``--seed``; ``levels=False`` (a command that
    packs or tests one specimen) leaves out ``calibration.levels``, which only a calibration
    runs and whose last level must be the case's own resolution."""
    from dataclasses import replace

    from fjcal.config import load_case

    case = load_case(path)
    if not levels and case.calibration.levels:
        case = replace(case, calibration=replace(case.calibration, levels=()))
    if resolution is not None:
        last = case.calibration.levels[-1].resolution if case.calibration.levels else None
        if last is not None and last != resolution:
            raise CaseError(
                f"--resolution = {resolution}: {path} has calibration.levels, whose last level "
                f"is the case's own resolution ({last}); change the levels in the case file",
                key="--resolution",
            )
        case = replace(case, packing=replace(case.packing, resolution=resolution))
    if seed is not None:
        case = replace(case, seed=seed)
    _log_advisories(case.advisories())
    return case


def _log_advisories(advisories) -> None:
    """Advice on valid values the paper does not use and on implausible values
    (``Case.advisories``), once per command."""
    for level, text in advisories:
        log.log(level, "%s", text)


def _max_particles(args: argparse.Namespace) -> int:
    from fjcal.specimen import MAX_PARTICLES

    return MAX_PARTICLES if args.max_particles is None else args.max_particles


def cmd_pack(args: argparse.Namespace) -> int:
    from fjcal.parallel import launched_under_mpi
    from fjcal.specimen import pack

    if launched_under_mpi():
        from mpi4py import MPI

        if MPI.COMM_WORLD.Get_size() > 1:  # every rank would pack the same folder
            raise CaseError(
                f"fjcal pack on {MPI.COMM_WORLD.Get_size()} MPI ranks: a packing runs on one "
                "rank; run it without mpiexec (a calibration packs its specimens side by side "
                "over its ranks)",
                key="mpiexec",
            )
    case = _load_case(args.case, args.resolution, args.seed, levels=False)
    _claim(args, args.out, new=True)  # a refused packing leaves no folder behind (outdir)
    start = time.perf_counter()
    specimen = pack(
        case.packing, args.out, seed=case.seed, micro=case.micro, max_particles=_max_particles(args)
    )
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


CASE_BESIDE = "case.yaml"
"""The resolved case a calibration writes into its run folder (``RUN/case.yaml``), which
``fjcal test`` finds beside ``--micro RUN/micro.yaml`` or beside ``RUN/specimen``."""

_SIGMA3_TINY = 1.0e3  # Pa: a confining stress below this looks like MPa written as Pa


@dataclass(frozen=True)
class _TestInputs:
    """What ``fjcal test`` runs with, and where each part came from (logged and recorded)."""

    specimen: Any
    micro: Any
    loading: Any
    seed: int
    case: Any  # Case | None
    loading_from: str
    seed_from: str
    sigma3: tuple[float, ...] | None = None
    sigma_c: float | None = None
    sigma_c_source: str = ""


def _found_case(args: argparse.Namespace):
    """The case file beside ``--micro`` or beside the specimen directory (a calibration's
    ``RUN/case.yaml``), loaded, with a note on where it was found; (None, "") if none."""
    from fjcal.config import load_case

    seen: set[Path] = set()
    for folder, what in (
        (Path(args.micro).parent, "--micro"),
        (Path(args.specimen).parent, "the specimen directory"),
    ):
        candidate = folder / CASE_BESIDE
        key = candidate.resolve()
        if key in seen or not candidate.is_file():
            continue
        seen.add(key)
        return load_case(candidate), f"{candidate} (found beside {what}; --case to use another)"
    return None, ""


def _test_inputs(args: argparse.Namespace) -> _TestInputs:
    """Everything ``fjcal test`` needs, validated before anything is written.

    Never a silent default: the micro-properties come from ``--micro`` (a case file or a micro
    file, :func:`fjcal.config.load_micro_source`); the loading settings from ``--case``, else
    from ``--micro`` when it is a case file, else from a ``case.yaml`` beside ``--micro`` or
    the specimen (a calibration's), else the built-in defaults with a warning; the seed is the
    specimen's unless ``--seed``.
    """
    from dataclasses import replace

    from fjcal.config import Loading, load_case, load_micro_source
    from fjcal.specimen import load_specimen

    source = load_micro_source(args.micro)
    for text in source.warnings:
        log.warning("%s: %s", source.file, text)
    if args.test != "triaxial" and (args.sigma3 or args.sigma_c is not None):
        flag = "--sigma3" if args.sigma3 else "--sigma-c"
        raise CaseError(
            f"{flag}: only the triaxial test takes it (test {args.test})", key=flag.lstrip("-")
        )
    if args.sigma3 is not None and len(args.sigma3) < 2:
        raise CaseError(
            f"--sigma3 {args.sigma3[0]!r}: a triaxial series needs >= 2 confining "
            "stresses (repeat --sigma3), or none to space them from sigma_c",
            key="sigma3",
        )
    specimen = load_specimen(args.specimen)

    case = None
    if args.case is not None:
        case = load_case(args.case)
        loading_from = f"{args.case} (--case)"
    elif source.case is not None:
        case = source.case
        loading_from = f"{args.micro} (--micro is a case file)"
    else:
        case, loading_from = _found_case(args)
    if case is not None:
        for finding in case.findings():  # implausible values (impossible ones were refused)
            log.warning("%s: %s", case.source, finding.text)
        loading = case.loading
        if "packing" in case.given and case.packing != specimen.packing:
            diff = sorted(
                k
                for k, v in case.packing.to_dict().items()
                if specimen.packing.to_dict().get(k) != v
            )
            log.warning(
                "the specimen %s was not packed from the packing of %s (differs in %s)",
                args.specimen,
                case.source,
                ", ".join(diff),
            )
    else:
        loading = Loading()
        loading_from = "the built-in defaults"
        log.warning(
            "no case file (--case, or a %s beside --micro or the specimen): the loading "
            "settings are the built-in defaults (the Rewan case's, step_strain %g); "
            "give --case to run at a case's rate",
            CASE_BESIDE,
            loading.step_strain,
        )
    if args.step_strain is not None:
        loading = replace(loading, step_strain=args.step_strain)
        loading_from += ", step_strain from --step-strain"
    _log_advisories(specimen.packing.advisories())  # the specimen tested, not the case's
    if args.test == "triaxial":
        _log_advisories(loading.advisories())
    seed = specimen.seed if args.seed is None else args.seed
    seed_from = "--seed" if args.seed is not None else "the specimen's"

    sigma3 = tuple(args.sigma3) if args.sigma3 else None
    sigma_c, sigma_c_source = None, ""
    if args.test == "triaxial":
        if args.sigma_c is not None:
            sigma_c, sigma_c_source = args.sigma_c, "--sigma-c"
        elif sigma3 is None and case is not None and "targets" in case.given:
            sigma_c = case.targets.effective()["sigma_c"]
            sigma_c_source = f"targets.sigma_c of {case.source or loading_from}"
        for s3 in sigma3 or ():
            if 0.0 < s3 < _SIGMA3_TINY:
                log.warning(
                    "--sigma3 %r Pa is a very small confining stress (MPa written as "
                    "Pa? 2 MPa is 2e6)",
                    s3,
                )
    return _TestInputs(
        specimen=specimen,
        micro=source.micro,
        loading=loading,
        seed=seed,
        case=case,
        loading_from=loading_from,
        seed_from=seed_from,
        sigma3=sigma3,
        sigma_c=sigma_c,
        sigma_c_source=sigma_c_source,
    )


def cmd_test(args: argparse.Namespace, executor: Any = None) -> int:
    """Run one lab test; under ``mpiexec -n N`` one LAMMPS decomposed over the N ranks (the
    root holds ``--out``, writes the results and draws the plots)."""
    from fjcal import lab

    inputs = _test_inputs(args)
    _claim(args, args.out, new=True, executor=executor)
    root = executor is None or executor.is_root
    log.info(
        "micro-properties from %s; loading settings from %s; seed %d (%s)",
        args.micro,
        inputs.loading_from,
        inputs.seed,
        inputs.seed_from,
    )
    options: dict[str, Any] = {}
    if args.test == "triaxial":  # the confining stresses, or sigma_c to space them
        options = {
            "sigma3": inputs.sigma3,
            "sigma_c": inputs.sigma_c,
            "sigma_c_source": inputs.sigma_c_source,
        }
    from fjcal.lab.progress import Progress

    case = inputs.case
    targets = case.targets if case is not None and "targets" in case.given else None
    progress = Progress(interval=args.progress, targets=targets) if args.progress else None
    result = lab.TESTS[args.test].run(
        inputs.specimen,
        inputs.micro,
        inputs.loading,
        Path(args.out),
        seed=inputs.seed,
        progress=progress,
        **options,
    )
    summary = {k: v for k, v in result.to_dict().items() if not isinstance(v, (dict, list))}
    log.info("%s: %s", args.test, json.dumps(summary, default=str))
    if result.run_dir is not None and root:
        from fjcal.plots import plot_run

        try:
            for png in plot_run(result.run_dir, result):
                log.info("plot %s", png)
        except Exception:  # the numbers are in result.json; a plot failure must not lose them
            log.warning("plotting %s failed", result.run_dir, exc_info=True)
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
    exists = (out / "record.jsonl").exists() or (out / "calibration.json").exists()
    if start is not None and write and (resume or not exists):
        out.mkdir(parents=True, exist_ok=True)
        dump_micro(start, kept)
    return start


def _calibration_case(args: argparse.Namespace):
    """The case the calibration runs: the case file with the command's overrides."""
    from dataclasses import replace

    case = _load_case(args.case, args.resolution, args.seed)
    changes = {
        key: value
        for key, value in (
            ("method", args.method),
            ("tolerance", args.tolerance),
            ("replicates", args.replicates),
        )
        if value is not None
    }
    if changes:
        case = replace(case, calibration=replace(case.calibration, **changes))
    return case


def cmd_calibrate(args: argparse.Namespace, executor) -> int:
    from fjcal.calibrate import calibrate
    from fjcal.calibrate.calibration import check_case, level_plan
    from fjcal.calibrate.lammps_lab import LammpsLab
    from fjcal.report import REPORT_MD, write_calibration_report
    from fjcal.specimen import check_packing_size

    case = _calibration_case(args)
    max_particles = _max_particles(args)
    for level in level_plan(case, args.out):  # every level's packing, before anything is written
        check_packing_size(level.case.packing, max_particles)
    executor, case = _ranks_per_test(executor, case, args.ranks_per_test)
    out = Path(args.out)
    if args.resume:  # refuse another case before anything is touched (start.yaml included)
        check_case(case, out, resume=True, is_root=False)
    _claim(args, out, new=False, executor=executor)
    start = _warm_start(args.start, out, resume=args.resume, write=executor.is_root)

    def lab_for(level_case, level_dir: Path) -> LammpsLab:
        return LammpsLab(
            level_case,
            level_dir,
            executor=executor,
            resume=args.resume,
            max_particles=max_particles,
        )

    result = calibrate(
        case, lab_for, out, resume=args.resume, is_root=executor.is_root, start=start
    )
    if result.already_finished and (out / REPORT_MD).is_file():
        return EXIT_OK if result.converged else EXIT_FAILED  # calibrate() said so
    last = level_plan(case, out)[-1]
    lab = lab_for(last.case, last.dir)
    lab.prepare(result.replicates[:1] or None)
    write_calibration_report(result, lab, out, is_root=executor.is_root)
    if executor.is_root:
        ses = {
            k: se / result.targets[k]
            for k, se in result.standard_errors.items()
            if se is not None and k in result.errors
        }
        errors = ", ".join(
            f"{k} {v:+.2%}" + (f" (SE {ses[k]:.2%})" if k in ses else "")
            for k, v in result.errors.items()
        )
        log.info(
            "calibration %s after %d lab evaluations in %.0f s: %s",
            "converged" if result.converged else f"NOT converged ({result.flag})",
            result.iterations,
            result.wall_time,
            errors,
        )
        log.info("micro-properties: %s; report: %s", out / "micro.yaml", out / REPORT_MD)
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
            f"lab test); run under mpiexec -n N with N a multiple of {k}",
            key=key,
        ) from None
    return executor, replace(case, parallel=replace(case.parallel, ranks_per_test=k))


def cmd_report(args: argparse.Namespace) -> int:
    from fjcal.report import SUMMARY_JSON, rewrite_report

    run = Path(args.run)
    summary = run / SUMMARY_JSON
    if not run.is_dir():
        raise CaseError(f"{run}: calibration run directory not found", key="run")
    if summary.is_file():
        try:
            data = json.loads(summary.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise CaseError(
                f"{summary}: not a valid calibration summary (not JSON: {exc})", key="run"
            ) from None
        if not isinstance(data, dict) or "micro" not in data:
            raise CaseError(
                f"{summary}: not a calibration summary (a JSON object with micro, "
                "macro, errors, ...)",
                key="run",
            )
    _claim(args, run, new=False)
    path = rewrite_report(run)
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
        log.warning(
            "%d statements not run (PFC commands, calls of FISHTank functions): listed "
            "in the header of %s",
            len(imported.skipped),
            args.out,
        )
    log.info(
        "wrote %s (case %s; %d values converted with a change of convention, see its header)",
        args.out,
        imported.case.name,
        len(imported.converted),
    )
    return EXIT_OK


def _failure(exc: BaseException) -> tuple[int, str]:
    """The exit code and the one-line message of an exception that ended a command."""
    from fjcal.outdir import OutputError

    text = _one_line(str(exc)) or type(exc).__name__
    if isinstance(exc, OutputError):
        return EXIT_INPUT, f"refused: {text}"
    if isinstance(exc, (ValueError, FileNotFoundError, NotADirectoryError, IsADirectoryError)):
        if isinstance(exc, OSError) and exc.filename and exc.strerror:
            text = f"{exc.filename}: {exc.strerror}"
        return EXIT_INPUT, f"bad input: {text}"
    if isinstance(exc, MemoryError):
        return EXIT_FAILED, f"out of memory: {text} (a smaller packing.resolution or specimen?)"
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return EXIT_FAILED, f"failed: {where}{exc.strerror or text}"
    if isinstance(exc, RuntimeError):  # LAMMPS, packing, MPI task errors
        return EXIT_FAILED, f"failed: {text}"
    return EXIT_FAILED, (
        f"failed: {type(exc).__name__}: {text} (an internal error; --verbose shows the traceback)"
    )


def _dispatch(args: argparse.Namespace, executor) -> int:
    if args.command == "pack":
        return cmd_pack(args)
    if args.command == "test":
        return cmd_test(args, executor)
    if args.command == "calibrate":
        return cmd_calibrate(args, executor)
    if args.command == "import-fishtank":
        return cmd_import_fishtank(args)
    return cmd_report(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; the exit code (0, 1 or 2; 130 when interrupted). See the module
    docstring for the error contract."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    from fjcal.parallel import get_executor

    try:
        # calibrate spreads tests over the ranks; test runs one LAMMPS over all of them (its
        # executor only says which rank is the root that holds --out and writes)
        mode = {"calibrate": getattr(args, "parallel", "serial"), "test": "auto"}
        executor = get_executor(mode.get(args.command, "serial"))
    except Exception as exc:
        _configure_logging(args.verbose, args.quiet)
        code, text = _failure(exc)
        log.error("%s", text, exc_info=exc if args.verbose else None)
        return code
    _configure_logging(args.verbose, args.quiet, executor.rank)
    try:
        with contextlib.ExitStack() as outputs:  # the output folders held (released on exit)
            args.outputs = outputs
            return _dispatch(args, executor)
    except KeyboardInterrupt:
        log.error("interrupted; results written so far are kept (resume with --resume)")
        return 130
    except Exception as exc:
        code, text = _failure(exc)
        log.error("%s", text, exc_info=exc if args.verbose else None)
        return code


if __name__ == "__main__":
    sys.exit(main())
