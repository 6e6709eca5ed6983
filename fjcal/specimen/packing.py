"""Specimen packing: the grain cloud, grain scaling, and :func:`pack` (paper Sect. 3.1).

:func:`pack` builds one specimen from a :class:`~fjcal.config.Packing` and a seed, following the
grain-scaling procedure of Potyondy (2017) as coded in Itasca's FISHTank (``ft.fis``
``_mpMakeGrains``, ``_mpPackIsoState``, ``_mpPackGrainScale``, ``_GSgetAlpha``; doc/formulation.md
Sect. 4.5):

1. *Cloud.* Diameters uniform in [D_min, D_max] (Eqs 1-3) are drawn until the grains cover
   ``(1 - n_c) W H`` (cloud porosity ``n_c``, overlaps not counted); centres are random with
   every grain fully inside the W x H vessel of four frictionless walls.
2. *Calm.* Frictionless linear contacts (pair ``hooke`` kn = E_pack t, walls kn = 2 E_pack t),
   velocities zeroed every 5 steps until the largest overlap ratio (overlap / diameter) is
   <= 0.25; grains whose centres left the vessel are deleted. Then cycle to equilibrium.
3. *Grain scaling.* Every radius is multiplied by ``1 + alpha`` with the Newton step
   ``alpha = d A (sigma0 - sigma_m) / sum_b sum_c r_cb kn (R_b + R_o)`` (FISHTank's formula,
   compression positive; a safeguarded secant on the observed stress once two states exist),
   then 10 steps and a run to equilibrium, until ``|sigma_m - sigma0| <= tol sigma0`` and the
   assembly is in equilibrium (PFC's ``aratio``, mean unbalanced force / mean contact force,
   <= 2e-3; FISHTank uses 8e-3, which leaves ~1 % between the wall stress and the internal
   stress). ``sigma_m`` is the mean of the four wall stresses.
   Like FISHTank, the loop starts from a tight pack: a calmed cloud that carries no load
   (``cloud_porosity`` too large) is refused at once. Near sigma0 (mean overlaps ~ sigma0 /
   E_pack of a diameter, 1e-4 in the shipped cases) the frictionless pack is close to
   jamming and its grains can rearrange: the stress then falls at a size that carried more
   before, or the pack comes apart. Runs to equilibrium also stop when the pack has come
   apart (FISHTank's near-zero halt); its grains are then stopped (free grains keep their
   speed under local damping) and regrown by the affine strain of sigma0, times 4 per
   further unloaded state. The secant and the bracket use only states of the current
   arrangement: a state that the newest contradicts (stress falling as the radii grow, or
   rising faster than 3 x the affine rate) is dropped with those before it. After 4
   rearrangements, or 3 runs cut off at the step limit, the loop ends with the reason.
4. *Installation* of the flat joints (:mod:`fjcal.specimen.joints`).
5. *Saved states* in the output directory: ``vessel.data`` (in the vessel, for compression
   tests) and ``free.data`` (vessel removed, for tension tests), LAMMPS data files for
   ``atom_style bpm/sphere`` with a Bonds section, and ``specimen.json``. With micro-properties
   and the FLATJOINT plugin both states are relaxed with the joints active; otherwise both hold
   the packed positions and ``specimen.json`` says ``"relaxed": false``.
   The relaxation is :mod:`fjcal.specimen.relax`.

Same seed, same specimen: every random choice derives from the seed, LAMMPS runs serially with
atom sorting off (:mod:`fjcal.specimen.driver`), and the files carry no timestamps.

Size: :func:`pack` first estimates the disc count and memory and refuses more than
``max_particles`` discs (:mod:`fjcal.specimen.size`).

Size: about 640 lines, over the house's ~500: grain scaling is one procedure whose steps
(cloud, calm, isotropic state, scaling iterations, installation) share one running LAMMPS and
its state; the deck text is in ``inputs/templates``, the relaxation in
:mod:`fjcal.specimen.relax`, the joints in :mod:`fjcal.specimen.joints`.
"""

from __future__ import annotations

