"""Lab-test plots (matplotlib, Agg canvas; no pyplot state).

* :func:`plot_stress_strain`: axial stress against axial and lateral strain with the volumetric
  strain, the peak and the damage thresholds marked.
* :func:`plot_damage`: crack counts and ``|delta eps_ratio|`` against axial strain, with the
  stress-strain curve (Tsang et al. 2023 Fig. 11).
* :func:`plot_triaxial`: the triaxial peaks with the fitted Hoek-Brown envelope and the
  Mohr-Coulomb line.
* :func:`plot_specimen`: the specimen at the end of a test with its cracks (tensile and shear in
  two colours) and the flat-joint force chains (Fig. 10), from the deck's ``final.dump``,
  ``joints.dump`` and ``cracks.dump`` (LAMMPS dump files, which OVITO also reads).
* :func:`plot_run`: the plots of one run directory, written next to its outputs.

Every function writes one image file and returns its path. Stresses are drawn in MPa, strains
in per cent; the data stay SI.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Mapping
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from numpy.typing import NDArray

from fjcal import measure

__all__ = [
    "plot_damage",
    "plot_run",
    "plot_specimen",
    "plot_stress_strain",
    "plot_triaxial",
    "read_dump",
]

log = logging.getLogger(__name__)

MPA = 1.0e-6
PERCENT = 100.0
TENSILE_COLOUR = "#d62728"
SHEAR_COLOUR = "#1f77b4"
COMPRESSION_COLOUR = "#222222"
TENSION_COLOUR = "#e377c2"
DPI = 150


def _save(fig: Figure, path: str | os.PathLike[str]) -> Path:
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    fig.savefig(out, dpi=DPI)
    return out


def _column(series: Mapping[str, Any], name: str) -> NDArray[np.float64]:
    if name not in series:
        raise KeyError(f"time series has no column {name!r} (columns: {', '.join(series)})")
    return np.asarray(series[name], dtype=float)


def _attr(result: Any, name: str) -> float:
    value = getattr(result, name, math.nan) if result is not None else math.nan
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


# --------------------------------------------------------------------------------------------
# time series


def plot_stress_strain(
    series: Mapping[str, Any],
    path: str | os.PathLike[str],
    *,
    result: Any = None,
    title: str | None = None,
    tension: bool = False,
) -> Path:
    """Axial stress vs axial strain (right) and lateral strain (left), volumetric strain on a
    second axis; peak, sigma_ci and sigma_cd marked when ``result`` carries them.

    Parameters
    ----------
    series
        Columns of a deck's ``timeseries.csv``.
    path
        Image file to write.
    result
        A UCS/tension/triaxial result (for the threshold markers), optional.
    title
        Figure title.
    tension
        The series is a tension test (tension-positive columns).
    """
    ea = _column(series, "axial_strain") * PERCENT
    el = _column(series, "lateral_strain") * PERCENT
    sa = _column(series, "axial_stress") * MPA
    fig = Figure(figsize=(7.0, 4.8))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(
        ea,
        sa,
        color="black",
        lw=1.4,
        label="axial strain (platens)" if not tension else "axial strain (grips)",
    )
    ax.plot(el, sa, color="0.45", lw=1.2, ls="--", label="lateral strain (region)")
    if "volumetric_strain" in series and not tension:
        ev = _column(series, "volumetric_strain") * PERCENT
        ax.plot(ev, sa, color="#2ca02c", lw=1.2, label="volumetric strain (region)")
    i_pk = int(np.argmax(sa))
    ax.plot([ea[i_pk]], [sa[i_pk]], "o", color="black", ms=5)
    for name, colour, label in (
        ("sigma_ci", "#ff7f0e", r"$\sigma_{ci}$"),
        ("sigma_cd", "#9467bd", r"$\sigma_{cd}$"),
    ):
        value = _attr(result, name) * MPA
        if math.isfinite(value):
            ax.axhline(value, color=colour, lw=0.9, ls=":", label=f"{label} = {value:.3g} MPa")
    ax.axvline(0.0, color="0.8", lw=0.6)
    ax.set_xlabel("strain (%)" + ("  [tension positive]" if tension else ""))
    ax.set_ylabel("axial stress (MPa)" + ("  [tension positive]" if tension else ""))
    ax.legend(loc="lower right" if tension else "lower left", fontsize=8, frameon=False)
    ax.set_title(title or ("Direct tension" if tension else "Axial stress and strains"))
    fig.tight_layout()
    return _save(fig, path)


def plot_damage(
    series: Mapping[str, Any],
    path: str | os.PathLike[str],
    *,
    result: Any = None,
    title: str | None = None,
) -> Path:
    """Crack counts and ``|delta eps_ratio|`` against axial strain, over the stress-strain curve
    (paper Fig. 11)."""
    ea = _column(series, "axial_strain") * PERCENT
    sa = _column(series, "axial_stress") * MPA
    ct = _column(series, "cracks_tensile")
    cs = _column(series, "cracks_shear")
    if "abs_delta_eps_ratio" in series:
        d = _column(series, "abs_delta_eps_ratio")
    else:
        d = measure.strain_ratio_change(
            _column(series, "axial_strain_region"), _column(series, "lateral_strain")
        )
    fig = Figure(figsize=(7.0, 6.4))
    top = fig.add_subplot(2, 1, 1)
    bottom = fig.add_subplot(2, 1, 2, sharex=top)
    top.plot(ea, sa, color="black", lw=1.4, label="axial stress")
    top.set_ylabel("axial stress (MPa)")
    twin = top.twinx()
    twin.plot(ea, ct, color=TENSILE_COLOUR, lw=1.1, label="tensile cracks")
    twin.plot(ea, cs, color=SHEAR_COLOUR, lw=1.1, label="shear cracks")
    twin.set_ylabel("cracks (element failures)")
    lines = top.get_lines() + twin.get_lines()
    top.legend(lines, [ln.get_label() for ln in lines], loc="upper left", fontsize=8, frameon=False)
    for name, colour in (("sigma_ci", "#ff7f0e"), ("sigma_cd", "#9467bd")):
        value = _attr(result, name)
        if math.isfinite(value):
            k = int(np.argmax(_column(series, "axial_stress") >= value))
            for a in (top, bottom):
                a.axvline(ea[k], color=colour, lw=0.9, ls=":")
    ok = np.isfinite(d)
    bottom.plot(ea[ok], d[ok], color="0.3", lw=0.8)
    bottom.set_yscale("log" if np.any(d[ok] > 0) else "linear")
    bottom.set_xlabel("axial strain (%)")
    bottom.set_ylabel(r"$|\Delta\epsilon_{ratio}|$")
    top.set_title(title or "Damage evolution")
    fig.tight_layout()
    return _save(fig, path)


def plot_triaxial(result: Any, path: str | os.PathLike[str], *, title: str | None = None) -> Path:
    """Triaxial peaks (sigma3, sigma1) with the Hoek-Brown envelope and the Mohr-Coulomb line.

    ``result`` is a :class:`fjcal.lab.TriaxialResult` (or anything with ``sigma3``, ``sigma1``,
    ``m_i``, ``sigma_ci_hb``, ``phi``, ``phi_mc``, ``c_mc``).
    """
    s3 = np.asarray(result.sigma3, dtype=float)
    s1 = np.asarray(result.sigma1, dtype=float)
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(s3 * MPA, s1 * MPA, "o", color="black", label="peaks")
    top = float(np.nanmax(s3)) if s3.size else 1.0
    x = np.linspace(0.0, 1.15 * top if top > 0 else 1.0, 100)
    m_i, sci = _attr(result, "m_i"), _attr(result, "sigma_ci_hb")
    if math.isfinite(m_i) and math.isfinite(sci) and sci > 0:
        y = measure.hoek_brown_sigma1(x, sci, m_i)
        ax.plot(
            x * MPA,
            np.asarray(y) * MPA,
            color="#d62728",
            label=f"Hoek-Brown: $m_i$ = {m_i:.3g}, $\\phi$ = {_attr(result, 'phi'):.3g}°",
        )
    phi_mc, c_mc = _attr(result, "phi_mc"), _attr(result, "c_mc")
    if math.isfinite(phi_mc) and math.isfinite(c_mc):
        k = measure.mc_k(phi_mc)
        ax.plot(
            x * MPA,
            (2.0 * c_mc * math.sqrt(k) + k * x) * MPA,
            color="#1f77b4",
            ls="--",
            label=f"Mohr-Coulomb: $\\phi$ = {phi_mc:.3g}°, c = {c_mc * MPA:.3g} MPa",
        )
    ax.set_xlabel(r"$\sigma_3$ (MPa)")
    ax.set_ylabel(r"$\sigma_1$ at peak (MPa)")
    ax.legend(fontsize=8, frameon=False, loc="upper left")
    ax.set_title(title or "Triaxial strength")
    fig.tight_layout()
    return _save(fig, path)


# --------------------------------------------------------------------------------------------
# dumps and the specimen picture


def read_dump(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Frames of a LAMMPS text dump (custom or local style).

    Returns
    -------
    list of dict
        Per frame: ``timestep`` (int) and one float array per column named in the
        ``ITEM: ATOMS``/``ITEM: ENTRIES`` line.
    """
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    frames: list[dict[str, Any]] = []
    i = 0
    while i < len(lines):
        if not lines[i].startswith("ITEM: TIMESTEP"):
            i += 1
            continue
        frame: dict[str, Any] = {"timestep": int(lines[i + 1].split()[0])}
        i += 2
        count = 0
        while i < len(lines) and lines[i].startswith("ITEM:"):
            head = lines[i]
            if head.startswith("ITEM: NUMBER OF"):
                count = int(lines[i + 1].split()[0])
                i += 2
            elif head.startswith("ITEM: BOX BOUNDS"):
                i += 4
            elif head.startswith(("ITEM: ATOMS", "ITEM: ENTRIES")):
                names = head.split()[2:]
                rows = [ln.split() for ln in lines[i + 1 : i + 1 + count]]
                data = np.array(rows, dtype=float).reshape(count, len(names))
                for k, name in enumerate(names):
                    frame[name] = data[:, k]
                i += 1 + count
                break
            else:
                i += 1
        frames.append(frame)
    return frames


