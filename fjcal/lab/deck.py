"""Lab-test decks: their parameters, the numbers they need, and rendering (pure: runs nothing).

Every lab test is one LAMMPS deck rendered from ``inputs/templates/<test>.lmp.j2`` (shared parts in
``common.lmp.j2``) with jinja2 in strict mode. The deck holds the whole procedure: set-up, servo
phases, the loading loop over ``run n_sample`` chunks, the running peak, the stop rule, the time
series (``timeseries.csv``) and the outcome (``status.yaml``). So a rendered deck runs standalone
with ``lmp -in <test>.lmp``, and fjcal runs exactly that file in-process
(:func:`fjcal.lab.run.run_deck`) and parses its outputs.

Numbers the deck needs are worked out here, once, from the specimen, the micro-properties and
the loading settings (paper Sect. 3.2):

* ``t_crit`` from :mod:`fjcal.timestep` (flat joints, linear contacts of touching unjoined pairs,
  and one wall contact per disc, conservatively), on the vessel state, so that every test of a
  specimen runs at the same rate; ``dt = timestep_factor * t_crit``. It is computed once per
  specimen and stiffness in a process (:func:`lab_timestep` is cached), not once per test.
* strain rate ``step_strain / t_crit`` (Eq 4): ``step_strain * timestep_factor`` per step;
  platen or grip speed ``rate * H / 2`` (Eq 5).
* wall (platen) normal stiffness ``kn = 2 E*_wall t`` with ``E*_wall = platen_modulus_factor *
  emod``; linear disc contacts ``kn = emod t``, ``ks = kn / kratio``, friction ``fric``.
* the loading speed ramps from 0 to full over ``ramp_steps`` (default five transit times of a
  compression wave over the specimen height), so that no stress wave from a velocity jump is
  taken for a peak; the stop rule (``post_peak_drop`` below the running peak) applies once the
  peak exceeds ``stress_floor`` (twice the seating stress; 5 % of ``ten`` in tension).
* the fast start (``loading.fast_factor = k > 1``, triaxial stages only): the platens
  converge at ``k vload`` until ``fast_crack_fraction`` of the bonded elements have broken since
  loading began, then slow down linearly to ``vload`` over ``ramp_steps``; samples stay every
  ``n_sample`` steps. Off (k = 1) the decks hold none of it.

Parameters are frozen dataclasses validated by :mod:`fjcal.config`'s rules: :class:`DeckParams`
(every deck), :class:`ServoParams` (decks whose platens are servo-controlled before loading), and
one subclass per test in its own module (``UCSParams`` in :mod:`fjcal.lab.ucs`, ...), which also
adds that test's part of the context (:meth:`DeckParams.test_context`). :func:`build_context`
puts the shared numbers and the test's together.

Walls and platens are ``fix flatjoint/wall`` of the plugin, which holds them, moves them at the
ramped loading speed or servo-controls them (PFC gain, speed limit ``vlimit_factor * vload``)
itself: nothing in a deck is evaluated every step (no variable, controller or reduce; the
tension grips use ``fix move variable`` during the speed ramp only), so the per-atom virial of
the stress measurement is tallied only on the sample steps. The deck
parameter ``timing = 1`` writes LAMMPS's timer breakdown of every run to the log
(``bench/bench_ucs.py`` sums them).
"""

from __future__ import annotations

import functools
import math
import os
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, fields
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import jinja2
import numpy as np
from numpy.typing import NDArray

from fjcal.config import CaseError, Loading, Micro, _check, _param, _rules
from fjcal.lammps_input import bond_coeff_lines, bond_style_line, micro_to_bond_coeff, num, render
from fjcal.specimen.files import THICKNESS, Specimen, load_specimen, read_data_file
from fjcal.timestep import flatjoint_stiffness, linear_stiffness, timestep_limits, wall_stiffness

__all__ = [
    "DeckBase",
    "DeckParams",
    "LabError",
    "ServoParams",
    "Timestep",
    "as_specimen",
    "build_context",
    "lab_timestep",
    "render_template",
]

