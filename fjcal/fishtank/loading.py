"""FISHTank's compression- and tension-test settings (``ct_*``, ``tt_*``), damping and vessel
modulus as fjcal's ``loading`` section, with the rate conversion to a strain per critical
timestep."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fjcal.config import Loading, Micro, Packing
from fjcal.fishtank.fish import Assignment
from fjcal.fishtank.record import Reader, rounded
from fjcal.timestep import critical_timestep

__all__ = ["NOMINAL_JOINTS", "estimated_t_crit", "loading"]

NOMINAL_JOINTS = 6
"""Joints of the disc used to estimate t_crit for the rate conversion (smallest disc, equal
neighbours, one platen contact)."""

_THICKNESS = 1.0  # out-of-plane thickness of fjcal's 2D discs, m (fjcal.specimen.THICKNESS)


def _rate_note(r: Reader) -> tuple[float | None, Assignment | None]:
    rate, a_ct = r.number("ct_erate", 0.0)
    trate, a_tt = r.number("tt_erate", 0.0)
    if a_ct is None and a_tt is not None:
        return trate, a_tt
    if a_tt is not None and a_ct is not None and not math.isclose(rate, trate, rel_tol=1e-12):
        r.note(
            "tt_eRate",
            a_tt,
            "fjcal has one loading rate for every test; the compression test's ct_eRate is used",
            kind="not",
        )
    return (rate if a_ct is not None else None), a_ct


def loading(r: Reader, packing: Packing, micro: Micro) -> dict[str, Any]:
    base = Loading()
    out = base.to_dict()
    damp, a_damp = r.number("cm_localdampfac", 0.0)
    out["damping"] = damp
    r.set(
        "loading.damping",
        [a_damp],
        "Cundall local damping (fix damping/cundall)"
        + ("" if a_damp else " (FISHTank's default when unset is 0.0)"),
    )
    wall, a_wall = r.number("mv_emod", 0.0)
    if a_wall is not None:
        out["platen_modulus_factor"] = rounded(wall / micro.emod)
        text = (
            f"mv_emod / fjm_emod = {wall!r} / {micro.emod!r}: fjcal gives walls E*_wall = "
            "factor x micro.emod (disc-wall kn = 2 E*_wall t, as PFC's linear ball-facet "
            "contact)"
        )
        r.set("loading.platen_modulus_factor", [a_wall], text)
        r.note(
            "mv_emod",
            a_wall,
            f"-> loading.platen_modulus_factor = {out['platen_modulus_factor']!r}",
        )
    else:
        r.set("loading.platen_modulus_factor", [], "fjcal default (mv_emod not set)")
    rate, a_rate = _rate_note(r)
    if rate is not None and rate > 0.0:
        trial = r.checked(Loading, {**out, "step_strain": 1e-8})
        t_crit = estimated_t_crit(packing, micro, trial)
        out["step_strain"] = rounded(rate * t_crit, 4)
        text = (
            f"fjcal's rate is strain per critical timestep (paper Eq 4): step_strain = "
            f"eRate x t_crit with t_crit ~ {t_crit:.4g} s estimated for the smallest disc "
            f"with {NOMINAL_JOINTS} joints and a platen; the decks compute t_crit of the "
            "packed specimen and log the rate (1/s) they run at"
        )
        r.set("loading.step_strain", [a_rate], text)
        r.note(
            a_rate.name if a_rate else "ct_eRate",
            a_rate,
            f"-> loading.step_strain = {out['step_strain']!r}: {text}",
        )
    else:
        r.set(
            "loading.step_strain",
            [],
            "fjcal default, the paper's quasi-static rate (no ct_eRate or tt_eRate in the files)",
        )
    ttype, a_type = r.number("ct_testtype", 0, integer=True)  # FISHTank: unset is 0, confined
    fac, a_fac = r.number("ct_loadfac", 0.9)
    tfac, a_tfac = r.number("tt_loadfac", 0.9)
    for key in ("ct_loadcode", "tt_loadcode"):
        code, a_code = r.number(key, 0, integer=True)
        if code != 0:
            r.note(
                a_code.name,
                a_code,
                "multiple load stages: fjcal loads in one stage",
                kind="not",
            )
    drop_src = [a_fac] if (a_fac is not None and ttype == 1) else ([a_tfac] if a_tfac else [])
    drop = rounded(1.0 - fac) if (a_fac is not None and ttype == 1) else rounded(1.0 - tfac)
    out["post_peak_drop"] = drop
    r.set(
        "loading.post_peak_drop",
        drop_src,
        "1 - loadFac: FISHTank stops at |stress| <= "
        "loadFac x peak" + ("" if drop_src else " (FISHTank default loadFac 0.9)"),
    )
    if drop_src:
        r.note(drop_src[0].name, drop_src[0], f"-> loading.post_peak_drop = 1 - loadFac = {drop!r}")
    if (
        a_tfac is not None
        and drop_src
        and drop_src[0] is not a_tfac
        and not math.isclose(rounded(1.0 - tfac), drop, rel_tol=1e-12)
    ):
        r.note(
            "tt_loadFac",
            a_tfac,
            "fjcal stops UCS and tension tests at one post_peak_drop; "
            "the unconfined compression test's is used",
            kind="not",
        )
    if a_fac is not None and ttype == 0:
        out["triaxial_post_peak_drop"] = rounded(1.0 - fac)
        r.set(
            "loading.triaxial_post_peak_drop",
            [a_fac, a_type],
            "1 - ct_loadFac of the confined test",
        )
        r.note("ct_loadFac", a_fac, f"-> loading.triaxial_post_peak_drop = {rounded(1.0 - fac)!r}")
    pc, a_pc = r.number("ct_pc", 0.0)
    if a_pc is not None:
        if ttype == 0:
            text = (
                f"confining pressure of one confined test: run it with `fjcal test triaxial "
                f"--sigma3 {pc!r}`; the case's series is loading.triaxial_stages up to "
                "loading.sigma3_max_ratio x sigma_c"
            )
        else:
            text = (
                "seating pressure of the unconfined test: fjcal's UCS deck seats at its "
                "seating_stress parameter (1e5 Pa by default), not a case-file value"
            )
        r.note("ct_Pc", a_pc, text, kind="not")
    if a_type is not None and ttype == 2:
        r.note("ct_testType", a_type, "uniaxial-strain test: fjcal has none", kind="not")
    ptol, a_ptol = r.number("ct_ptol", 0.0)
    if a_ptol is not None and ptol > 0:
        out["servo_tolerance"] = ptol
        r.set("loading.servo_tolerance", [a_ptol], "relative tolerance of the confining servo")
    else:
        ptol2, a_pk = r.number("pk_ptol", 1e-2)
        out["servo_tolerance"] = ptol2
        r.set("loading.servo_tolerance", [a_pk], "ct_PTol not set: FISHTank's default is pk_PTol")
    for key in (
        "timestep_factor",
        "max_strain",
        "sample_every",
        "triaxial_stages",
        "sigma3_max_ratio",
        "fast_factor",
        "fast_crack_fraction",
    ):
        r.comments.setdefault(f"loading.{key}", "fjcal default (no FISHTank equivalent)")
    r.comments.setdefault("loading.triaxial_post_peak_drop", "fjcal default")
    return out


def estimated_t_crit(packing: Packing, micro: Micro, loading: Loading) -> float:
    """t_crit of the smallest disc with NOMINAL_JOINTS equal joined neighbours and a platen."""
    r = 0.5 * packing.d_min
    n = NOMINAL_JOINTS
    radius = np.full(n + 1, r)
    mass = np.full(n + 1, packing.density * math.pi * r * r * _THICKNESS)
    joints = np.array([(0, k) for k in range(1, n + 1)])
    wall_kn = 2.0 * loading.platen_modulus_factor * micro.emod * _THICKNESS
    return critical_timestep(
        radius,
        mass,
        joints,
        micro.emod,
        micro.kratio,
        packing.rmul,
        wall_kn,
        thickness=_THICKNESS,
        wall_bodies=[0],
    )