def plot_specimen(
    run_dir: str | os.PathLike[str],
    path: str | os.PathLike[str],
    *,
    until_step: int | None = None,
    from_step: int | None = None,
    rmul: float = 0.58,
    nr: int = 2,
    chains: bool = True,
    title: str | None = None,
) -> Path:
    """The specimen at the end of a test, its cracks and its force chains (paper Fig. 10).

    Cracks are drawn on the final configuration: each failed element as a segment along its
    joint's interface (length ``2 rmul min(R_i, R_j) / nr``), red for tension, blue for shear.
    Force chains join the centres of flat-jointed discs, line width proportional to the joint's
    normal force, dark for compression, pink for tension.

    Parameters
    ----------
    run_dir
        A lab-test run directory (``final.dump``, ``joints.dump``, ``cracks.dump``).
    path
        Image file to write.
    until_step, from_step
        Draw only the cracks formed in this step range (e.g. up to the peak step).
    rmul, nr
        Flat-joint radius multiplier and elements per joint (crack segment length).
    chains
        Draw the force chains.
    title
        Figure title.
    """
    run = Path(run_dir)
    atoms = read_dump(run / "final.dump")[-1]
    ids = atoms["id"].astype(np.int64)
    order = np.argsort(ids)
    ids = ids[order]
    xy = np.column_stack([atoms["x"][order], atoms["y"][order]])
    rad = atoms["radius"][order]

    def index(tags: NDArray[np.float64]) -> NDArray[np.int64]:
        k = np.searchsorted(ids, tags.astype(np.int64))
        return np.clip(k, 0, len(ids) - 1)

    fig = Figure(figsize=(5.0, 8.0))
    ax = fig.add_subplot(1, 1, 1)
    ax.add_collection(
        EllipseCollection(
            2.0 * rad,
            2.0 * rad,
            np.zeros_like(rad),
            offsets=xy,
            units="xy",
            offset_transform=ax.transData,
            facecolors="#f2e6c9",
            edgecolors="#b0a080",
            linewidths=0.3,
        )
    )

    if chains and (run / "joints.dump").is_file():
        joints = read_dump(run / "joints.dump")[-1]
        if "fn" in joints and len(joints["fn"]):
            i, j = index(joints["id1"]), index(joints["id2"])
            fn = joints["fn"]
            scale = float(np.max(np.abs(fn))) or 1.0
            segments = np.stack([xy[i], xy[j]], axis=1)
            widths = 3.0 * np.abs(fn) / scale
            colours = np.where(fn >= 0.0, COMPRESSION_COLOUR, TENSION_COLOUR)
            keep = widths > 0.05
            ax.add_collection(
                LineCollection(
                    segments[keep], linewidths=widths[keep], colors=colours[keep], zorder=2
                )
            )

    n_t = n_s = 0
    if (run / "cracks.dump").is_file():
        frames = read_dump(run / "cracks.dump")
        cracks = frames[-1] if frames else {}
        if cracks.get("mode") is not None and len(cracks["mode"]):
            keep = np.ones(len(cracks["mode"]), dtype=bool)
            if until_step is not None:
                keep &= cracks["step"] <= until_step
            if from_step is not None:
                keep &= cracks["step"] >= from_step
            i, j = index(cracks["id1"][keep]), index(cracks["id2"][keep])
            elem = cracks["element"][keep]
            mode = cracks["mode"][keep]
            d = xy[j] - xy[i]
            dist = np.hypot(d[:, 0], d[:, 1])
            dist[dist == 0.0] = 1.0
            nvec = d / dist[:, None]
            tvec = np.column_stack([-nvec[:, 1], nvec[:, 0]])
            gap = dist - rad[i] - rad[j]
            centre = xy[i] + (rad[i] + 0.5 * gap)[:, None] * nvec
            half = rmul * np.minimum(rad[i], rad[j])
            length = 2.0 * half / nr
            xi = -half + (elem - 0.5) * length
            mid = centre + xi[:, None] * tvec
            segments = np.stack(
                [mid - 0.5 * length[:, None] * tvec, mid + 0.5 * length[:, None] * tvec], axis=1
            )
            colours = np.where(mode == 1, TENSILE_COLOUR, SHEAR_COLOUR)
            ax.add_collection(LineCollection(segments, linewidths=1.6, colors=colours, zorder=3))
            n_t, n_s = int(np.sum(mode == 1)), int(np.sum(mode == 2))

    pad = float(rad.max()) if rad.size else 0.0
    ax.set_xlim(float(xy[:, 0].min()) - 2 * pad, float(xy[:, 0].max()) + 2 * pad)
    ax.set_ylim(float(xy[:, 1].min()) - 2 * pad, float(xy[:, 1].max()) + 2 * pad)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title or f"cracks: {n_t} tensile (red), {n_s} shear (blue)", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _result_from_json(path: Path) -> Any:
    """A ``result.json`` as an object with attributes (null -> NaN), stages included."""

    def convert(data: Any) -> Any:
        if isinstance(data, dict):
            return SimpleNamespace(**{k: convert(v) for k, v in data.items()})
        if isinstance(data, list):
            return [convert(v) for v in data]
        return math.nan if data is None else data

    result = convert(json.loads(path.read_text(encoding="utf-8")))
    for stage in getattr(result, "stages", None) or []:
        if isinstance(getattr(stage, "run_dir", None), str):
            stage.run_dir = Path(stage.run_dir)
    return result


