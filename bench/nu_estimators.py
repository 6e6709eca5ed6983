"""Strain, nu, E, crack and affine-bound estimators on the outputs of ``bench/nu_run.py`` (pure).

Every function takes plain arrays or a run directory and returns numbers; nothing is run.
Conventions as in :mod:`fjcal.measure`: compression positive, lateral bulging negative,
``nu = -d eps_l / d eps_a``; ``stress`` is the platen stress, fractions are of its rise to the
peak.

Estimators of nu (all on the same run):

regions (displacement-gradient least-squares fit of the discs inside at the zeroing, as the
deck's gauge): ``box80`` (the package's 0.8 W x 0.8 H box), ``box60``, ``box90``, ``all`` (every
disc), ``circ3`` (FISHTank's three circles of diameter 0.8 W on the axis spanning 0.8 H, the
mean of their gradients, fixed membership), ``circ3u`` (the same with PFC's moving membership:
increments between frames fitted on the discs inside at the start of each increment, summed),
``outer`` (width change between the left- and right-most discs of the middle 0.8 H, axial
strain from the platens), ``outer_box`` (the same lateral strain with the box80 axial strain);

windows (least squares on the samples up to the peak whose stress rise is in the window):
``o050`` through the origin over 0-50 % (the package's ``average_poisson``), ``l1050`` with an
intercept over 10-50 %, ``l0520`` with an intercept over 5-20 % (elastic), ``l0530`` 5-30 %,
``t50`` with an intercept over 40-60 % (tangent), ``s50`` secant at 50 %, ``lr50`` with an
intercept from the end of the loading-speed ramp to 50 %.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

WINDOWS: dict[str, tuple[str, float, float]] = {
    "o050": ("origin", 0.0, 0.5),
    "l1050": ("line", 0.10, 0.5),
    "l0520": ("line", 0.05, 0.20),
    "l0530": ("line", 0.05, 0.30),
    "t50": ("line", 0.40, 0.60),
    "s50": ("secant", 0.0, 0.5),
    "lr50": ("ramp", 0.0, 0.5),
}


# ----------------------------------------------------------------------------------------------
# files


def read_series(path: Path) -> dict[str, FloatArray]:
    lines = Path(path).read_text().splitlines()
    names = [n.strip() for n in lines[0].split(",")]
    rows = [r.split(",") for r in lines[1:] if r.strip()]
    data = np.array([[float(v) for v in r] for r in rows if len(r) == len(names)])
    return {n: data[:, k] for k, n in enumerate(names)}


def read_status(path: Path) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for line in Path(path).read_text().splitlines():
        if ":" in line:
            k, v = line.split(":", 1)
            try:
                out[k.strip()] = float(v)
            except ValueError:
                out[k.strip()] = v.strip()
    return out


def _frames(path: Path, count_item: str, data_item: str) -> tuple[list[int], list[str]]:
    """Timesteps and the data text of every frame of a LAMMPS dump (custom or local)."""
    steps: list[int] = []
    blocks: list[str] = []
    n = 0
    with Path(path).open() as fh:
        while True:
            line = fh.readline()
            if not line:
                break
            if line.startswith("ITEM: TIMESTEP"):
                steps.append(int(fh.readline()))
            elif line.startswith(count_item):
                n = int(fh.readline())
            elif line.startswith(data_item):
                blocks.append("".join(fh.readline() for _ in range(n)))
    return steps, blocks


def read_dump(path: Path, ncol: int) -> tuple[NDArray[np.int64], FloatArray]:
    """Frames of a ``dump custom`` file with constant atom count: steps (T,), data (T, N, ncol)."""
    steps, blocks = _frames(path, "ITEM: NUMBER OF ATOMS", "ITEM: ATOMS")
    data = np.array(" ".join(blocks).split(), dtype=float).reshape(len(steps), -1, ncol)
    return np.array(steps, dtype=np.int64), data


def read_local_dump(path: Path) -> tuple[NDArray[np.int64], list[FloatArray]]:
    """Frames of a ``dump local`` file (entries may vary): steps and one (n, ncol) array each."""
    steps, blocks = _frames(path, "ITEM: NUMBER OF ENTRIES", "ITEM: ENTRIES")
    frames = [np.array(b.split(), dtype=float).reshape(b.count("\n"), -1) for b in blocks]
    return np.array(steps, dtype=np.int64), frames


# ----------------------------------------------------------------------------------------------
# strain from positions


def gradients(x0: FloatArray, x: FloatArray) -> FloatArray:
    """Least-squares displacement gradients F (T, 2, 2) of ``x`` (T, n, 2) relative to ``x0``."""
    xc = x0 - x0.mean(axis=0)
    u = x - x0[None]
    u = u - u.mean(axis=1, keepdims=True)
    a = xc.T @ xc
    b = np.einsum("ni,tnj->tij", xc, u)  # sum X_i u_j
    ft = np.linalg.solve(a[None], b)  # (A^-1 B)[i, j] = dU_j/dX_i
    return np.transpose(ft, (0, 2, 1))


def axial_lateral(f: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Compression-positive axial (y) and lateral (x) strains of gradients (T, 2, 2)."""
    return -f[:, 1, 1], -f[:, 0, 0]