import json
import logging
import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjcal import __version__
from fjcal.config import Micro, Packing
from fjcal.lammps_input import num as _num
from fjcal.session import has_plugin, open_lammps
from fjcal.specimen.driver import (
    _DAMPING,
    _SKIN_FRACTION,
    _TIMESTEP_FACTOR,
    _Mechanics,
    _mechanics,
    _render,
    _Run,
    _serial_comm,
    _wall_specs,
)
from fjcal.specimen.files import (
    BOND_BONDED,
    BOND_GAPPED,
    BOND_SLIT,
    FREE_FILE,
    SPECIMEN_FILE,
    THICKNESS,
    VESSEL_FILE,
    PackingError,
    PackingInputError,
    Specimen,
    SpecimenError,
    Walls,
    _box,
    specimen_from_info,
    write_data_file,
)
from fjcal.specimen.joints import bond_coordination, install_joints
from fjcal.specimen.relax import _relax
from fjcal.specimen.size import MAX_PARTICLES, check_packing_size
from fjcal.timestep import linear_stiffness, timestep_limits, wall_stiffness

__all__ = ["pack"]

log = logging.getLogger(__name__)

# grain-scaling settings (FISHTank's defaults where it has one; damping, timestep factor and
# skin are fjcal.specimen.driver's, shared with the relaxation)
_NOMINAL_COORDINATION = 6  # contacts assumed for the lightest disc in the timestep estimate
_OVERLAP_RATIO_LIMIT = 0.25  # _pkORmaxLimit: calm until max overlap/diameter <= this
_CALM_EVERY = 5  # cycle ... calm 5
_CALM_CHECK_EVERY = 100  # _pkORupdateRate
_CALM_STEP_LIMIT = 200_000
_ARATIO_LIMIT = 2e-3  # fjcal choice, stricter than FISHTank's pk_ARatLimit = 8e-3
_NEAR_ZERO = 1e-3  # mean stress below this fraction of sigma0: the pack has unloaded
_EQ_CHUNK = 100  # steps between equilibrium checks
_EQ_STEP_LIMIT = 400_000  # steps per run to equilibrium (pk_stepLimit is 2e6)
_PROPAGATE_STEPS = 10  # cycle 10 after a radius change
_MAX_ITERATIONS = 60  # grain-scaling iterations
_MAX_LOG_STEP = 0.02  # largest radius change per iteration, |ln(1 + alpha)|
_UNLOADED_GROWTH = 0.002  # radius growth per iteration when the pack has no contacts
_SLOPE_MARGIN = 3.0  # a secant steeper than this x the affine slope: the pack rearranged
_REGROWTH_FACTOR = 4.0  # growth step ratio while a pack that came apart stays unloaded
_MAX_REARRANGEMENTS = 4  # the grains rearranged (or came apart) this often: give up
_MAX_STEP_LIMITS = 3  # consecutive equilibrations cut off at _EQ_STEP_LIMIT: give up
_LOOSE_CLOUD_HINT = (  # measured: 50-150 seeds at R = 8, 10; 11 at R = 20
    "packs of D_max/D_min = 2 discs at sigma0 = 1e-4 pack_modulus reach 0.19, 0.18, 0.17 at "
    "R = 8, 10, 20; the shipped cases use 0.08"
)
_WALL_CHECK_RTOL = 1e-6  # LAMMPS wall forces vs this module's model


# --------------------------------------------------------------------------------------------
# Input checks


def _check_inputs(packing: Packing, seed: int) -> None:
    if not isinstance(packing, Packing):
        raise SpecimenError(f"packing = {packing!r}: must be a fjcal.config.Packing")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise SpecimenError(f"seed = {seed!r}: must be an integer >= 0")


# --------------------------------------------------------------------------------------------
# Cloud of grains