_VLIMIT_FACTOR = 20.0  # servo speed limit / loading speed (FISHTank ct_vLimit)
_SETTLE_SAMPLES = 3  # consecutive in-tolerance samples that end a servo phase
_SETTLE_STRAIN = 2e-3  # servo phase step limit: steps to load this strain at the test rate
_KE_STRAIN = 0.1  # kinetic energy limit: strain energy of the specimen at this strain
_SKIN_FRACTION = 0.15  # neighbour skin / D_avg
_COMM_FACTOR = 3.0  # ghost cutoff / D_max
_RAMP_TRANSITS = 5.0  # default speed ramp: this many wave transits of the specimen height
_NEIGH_EVERY = 10  # steps between neighbour-list checks (a disc moves << skin/2 in 10 steps)


class LabError(ValueError):
    """Invalid lab-test input (names the parameter, the value and the allowed range)."""


@dataclass(frozen=True)
class Timestep:
    """Timestep of a lab test: ``t_crit`` of the assembly and ``dt = factor * t_crit`` (s)."""

    t_crit: float
    dt: float


# --------------------------------------------------------------------------------------------
# specimen and timestep


def as_specimen(specimen: Specimen | str | os.PathLike[str]) -> Specimen:
    """A :class:`~fjcal.specimen.Specimen`, loading it when given its directory."""
    if isinstance(specimen, Specimen):
        return specimen
    if isinstance(specimen, (str, os.PathLike)):
        return load_specimen(Path(specimen))
    raise LabError(
        f"specimen = {specimen!r}: must be a fjcal.specimen.Specimen or a specimen directory"
    )


def _file_key(path: str | os.PathLike[str]) -> tuple[str, int, int]:
    """A data file as a cache key: its path, modification time and size (a rewritten file is
    read again)."""
    file = Path(path).resolve()
    stat = file.stat()
    return str(file), stat.st_mtime_ns, stat.st_size


@functools.lru_cache(maxsize=8)
def _read_state(key: tuple[str, int, int]) -> dict[str, NDArray[Any]]:
    """:func:`~fjcal.specimen.read_data_file` of the file ``key`` names, read once (read-only)."""
    state = read_data_file(Path(key[0]))
    for array in state.values():
        array.setflags(write=False)
    return state