def moving_gradients(x: FloatArray, inside) -> FloatArray:  # type: ignore[no-untyped-def]
    """Summed incremental gradients with the membership ``inside(x_t) -> mask`` of each start."""
    out = np.zeros((x.shape[0], 2, 2))
    for t in range(1, x.shape[0]):
        m = inside(x[t - 1])
        out[t] = out[t - 1] + gradients(x[t - 1][m], x[t][m][None])[0]
    return out


def region_masks(x0: FloatArray, walls: dict[str, float]) -> dict[str, NDArray[np.bool_]]:
    xlo, xhi, ylo, yhi = walls["xlo"], walls["xhi"], walls["ylo"], walls["yhi"]
    w, h = xhi - xlo, yhi - ylo
    xc, yc = 0.5 * (xlo + xhi), 0.5 * (ylo + yhi)

    def box(fx: float, fy: float, dy: float = 0.0, dx: float = 0.0) -> NDArray[np.bool_]:
        return (np.abs(x0[:, 0] - xc - dx) <= 0.5 * fx * w) & (
            np.abs(x0[:, 1] - yc - dy) <= 0.5 * fy * h
        )

    out = {
        "box80": box(0.8, 0.8),
        "box60": box(0.6, 0.6),
        "box90": box(0.9, 0.9),
        "all": np.ones(len(x0), bool),
    }
    # sub-boxes of box80: 2 across x 4 along the axis (spatial variability inside a specimen)
    for i in range(2):
        for j in range(4):
            out[f"sub{i}{j}"] = (np.abs(x0[:, 0] - (xc - 0.2 * w + 0.4 * w * i)) <= 0.2 * w) & (
                np.abs(x0[:, 1] - (yc - 0.3 * h + 0.2 * h * j)) <= 0.1 * h
            )
    return out


def circles(walls: dict[str, float]) -> list[tuple[float, float, float]]:
    """FISHTank's three measurement circles (ft.fis _mvMpMake): (xc, yc, radius)."""
    xlo, xhi, ylo, yhi = walls["xlo"], walls["xhi"], walls["ylo"], walls["yhi"]
    w, h = xhi - xlo, yhi - ylo
    rad = 0.5 * 0.8 * min(w, h)
    off = 0.5 * 0.8 * max(w, h) - rad
    xc, yc = 0.5 * (xlo + xhi), 0.5 * (ylo + yhi)
    return [(xc, yc - off, rad), (xc, yc, rad), (xc, yc + off, rad)]


