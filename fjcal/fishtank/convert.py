"""A FISHTank flat-jointed material as a validated fjcal case (pure: no LAMMPS).

:func:`convert` maps the variables that FISHTank's parameter files set (``cm_*`` common,
``pk_*`` packing, ``fjm_*`` flat-jointed and ``lnm_*`` linear material groups, ``mv_*`` vessel,
``ct_*`` compression and ``tt_*`` tension tests; names as in FISHTank's ``ft.fis``, ``ct.fis``,
``tt.fis``, fistPkg25 and 6.x) onto a :class:`fjcal.config.Case`. Unset FISHTank variables take
FISHTank's own defaults (those of ``_mpCheck*Params``, ``_mvCheckParams``, ``_ctCheckParams``,
``_ttCheckParams``). Every value keeps its source (file, line, text) for the comment the case file
gets; values that need a change of convention are converted and the conversion explained; known
variables fjcal has no place for, unknown variables and statements that were not run are
listed, never dropped silently. Units stay SI, as in FISHTank. ``doc/pfc.md`` tabulates the map.

The groups are converted by :mod:`fjcal.fishtank.material` (packing, micro) and
:mod:`fjcal.fishtank.loading`; the variables the importer knows are in
:mod:`fjcal.fishtank.names`; :mod:`fjcal.fishtank.write` writes the case file.
"""

from __future__ import annotations

import re

from fjcal.config import (
    CalibrationSettings,
    Case,
    CaseError,
    Loading,
    Micro,
    Packing,
    Parallel,
    Targets,
)
from fjcal.fishtank import loading as _loading
from fjcal.fishtank import material as _material
from fjcal.fishtank.fish import FishValues
from fjcal.fishtank.names import UNUSED, meaning, spelled
from fjcal.fishtank.record import FishtankError, Imported, Note, Reader, value_text, where

__all__ = ["FishtankError", "Imported", "Note", "convert"]

_FJ_MAT_TYPES = (3, 4)  # flat-jointed: 3 in fistPkg25 (PFC 5), 4 in fistPkg 6.x (PFC 6)


def _leftovers(r: Reader) -> tuple[list[Note], list[Note]]:
    """Set variables that nothing used: known ones are not reproduced, others not understood."""
    not_reproduced, unknown = [], []
    handled = {n.parameter.lower() for n in r.not_reproduced}
    for key, a in r.fish.values.items():
        base = key.split("(", 1)[0]
        if key in r.used or base in r.used or a.name.lower() in handled:
            continue
        what = meaning(key)
        value = value_text(a) if a.value is not None else "(not evaluated)"
        if what is None:
            unknown.append(
                Note(
                    a.name,
                    value,
                    where(a.source),
                    "not a FISHTank flat-jointed material, vessel or test "
                    "parameter the importer knows" + (f"; {a.reason}" if a.reason else ""),
                )
            )
        else:
            why = UNUSED.get(spelled(base), "not used by fjcal")
            not_reproduced.append(Note(a.name, value, where(a.source), f"{what}: {why}"))
    return not_reproduced, unknown


def _case_name(r: Reader, name: str | None) -> str:
    if name is not None:
        return name
    a = r.text("cm_matname")
    raw = a.value if a is not None else ""
    clean = re.sub(r"[^A-Za-z0-9._-]+", "_", str(raw)).strip("._-")
    if a is not None:
        r.set("name", [a], "cm_matName")
    return clean or "fishtank"


def convert(fish: FishValues, *, name: str | None = None) -> Imported:
    """Map FISHTank variables onto a validated :class:`~fjcal.config.Case`.

    Raises
    ------
    FishtankError
        A required variable is missing, a value has the wrong type or is out of fjcal's range,
        or the material is not one fjcal can represent (not flat-jointed, clumps, several size
        distributions); the message names the file, the line and the variable.
    """
    r = Reader(fish)
    r.choice(
        "cm_mattype",
        3,
        _FJ_MAT_TYPES,
        "not a flat-jointed material (3 in fistPkg25, 4 in fistPkg 6.x)",
    )
    case_name = _case_name(r, name)
    seed, a_seed = r.number("pk_seed", 10000, integer=True)
    r.set(
        "seed",
        [a_seed],
        "pk_seed: the same number seeds fjcal's own generators (the packing "
        "is fjcal's, not PFC's)" + ("" if a_seed else " (FISHTank default 10000)"),
    )
    packing = r.checked(Packing, _material.packing(r, _material.grains(r)))
    micro = r.checked(Micro, _material.micro(r))
    loading = r.checked(Loading, _loading.loading(r, packing, micro))
    for key in Targets().to_dict():
        r.comments[f"targets.{key}"] = (
            "PLACEHOLDER, fjcal's default (the Rewan case, Table 4): FISHTank files hold no targets"
        )
    for key in CalibrationSettings().to_dict():
        r.comments[f"calibration.{key}"] = "fjcal default"
    for key in Parallel().to_dict():
        r.comments[f"parallel.{key}"] = "fjcal default"
    try:
        case = Case(
            name=case_name,
            seed=seed,
            packing=packing,
            micro=micro,
            loading=loading,
            targets=Targets(),
            calibration=CalibrationSettings(),
        )
    except CaseError as exc:
        raise r.located(exc) from exc
    extra_not, unknown = _leftovers(r)
    return Imported(
        case=case,
        comments=dict(r.comments),
        converted=tuple(r.converted),
        not_reproduced=tuple(r.not_reproduced + extra_not),
        unknown=tuple(unknown),
        skipped=fish.skipped,
        files=fish.files,
    )
