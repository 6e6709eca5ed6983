"""Calibration report: ``RUN/report.md`` with the paper's Tables 4 and 5 and a Fig. 9 plot.

:func:`write_calibration_report` is what follows a calibration (``fjcal calibrate`` calls it,
and so can a Python-API user of :func:`fjcal.calibrate.calibrate`): it runs the UCS test at the
calibrated micro-properties through the calibration's lab (a lab that keeps finished tests
serves it from there), copies that run's damage figure (Fig. 11) to ``RUN/damage.png`` and
writes the report. :func:`write_report` takes a :class:`~fjcal.calibrate.CalibrationResult` (or
the ``calibration.json`` mapping) and the calibration record; :func:`rewrite_report` rebuilds
the report of a finished (or interrupted) run directory from its files alone.

* Table 4 shape: property, target, calibrated value, error (%).
* Table 5 shape: micro-property, calibrated value, micro/macro ratio ``R`` (micro value divided
  by the target of its macro-property, e.g. ``R = kn/ks / nu``).
* ``calibration-record.png``: the error of each pair at each evaluation with the tolerance band
  (like the paper's Fig. 9).
* Damage evolution: ``sigma_ci/sigma_c`` and ``sigma_cd/sigma_c`` from a UCS result.

Size: about 600 lines, over the house's ~500: one job, the report's text (Tables 4 and 5,
the levels, the verification, the record, the final UCS that feeds it); the figures are in
:mod:`fjcal.plots`.
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fjcal.calibrate.record import RECORD_JSONL, SUMMARY_JSON, read_record
from fjcal.calibrate.results import noise_note

if TYPE_CHECKING:
    from fjcal.calibrate import CalibrationResult, Lab, Measured

__all__ = [
    "DAMAGE_PNG",
    "RECORD_PNG",
    "REPORT_MD",
    "final_ucs",
    "plot_record",
    "record_paths",
    "rewrite_report",
    "table4",
    "table5",
    "write_calibration_report",
    "write_report",
]

logger = logging.getLogger(__name__)

REPORT_MD = "report.md"
RECORD_PNG = "calibration-record.png"
DAMAGE_PNG = "damage.png"

_GPA, _MPA = 1e-9, 1e-6

# (key, label, scale to display units, decimals)
_TABLE4 = (
    ("nu", "Poisson's ratio, nu", 1.0, 3),
    ("E", "Young's modulus, E (GPa)", _GPA, 2),
    ("sigma_t", "Uniaxial tensile strength, abs(sigma_t) (MPa)", _MPA, 2),
    ("sigma_c", "Uniaxial compressive strength, sigma_c (MPa)", _MPA, 2),
    ("ratio", "Compressive-tensile strength ratio, sigma_c/abs(sigma_t)", 1.0, 2),
    ("phi", "Internal friction angle, phi (deg)", 1.0, 2),
)

_TABLE4_KEYS = tuple(key for key, *_ in _TABLE4)

_PAIR_LABELS = {
    "ratio": "c_b/sigma_b <-> sigma_c/|sigma_t|",
    "kratio": "kn/ks <-> nu",
    "emod": "E_c <-> E",
    "ten": "sigma_b <-> |sigma_t|",
    "coh": "c_b <-> sigma_c",
    "fa": "phi_b <-> phi",
    "coh (final)": "c_b <-> sigma_c (final)",
    "verify": "verification",
}


def _summary(result: Any) -> dict[str, Any]:
    if isinstance(result, Mapping):
        return dict(result)
    to_dict = getattr(result, "to_dict", None)
    if to_dict is None:
        raise TypeError(
            f"result = {type(result).__name__}: must be a CalibrationResult or the "
            "calibration.json mapping"
        )
    return dict(to_dict())


def _num(value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return math.nan
    return x


def _cell(value: float, scale: float, decimals: int) -> str:
    return "N/A" if not math.isfinite(value) else f"{value * scale:.{decimals}f}"


def _pct(x: float) -> str:
    return "N/A" if not math.isfinite(x) else f"{100 * x:+.2f}"


def table4(summary: Mapping[str, Any]) -> str:
    """Markdown table of target vs calibrated macro-properties (paper Table 4 shape).

    With several packings per evaluation the calibrated value is their mean and a column gives
    its standard error (% of the target) beside the error; with a held-out verification
    (``verification``) three columns give its mean, standard deviation (n packings) and error.
    """
    targets = summary.get("targets") or {}
    macro = summary.get("macro") or {}
    errors = summary.get("errors") or {}
    ses = summary.get("standard_errors") or {}
    held = summary.get("verification") or {}
    with_se = any(v is not None for v in ses.values())
    head = "| Laboratory property | Target value | Calibrated value | Error (%) |"
    rule = "|---|---:|---:|---:|"
    if with_se:
        head += " SE (%) |"
        rule += "---:|"
    if held:
        head += " Held-out mean | Held-out sd (n) | Held-out error (%) |"
        rule += "---:|---:|---:|"
    rows = [head, rule]
    for key, label, scale, dec in _TABLE4:
        target = _num(targets.get(key))
        row = (
            f"| {label} | {_cell(target, scale, dec)} | "
            f"{_cell(_num(macro.get(key)), scale, dec)} | {_pct(_num(errors.get(key)))} |"
        )
        if with_se:
            se = _num(ses.get(key))
            row += f" {'N/A' if not math.isfinite(se) else f'{100 * se / target:.2f}'} |"
        if held:
            h = held.get(key) or {}
            sd = _cell(_num(h.get("sd")), scale, dec + 1)
            row += (
                f" {_cell(_num(h.get('mean')), scale, dec)} | {sd} ({h.get('n', 0)}) | "
                f"{_pct(_num(h.get('error')))} |"
            )
        rows.append(row)
    phi_j = _num(targets.get("phi_j"))
    extra = (" N/A |" if with_se else "") + (" N/A | N/A | N/A |" if held else "")
    rows.append(
        f"| Discontinuity friction angle, phi_j (deg) | {_cell(phi_j, 1.0, 2)} | N/A | N/A |"
        + extra
    )
    return "\n".join(rows)


def table5(summary: Mapping[str, Any]) -> str:
    """Markdown table of calibrated micro-properties and ratios R (paper Table 5 shape).

    ``R`` is the micro value divided by the target of its macro-property: ``kn/ks / nu``,
    ``E_c / E``, ``sigma_b / |sigma_t|``, ``c_b / sigma_c``, ``(c_b/sigma_b) /
    (sigma_c/|sigma_t|)``, ``phi_b / phi``; the grain friction angle is compared to phi_j.
    """
    t = summary.get("targets") or {}
    m = summary.get("micro") or {}

    def ratio(a: float, b: float) -> float:
        return a / b if math.isfinite(a) and math.isfinite(b) and b != 0.0 else math.nan

    fric = _num(m.get("fric"))
    phi_g = math.degrees(math.atan(fric)) if math.isfinite(fric) else math.nan
    emod, kratio = _num(m.get("emod")), _num(m.get("kratio"))
    ten, coh, fa = _num(m.get("ten")), _num(m.get("coh")), _num(m.get("fa"))
    cov = _num(m.get("strength_cov"))
    cb_sb = ratio(coh, ten)
    target_ratio = _num(t.get("ratio"))
    if not math.isfinite(target_ratio):
        target_ratio = ratio(_num(t.get("sigma_c")), _num(t.get("sigma_t")))
    rows = [
        "| | Micro-property | Calibrated value | Micro-macro ratio, R |",
        "|---|---|---:|---:|",
        (
            f"| Fixed | Grain friction angle, phi_g (deg) | {_cell(phi_g, 1.0, 2)} "
            f"(mu = {_cell(fric, 1.0, 2)}) | {_cell(ratio(phi_g, _num(t.get('phi_j'))), 1.0, 2)} |"
        ),
        f"| | Bond strength coefficient of variation, sigma_cov | {_cell(cov, 1.0, 2)} | N/A |",
        (
            f"| Variable | Bond normal-shear stiffness ratio, kn/ks | {_cell(kratio, 1.0, 2)} | "
            f"{_cell(ratio(kratio, _num(t.get('nu'))), 1.0, 2)} |"
        ),
        (
            f"| | Bond contact modulus, E_c (GPa) | {_cell(emod, _GPA, 2)} | "
            f"{_cell(ratio(emod, _num(t.get('E'))), 1.0, 2)} |"
        ),
        (
            f"| | Bond mean tensile strength, sigma_b (MPa) | {_cell(ten, _MPA, 2)} | "
            f"{_cell(ratio(ten, _num(t.get('sigma_t'))), 1.0, 2)} |"
        ),
        (
            f"| | Bond mean cohesion, c_b (MPa) | {_cell(coh, _MPA, 2)} | "
            f"{_cell(ratio(coh, _num(t.get('sigma_c'))), 1.0, 2)} |"
        ),
        (
            f"| | Bond cohesion-tensile strength ratio, c_b/sigma_b | {_cell(cb_sb, 1.0, 2)} | "
            f"{_cell(ratio(cb_sb, target_ratio), 1.0, 2)} |"
        ),
        (
            f"| | Bond friction angle, phi_b (deg) | {_cell(fa, 1.0, 2)} | "
            f"{_cell(ratio(fa, _num(t.get('phi'))), 1.0, 2)} |"
        ),
    ]
    return "\n".join(rows)


def _series_name(entry: Mapping[str, Any]) -> str:
    pair = str(entry.get("pair", "?"))
    return f"{pair} (final)" if entry.get("stage") == "final" else pair


def plot_record(entries: Sequence[Mapping[str, Any]], tolerance: float, path: str | Path) -> Path:
    """Plot each pair's error (%) against the evaluation number with the tolerance band.

    Parameters
    ----------
    entries
        Lines of ``record.jsonl`` (``eval``, ``pair``, ``stage``, ``pass``, ``error``,
        ``level``), the levels' records one after the other.
    tolerance
        Relative tolerance (the band is ``+-100 tolerance`` %).
    path
        PNG file to write.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    out = Path(path)
    fig = Figure(figsize=(8.0, 4.5), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    band = 100.0 * tolerance
    n = len(entries)
    ax.axhspan(-band, band, color="0.85", zorder=0, label=f"tolerance +-{band:g} %")
    ax.axhline(0.0, color="0.4", lw=0.8, zorder=1)
    # one line per run of consecutive evaluations of a pair; one colour per pair
    runs: list[tuple[str, list[int], list[float]]] = []
    last_pass = None
    last_level = entries[0].get("level", 1) if entries else 1
    last_run = None
    for i, entry in enumerate(entries, start=1):
        p = entry.get("pass")
        level = entry.get("level", 1)
        if level != last_level:  # a new level of calibration.levels: a solid line
            ax.axvline(i - 0.5, color="0.3", lw=1.0, zorder=1)
            ax.text(
                i - 0.3,
                0.98,
                f"level {level}",
                transform=ax.get_xaxis_transform(),
                fontsize=7,
                va="top",
            )
        elif last_pass is not None and p != last_pass:
            ax.axvline(i - 0.5, color="0.6", lw=0.6, ls=":", zorder=1)
        last_pass, last_level = p, level
        name = _series_name(entry)
        run = (level, p, entry.get("stage"), name)
        if run != last_run:
            runs.append((name, [], []))
            last_run = run
        err = _num(entry.get("error"))
        runs[-1][1].append(i)
        runs[-1][2].append(100.0 * err if math.isfinite(err) else math.nan)
    markers = "osD^vP*Xh"
    colours = [f"C{k}" for k in range(10)]
    styles: dict[str, tuple[str, str]] = {}
    for name, xs, ys in runs:
        if name not in styles:
            k = len(styles)
            styles[name] = (colours[k % 10], markers[k % len(markers)])
            label = _PAIR_LABELS.get(name, name)
        else:
            label = None
        colour, marker = styles[name]
        ax.plot(xs, ys, color=colour, marker=marker, ms=4, lw=0.9, label=label, zorder=2)
    # symmetric log scale: the tolerance band stays readable next to large first errors
    ax.set_yscale("symlog", linthresh=max(2.0 * band, 1.0))
    finite = [abs(y) for _, _, ys in runs for y in ys if math.isfinite(y)]
    top = max([3.0 * band, *finite]) if finite else 3.0 * band
    ax.set_ylim(-1.3 * top, 1.3 * top)
    ticks = sorted(
        {
            0.0,
            band,
            -band,
            *(
                s * 10.0**k
                for k in range(1, 6)
                for s in (1, -1)
                if 10.0**k <= 1.3 * top and 10.0**k > 2.0 * band
            ),
        }
    )
    ax.set_yticks(ticks)
    ax.set_yticklabels([f"{t:+g}" if t else "0" for t in ticks])
    ax.minorticks_off()
    ax.set_xlim(0.5, max(n, 1) + 0.5)
    ax.set_xlabel("evaluation (lab run)")
    ax.set_ylabel("error of the pair's macro-property (%)")
    ax.set_title("Calibration record")
    ax.legend(fontsize=7, loc="upper right", ncol=2)
    fig.tight_layout()
    fig.savefig(out)
    return out


def _damage(summary: Mapping[str, Any], ucs_result: Any, figure: str | None = None) -> list[str]:
    if ucs_result is not None:
        sc = _num(getattr(ucs_result, "sigma_c", math.nan))
        sci = _num(getattr(ucs_result, "sigma_ci", math.nan))
        scd = _num(getattr(ucs_result, "sigma_cd", math.nan))
        share = _num(getattr(ucs_result, "shear_crack_share", math.nan))
        source = "UCS test at the calibrated micro-properties"
    else:
        macro = summary.get("macro") or {}
        sc, sci, scd = (_num(macro.get(k)) for k in ("sigma_c", "sigma_ci", "sigma_cd"))
        share = _num(macro.get("shear_crack_share"))
        source = "last UCS test of the calibration"
    if not (math.isfinite(sc) and sc > 0 and (math.isfinite(sci) or math.isfinite(scd))):
        return []
    lines = [
        "## Damage evolution",
        "",
        (
            f"From the {source} (paper: sigma_ci/sigma_c = 0.46, sigma_cd/sigma_c = 0.83; "
            "laboratory ranges 0.42-0.47 and 0.78-0.90)."
        ),
        "",
        "| Threshold | Stress (MPa) | Normalised by sigma_c |",
        "|---|---:|---:|",
        f"| Peak, sigma_c | {sc * _MPA:.2f} | 1.00 |",
    ]
    for name, value in (("Crack initiation, sigma_ci", sci), ("Crack damage, sigma_cd", scd)):
        if math.isfinite(value):
            lines.append(f"| {name} | {value * _MPA:.2f} | {value / sc:.2f} |")
    if math.isfinite(share):
        lines += ["", f"Shear-crack share at peak: {100 * share:.1f} %."]
    if figure:
        lines += ["", f"![damage evolution (Fig. 11)]({figure})"]
    return [*lines, ""]


def _start_line(start: Any) -> str:
    """The warm start of a calibration, or the paper's iteration-1 values."""
    if not isinstance(start, dict):
        return "- Start: the paper's iteration-1 values (R = 1, kn/ks = 1)"
    return (
        f"- Warm start (`--start`): E_c {_num(start.get('emod')) / 1e9:.3g} GPa, kn/ks "
        f"{_num(start.get('kratio')):.3g}, sigma_b {_num(start.get('ten')) / 1e6:.3g} MPa, "
        f"c_b {_num(start.get('coh')) / 1e6:.3g} MPa, phi_b {_num(start.get('fa')):.3g} deg"
    )


def record_paths(summary: Mapping[str, Any], run_dir: str | Path) -> list[Path]:
    """The ``record.jsonl`` of every level of the calibration in ``run_dir``, in order."""
    run = Path(run_dir)
    dirs = [str(level.get("dir", ".")) for level in summary.get("levels") or ()] or ["."]
    return [run / d / RECORD_JSONL for d in dirs]


def _levels_table(summary: Mapping[str, Any]) -> list[str]:
    """The levels of a calibration with more than one (empty otherwise)."""
    levels = summary.get("levels") or []
    if len(levels) < 2:
        return []
    rows = [
        "## Levels",
        "",
        (
            "Each level starts from the previous level's micro-properties; in the calibration "
            "record below solid lines separate the levels."
        ),
        "",
        (
            "| Level | Folder | R | Step strain | Tolerance (%) | Packings | Evaluations | "
            "Wall time (s) | Outcome |"
        ),
        "|---:|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for lv in levels:
        rows.append(
            f"| {lv.get('level')} | {lv.get('dir')} | {lv.get('resolution')} | "
            f"{_num(lv.get('step_strain')):.3g} | {100 * _num(lv.get('tolerance')):.2f} | "
            f"{len(lv.get('replicates') or ())} | {lv.get('iterations')} | "
            f"{_num(lv.get('wall_time')):.0f} | `{lv.get('flag')}` |"
        )
    return [*rows, ""]


def _ensemble_lines(summary: Mapping[str, Any], tol: float) -> list[str]:
    """Where Table 4's numbers come from, and the properties the noise limits."""
    seeds = list(summary.get("replicates") or [summary.get("seed", "?")])
    n = len(seeds)
    lines = []
    where = summary.get("macro_eval")
    what = (
        f"the mean of {n} packings (seeds {', '.join(str(x) for x in seeds)}; SE: the standard "
        "error of the mean, % of the target)"
        if n > 1
        else f"one packing (seed {seeds[0]})"
    )
    if where is not None:
        lines.append(
            f"Calibrated values: evaluation {where} of the record (all targets at the calibrated "
            f"micro-properties), {what}."
        )
        failed = list(summary.get("failed_tests") or ())
        if failed:
            lines.append(
                f"The {', '.join(failed)} test failed in that evaluation: the properties it "
                "measures are missing from Table 4."
            )
    held = summary.get("verification")
    run = summary.get("verification_run") or {}
    if held:
        hs = ", ".join(str(x) for x in run.get("seeds", ()))
        lines.append(
            f"Held-out: the calibrated micro-properties on {len(run.get('seeds', ()))} packings "
            f"the calibration never used (seeds {hs}): mean, sample standard deviation (number "
            "of packings) and error of the mean. These are the figures to quote."
        )
        for seed, reason in (run.get("failed") or {}).items():
            lines.append(f"Held-out packing seed {seed} failed: {reason}.")
    elif run.get("skipped") or run.get("error"):
        lines.append(f"Held-out verification not made: {run.get('skipped') or run.get('error')}.")
    targets = summary.get("targets") or {}
    for key, se in (summary.get("standard_errors") or {}).items():
        target = _num(targets.get(key))
        rel = _num(se) / target if math.isfinite(target) and target else math.nan
        if key in _TABLE4_KEYS and math.isfinite(rel) and rel > 0.5 * tol:
            lines.append(f"**Noise:** {noise_note(key, rel, tol, n)}.")
    return [line for text in lines for line in (text, "")]


def write_report(
    result: Any,
    record_path: str | Path | Sequence[str | Path],
    out_dir: str | Path,
    ucs_result: Any = None,
    damage_figure: str | None = None,
) -> Path:
    """Write ``out_dir/report.md`` and ``out_dir/calibration-record.png``.

    Parameters
    ----------
    result
        A :class:`~fjcal.calibrate.CalibrationResult` or the ``calibration.json``
        mapping.
    record_path
        The run's ``record.jsonl``, or the records of its levels in order
        (:func:`record_paths`).
    out_dir
        Directory to write into.
    ucs_result
        Optional UCS result at the calibrated micro-properties (attributes ``sigma_c``,
        ``sigma_ci``, ``sigma_cd``, optionally ``shear_crack_share``) for the damage section;
        without it the thresholds of the last UCS of the calibration are used when recorded.
    damage_figure
        Optional file name (relative to ``out_dir``) of the stress-strain and crack plot of that
        UCS test (the paper's Fig. 11), shown in the damage section.

    Returns
    -------
    Path
        The report file.
    """
    summary = _summary(result)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [record_path] if isinstance(record_path, (str, Path)) else list(record_path)
    entries = [entry for path in paths for entry in read_record(path)]
    tol = _num(summary.get("tolerance"))
    png = plot_record(entries, tol if math.isfinite(tol) else 0.03, out / RECORD_PNG)
    converged = bool(summary.get("converged"))
    wall = _num(summary.get("wall_time"))
    lines = [
        "# Calibration report",
        "",
        (
            f"- Status: **{'converged' if converged else 'NOT converged'}** "
            f"(flag `{summary.get('flag', '?')}`)"
        ),
        f"- {summary.get('message', '')}",
        (
            f"- Method: {summary.get('method', '?')}, tolerance {100 * tol:.2f} %, "
            f"seed {summary.get('seed', '?')}"
        ),
        f"- Lab evaluations: {summary.get('iterations', len(entries))}, total wall time "
        f"{wall / 3600:.2f} h ({wall:.0f} s)"
        if math.isfinite(wall)
        else f"- Lab evaluations: {summary.get('iterations', len(entries))}",
        _start_line(summary.get("start")),
        "",
        *_levels_table(summary),
        "## Calibrated macro-properties (Table 4)",
        "",
        table4(summary),
        "",
        *_ensemble_lines(summary, tol if math.isfinite(tol) else 0.03),
        "## Calibrated micro-properties (Table 5)",
        "",
        table5(summary),
        "",
        "## Calibration record (Fig. 9)",
        "",
        f"![calibration record]({png.name})",
        "",
        (
            f"Each point is one lab evaluation; the shaded band is the +-{100 * tol:.2f} % "
            "tolerance; dotted lines separate the outer (phi_b) passes."
        ),
        "",
    ]
    lines += _damage(summary, ucs_result, damage_figure)
    report = out / REPORT_MD
    report.write_text("\n".join(lines), encoding="utf-8")
    logger.info("report written to %s", report)
    return report


def rewrite_report(run_dir: str | Path) -> Path:
    """Rebuild ``run_dir/report.md`` from ``calibration.json`` and ``record.jsonl``.

    Raises
    ------
    FileNotFoundError
        If ``run_dir`` has no ``calibration.json``.
    """
    run = Path(run_dir)
    summary_path = run / SUMMARY_JSON
    if not summary_path.is_file():
        raise FileNotFoundError(
            f"{summary_path}: no calibration summary (not a calibration run directory?)"
        )
    summary = json.loads(summary_path.read_text(encoding="utf-8"))
    return write_report(summary, record_paths(summary, run), run)


def final_ucs(lab: Lab, result: CalibrationResult) -> Measured | None:
    """The UCS test at the calibrated micro-properties, run through the calibration's ``lab``;
    None if it fails or cannot be had. Under MPI every rank must call it (the lab spreads its
    tests over the ranks)."""
    seed = result.replicates[0] if result.replicates else result.seed
    try:
        out = lab.run(result.micro, ("ucs",), (seed,))
        ucs = out["ucs"][0]
    except Exception:  # the report is still written without the damage section
        logger.exception("final UCS at the calibrated micro-properties failed")
        return None
    return ucs if ucs is not None and ucs.success else None


def _copy_damage_figure(ucs: Measured, out: Path) -> str | None:
    """Plot the UCS run and copy its damage figure into ``out``: its file name, or None."""
    if ucs.run_dir is None:
        return None
    import shutil

    from fjcal.plots import plot_run

    figure = None
    try:
        for png in plot_run(ucs.run_dir, ucs):
            if png.name == DAMAGE_PNG:
                shutil.copyfile(png, out / DAMAGE_PNG)
                figure = DAMAGE_PNG
    except Exception:  # plots are a convenience; the numbers are in the record
        logger.exception("plotting the final UCS test failed")
    return figure


def write_calibration_report(
    result: CalibrationResult, lab: Lab, out_dir: str | Path, *, is_root: bool = True
) -> Path | None:
    """Run the final UCS at the calibrated micro-properties and write the calibration report.

    Parameters
    ----------
    result
        The outcome of :func:`fjcal.calibrate.calibrate` in ``out_dir``.
    lab
        The lab the calibration ran with (:class:`fjcal.calibrate.Lab`).
    out_dir
        The calibration's run directory (with its ``record.jsonl``).
    is_root
        Write files (False on non-root MPI ranks, which still take part in the UCS test).

    Returns
    -------
    Path or None
        ``out_dir/report.md`` (None when not ``is_root``). With a UCS result the report has the
        damage section at the calibrated micro-properties and, when the lab kept the run's
        outputs, shows ``out_dir/damage.png`` (Fig. 11).
    """
    ucs = final_ucs(lab, result)
    if not is_root:
        return None
    out = Path(out_dir)
    figure = _copy_damage_figure(ucs, out) if ucs is not None else None
    return write_report(
        result, record_paths(result.to_dict(), out), out, ucs_result=ucs, damage_figure=figure
    )