def outer_sets(
    x0: FloatArray, r: FloatArray, walls: dict[str, float], d_avg: float, band: float = 0.8
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Left- and right-most discs (within 0.25 D_avg of the extreme edge) of the middle band."""
    yc, h = 0.5 * (walls["ylo"] + walls["yhi"]), walls["yhi"] - walls["ylo"]
    mid = np.abs(x0[:, 1] - yc) <= 0.5 * band * h
    left_edge, right_edge = x0[:, 0] - r, x0[:, 0] + r
    lm = mid & (left_edge <= left_edge[mid].min() + 0.25 * d_avg)
    rm = mid & (right_edge >= right_edge[mid].max() - 0.25 * d_avg)
    return lm, rm


# ----------------------------------------------------------------------------------------------
# windows


def _rise(s: FloatArray) -> tuple[FloatArray, int, float]:
    s = s - s[0]
    i = int(np.argmax(s))
    return s, i, float(s[i])


def slope(
    x: FloatArray,
    y: FloatArray,
    stress: FloatArray,
    kind: str,
    lo: float,
    hi: float,
    *,
    ramp_end: int = 0,
    peak: float | None = None,
) -> float:
    """d y / d x by one window rule (``WINDOWS``); x, y relative to their first sample."""
    s, ipk, pk = _rise(stress)
    if peak is not None:
        pk = peak - stress[0]
        ipk = len(s) - 1 if s.max() < pk else int(np.argmax(s >= pk))
    x, y = x - x[0], y - y[0]
    idx = np.arange(len(s))
    pre = idx <= ipk
    if kind == "secant":
        j = int(np.argmax(pre & (s >= hi * pk)))
        if j == 0:
            return math.nan
        t = (hi * pk - s[j - 1]) / (s[j] - s[j - 1])
        return float(((1 - t) * y[j - 1] + t * y[j]) / ((1 - t) * x[j - 1] + t * x[j]))
    m = pre & (s <= hi * pk)
    if kind == "origin":
        return float(np.dot(x[m], y[m]) / np.dot(x[m], x[m]))
    if kind == "ramp":
        m &= idx >= ramp_end
    else:
        m &= s >= lo * pk
    if m.sum() < 3:
        return math.nan
    return float(np.polyfit(x[m], y[m], 1)[0])


def all_windows(
    ea: FloatArray,
    el: FloatArray,
    stress: FloatArray,
    *,
    ramp_end: int = 0,
    peak: float | None = None,
) -> dict[str, float]:
    return {k: -slope(ea, el, stress, *v, ramp_end=ramp_end, peak=peak) for k, v in WINDOWS.items()}


def moduli(
    ea: FloatArray, stress: FloatArray, *, ramp_end: int = 0, peak: float | None = None
) -> dict[str, float]:
    return {
        k: slope(ea, stress, stress, *v, ramp_end=ramp_end, peak=peak) for k, v in WINDOWS.items()
    }


# ----------------------------------------------------------------------------------------------
# one run


def ramp_end_index(steps: FloatArray, status: dict[str, Any], ramp_steps: int) -> int:
    start = float(status.get("load_step0", -1))
    if start < 0:
        return 0
    return int(np.searchsorted(steps, start + ramp_steps))


def deck_ramp_steps(run: Path) -> int:
    for line in (run / "ucs.lmp").read_text().splitlines():
        if line.startswith("variable        ramp_steps equal"):
            return int(float(line.split()[3]))
    return 0


def analyse_ucs(
    run: Path, *, peak: float | None = None, d_avg: float | None = None, with_moving: bool = True
) -> dict[str, Any]:
    """Every nu / E estimator of one UCS run with ``traj.dump`` (see module doc)."""
    run = Path(run)
    ser = read_series(run / "timeseries.csv")
    status = read_status(run / "status.yaml")
    spec = json.loads(
        (
            Path(json.loads((run / "diag.json").read_text())["specimen"]) / "specimen.json"
        ).read_text()
    )
    walls = spec["walls"]
    d_avg = d_avg or spec["d_avg"]
    out: dict[str, Any] = {"run": str(run), "status": status.get("status")}
    sa, steps = ser["axial_stress"], ser["step"]
    ramp = ramp_end_index(steps, status, deck_ramp_steps(run))
    out["ramp_end_sample"] = ramp
    out["ramp_end_fraction"] = float(
        (sa[min(ramp, len(sa) - 1)] - sa[0]) / ((peak or sa.max()) - sa[0])
    )
    out["series"] = {
        "nu": all_windows(
            ser["axial_strain_region"], ser["lateral_strain"], sa, ramp_end=ramp, peak=peak
        ),
        "nu_platen_axial": all_windows(
            ser["axial_strain"], ser["lateral_strain"], sa, ramp_end=ramp, peak=peak
        ),
        "E": moduli(ser["axial_strain"], sa, ramp_end=ramp, peak=peak),
        "E_region": moduli(ser["axial_strain_region"], sa, ramp_end=ramp, peak=peak),
    }
    if not (run / "traj.dump").is_file():
        return out
    fsteps, data = read_dump(run / "traj.dump", 3)
    _, ref = read_dump(run / "ref_all.dump", 4)
    ref = ref[0]
    x0, r = ref[:, 1:3], ref[:, 3]
    x = data[:, :, 1:3]
    # frames on sample steps, from the zeroing on
    keep = np.isin(fsteps, steps)
    fsteps, x = fsteps[keep], x[keep]
    rows = np.searchsorted(steps, fsteps)
    s_f, ea_platen = sa[rows], ser["axial_strain"][rows]
    # frames start at the first sample after zeroing: prepend the reference as sample 0
    if rows[0] != 0:
        x = np.concatenate([x0[None], x], axis=0)
        rows = np.concatenate([[0], rows])
        s_f, ea_platen = sa[rows], ser["axial_strain"][rows]
    ramp_f = int(np.searchsorted(rows, ramp))
    res: dict[str, dict[str, float]] = {}
    grads: dict[str, FloatArray] = {}
    for name, m in region_masks(x0, walls).items():
        f = gradients(x0[m], x[:, m])
        grads[name] = f
        ea, el = axial_lateral(f)
        res[name] = all_windows(ea, el, s_f, ramp_end=ramp_f, peak=peak)
    fc = [
        gradients(
            x0[(np.hypot(*(x0 - [cx, cy]).T) <= rad)], x[:, np.hypot(*(x0 - [cx, cy]).T) <= rad]
        )
        for cx, cy, rad in circles(walls)
    ]
    f3 = sum(fc) / 3.0
    grads["circ3"] = f3
    res["circ3"] = all_windows(*axial_lateral(f3), s_f, ramp_end=ramp_f, peak=peak)
    if with_moving:
        fm = (
            sum(
                moving_gradients(x, lambda p, c=c: np.hypot(*(p - [c[0], c[1]]).T) <= c[2])
                for c in circles(walls)
            )
            / 3.0
        )
        res["circ3u"] = all_windows(*axial_lateral(fm), s_f, ramp_end=ramp_f, peak=peak)
    lm, rm = outer_sets(x0, r, walls, d_avg)
    w0 = x0[rm, 0].mean() - x0[lm, 0].mean()
    el_out = -((x[:, rm, 0].mean(axis=1) - x[:, lm, 0].mean(axis=1)) - w0) / w0
    res["outer"] = all_windows(ea_platen, el_out, s_f, ramp_end=ramp_f, peak=peak)
    res["outer_box"] = all_windows(
        axial_lateral(grads["box80"])[0], el_out, s_f, ramp_end=ramp_f, peak=peak
    )
    out["frames"] = res
    out["n_frames"] = len(rows)
    out["n_outer"] = [int(lm.sum()), int(rm.sum())]
    # non-affine displacement of the box80 discs at 50 % of peak, relative to the disc size
    s_rel = s_f - s_f[0]
    j = int(np.argmax(s_rel >= 0.5 * ((peak or sa.max()) - sa[0])))
    m = region_masks(x0, walls)["box80"]
    xc = x0[m] - x0[m].mean(axis=0)
    u = x[j, m] - x0[m]
    u = u - u.mean(axis=0)
    na = u - xc @ grads["box80"][j].T
    out["nonaffine_rms_over_affine_rms"] = float(
        np.sqrt((na**2).sum(axis=1).mean() / ((xc @ grads["box80"][j].T) ** 2).sum(axis=1).mean())
    )
    return out


def crack_stats(
    run: Path, fractions: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0), d_avg: float | None = None
) -> dict[str, Any]:
    """Element failures before given fractions of the peak: counts, modes, where."""
    run = Path(run)
    ser = read_series(run / "timeseries.csv")
    status = read_status(run / "status.yaml")
    spec = json.loads(
        (
            Path(json.loads((run / "diag.json").read_text())["specimen"]) / "specimen.json"
        ).read_text()
    )
    walls, d_avg = spec["walls"], d_avg or spec["d_avg"]
    txt = (run / "cracks.dump").read_text().split("ITEM: ENTRIES")[-1].split("\n", 1)[1].split()
    c = np.array(txt, dtype=float).reshape(-1, 7) if txt else np.zeros((0, 7))
    c = c[c[:, 0] >= float(status["load_step0"])]
    sa, steps = ser["axial_stress"], ser["step"]
    ipk = int(np.argmax(sa))
    pk = sa[ipk] - sa[0]
    out: dict[str, Any] = {"n_elements": 2 * spec["n_joints"]}
    for f in fractions:
        j = int(np.argmax(sa - sa[0] >= f * pk)) if f < 1 else ipk
        sel = c[c[:, 0] <= steps[j]]
        near_platen = np.minimum(sel[:, 6] - walls["ylo"], walls["yhi"] - sel[:, 6]) < 2.0 * d_avg
        near_side = np.minimum(sel[:, 5] - walls["xlo"], walls["xhi"] - sel[:, 5]) < 1.0 * d_avg
        out[f"{int(100 * f)}"] = {
            "tensile": int((sel[:, 4] == 1).sum()),
            "shear": int((sel[:, 4] == 2).sum()),
            "near_platen": int(near_platen.sum()),
            "near_side": int(near_side.sum()),
        }
    return out


# ----------------------------------------------------------------------------------------------
# affine (Voigt) estimate


def affine_elastic(
    x: FloatArray,
    r: FloatArray,
    joints: NDArray[np.int64],
    emod: float,
    kratio: float,
    rmul: float,
    area: float,
    thickness: float = 1.0,
) -> dict[str, float]:
    """Voigt (affine, no spin) plane moduli of a flat-joint network: E_y, E_x, nu_yx, nu_xy.

    Per joint: K_n = emod/(R_i+R_j) 2 rmul min(R_i,R_j) t, K_s = K_n/kratio (interface normal
    and shear stiffness, N/m); for a uniform strain eps the joint's relative displacement is
    eps . d n, so the stored energy is 1/2 sum (K_n (d n.eps.n)^2 + K_s (d t.eps.n)^2) and
    C = (1/area) sum d^2 [K_n nnnn + K_s sym(tn) sym(tn)] (Voigt 3x3 with engineering shear).
    """
    i, j = joints[:, 0], joints[:, 1]
    dx = x[j] - x[i]
    d = np.hypot(dx[:, 0], dx[:, 1])
    n = dx / d[:, None]
    t = np.column_stack([-n[:, 1], n[:, 0]])
    kn = emod / (r[i] + r[j]) * 2.0 * rmul * np.minimum(r[i], r[j]) * thickness
    ks = kn / kratio
    # Voigt vectors of n n and sym(t n) (engineering shear: the xy entry doubled)
    nn = np.column_stack([n[:, 0] ** 2, n[:, 1] ** 2, 2 * n[:, 0] * n[:, 1]])
    tn = np.column_stack(
        [t[:, 0] * n[:, 0], t[:, 1] * n[:, 1], t[:, 0] * n[:, 1] + t[:, 1] * n[:, 0]]
    )
    # energy 1/2 e^T C e with e = (exx, eyy, gxy): n.eps.n = nn' . e with nn' = (nx^2, ny^2, nxny)
    nn_e = nn * np.array([1, 1, 0.5])
    tn_e = tn * np.array([1, 1, 0.5])
    c = (
        np.einsum("k,ka,kb->ab", d**2 * kn, nn_e, nn_e)
        + np.einsum("k,ka,kb->ab", d**2 * ks, tn_e, tn_e)
    ) / (area * thickness)
    s = np.linalg.inv(c)
    return {
        "E_y": 1.0 / s[1, 1],
        "E_x": 1.0 / s[0, 0],
        "nu_yx": -s[0, 1] / s[1, 1],
        "nu_xy": -s[0, 1] / s[0, 0],
        "C11": c[0, 0],
        "C22": c[1, 1],
        "C12": c[0, 1],
        "C33": c[2, 2],
    }


def crack_damage_regions(run: Path) -> dict[str, float]:
    """sigma_cd / sigma_c (volumetric-strain reversal, fjcal.measure.crack_damage_stress) with the
    areal strain of several regions (frames of ``traj.dump``; ``series`` = the package's)."""
    from fjcal import measure

    run = Path(run)
    ser = read_series(run / "timeseries.csv")
    spec = json.loads(
        (
            Path(json.loads((run / "diag.json").read_text())["specimen"]) / "specimen.json"
        ).read_text()
    )
    walls = spec["walls"]
    sa, steps = ser["axial_stress"], ser["step"]
    ipk = int(np.argmax(sa))
    out = {
        "series": measure.crack_damage_stress(sa[: ipk + 1], ser["volumetric_strain"][: ipk + 1])
        / sa[ipk]
    }
    fsteps, data = read_dump(run / "traj.dump", 3)
    _, ref = read_dump(run / "ref_all.dump", 4)
    x0, r = ref[0][:, 1:3], ref[0][:, 3]
    keep = np.isin(fsteps, steps) & (fsteps <= steps[ipk])
    x = np.concatenate([x0[None], data[keep][:, :, 1:3]])
    rows = np.concatenate([[0], np.searchsorted(steps, fsteps[keep])])
    s_f = sa[rows]
    for name, m in region_masks(x0, walls).items():
        if name.startswith("sub"):
            continue
        ea, el = axial_lateral(gradients(x0[m], x[:, m]))
        out[name] = measure.crack_damage_stress(s_f, ea + el) / sa[ipk]
    lm, rm = outer_sets(x0, r, walls, spec["d_avg"])
    w0 = x0[rm, 0].mean() - x0[lm, 0].mean()
    el_out = -((x[:, rm, 0].mean(axis=1) - x[:, lm, 0].mean(axis=1)) - w0) / w0
    out["outer_platen"] = (
        measure.crack_damage_stress(s_f, ser["axial_strain"][rows] + el_out) / sa[ipk]
    )
    return out
