"""Forward check against the paper: Table 5 micro-properties in, macro-properties beside Table 4.

For every reading of the radius multiplier lambda (default: 0.58 as printed in Table 3, and 1.0,
FISHTank's default ``fjm_rmulVal``) and every one of N packings (default 3; packing k uses seed
``case seed + k``, recorded), this packs the Rewan specimen (Table 3, the case's resolution,
R = 20) and runs the UCS, direct-tension and full triaxial series (phi and m_i from the
Hoek-Brown fit, sigma3 from 0 to ``sigma3_max_ratio`` x the target sigma_c, as the calibration
does) with the case's micro-properties (Table 5) at the case's rate (the paper's, Eq 4). It
prints, and writes to ``OUT/table5.json`` and ``OUT/table5.md``, the mean and sample standard
deviation over the packings of every property beside Table 4: E, nu, |sigma_t|, sigma_c,
sigma_c/|sigma_t|, phi, m_i, sigma_ci/sigma_c (lateral-strain response and crack onset) and
sigma_cd/sigma_c. A report, not a test.

The tests run through the calibration's lab (:class:`fjcal.calibrate.lammps_lab.LammpsLab`):
resumable (a test already finished in OUT with the same inputs is read back, not rerun; so is a
packed specimen), and under ``mpiexec -n N`` the specimens are packed side by side and the tests
of each (reading, packing) spread over the ranks (:mod:`fjcal.parallel`)::

    python bench/forward_rewan.py --out runs/table5
    mpiexec -n 2 python bench/forward_rewan.py --out runs/table5 [--packings 3] [--rate-check]
    python bench/forward_rewan.py --out /tmp/toy --resolution 8 --step-strain 1e-6 \\
        --packings 1 --stages 2                                     # a smoke run, minutes

``--rate-check`` repeats the UCS and tension tests of packing 0 at half the rate (the
quasi-static criterion: changes < 2 %). A second run into the same OUT with other settings stops
(exit 2) instead of overwriting what is there.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import statistics
import sys
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjcal.config import Case, CaseError, Micro, Packing, load_case
from fjcal.parallel import get_executor

log = logging.getLogger("bench.forward")

# Table 4 (PFC2D, Tsang et al. 2023) and the damage thresholds of Sect. 5.2
TABLE4: dict[str, float] = {
    "E": 9.70e9,
    "nu": 0.190,
    "sigma_t": 3.00e6,
    "sigma_c": 32.40e6,
    "ratio": 10.80,
    "phi": 54.70,
    "ci_ratio": 0.46,
    "cd_ratio": 0.83,
}
# (key, column heading, scale to the shown unit, format)
COLUMNS: tuple[tuple[str, str, float, str], ...] = (
    ("E", "E (GPa)", 1e-9, ".2f"),
    ("nu", "nu", 1.0, ".3f"),
    ("sigma_t", "abs(sigma_t) (MPa)", 1e-6, ".2f"),
    ("sigma_c", "sigma_c (MPa)", 1e-6, ".1f"),
    ("ratio", "sigma_c/abs(sigma_t)", 1.0, ".1f"),
    ("phi", "phi (deg)", 1.0, ".1f"),
    ("m_i", "m_i", 1.0, ".1f"),
    ("ci_ratio", "sigma_ci/sigma_c (LSR)", 1.0, ".2f"),
    ("ci_cracks_ratio", "sigma_ci/sigma_c (crack onset)", 1.0, ".2f"),
    ("cd_ratio", "sigma_cd/sigma_c", 1.0, ".2f"),
)
EXIT_INPUT = 2


@dataclass(frozen=True)
class _Pack:
    """One specimen to pack (picklable, for the executor); reuses a finished one."""

    packing: Packing
    directory: Path
    seed: int
    micro: Micro

    def __call__(self, _: object = None) -> dict[str, Any]:
        from fjcal.specimen import pack

        info_file = self.directory / "specimen.json"
        if not info_file.is_file():
            t0 = time.perf_counter()
            pack(self.packing, self.directory, seed=self.seed, micro=self.micro)
            log.info("packed %s in %.0f s", self.directory, time.perf_counter() - t0)
        return json.loads(info_file.read_text())


def _run(task: _Pack) -> dict[str, Any]:
    return task()


def packing_seed(case_seed: int, k: int) -> int:
    """The seed of packing ``k`` (packing 0 is the case's own specimen)."""
    return case_seed + k


def reading_case(base: Case, rmul: float, k: int) -> Case:
    """``base`` with lambda = ``rmul`` and the seed of packing ``k``."""
    return replace(base, seed=packing_seed(base.seed, k), packing=replace(base.packing, rmul=rmul))


def macro_of(results: Mapping[str, Any]) -> dict[str, float]:
    """The compared properties of one packing (NaN where a test failed)."""
    nan = math.nan
    ucs, ten, tri = results.get("ucs"), results.get("tension"), results.get("triaxial")
    ok = [r is not None and r.success for r in (ucs, ten, tri)]
    sigma_c = ucs.sigma_c if ok[0] else nan
    sigma_t = ten.sigma_t if ok[1] else nan
    return {
        "E": ucs.E if ok[0] else nan,
        "nu": ucs.nu if ok[0] else nan,
        "sigma_t": sigma_t,
        "sigma_c": sigma_c,
        "ratio": sigma_c / sigma_t if ok[0] and ok[1] and sigma_t else nan,
        "phi": tri.phi if ok[2] else nan,
        "m_i": tri.m_i if ok[2] else nan,
        "ci_ratio": ucs.sigma_ci / sigma_c if ok[0] else nan,
        "ci_cracks_ratio": ucs.sigma_ci_cracks / sigma_c if ok[0] else nan,
        "cd_ratio": ucs.sigma_cd / sigma_c if ok[0] else nan,
    }


def summarize(values: Sequence[float]) -> dict[str, float]:
    """Mean, sample standard deviation (NaN for fewer than 2) and count of the finite values."""
    finite = [float(v) for v in values if math.isfinite(v)]
    n = len(finite)
    return {
        "mean": statistics.fmean(finite) if n else math.nan,
        "sd": statistics.stdev(finite) if n > 1 else math.nan,
        "n": n,
    }


def _cell(stat: Mapping[str, float], key: str, scale: float, fmt: str, packings: int) -> str:
    if not stat["n"]:
        return "n/a"
    text = format(stat["mean"] * scale, fmt)
    if stat["n"] > 1:
        text += " ± " + format(stat["sd"] * scale, fmt)
    if key in TABLE4:
        text += f" ({stat['mean'] / TABLE4[key] - 1:+.1%})"
    if stat["n"] < packings:
        text += f" [{stat['n']} of {packings}]"
    return text


def markdown_table(summary: Mapping[str, Mapping[str, Mapping[str, float]]], packings: int) -> str:
    """Table 4 and the mean ± sd (difference from Table 4) of every reading."""
    head = "| reading | packings | " + " | ".join(c[1] for c in COLUMNS) + " |"
    rule = "|---|---:|" + "---:|" * len(COLUMNS)
    rows = [head, rule]
    paper = " | ".join(format(TABLE4[k] * s, f) if k in TABLE4 else "-" for k, _, s, f in COLUMNS)
    rows.append(f"| Table 4 (PFC2D) | - | {paper} |")
    for label, stats in summary.items():
        cells = " | ".join(_cell(stats[k], k, s, f, packings) for k, _, s, f in COLUMNS)
        rows.append(f"| {label} | {packings} | {cells} |")
    return "\n".join(rows)


def _settings(args: argparse.Namespace, base: Case, readings: Sequence[float]) -> dict[str, Any]:
    return {
        "case": str(Path(args.case).resolve()),
        "resolution": base.packing.resolution,
        "step_strain": base.loading.step_strain,
        "triaxial_stages": base.loading.triaxial_stages,
        "case_seed": base.seed,
        "readings": list(readings),
        "seeds": [packing_seed(base.seed, k) for k in range(args.packings)],
        "micro": base.micro.to_dict(),
        "rate_check": bool(args.rate_check),
        "tests": list(_tests(args)),
    }


def _check_settings(out: Path, settings: Mapping[str, Any]) -> None:
    """Stop if OUT holds runs made with other settings (nothing there is overwritten)."""
    path = out / "forward-settings.json"
    if path.is_file():
        before = json.loads(path.read_text())
        same = {k: before.get(k) == v for k, v in settings.items()}
        grown = all(same[k] for k in same if k not in ("seeds", "readings", "rate_check", "tests"))
        if not grown:
            diff = ", ".join(
                f"{k}: {before.get(k)!r} there, {settings[k]!r} now"
                for k, ok in same.items()
                if not ok
            )
            raise CaseError(f"{out}: holds runs with other settings ({diff}); use a new --out")


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/table5"))
    parser.add_argument(
        "--case",
        type=Path,
        default=ROOT / "inputs" / "rewan-table5.yaml",
        help="case file: packing, micro-properties, loading (lambda is set by --readings)",
    )
    parser.add_argument(
        "--readings", default="0.58,1.0", help="comma-separated lambda values (packing.rmul) to run"
    )
    parser.add_argument("--packings", type=int, default=3, help="packings per reading")
    parser.add_argument("--resolution", type=int, help="override packing.resolution")
    parser.add_argument("--step-strain", type=float, help="override loading.step_strain")
    parser.add_argument("--stages", type=int, help="override loading.triaxial_stages (>= 2)")
    parser.add_argument(
        "--rate-check",
        action="store_true",
        help="also run the UCS and tension tests of packing 0 at half the rate",
    )
    parser.add_argument(
        "--tests",
        default="ucs,tension,triaxial",
        help="comma-separated tests to run (e.g. ucs,tension first, the triaxial series in a "
        "second run into the same --out, which reuses them)",
    )
    return parser.parse_args(argv)


def _tests(args: argparse.Namespace) -> tuple[str, ...]:
    """The tests to run, in the lab's order; CaseError for an unknown name."""
    wanted = [t.strip() for t in args.tests.split(",") if t.strip()]
    allowed = ("ucs", "tension", "triaxial")
    bad = [t for t in wanted if t not in allowed]
    if bad or not wanted:
        raise CaseError(
            f"--tests = {args.tests!r}: must be a comma-separated subset of {', '.join(allowed)}"
        )
    return tuple(t for t in allowed if t in wanted)


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    from fjcal.calibrate.lammps_lab import LammpsLab

    executor = get_executor("auto")
    try:
        base = load_case(args.case)
        if args.resolution is not None:
            base = replace(base, packing=replace(base.packing, resolution=args.resolution))
        if args.step_strain is not None:
            base = replace(base, loading=replace(base.loading, step_strain=args.step_strain))
        if args.stages is not None:
            base = replace(base, loading=replace(base.loading, triaxial_stages=args.stages))
        readings = [float(x) for x in args.readings.split(",") if x.strip()]
        cases = {
            (lam, k): reading_case(base, lam, k) for lam in readings for k in range(args.packings)
        }
        if args.packings < 1 or not readings:
            raise CaseError("--packings must be >= 1 and --readings must name a lambda")
        out = args.out.resolve()
        settings = _settings(args, base, readings)
        _check_settings(out, settings)
    except (CaseError, ValueError) as exc:
        log.error("bad input: %s", exc)
        return EXIT_INPUT
    if executor.is_root:
        out.mkdir(parents=True, exist_ok=True)
        (out / "forward-settings.json").write_text(json.dumps(settings, indent=2))

    def run_dir(lam: float, k: int) -> Path:
        return out / f"lambda-{lam:g}" / f"packing-{k}"

    t0 = time.perf_counter()
    packs = [
        _Pack(c.packing, run_dir(lam, k) / "specimen", c.seed, c.micro)
        for (lam, k), c in cases.items()
    ]
    infos = dict(zip(cases, executor.map(_run, packs), strict=True))
    records: dict[str, list[dict[str, Any]]] = {}
    summary: dict[str, dict[str, dict[str, float]]] = {}
    report: dict[str, Any] = {"settings": settings, "table4": TABLE4, "ranks": executor.size}
    for lam in readings:
        label = f"lambda {lam:g}" + (
            " (Table 3 as printed)"
            if lam == 0.58
            else " (FISHTank's default)"
            if lam == 1.0
            else ""
        )
        rows = records.setdefault(label, [])
        for k in range(args.packings):
            case = cases[(lam, k)]
            lab = LammpsLab(case, run_dir(lam, k), executor=executor, resume=True)
            lab.prepare()
            results = {t: r[0] for t, r in lab.run(case.micro, _tests(args)).items()}
            info = infos[(lam, k)]
            row = {
                "packing": k,
                "seed": case.seed,
                "run_dir": str(run_dir(lam, k)),
                "specimen": {
                    key: info[key] for key in ("n_particles", "n_joints", "bcn", "porosity")
                },
                "sigma3": list(lab.sigma3_stages()),
                "macro": macro_of(results),
                "failed": {t: r.reason for t, r in results.items() if not r.success},
                "wall_time": {t: r.wall_time for t, r in results.items()},
            }
            if args.rate_check and k == 0:
                row["half_rate_change"] = _half_rate(case, run_dir(lam, k), executor, results)
            rows.append(row)
            if executor.is_root:
                report["readings"] = records
                (out / "table5.json").write_text(json.dumps(report, indent=2, default=str))
        summary[label] = {key: summarize([r["macro"][key] for r in rows]) for key, *_ in COLUMNS}
    report["summary"] = summary
    report["wall_time_total"] = time.perf_counter() - t0
    if not executor.is_root:
        return 0
    table = markdown_table(summary, args.packings)
    seeds = ", ".join(str(s) for s in settings["seeds"])
    stages = records[next(iter(records))][0]["sigma3"]
    caption = (
        f"Table 5 micro-properties (`{Path(args.case).name}`), R = "
        f"{base.packing.resolution}, step strain {base.loading.step_strain:g}, "
        f"{args.packings} packing(s) per reading (seeds {seeds}); mean ± sample sd "
        "(difference of the mean from Table 4; n/a: no value, e.g. phi and m_i need >= 3 stages; "
        "failed tests are listed below the table); phi from the Hoek-Brown fit over sigma3 = "
        + ", ".join(f"{s / 1e6:.3g}" for s in stages)
        + " MPa; "
        f"{executor.size} rank(s), {report['wall_time_total']:.0f} s."
    )
    (out / "table5.md").write_text(caption + "\n\n" + table + "\n")
    (out / "table5.json").write_text(json.dumps(report, indent=2, default=str))
    print(caption)
    print(table)
    for label, rows in records.items():
        for row in rows:
            for test, reason in row["failed"].items():
                print(f"{label}, packing {row['packing']}: {test} FAILED: {reason}")
            if "half_rate_change" in row:
                print(
                    f"{label}, packing {row['packing']}, half the rate: "
                    + ", ".join(f"{k} {v:+.2%}" for k, v in row["half_rate_change"].items())
                )
    return 0


def _half_rate(
    case: Case, directory: Path, executor: Any, full: Mapping[str, Any]
) -> dict[str, float]:
    """UCS and tension of this packing at half the rate; relative changes from ``full``."""
    from fjcal.calibrate.lammps_lab import LammpsLab

    half = replace(case, loading=replace(case.loading, step_strain=case.loading.step_strain / 2))
    where = directory / "half-rate"
    if executor.is_root and not (where / "specimen").exists():
        where.mkdir(parents=True, exist_ok=True)
        (where / "specimen").symlink_to(directory / "specimen")  # the same specimen
    executor.barrier()
    lab = LammpsLab(half, where, executor=executor, resume=True)
    lab.prepare()
    res = {t: r[0] for t, r in lab.run(case.micro, ("ucs", "tension")).items()}
    a, b = macro_of(full), macro_of({**res, "triaxial": None})
    return {k: b[k] / a[k] - 1.0 for k in ("E", "nu", "sigma_c", "sigma_t")}


if __name__ == "__main__":
    sys.exit(main())