def plot_run(run_dir: str | os.PathLike[str], result: Any = None) -> list[Path]:
    """The plots of one lab-test run directory, written into it.

    UCS and triaxial stages: ``stress_strain.png``, ``damage.png``, ``specimen.png``; tension:
    ``stress_strain.png``, ``specimen.png``; a triaxial series (``result`` a TriaxialResult):
    ``triaxial.png`` plus each stage's plots.
    """
    from fjcal.lab.run import read_status, read_timeseries

    run = Path(run_dir)
    out: list[Path] = []
    if result is None and (run / "result.json").is_file():
        result = _result_from_json(run / "result.json")
    stages = getattr(result, "stages", None)
    if stages:
        out.append(plot_triaxial(result, run / "triaxial.png"))
        for stage in stages:
            if stage.run_dir is not None:
                out += plot_run(stage.run_dir, stage)
        return out
    status = read_status(run / "status.yaml") if (run / "status.yaml").is_file() else {}
    test = str(status.get("test", getattr(result, "test", "")))
    if (run / "timeseries.csv").is_file():
        series = read_timeseries(run / "timeseries.csv")
        if len(series.get("step", ())) >= 2:
            out.append(
                plot_stress_strain(
                    series, run / "stress_strain.png", result=result, tension=test == "tension"
                )
            )
            if test != "tension":
                out.append(plot_damage(series, run / "damage.png", result=result))
    if (run / "final.dump").is_file():
        start = status.get("load_step0")
        out.append(
            plot_specimen(
                run,
                run / "specimen.png",
                from_step=int(start) if start is not None and start >= 0 else None,
            )
        )
    return out