def _make_cloud(
    packing: Packing, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Random grains covering ``(1 - n_c) W H``, fully inside the vessel: (positions, radii)."""
    w, h = packing.width, packing.height
    target = (1.0 - packing.cloud_porosity) * w * h
    d_lo, d_hi = packing.d_min, packing.d_max
    mean_area = math.pi / 4.0 * (d_lo * d_lo + d_lo * d_hi + d_hi * d_hi) / 3.0
    batch = int(1.2 * target / mean_area) + 16
    diameters = np.empty(0)
    while True:
        diameters = np.concatenate([diameters, rng.uniform(d_lo, d_hi, batch)])
        covered = np.cumsum(math.pi / 4.0 * diameters**2)
        if covered[-1] >= target:
            n = int(np.searchsorted(covered, target)) + 1
            break
    r = 0.5 * diameters[:n]
    x = np.column_stack([rng.uniform(r, w - r), rng.uniform(r, h - r)])
    return x, r


def _packing_timestep(
    r: NDArray[np.float64], density: float, kn: float, wall_kn: float, pairs: NDArray[np.int64]
) -> float:
    """Stable timestep of the frictionless packing: 0.2 x the smaller of the current-contact
    limit and a nominal limit (lightest disc with 6 contacts and a wall)."""
    mass = density * math.pi * r**2 * THICKNESS
    k = linear_stiffness(r, pairs, kn, 0.0) + wall_stiffness(len(r), wall_kn)
    t_now = timestep_limits(r, mass, k).critical
    t_nominal = math.sqrt(float(mass.min()) / (_NOMINAL_COORDINATION * kn + wall_kn))
    return _TIMESTEP_FACTOR * min(t_now, t_nominal)


@dataclass(frozen=True)
class _PackResult:
    ids: NDArray[np.int64]
    x: NDArray[np.float64]
    r: NDArray[np.float64]
    mech: _Mechanics
    iterations: int
    steps: int
    dt: float
    n_deleted: int
    history: tuple[tuple[float, float], ...]  # (cumulative ln scale, sigma_m) per iteration


def _equilibrate(
    run: _Run,
    measure: Callable[[], _Mechanics],
    stop: Callable[[_Mechanics], bool],
    step_limit: int,
) -> tuple[_Mechanics, bool]:
    """Run chunks until ``stop`` holds or ``step_limit`` steps have passed."""
    steps = 0
    while True:
        run.run(_EQ_CHUNK)
        steps += _EQ_CHUNK
        mech = measure()
        if stop(mech):
            return mech, True
        if steps >= step_limit:
            return mech, False


def _next_log_scale(
    history: list[tuple[float, float]],
    mech: _Mechanics,
    sigma0: float,
    area: float,
    growth: float = _UNLOADED_GROWTH,
) -> tuple[float, str]:
    """Next cumulative ln(radius scale): safeguarded secant / Newton (FISHTank) / growth.

    An unloaded pack grows by ``growth``, times ``_REGROWTH_FACTOR`` for each earlier unloaded
    state at the end of ``history`` (a search for the size that carries load again).
    """
    c, sigma = history[-1]
    lo = max((ci for ci, si in history if si < sigma0), default=-math.inf)
    hi = min((ci for ci, si in history if si > sigma0), default=math.inf)
    step: float | None = None
    how = ""
    if len(history) >= 2:
        c_prev, s_prev = history[-2]
        if c != c_prev and sigma > _NEAR_ZERO * sigma0 and s_prev > _NEAR_ZERO * sigma0:
            slope = (sigma - s_prev) / (c - c_prev)
            if slope > 0.0:
                step, how = (sigma0 - sigma) / slope, "secant"
    if step is None:
        if mech.stiffness_sum > 0.0 and sigma > _NEAR_ZERO * sigma0:
            alpha = 2.0 * area * (sigma0 - sigma) / mech.stiffness_sum
            step, how = math.log1p(max(alpha, -0.5)), "newton"
        else:
            unloaded = 0
            for _, si in reversed(history[:-1]):
                if si > _NEAR_ZERO * sigma0:
                    break
                unloaded += 1
            step, how = growth * _REGROWTH_FACTOR**unloaded, "growth"
    step = max(-_MAX_LOG_STEP, min(_MAX_LOG_STEP, step))
    new = c + step
    if math.isfinite(lo) and math.isfinite(hi) and not lo < new < hi:
        new, how = 0.5 * (lo + hi), "bisection"
    return new, how


def _loose_cloud_error(
    packing: Packing, r: NDArray[np.float64], mech: _Mechanics
) -> PackingInputError:
    cover = float(np.sum(math.pi * r**2)) / (packing.width * packing.height)
    return PackingInputError(
        f"packing.cloud_porosity = {packing.cloud_porosity!r}: the calmed cloud is loose (its "
        f"grains cover {cover:.1%} of the vessel and carry sigma_m = {mech.sigma_m:.3g} Pa); "
        "grain scaling shrinks a tight pack: must be well below the porosity of a jammed pack "
        f"(dimensionless; {_LOOSE_CLOUD_HINT})",
        key="packing.cloud_porosity",
    )


def _hopeless_error(
    packing: Packing, mech: _Mechanics, rearrangements: int, step_limits: int, iterations: int
) -> PackingError:
    if rearrangements >= _MAX_REARRANGEMENTS:
        return PackingInputError(
            f"packing.sigma0 = {packing.sigma0!r}: grain scaling stopped after {iterations} "
            f"iterations: the grains rearranged {rearrangements} times near the target, the "
            "stress does not follow the grain size; sigma0 / pack_modulus = "
            f"{packing.sigma0 / packing.pack_modulus:.3g} (about the mean overlap per diameter) "
            "is at the edge of jamming: raise packing.sigma0 (Pa) or lower "
            "packing.pack_modulus (the shipped cases: 1e5 Pa / 1e9 Pa = 1e-4)",
            key="packing.sigma0",
        )
    return PackingError(
        f"grain scaling stopped after {iterations} iterations: no static equilibrium "
        f"(aratio {mech.aratio:.3g} > {_ARATIO_LIMIT}) within {_EQ_STEP_LIMIT} steps, "
        f"{step_limits} times in a row, at sigma_m = {mech.sigma_m:.4g} Pa "
        f"(packing.sigma0 = {packing.sigma0!r} Pa)"
    )


def _same_arrangement(
    points: list[tuple[float, float]], slope_bound: float, noise: float
) -> list[tuple[float, float]]:
    """The states of ``points`` (ln scale, sigma_m) that the newest can share an arrangement with.

    Within one arrangement of the grains the mean stress rises with the radii, at most at the
    affine rate ``stiffness_sum / (2 A)`` per unit ln(scale) of scaling about fixed centres
    (``_GSgetAlpha``; relaxation only lowers the rate). A state that the newest contradicts
    (the stress fell as the radii grew, or rose as they shrank, by more than ``noise`` Pa, or
    changed faster than ``_SLOPE_MARGIN`` times ``slope_bound``) belongs to an arrangement
    that has since collapsed and no longer brackets the target; it is dropped with every state
    before it.
    """
    c_new, s_new = points[-1]
    start = 0
    for i, (ci, si) in enumerate(points[:-1]):
        rise = (s_new - si) * (1.0 if c_new >= ci else -1.0)
        if not -noise <= rise <= _SLOPE_MARGIN * slope_bound * abs(c_new - ci) + noise:
            start = i + 1
    return points[start:]


def _grain_scale(
    packing: Packing, cloud: tuple[NDArray[np.float64], NDArray[np.float64]], work: Path
) -> _PackResult:
    """Steps 2-3 of the procedure (calm, equilibrate, grain-scaling loop) in LAMMPS."""
    walls = Walls(0.0, packing.width, 0.0, packing.height)
    x0, r0 = cloud
    kn = packing.pack_modulus * THICKNESS
    wall_kn = 2.0 * packing.pack_modulus * THICKNESS
    sigma0 = packing.sigma0
    area = walls.width * walls.height
    cloud_file = write_data_file(
        work / "cloud.data", x0, r0, packing.density, _box(walls), title="fjcal grain cloud"
    )
    first = _mechanics(x0, r0, kn, wall_kn, walls)
    dt = _packing_timestep(r0, packing.density, kn, wall_kn, first.pairs)
    deck = _render(
        joints=False,
        data_file=str(cloud_file),
        skin=_num(_SKIN_FRACTION * packing.d_avg),
        kn=_num(kn),
        wall_kn=_num(wall_kn),
        walls=_wall_specs(walls),
        damping=_num(_DAMPING),
        dt=_num(dt),
    )
    with open_lammps(comm=_serial_comm(), plugin=False) as lmp:
        lmp.commands_string(deck)
        run = _Run(lmp, packing.density)

        def measure() -> _Mechanics:
            _, x, r = run.state()
            return _mechanics(x, r, kn, wall_kn, walls)

        # 2a. calm until the overlaps are moderate
        log.info(
            "packing: %d grains, dt = %.3g s; calming (max overlap ratio %.3g)",
            len(r0),
            dt,
            first.max_overlap_ratio,
        )
        mech = first
        while mech.max_overlap_ratio > _OVERLAP_RATIO_LIMIT:
            for _ in range(_CALM_CHECK_EVERY // _CALM_EVERY):
                run.run(_CALM_EVERY)
                run.zero_velocities()
            mech = measure()
            if run.steps >= _CALM_STEP_LIMIT:
                raise PackingError(
                    f"calming: max overlap ratio still {mech.max_overlap_ratio:.3g} > "
                    f"{_OVERLAP_RATIO_LIMIT} after {run.steps} steps"
                )
        ids, x, r = run.state()
        outside = (
            (x[:, 0] < walls.xlo)
            | (x[:, 0] > walls.xhi)
            | (x[:, 1] < walls.ylo)
            | (x[:, 1] > walls.yhi)
        )
        n_deleted = int(outside.sum())
        if n_deleted:
            log.warning("packing: deleted %d grains whose centres left the vessel", n_deleted)
            run.delete(ids[outside])
        log.info(
            "packing: calm after %d steps (max overlap ratio %.3g)",
            run.steps,
            mech.max_overlap_ratio,
        )

        # 2b. cycle until the pack has unloaded or is in equilibrium
        mech, ok = _equilibrate(
            run,
            measure,
            lambda m: m.aratio <= _ARATIO_LIMIT or m.sigma_m <= _NEAR_ZERO * sigma0,
            _EQ_STEP_LIMIT,
        )
        log.info(
            "packing: isotropic state sigma_m = %.4g Pa, aratio = %.3g (%d steps)",
            mech.sigma_m,
            mech.aratio,
            run.steps,
        )

        # 3. grain-scaling loop; it shrinks a tight pack (FISHTank _mpPackGrainScale)
        if mech.sigma_m <= _NEAR_ZERO * sigma0:
            raise _loose_cloud_error(packing, run.state()[2], mech)
        c = 0.0
        history = [(c, mech.sigma_m)]
        points = list(history)  # the states of the current arrangement of the grains
        slope_bound = mech.stiffness_sum / (2.0 * area)  # largest affine d sigma_m / d ln(scale)
        growth = sigma0 / slope_bound  # regrowth step of a pack that came apart
        rearrangements = step_limits = 0
        iterations = 0
        while True:
            converged = abs(mech.sigma_m - sigma0) <= packing.sigma0_tol * sigma0
            if converged and mech.aratio <= _ARATIO_LIMIT:
                break
            if iterations >= _MAX_ITERATIONS:
                raise PackingError(
                    f"grain scaling did not converge in {_MAX_ITERATIONS} iterations: "
                    f"sigma_m = {mech.sigma_m:.4g} Pa (target {sigma0:.4g} +- "
                    f"{packing.sigma0_tol:.2%}), aratio = {mech.aratio:.3g}"
                )
            iterations += 1
            if converged:
                how = "equilibrate"
            else:
                c_new, how = _next_log_scale(points, mech, sigma0, area, growth)
                run.scale_radii(math.exp(c_new - c))
                c = c_new
                _, x, r = run.state()
                pairs = _mechanics(x, r, kn, wall_kn, walls).pairs
                dt_new = _packing_timestep(r, packing.density, kn, wall_kn, pairs)
                if dt_new < dt:
                    dt = dt_new
                    run.timestep(dt)
                run.run(_PROPAGATE_STEPS, setup=True)
            mech, ok = _equilibrate(
                run,
                measure,
                lambda m: m.aratio <= _ARATIO_LIMIT or m.sigma_m <= _NEAR_ZERO * sigma0,
                _EQ_STEP_LIMIT,
            )
            history.append((c, mech.sigma_m))
            unloaded = mech.sigma_m <= _NEAR_ZERO * sigma0
            if unloaded:
                # the pack came apart: free grains keep their speed (local damping acts on
                # forces), and the earlier loaded states belong to another arrangement
                run.zero_velocities()
                before = points if points[-1][1] <= _NEAR_ZERO * sigma0 else []
                rearrangements += not before
                points = [*before, (c, mech.sigma_m)]
            else:
                slope = mech.stiffness_sum / (2.0 * area)
                slope_bound, growth = max(slope_bound, slope), sigma0 / slope
                kept = _same_arrangement(
                    [*points, (c, mech.sigma_m)], slope_bound, packing.sigma0_tol * sigma0
                )
                dropped = points[: len(points) + 1 - len(kept)]
                rearrangements += any(si > _NEAR_ZERO * sigma0 for _, si in dropped)
                points = kept
            step_limits = 0 if ok else step_limits + 1
            log.info(
                "grain scaling %2d (%s): radius scale %.6f, sigma_m = %.6g Pa (%+.2f %%), "
                "aratio = %.2e%s, %d steps",
                iterations,
                how,
                math.exp(c),
                mech.sigma_m,
                100.0 * (mech.sigma_m / sigma0 - 1.0),
                mech.aratio,
                " (came apart)" if unloaded else "" if ok else " (step limit)",
                run.steps,
            )
            if rearrangements >= _MAX_REARRANGEMENTS or step_limits >= _MAX_STEP_LIMITS:
                raise _hopeless_error(packing, mech, rearrangements, step_limits, iterations)

        # LAMMPS's own wall forces must agree with the model used above
        reported = run.wall_force_sums()
        ours = list(mech.wall_sums)
        scale = max(*ours, 1e-300)
        if max(abs(a - b) for a, b in zip(reported, ours, strict=True)) > _WALL_CHECK_RTOL * scale:
            raise PackingError(
                f"wall forces reported by LAMMPS {reported} differ from the packing model {ours}"
            )
        ids, x, r = run.state()
        return _PackResult(ids, x, r, mech, iterations, run.steps, dt, n_deleted, tuple(history))


# --------------------------------------------------------------------------------------------
# pack / load


def pack(
    packing: Packing,
    out_dir: Path,
    *,
    seed: int,
    micro: Micro | None = None,
    max_particles: int = MAX_PARTICLES,
) -> Specimen:
    """Pack a specimen by grain scaling, install its flat joints and save both states.

    Parameters
    ----------
    packing
        Geometry and packing parameters (paper Table 3).
    out_dir
        Specimen directory (created); receives ``vessel.data``, ``free.data`` and
        ``specimen.json``.
    seed
        Seed of every random choice (grain sizes and positions, bond types).
    micro
        Flat-joint micro-properties for the relaxation of the saved states; without them, or
        without the FLATJOINT plugin, the packed positions are saved unrelaxed.
    max_particles
        Refuse a packing expected to hold more discs
        (:func:`~fjcal.specimen.size.check_packing_size`).

    Returns
    -------
    Specimen

    Raises
    ------
    PackingInputError
        A :class:`SpecimenError` for inputs that cannot give a specimen: more than
        ``max_particles`` discs (before anything runs), a loose cloud (``cloud_porosity``), a
        target stress at the edge of jamming (``sigma0``); the message names the key.
    SpecimenError
        Inconsistent inputs (e.g. an unreachable ``bcn``; unsupported packing values such as
        ``gap0_sd > 0`` are refused by :class:`~fjcal.config.Packing` itself).
    PackingError
        The packing or relaxation did not converge or became unstable.
    """
    _check_inputs(packing, seed)
    estimate = check_packing_size(packing, max_particles)
    log.info(
        "packing: about %d discs expected (about %.0f MB of memory)",
        estimate.n_particles,
        estimate.memory / 1e6,
    )
    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cloud_seq, joint_seq = np.random.SeedSequence(int(seed)).spawn(2)
    cloud = _make_cloud(packing, np.random.default_rng(cloud_seq))
    walls = Walls(0.0, packing.width, 0.0, packing.height)

    with tempfile.TemporaryDirectory(prefix="fjcal-pack-") as tmp:
        work = Path(tmp)
        packed = _grain_scale(packing, cloud, work)
        x, r = packed.x, packed.r
        joints = install_joints(x, r, packing, np.random.default_rng(joint_seq))
        n = len(r)
        porosity = 1.0 - float(np.sum(math.pi * r**2)) / (walls.width * walls.height)
        bcn = bond_coordination(joints.count(BOND_BONDED), n, packing.nr)
        joint_coordination = 2.0 * joints.n_joints / n
        gap_ratio_used = joints.installation_gap / packing.d_avg
        log.info(
            "installation: %d discs, %d joints (%.3f per disc), B_CN = %.4f (target %s), "
            "g_i/D_avg = %.4f, porosity = %.4f",
            n,
            joints.n_joints,
            joint_coordination,
            bcn,
            packing.bcn,
            gap_ratio_used,
            porosity,
        )

        relax_info: dict[str, Any] | None = None
        if micro is None:
            note = "unrelaxed: no micro-properties given"
        elif not has_plugin():
            note = "unrelaxed: FLATJOINT plugin not found"
            log.warning("pack: %s; saving the packed positions", note)
        else:
            note = "relaxed with the flat joints active (vessel state in the walls, free state "
            note += "after removing them)"
            x_vessel, x_free, relax_info = _relax(x, r, joints, packing, micro, work, seed=seed)
        if relax_info is None:
            x_vessel = x_free = x

    box = _box(walls)
    write_data_file(
        out / VESSEL_FILE,
        x_vessel,
        r,
        packing.density,
        box,
        joints,
        title="fjcal specimen, vessel state",
    )
    write_data_file(
        out / FREE_FILE, x_free, r, packing.density, box, joints, title="fjcal specimen, free state"
    )

    diam = 2.0 * r
    info: dict[str, Any] = {
        "porosity": porosity,
        "bcn": bcn,
        "bcn_target": packing.bcn,
        "bcn_definition": "bonded flat-joint elements per grain, 2 nr n_bonded / n_particles",
        "joint_coordination": joint_coordination,
        "n_particles": n,
        "n_joints": joints.n_joints,
        "n_bonded": joints.count(BOND_BONDED),
        "n_slit": joints.count(BOND_SLIT),
        "n_gapped": joints.count(BOND_GAPPED),
        "n_unjoined_particles": int(n - len(np.unique(joints.pairs))),
        "seed": int(seed),
        "gap_ratio_used": gap_ratio_used,
        "installation_gap": joints.installation_gap,
        "d_avg": packing.d_avg,
        "d_mean": float(diam.mean()),
        "d_min": float(diam.min()),
        "d_max": float(diam.max()),
        "radius_scale": math.exp(packed.history[-1][0]),
        "walls": walls.to_dict(),
        "box": {
            "xlo": box[0][0],
            "xhi": box[0][1],
            "ylo": box[1][0],
            "yhi": box[1][1],
            "zlo": box[2][0],
            "zhi": box[2][1],
        },
        "thickness": THICKNESS,
        "packing": packing.to_dict(),
        "sigma_m": packed.mech.sigma_m,
        "sigma_xx": packed.mech.sigma_xx,
        "sigma_yy": packed.mech.sigma_yy,
        "aratio": packed.mech.aratio,
        "iterations": packed.iterations,
        "steps": packed.steps,
        "n_deleted": packed.n_deleted,
        "pack_kn": packing.pack_modulus * THICKNESS,
        "pack_wall_kn": 2.0 * packing.pack_modulus * THICKNESS,
        "pack_dt": packed.dt,
        "relaxed": relax_info is not None,
        "relaxation": note,
        "relax": relax_info,
        "micro": micro.to_dict() if relax_info is not None and micro is not None else None,
        "bond_types": {
            str(BOND_BONDED): "bonded (gap0 0)",
            str(BOND_SLIT): "slit (bonded no, gap0 0)",
            str(BOND_GAPPED): f"gapped (bonded no, gap0 {packing.gap0_mean!r} m)",
        },
        "fjcal_version": __version__,
        "files": {"vessel": VESSEL_FILE, "free": FREE_FILE},
    }
    (out / SPECIMEN_FILE).write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    log.info("pack: specimen written to %s (%.1f s)", out, time.perf_counter() - start)
    return specimen_from_info(out, info)
