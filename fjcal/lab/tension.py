"""Direct tension test (paper Sect. 3.2-3.3, Table 1): its deck parameters
(:class:`TensionParams`: grips and free relaxation), its measurement and its run."""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from fjcal.config import Loading, Micro, _param
from fjcal.lab.common import finish, peak_index, run_test
from fjcal.lab.deck import DeckBase, DeckParams
from fjcal.lab.progress import Progress
from fjcal.lab.results import TensionResult
from fjcal.lammps_input import num
from fjcal.specimen.files import Specimen

__all__ = ["TensionParams", "measure_tension", "run_tension"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class TensionParams(DeckParams):
    """Tension deck parameters: the common ones (:class:`~fjcal.lab.deck.DeckParams`), the grip
    thickness and the free relaxation before pulling. The test starts from the free state; the
    measurement region lies between the grips; the stop rule waits for 5 % of ``micro.ten``
    (at least 1 kPa)."""

    TEST: ClassVar[str] = "tension"
    STATE: ClassVar[str] = "free"

    grip_fraction: float = _param(
        0.1, "float", "grip thickness / specimen height (FISHTank t_g)", gt=0, le=0.4
    )
    relax_steps: int | None = _param(
        None, "int", "steps of free relaxation before pulling", ge=0, optional=True
    )

    def grip(self, height: float) -> float:
        return self.grip_fraction * height

    def default_stress_floor(self, micro: Micro) -> float:
        return max(0.05 * micro.ten, 1.0e3)

    def test_context(self, base: DeckBase) -> dict[str, Any]:
        relax = self.relax_steps
        if relax is None:
            relax = max(1000, 5 * base.n_sample)
        return {
            "grip_thickness": num(self.grip(base.height)),
            "relax_steps": base.round_up(relax) if relax > 0 else 0,
        }


def measure_tension(
    series: Mapping[str, NDArray[np.float64]], ipk: int | None = None
) -> dict[str, Any]:
    """|sigma_t| and crack counts of a tension time series (pure; tension-positive columns).

    Raises
    ------
    ValueError
        The peak stress is not positive (no tension was measured).
    """
    st = np.asarray(series["axial_stress"], dtype=float)
    ea = np.asarray(series["axial_strain"], dtype=float)
    ct = np.asarray(series["cracks_tensile"], dtype=float)
    cs = np.asarray(series["cracks_shear"], dtype=float)
    if ipk is None:
        ipk = int(np.argmax(st))
    peak = float(st[ipk])
    if not peak > 0.0:
        raise ValueError(f"peak measurement-region stress = {peak:.6g} Pa: no tension measured")
    return {
        "sigma_t": peak,
        "peak_strain": float(ea[ipk]),
        "cracks_tensile": int(round(ct[ipk])),
        "cracks_shear": int(round(cs[ipk])),
        "cracks_tensile_end": int(round(ct[-1])),
        "cracks_shear_end": int(round(cs[-1])),
    }


def run_tension(
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    out_dir: str | os.PathLike[str],
    *,
    seed: int | None = None,
    comm: Any = None,
    progress: Progress | None = None,
    **params: Any,
) -> TensionResult:
    """Run a direct tension test and measure |sigma_t|.

    Starts from the free state (vessel removed), relaxes it, grips the discs whose centres lie
    within ``grip_fraction`` (default 0.1) of the height from the top and bottom, and pulls the
    grips apart at the compression tests' speed until the measurement-region stress has fallen
    ``loading.post_peak_drop`` below its peak. |sigma_t| is the peak region stress (stress/atom of
    the discs in the region, bonds included, / region area; positive in tension).

    Parameters are those of :func:`fjcal.lab.run_ucs`; deck parameters :class:`TensionParams`
    (``grip_fraction``, ``relax_steps`` and the common ones).
    """
    run = run_test(
        TensionParams,
        specimen,
        micro,
        loading,
        out_dir,
        seed=seed,
        comm=comm,
        progress=progress,
        **params,
    )
    result = TensionResult(**run.base)
    if result.success:
        try:
            ipk = peak_index(run, np.asarray(run.series["axial_stress"]))
            result = replace(result, **measure_tension(run.series, ipk))
        except (KeyError, ValueError) as exc:
            result = replace(result, success=False, reason=f"measurement: {exc}")
    log.info(
        "tension %s: sigma_t = %.4g Pa (%.1f s)",
        "ok" if result.success else f"FAILED ({result.reason})",
        result.sigma_t,
        result.wall_time,
    )
    return finish(result, comm)
