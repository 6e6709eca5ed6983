"""Crack-initiation detectors side by side on the same UCS time series (pure post-processing).

    python bench/nu_sigci.py RUN ... [--json OUT]

Per run, sigma_ci / sigma_c by:
  pkg          the package's detector (fjcal.measure.crack_initiation_stress, ramp samples left
               out, as fjcal.lab.ucs.measure_ucs)
  pkg_dec{n}   the same detector on the series decimated to every n-th sample (the strain ratio
               of increments n times larger)
  cracks1      package sigma_ci_cracks: cumulative cracks > 1 % of their count at the peak
  cracks5      the same at 5 %
  lsr          lateral-strain response (Nicksiar & Martin 2012; fjcal.measure.crack_initiation_lsr)
               with the package's sigma_cd
  nu10         tangent nu (least squares over sliding stress windows of 5 % of the peak) first
               and for good (every later window) above 1.10 x the elastic nu (5-20 % fit)
  vis{p}       first |delta eps_ratio| sample above p % of its largest value before the peak
               (what a linear plot of the whole record shows as a "major perturbation")
and the trigger of the package detector: cracks and platen contacts gained up to it.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "bench"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from nu_estimators import deck_ramp_steps, ramp_end_index, read_series, read_status

from fjcal import measure


def tangent_nu_onset(
    sa: np.ndarray,
    ea: np.ndarray,
    el: np.ndarray,
    ipk: int,
    factor: float = 1.10,
    width: float = 0.05,
) -> float:
    s = sa[: ipk + 1] - sa[0]
    pk = s[-1]
    f = s / pk
    m = (f >= 0.05) & (f <= 0.20)
    nu_e = -np.polyfit(ea[: ipk + 1][m], el[: ipk + 1][m], 1)[0]
    centres = np.arange(0.05 + width / 2, 1.0 - width / 2 + 1e-9, 0.01)
    above = []
    for c in centres:
        w = (f >= c - width / 2) & (f < c + width / 2)
        if w.sum() < 4:
            above.append(False)
            continue
        above.append(-np.polyfit(ea[: ipk + 1][w], el[: ipk + 1][w], 1)[0] > factor * nu_e)
    above = np.array(above)
    for k in range(len(above)):
        if above[k:].all():
            return float(centres[k] - width / 2)
    return math.nan


def detectors(run: Path) -> dict[str, float]:
    s = read_series(run / "timeseries.csv")
    status = read_status(run / "status.yaml")
    res = json.loads((run / "result.json").read_text())
    sa, ea, el = s["axial_stress"], s["axial_strain_region"], s["lateral_strain"]
    steps = s["step"]
    ipk = (
        int(np.flatnonzero(steps == status["peak_step"])[0])
        if np.any(steps == status["peak_step"])
        else int(np.argmax(sa))
    )
    n = ipk + 1
    pk = sa[ipk]
    ramp = ramp_end_index(steps, status, deck_ramp_steps(run))
    k0 = min(max(ramp, 0), max(n - 3, 0))
    out: dict[str, float] = {"sigma_c": float(pk)}

    def rel(v: float) -> float:
        return float(v / pk) if math.isfinite(v) else math.nan

    sci = measure.crack_initiation_stress(sa[k0:n], ea[k0:n], el[k0:n])
    out["pkg"] = rel(sci)
    out["pkg_result"] = rel(res["sigma_ci"]) if res.get("sigma_ci") is not None else math.nan
    for dec in (5, 25, 100):
        idx = np.arange(k0, n, dec)
        try:
            out[f"pkg_dec{dec}"] = rel(measure.crack_initiation_stress(sa[idx], ea[idx], el[idx]))
        except measure.MeasureError:
            out[f"pkg_dec{dec}"] = math.nan
    c = s["cracks_tensile"] + s["cracks_shear"]
    out["cracks1"] = rel(measure.crack_onset_stress(sa[:n], c[:n], 0.01))
    out["cracks5"] = rel(measure.crack_onset_stress(sa[:n], c[:n], 0.05))
    sig_cd = res.get("sigma_cd")
    out["sigma_cd"] = rel(sig_cd) if sig_cd is not None else math.nan
    out["lsr"] = rel(measure.crack_initiation_lsr(sa[:n], el[:n], sig_cd)) if sig_cd else math.nan
    out["nu10"] = tangent_nu_onset(sa, ea, el, ipk)
    d = measure.strain_ratio_change(ea[:n], el[:n])
    dm = np.where(np.isfinite(d), d, 0.0)
    dm[:k0] = 0.0
    for p in (5, 10, 20):
        j = int(np.argmax(dm > p / 100.0 * dm.max()))
        out[f"vis{p}"] = rel(sa[j])
    # what fired the package detector
    if math.isfinite(sci):
        j = int(np.argmax(sa[:n] >= sci))
        out["pkg_trigger_cracks"] = float(c[j])
        gained = (s["top_contacts"][k0 : j + 1].max() - s["top_contacts"][k0]) + (
            s["bottom_contacts"][k0 : j + 1].max() - s["bottom_contacts"][k0]
        )
        out["pkg_trigger_platen_contacts_gained"] = float(gained)
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("runs", nargs="+", type=Path)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    rows = {}
    keys = None
    for run in args.runs:
        d = detectors(run)
        rows[str(run)] = d
        if keys is None:
            keys = [k for k in d if k != "sigma_c"]
            print(f"{'run':28s}" + "".join(f"{k[:9]:>10s}" for k in keys))
        print(f"{run.name:28s}" + "".join(f"{d.get(k, math.nan):10.3f}" for k in keys))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