def _touching_unjoined(
    x: NDArray[np.float64], r: NDArray[np.float64], joints: NDArray[np.int64]
) -> NDArray[np.int64]:
    """Pairs of discs that overlap now and have no flat joint (0-based, i < j)."""
    from scipy.spatial import cKDTree  # only when a timestep is worked out (slow to import)

    tree = cKDTree(x)
    pairs = tree.query_pairs(2.0 * float(r.max()), output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d = np.hypot(*(x[pairs[:, 1]] - x[pairs[:, 0]]).T)
    pairs = pairs[d < r[pairs[:, 0]] + r[pairs[:, 1]]]
    pairs = np.sort(pairs, axis=1)
    joined = {(int(i), int(j)) for i, j in np.sort(joints, axis=1)}
    keep = [k for k, (i, j) in enumerate(pairs.tolist()) if (i, j) not in joined]
    return pairs[keep].astype(np.int64).reshape(-1, 2)


@functools.lru_cache(maxsize=32)
def _critical_timestep(
    key: tuple[str, int, int], emod: float, kratio: float, rmul: float, wall_kn: float
) -> float:
    """``t_crit`` of the vessel state ``key`` (see :func:`lab_timestep`), cached per stiffness."""
    state = _read_state(key)
    x, r, mass, bonds = state["x"], state["r"], state["mass"], state["bonds"]
    joints = bonds[:, 1:3].astype(np.int64)
    k = flatjoint_stiffness(r, joints, emod, kratio, rmul, thickness=THICKNESS, positions=x)
    contacts = _touching_unjoined(x, r, joints)
    kn = emod * THICKNESS
    if len(contacts):
        k = k + linear_stiffness(r, contacts, kn, kn / kratio, positions=x)
    k = k + wall_stiffness(len(r), wall_kn)
    return timestep_limits(r, mass, k).critical


def lab_timestep(specimen: Specimen, micro: Micro, loading: Loading) -> Timestep:
    """Critical and run timestep of the lab tests on ``specimen`` with ``micro``.

    ``t_crit`` sums, per disc, the flat joints (all bond types), the linear contacts of touching
    pairs without a joint (kn = emod t, ks = kn/kratio) and one platen contact (kn = 2 E*_wall t)
    for every disc (conservative), on the vessel state (doc/formulation.md Sect. 2.1). The vessel
    state and its contacts are read once, and ``t_crit`` is worked out once per specimen and
    stiffness (``emod``, ``kratio``, ``rmul``, platen stiffness) in a process.
    """
    wall_kn = _wall_kn(micro, loading)
    t_crit = _critical_timestep(
        _file_key(specimen.vessel_data), micro.emod, micro.kratio, specimen.packing.rmul, wall_kn
    )
    if not (math.isfinite(t_crit) and t_crit > 0.0):
        raise LabError(f"critical timestep = {t_crit!r} s: the specimen has no contacts")
    return Timestep(t_crit=t_crit, dt=loading.timestep_factor * t_crit)


def _wall_kn(micro: Micro, loading: Loading) -> float:
    return 2.0 * loading.platen_modulus_factor * micro.emod * THICKNESS


# --------------------------------------------------------------------------------------------
# parameters


_P = TypeVar("_P", bound="DeckParams")


@dataclass(frozen=True, kw_only=True)
class DeckParams:
    """Parameters every lab deck takes, validated on construction (:meth:`parse` from keywords).

    A test's parameters subclass this (``TEST`` names the test and its template, ``STATE`` the
    saved state it starts from) and add their part of the deck context in
    :meth:`test_context`. ``None`` means "worked out from the inputs" (see :func:`build_context`).
    A bad value raises :class:`LabError` naming the test, the parameter, the value, the range
    and the units.
    """

    TEST: ClassVar[str] = ""
    STATE: ClassVar[str] = "vessel"  # "vessel" (vessel.data) or "free" (free.data)
    FAST: ClassVar[bool] = False  # whether loading.fast_factor applies (flatjoint/wall platens)

    seed: int | None = _param(
        None, "int", "random seed; default: the specimen's", ge=0, optional=True
    )
    plugin: str = ""  # FLATJOINT plugin for `plugin load` (a path); default: the one found
    region_fraction: float = _param(
        0.8, "float", "measurement region size / specimen size", gt=0, le=1
    )
    vlimit_factor: float = _param(
        _VLIMIT_FACTOR, "float", "servo speed limit / loading speed", gt=0
    )
    stress_floor: float | None = _param(
        None,
        "float",
        "Pa, a peak must exceed this before the stop rule applies",
        ge=0,
        optional=True,
    )
    ke_limit: float | None = _param(
        None, "float", "J/m, kinetic energy that marks a run unstable", gt=0, optional=True
    )
    settle_samples: int = _param(
        _SETTLE_SAMPLES, "int", "consecutive in-tolerance samples ending a servo phase", ge=1
    )
    settle_max_steps: int | None = _param(
        None, "int", "steps allowed for a servo phase", ge=1, optional=True
    )
    thermo_every: int = _param(0, "int", "steps between thermo lines (0: run ends only)", ge=0)
    timing: int = _param(
        0, "int", "1: every run writes LAMMPS's timer breakdown to the log (post yes)", ge=0, le=1
    )
    ramp_steps: int | None = _param(
        None, "int", "steps over which the loading speed ramps up from 0", ge=0, optional=True
    )

    def __post_init__(self) -> None:
        for name, rule in _rules(type(self)).items():
            value = getattr(self, name)
            if rule.kind == "int" and isinstance(value, float) and value.is_integer():
                value = int(value)  # 1e4 steps is an integer number of steps
            try:
                value = _check(f"{self.TEST} parameter {name}", rule, value)
            except CaseError as exc:
                raise LabError(str(exc)) from None
            object.__setattr__(self, name, value)
        object.__setattr__(self, "plugin", str(Path(self.plugin)) if self.plugin else "")

    @classmethod
    def parse(cls: type[_P], params: Mapping[str, Any]) -> _P:
        """The parameters from keywords; ``None`` values take the default.

        Raises
        ------
        LabError
            An unknown or missing (required) parameter, or a bad value.
        """
        known = {f.name: f for f in fields(cls)}
        for name, value in params.items():
            if name not in known:
                raise LabError(
                    f"{cls.TEST} parameter {name} = {value!r}: unknown (allowed: "
                    f"{', '.join(sorted(known))})"
                )
        given = {name: value for name, value in params.items() if value is not None}
        for name, f in known.items():
            if f.default is MISSING and name not in given:
                units = getattr(f.metadata.get("rule"), "units", "")
                raise LabError(f"{cls.TEST} parameter {name}: required ({units})")
        return cls(**given)

    def grip(self, height: float) -> float:
        """Grip thickness at each end, m (only the tension test holds its specimen by grips)."""
        return 0.0

    def default_stress_floor(self, micro: Micro) -> float:
        """Pa, the stress a peak must exceed before the stop rule applies, when not given."""
        return 0.0

    def test_context(self, base: DeckBase) -> dict[str, Any]:
        """The template variables of this test alone."""
        return {}


@dataclass(frozen=True, kw_only=True)
class ServoParams(DeckParams):
    """Parameters of the decks that servo the platens (and walls) before loading: the UCS
    seating and the triaxial confinement. The stop rule waits for twice the seating stress."""

    seating_stress: float = _param(1.0e5, "float", "Pa, platen stress before loading", gt=0)

    def default_stress_floor(self, micro: Micro) -> float:
        return 2.0 * self.seating_stress

    def servo_context(self, base: DeckBase) -> dict[str, Any]:
        """The variables of the servo phases: the vessel walls, the settling rule."""
        settle_max = self.settle_max_steps
        if settle_max is None:
            settle_max = max(50 * base.n_sample, _SETTLE_STRAIN / base.strain_per_step)
        return {
            "walls0": {k: num(v) for k, v in base.specimen.walls.to_dict().items()},
            "W0": num(base.width),
            "settle_samples": self.settle_samples,
            "settle_max_steps": base.round_up(settle_max),
        }


# --------------------------------------------------------------------------------------------
# context


@dataclass(frozen=True)
class DeckBase:
    """What the per-test part of a deck context builds on (SI units)."""

    specimen: Specimen
    micro: Micro
    loading: Loading
    width: float  # specimen (vessel) width, m
    height: float  # specimen height, m
    n_sample: int  # steps per sample
    strain_per_step: float

    def round_up(self, steps: float) -> int:
        """``steps`` rounded up to a whole number of samples (at least one)."""
        return int(math.ceil(max(steps, 1) / self.n_sample)) * self.n_sample


def _plugin_text(value: str) -> str:
    if value:
        return value
    from fjcal.session import has_plugin

    if has_plugin():
        from fjcal import plugin_path

        return str(plugin_path())
    return ""


def build_context(
    params: DeckParams,
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    out_dir: str | os.PathLike[str],
) -> dict[str, Any]:
    """Every variable the template of ``params.TEST`` needs (pure: reads the specimen files,
    runs nothing). :func:`fjcal.lab.deck_context` is the same by test name and keywords.

    Raises
    ------
    LabError
        ``micro``, ``loading`` or ``specimen`` of the wrong type.
    """
    if not isinstance(micro, Micro):
        raise LabError(f"micro = {micro!r}: must be a fjcal.config.Micro")
    if not isinstance(loading, Loading):
        raise LabError(f"loading = {loading!r}: must be a fjcal.config.Loading")
    spec = as_specimen(specimen)
    p = params
    test = p.TEST
    seed = spec.seed if p.seed is None else p.seed
    run_dir = Path(out_dir).resolve()

    ts = lab_timestep(spec, micro, loading)
    walls = spec.walls
    width, height = walls.width, walls.height
    n_sample = loading.sample_every
    strain_per_step = loading.step_strain * ts.dt / ts.t_crit
    rate = loading.step_strain / ts.t_crit
    vload = 0.5 * rate * height
    data_file = spec.free_data if p.STATE == "free" else spec.vessel_data
    r = _read_state(_file_key(data_file))["r"]
    d_avg = float(np.mean(2.0 * r))
    base = DeckBase(
        specimen=spec,
        micro=micro,
        loading=loading,
        width=width,
        height=height,
        n_sample=n_sample,
        strain_per_step=strain_per_step,
    )

    xc, yc = 0.5 * (walls.xlo + walls.xhi), 0.5 * (walls.ylo + walls.yhi)
    f = p.region_fraction
    grip = p.grip(height)
    gauge_w, gauge_h = f * width, f * (height - 2.0 * grip)
    gauge = {
        "xlo": num(xc - 0.5 * gauge_w),
        "xhi": num(xc + 0.5 * gauge_w),
        "ylo": num(yc - 0.5 * gauge_h),
        "yhi": num(yc + 0.5 * gauge_h),
        "xc": num(xc),
        "yc": num(yc),
        "width": num(gauge_w),
        "height": num(gauge_h),
        "area": num(gauge_w * gauge_h * THICKNESS),
    }

    floor = p.stress_floor if p.stress_floor is not None else p.default_stress_floor(micro)
    ke_limit = p.ke_limit
    if ke_limit is None:
        ke_limit = 0.5 * micro.emod * width * height * THICKNESS * _KE_STRAIN**2
    ramp = p.ramp_steps
    if ramp is None:
        # transit time of a compression wave over the height, c = sqrt(emod / rho)
        transit = height / math.sqrt(micro.emod / spec.packing.density)
        ramp = _RAMP_TRANSITS * transit / ts.dt
    ramp = base.round_up(ramp) if ramp > 0 else 0
    fast = loading.fast_factor if p.FAST else 1

    ctx: dict[str, Any] = {
        "test": test,
        "deck_name": f"{test}.lmp",
        "run_dir": str(run_dir),
        "data_file": str(Path(data_file).resolve()),
        "specimen_dir": str(Path(spec.directory).resolve()),
        "n_particles": spec.n_particles,
        "n_joints": spec.n_joints,
        "seed": seed,
        "micro_text": micro_to_bond_coeff(micro, spec.packing),
        "plugin": _plugin_text(p.plugin),
        "bond_style": bond_style_line(spec.packing.nr, seed),
        "bond_coeffs": bond_coeff_lines(micro, spec.packing),
        "density": num(spec.packing.density),
        "pair_kn": num(micro.emod * THICKNESS),
        "pair_ks": num(micro.emod * THICKNESS / micro.kratio),
        "fric": num(micro.fric),
        "skin": num(_SKIN_FRACTION * d_avg),
        "comm_cutoff": num(_COMM_FACTOR * 2.0 * float(r.max())),
        "damping": num(loading.damping),
        "t_crit": num(ts.t_crit),
        "dt": num(ts.dt),
        "timestep_factor": num(loading.timestep_factor),
        "n_sample": n_sample,
        "strain_rate": num(rate),
        "vload": num(vload),
        "vlimit": num(p.vlimit_factor * vload),
        "vlimit_factor": num(p.vlimit_factor),
        "drop": num(loading.drop_for(test)),
        "max_strain": num(loading.max_strain),
        "stress_floor": num(floor),
        "ke_limit": num(ke_limit),
        "wall_kn": num(_wall_kn(micro, loading)),
        "platen_modulus_factor": num(loading.platen_modulus_factor),
        "gauge": gauge,
        "thermo_every": p.thermo_every,
        "run_post": "yes" if p.timing else "no",
        "neigh_every": _NEIGH_EVERY,
        "ramp_steps": ramp,
        "fast_factor": float(fast),
    }
    if fast > 1:  # the fast start's numbers, in the decks only when it is on
        ctx.update(fast_crack_fraction=num(loading.fast_crack_fraction))
    ctx.update(p.test_context(base))
    return ctx


# --------------------------------------------------------------------------------------------
# rendering


def render_template(test: str, context: Mapping[str, Any]) -> str:
    """Render ``<test>.lmp.j2`` with ``context``.

    Raises
    ------
    LabError
        No template ``<test>.lmp.j2``, or a variable the template uses is missing from
        ``context`` (the message names it).
    """
    try:
        text = render(f"{test}.lmp.j2", context)
    except FileNotFoundError as exc:
        raise LabError(f"test = {test!r}: no deck template ({exc})") from None
    except jinja2.UndefinedError as exc:
        raise LabError(f"{test} deck: template variable missing: {exc.message}") from exc
    if "{{" in text or "{%" in text:
        raise LabError(f"{test} deck: unrendered template syntax left in the deck")
    return text
