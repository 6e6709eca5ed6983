"""Case-file schema: validated, frozen configuration for one fjcal material.

A case file (YAML) describes one material: how to pack the specimen (:class:`Packing`), the
flat-joint micro-properties (:class:`Micro`), the target macro-properties (:class:`Targets`), the
lab-test loading settings (:class:`Loading`), the calibration settings
(:class:`CalibrationSettings`) and how the lab tests use MPI ranks (:class:`Parallel`).
:func:`load_case` reads it into a :class:`Case`; every value is checked once, when its dataclass
is constructed, and bad input raises :class:`CaseError` naming the key path, the value, the
allowed range and the units, e.g.::

    micro.kratio = -1.0: must be > 0 (kn/ks, dimensionless)

All values are SI (Pa, m, s, kg); angles are in degrees. Every section except ``name`` may be
omitted and then takes the defaults of the Rewan Sandstone case (Tsang et al. 2023, Tables 3-5).

PyYAML follows YAML 1.1, where ``1e5`` (no dot) is a string, not a number; float fields
therefore accept a string that :func:`float` parses. Anything else of the wrong type is an error.

The module is one job, the schema, and over 500 lines on purpose: the rule engine (``_Rule``,
``_check``, ``_param``, also used for the lab-deck parameters of :mod:`fjcal.lab.deck`) and every
section's rules and cross-checks stay together, so each message and its range are written once.
Valid values the paper does not use give advice (``Case.advisories()``), not log lines, so that
``replace`` stays quiet and a command logs them once.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import numbers
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, Literal, TypeVar

import yaml

__all__ = [
    "CALIBRATION_METHODS",
    "SEED_SPAN",
    "CalibrationSettings",
    "Case",
    "CaseError",
    "Level",
    "Loading",
    "Micro",
    "MicroSource",
    "Packing",
    "Parallel",
    "Targets",
    "case_from_dict",
    "dump_micro",
    "load_case",
    "load_micro",
    "load_micro_source",
]

CALIBRATION_METHODS: tuple[str, ...] = ("bisect", "secant", "brent", "illinois")
"""Root finders accepted by ``calibration.method``: the one list of methods. It lives here, below
the calibration package, so that the case schema needs no import of it; the solvers
(:data:`fjcal.calibrate.solvers.METHODS` is this tuple) have one step rule per name."""

_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*\Z")
_PAPER_ASPECT = 2.0  # H/W of the paper's specimens (Table 3)
_PAPER_MIN_RESOLUTION = 20  # R >= 20 after Ding et al. (2014), paper Sect. 3.1
_PAPER_MIN_STAGES = 5  # n >= 5 triaxial stages, paper Table 1
_DEFAULT_PHI_G = 27.8  # deg, Table 5 (= phi_j of Table 4)


class CaseError(ValueError):
    """Invalid case file or configuration value.

    Parameters
    ----------
    message
        Human-readable description naming the key path, the value and the allowed range.
    key
        Dotted key path of the offending entry (``"micro.kratio"``), if there is one.
    """

    def __init__(self, message: str, *, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


# --------------------------------------------------------------------------------------------
# Field rules


@dataclass(frozen=True)
class _Rule:
    """What one configuration value must be: kind, bounds and a units/meaning note."""

    kind: Literal["float", "int", "bool", "choice"]
    units: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    optional: bool = False
    choices: tuple[str, ...] = ()

    def bounds_text(self) -> str:
        """The range as text: ``> 0``, ``>= 4``, ``in [0, 90)``, or ``""`` if unbounded."""
        if self.lo is not None and self.hi is not None:
            left = "(" if self.lo_open else "["
            right = ")" if self.hi_open else "]"
            return f"in {left}{self.lo:g}, {self.hi:g}{right}"
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {self.hi:g}"
        return ""

    def requirement(self, *, with_type: bool) -> str:
        """The full requirement, e.g. ``a finite number > 0`` or ``an integer >= 4``."""
        if self.kind == "bool":
            text = "true or false"
        elif self.kind == "choice":
            text = "one of: " + ", ".join(self.choices)
        else:
            bounds = self.bounds_text()
            if self.kind == "int":
                text = "an integer" + (f" {bounds}" if bounds else "")
            elif with_type:
                text = "a finite number" + (f" {bounds}" if bounds else "")
            else:
                text = bounds
        if self.optional:
            text += " or null"
        return text

    def in_range(self, x: float) -> bool:
        """True when ``x`` lies within the bounds."""
        below = self.lo is not None and (x <= self.lo if self.lo_open else x < self.lo)
        above = self.hi is not None and (x >= self.hi if self.hi_open else x > self.hi)
        return not (below or above)


_SHOW_MAX = 120  # characters of a value an error message shows


def _show(value: object) -> str:
    """Value as shown in error messages (``-1.0``, ``'abc'``, ``None``), cut to a line: a huge
    value (a long list, a deep mapping) never floods the terminal."""
    text = repr(value)
    if len(text) > _SHOW_MAX:
        text = f"{text[: _SHOW_MAX - 20]}... ({len(text)} characters)"
    return text


def _fail(path: str, value: object, rule: _Rule, *, with_type: bool) -> CaseError:
    units = f" ({rule.units})" if rule.units else ""
    return CaseError(
        f"{path} = {_show(value)}: must be {rule.requirement(with_type=with_type)}{units}",
        key=path,
    )


def _check(path: str, rule: _Rule, value: object) -> Any:
    """Validate ``value`` against ``rule``; return it normalised (float/int/bool/str)."""
    if value is None and rule.optional:
        return None
    if rule.kind == "bool":
        if not isinstance(value, bool):
            raise _fail(path, value, rule, with_type=True)
        return value
    if rule.kind == "choice":
        if not isinstance(value, str) or value not in rule.choices:
            raise _fail(path, value, rule, with_type=True)
        return value
    if rule.kind == "int":
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            raise _fail(path, value, rule, with_type=True)
        n = int(value)
        if not rule.in_range(n):
            raise _fail(path, value, rule, with_type=True)
        return n
    # float
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise _fail(path, value, rule, with_type=True)
    x = float(value)
    if not math.isfinite(x):
        raise _fail(path, value, rule, with_type=True)
    if not rule.in_range(x):
        raise _fail(path, value, rule, with_type=False)
    return x


def _param(
    default: Any,
    kind: Literal["float", "int", "bool", "choice"],
    units: str = "",
    *,
    gt: float | None = None,
    ge: float | None = None,
    lt: float | None = None,
    le: float | None = None,
    optional: bool = False,
    choices: tuple[str, ...] = (),
) -> Any:
    """A dataclass field carrying its validation rule in ``metadata["rule"]``."""
    rule = _Rule(
        kind=kind,
        units=units,
        lo=gt if gt is not None else ge,
        hi=lt if lt is not None else le,
        lo_open=gt is not None,
        hi_open=lt is not None,
        optional=optional,
        choices=choices,
    )
    return field(default=default, metadata={"rule": rule})


def _rules(cls: type) -> dict[str, _Rule]:
    return {f.name: f.metadata["rule"] for f in fields(cls) if "rule" in f.metadata}


def _yaml_number(rule: _Rule, value: object) -> object:
    """Turn a YAML-1.1 numeric string such as ``'1e5'`` into a float for float fields."""
    if rule.kind == "float" and isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def _as_mapping(path: str, data: object, what: str) -> Mapping[Any, Any]:
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise CaseError(f"{path} = {_show(data)}: must be a mapping of {what}", key=path)
    return data


def _reject_unknown(path: str, data: Mapping[Any, Any], allowed: tuple[str, ...]) -> None:
    for key, value in data.items():
        if key not in allowed:
            sub = f"{path}.{key}" if path else str(key)
            raise CaseError(
                f"{sub} = {_show(value)}: unknown key (allowed keys: {', '.join(allowed)})",
                key=sub,
            )


_S = TypeVar("_S", bound="_Section")


class _Section:
    """Shared behaviour of the section dataclasses: validation, to_dict, from_dict."""

    SECTION: ClassVar[str] = ""

    def __post_init__(self) -> None:
        for name, rule in _rules(type(self)).items():
            value = _check(f"{self.SECTION}.{name}", rule, getattr(self, name))
            object.__setattr__(self, name, value)
        self._validate()

    def _validate(self) -> None:
        """Cross-field checks; overridden where needed."""

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """Keys accepted in this section of a case file."""
        return tuple(f.name for f in fields(cls))  # type: ignore[arg-type]

    def to_dict(self) -> dict[str, Any]:
        """Plain-type mapping that :meth:`from_dict` turns back into an equal object."""
        return {f.name: getattr(self, f.name) for f in fields(self)}  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls: type[_S], data: object) -> _S:
        """Build from a case-file mapping (unknown keys and bad values raise CaseError)."""
        mapping = _as_mapping(cls.SECTION, data, f"{cls.SECTION} keys")
        _reject_unknown(cls.SECTION, mapping, cls.keys())
        rules = _rules(cls)
        kwargs = {key: _yaml_number(rules[key], value) for key, value in mapping.items()}
        return cls(**kwargs)


# --------------------------------------------------------------------------------------------
# Sections


@dataclass(frozen=True)
class Packing(_Section):
    """Specimen geometry and grain-scaling packing parameters (paper Table 3, Eqs 1-3).

    Derived diameters follow Eqs 1-3: ``d_avg = min(W, H)/R``, ``d_min = 2 d_avg/(1 + D_ratio)``,
    ``d_max = D_ratio d_min`` (uniformly distributed diameters).
    """

    SECTION: ClassVar[str] = "packing"

    width: float = _param(0.054, "float", "m, specimen width W", gt=0)
    height: float = _param(0.108, "float", "m, specimen height H", gt=0)
    resolution: int = _param(20, "int", "particles across the width", ge=4)
    d_ratio: float = _param(2.0, "float", "D_max/D_min, dimensionless", ge=1)
    density: float = _param(2650.0, "float", "kg/m^3, grain density", gt=0)
    sigma0: float = _param(1.0e5, "float", "Pa, target mean packing stress", gt=0)
    sigma0_tol: float = _param(0.01, "float", "relative tolerance on sigma0", gt=0, le=0.5)
    bcn: float | None = _param(
        10.0, "float", "target bond coordination number", gt=0, optional=True
    )
    gap_ratio: float = _param(0.18, "float", "g_i/D_avg, dimensionless", ge=0)
    nr: int = _param(2, "int", "flat-joint elements per joint", ge=1)
    rmul: float = _param(0.58, "float", "lambda, radius multiplier", gt=0, le=1)
    slit_fraction: float = _param(0.0, "float", "F_s, fraction of joints", ge=0, lt=1)
    gapped_fraction: float = _param(0.0, "float", "F_g, fraction of joints", ge=0, lt=1)
    gap0_mean: float = _param(0.0, "float", "m, mean initial gap of gapped joints", ge=0)
    gap0_sd: float = _param(
        0.0, "float", "m, standard deviation of the initial gap (only 0 is supported)", ge=0
    )
    pack_modulus: float = _param(
        1.0e9, "float", "Pa, modulus of the frictionless packing contacts", gt=0
    )
    cloud_porosity: float = _param(
        0.08, "float", "initial cloud porosity, dimensionless", gt=0, lt=0.5
    )

    def _validate(self) -> None:
        total = self.slit_fraction + self.gapped_fraction
        if total >= 1.0:
            raise CaseError(
                f"packing.slit_fraction + packing.gapped_fraction = {self.slit_fraction!r} + "
                f"{self.gapped_fraction!r} = {total!r}: must be < 1 (fractions of joints)",
                key="packing.gapped_fraction",
            )
        if self.gap0_sd != 0.0:
            raise CaseError(
                f"packing.gap0_sd = {self.gap0_sd!r}: scattered initial gaps of gapped joints are "
                "not supported yet; must be 0 (m; every gapped joint gets gap0 = "
                "packing.gap0_mean)",
                key="packing.gap0_sd",
            )

    def advisories(self) -> list[tuple[int, str]]:
        """Values that are valid but differ from the paper's practice, as (log level, text).

        Constructing a :class:`Packing` logs nothing (every ``replace`` would repeat it); a
        command logs these once (:meth:`Case.advisories`).
        """
        out: list[tuple[int, str]] = []
        aspect = self.height / self.width
        if not math.isclose(aspect, _PAPER_ASPECT, rel_tol=1e-9):
            text = f"packing: H/W = {aspect:.6g} differs from the paper's H/W = {_PAPER_ASPECT:g}"
            out.append((logging.WARNING, text))
        if self.resolution < _PAPER_MIN_RESOLUTION:
            text = (
                f"packing.resolution = {self.resolution:d} is below the paper's "
                f"R >= {_PAPER_MIN_RESOLUTION:d} (coarse specimen)"
            )
            out.append((logging.INFO, text))
        if self.gapped_fraction > 0.0 and self.gap0_mean == 0.0:
            out.append(
                (
                    logging.WARNING,
                    "packing: gapped_fraction > 0 but gap0_mean = 0 (gaps are closed)",
                )
            )
        return out

    @property
    def d_avg(self) -> float:
        """Average particle diameter, m (Eq 1): ``min(W, H) / R``."""
        return min(self.width, self.height) / self.resolution

    @property
    def d_min(self) -> float:
        """Minimum particle diameter, m (Eq 2): ``2 D_avg / (1 + D_ratio)``."""
        return 2.0 * self.d_avg / (1.0 + self.d_ratio)

    @property
    def d_max(self) -> float:
        """Maximum particle diameter, m (Eq 3): ``D_ratio D_min``."""
        return self.d_ratio * self.d_min


@dataclass(frozen=True)
class Micro(_Section):
    """Flat-joint micro-properties; field names follow the ``bond_coeff`` keywords.

    In a case file the grain friction may be given as ``fric`` (mu) or as ``phi_g`` (deg,
    ``fric = tan(phi_g)``), not both; it is always stored as ``fric``.
    """

    SECTION: ClassVar[str] = "micro"

    emod: float = _param(10.2e9, "float", "Pa, bond effective modulus E_c", gt=0)
    kratio: float = _param(2.84, "float", "kn/ks, dimensionless", gt=0)
    ten: float = _param(4.47e6, "float", "Pa, bond mean tensile strength sigma_b", ge=0)
    coh: float = _param(14.28e6, "float", "Pa, bond mean cohesion c_b", ge=0)
    fa: float = _param(42.97, "float", "deg, bond friction angle phi_b", ge=0, lt=90)
    fric: float = _param(
        math.tan(math.radians(_DEFAULT_PHI_G)), "float", "mu = tan(phi_g), dimensionless", ge=0
    )
    strength_cov: float = _param(
        0.0, "float", "coefficient of variation of ten and coh, dimensionless", ge=0
    )

    PHI_G_RULE: ClassVar[_Rule] = _Rule(
        "float", "deg, grain friction angle, fric = tan(phi_g)", lo=0.0, hi=90.0, hi_open=True
    )

    @property
    def ten_sd(self) -> float:
        """Standard deviation of the tensile strength, Pa: ``strength_cov * ten``."""
        return self.strength_cov * self.ten

    @property
    def coh_sd(self) -> float:
        """Standard deviation of the cohesion, Pa: ``strength_cov * coh``."""
        return self.strength_cov * self.coh

    @property
    def phi_g(self) -> float:
        """Grain (unbonded) friction angle, deg: ``atan(fric)``."""
        return math.degrees(math.atan(self.fric))

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """Keys accepted in the ``micro`` section (``phi_g`` as an alternative to ``fric``)."""
        return (*super().keys(), "phi_g")

    @classmethod
    def _fric_from_phi_g(cls, kwargs: dict[str, Any], *, yaml_input: bool) -> dict[str, Any]:
        """Replace a ``phi_g`` entry by ``fric``; both given is an error."""
        if "phi_g" not in kwargs:
            return kwargs
        out = dict(kwargs)
        value = out.pop("phi_g")
        if "fric" in out:
            raise CaseError(
                f"micro.phi_g = {_show(value)}: cannot be given together with "
                f"micro.fric = {_show(out['fric'])} (give exactly one; fric = tan(phi_g))",
                key="micro.phi_g",
            )
        if yaml_input:
            value = _yaml_number(cls.PHI_G_RULE, value)
        phi_g = _check("micro.phi_g", cls.PHI_G_RULE, value)
        out["fric"] = math.tan(math.radians(phi_g))
        return out

    @classmethod
    def from_dict(cls, data: object) -> Micro:
        """Build from a ``micro`` mapping; accepts ``phi_g`` (deg) instead of ``fric``."""
        mapping = _as_mapping(cls.SECTION, data, "micro keys")
        _reject_unknown(cls.SECTION, mapping, cls.keys())
        kwargs = cls._fric_from_phi_g(dict(mapping), yaml_input=True)
        rules = _rules(cls)
        return cls(**{key: _yaml_number(rules[key], value) for key, value in kwargs.items()})

    def replace(self, **changes: Any) -> Micro:
        """Validated copy with ``changes`` applied (``phi_g=...`` sets ``fric``).

        Raises
        ------
        CaseError
            On an unknown name, both ``fric`` and ``phi_g``, or an invalid value.
        """
        _reject_unknown(self.SECTION, changes, self.keys())
        return dataclasses.replace(self, **self._fric_from_phi_g(changes, yaml_input=False))


@dataclass(frozen=True)
class Targets(_Section):
    """Target macro-properties (paper Table 4).

    By default the values are those printed in Table 4, already downgraded to 80 % of the
    laboratory values; with ``lab_values: true`` they are laboratory values and ``reduction``
    is applied to E, sigma_t and sigma_c by :meth:`effective`.
    """

    SECTION: ClassVar[str] = "targets"

    E: float = _param(9.70e9, "float", "Pa, Young's modulus", gt=0)
    nu: float = _param(0.19, "float", "Poisson's ratio, dimensionless", ge=0, lt=0.5)
    sigma_t: float = _param(3.00e6, "float", "Pa, uniaxial tensile strength magnitude", gt=0)
    sigma_c: float = _param(32.4e6, "float", "Pa, uniaxial compressive strength", gt=0)
    phi: float = _param(54.7, "float", "deg, internal friction angle", gt=0, lt=90)
    phi_j: float = _param(27.8, "float", "deg, discontinuity friction angle", ge=0, lt=90)
    lab_values: bool = _param(False, "bool", "E, sigma_t, sigma_c are laboratory values")
    reduction: float = _param(0.8, "float", "factor on laboratory values", gt=0, le=1)

    def _validate(self) -> None:
        if self.sigma_c <= self.sigma_t:
            raise CaseError(
                f"targets.sigma_c = {self.sigma_c!r}: must be > targets.sigma_t = "
                f"{self.sigma_t!r} (Pa; sigma_c/|sigma_t| > 1)",
                key="targets.sigma_c",
            )

    def effective(self) -> dict[str, float]:
        """Targets the calibration aims at.

        Returns
        -------
        dict
            Keys ``E`` (Pa), ``nu``, ``sigma_t`` (Pa), ``sigma_c`` (Pa), ``phi`` (deg) and
            ``ratio`` = sigma_c/sigma_t; E, sigma_t and sigma_c are multiplied by ``reduction``
            when ``lab_values`` is true.
        """
        factor = self.reduction if self.lab_values else 1.0
        sigma_t = factor * self.sigma_t
        sigma_c = factor * self.sigma_c
        return {
            "E": factor * self.E,
            "nu": self.nu,
            "sigma_t": sigma_t,
            "sigma_c": sigma_c,
            "phi": self.phi,
            "ratio": sigma_c / sigma_t,
        }


@dataclass(frozen=True)
class Loading(_Section):
    """Lab-test loading and stopping settings (paper Sect. 3.2, Eqs 4-5, Table 1).

    ``fast_factor = k > 1`` is the fast start (opt-in) of the triaxial stages, where only the
    peak matters: the platens converge at k times the quasi-static speed until
    ``fast_crack_fraction`` of the flat-joint elements have broken since loading began (the
    elastic part), then slow down to it over the speed ramp. The UCS keeps the quasi-static
    rate throughout (the strain-ratio noise of the fast part moves sigma_ci).
    """

    SECTION: ClassVar[str] = "loading"

    step_strain: float = _param(1.1e-8, "float", "strain per step", gt=0, le=1e-3)
    timestep_factor: float = _param(0.5, "float", "dt / t_crit", gt=0, le=1)
    damping: float = _param(0.7, "float", "Cundall local damping coefficient", ge=0, lt=1)
    platen_modulus_factor: float = _param(1.15, "float", "wall modulus / micro.emod", ge=1, le=2)
    post_peak_drop: float = _param(
        0.2, "float", "fraction of peak stress lost before stopping", gt=0, lt=1
    )
    triaxial_post_peak_drop: float = _param(
        0.1,
        "float",
        "fraction of peak deviator stress lost before a triaxial stage stops",
        gt=0,
        lt=1,
    )
    max_strain: float = _param(0.05, "float", "axial strain limit without a peak", gt=0, lt=1)
    sample_every: int = _param(200, "int", "steps between samples", ge=1)
    triaxial_stages: int = _param(5, "int", "confined tests in the triaxial series", ge=2)
    sigma3_max_ratio: float = _param(0.25, "float", "sigma_3max / sigma_c", gt=0, le=1)
    servo_tolerance: float = _param(
        0.01, "float", "relative confining-stress tolerance", gt=0, lt=0.5
    )
    fast_factor: float = _param(
        1.0,
        "float",
        "triaxial platen speed / quasi-static speed until the first cracks (1: off)",
        ge=1,
        le=16,
    )
    fast_crack_fraction: float = _param(
        0.001,
        "float",
        "share of the flat-joint elements broken since loading began that ends the fast start",
        gt=0,
        lt=1,
    )

    def drop_for(self, test: str) -> float:
        """The post-peak stop drop of ``test`` (triaxial stages may stop sooner: only their
        peak enters the Hoek-Brown fit)."""
        if test == "triaxial":
            return self.triaxial_post_peak_drop
        return self.post_peak_drop

    def advisories(self) -> list[tuple[int, str]]:
        """Valid values that differ from the paper's practice, as (log level, text); see
        :meth:`Packing.advisories`."""
        if self.triaxial_stages < _PAPER_MIN_STAGES:
            text = (
                f"loading.triaxial_stages = {self.triaxial_stages:d} is below the paper's "
                f"n >= {_PAPER_MIN_STAGES:d}"
            )
            return [(logging.INFO, text)]
        return []


SEED_SPAN = 1000
"""Seeds of the packings of a calibration (:meth:`Case.replicate_seeds`): replicate ``k`` packs
with ``seed + k``, held-out verification packing ``j`` with ``seed + SEED_SPAN + j``; the two
ranges stay apart because each count is at most ``SEED_SPAN``."""


@dataclass(frozen=True)
class Level:
    """One level of a coarse-to-fine calibration (``calibration.levels``).

    A level calibrates the case at its own ``resolution`` (``packing.resolution``),
    ``step_strain`` (``loading.step_strain``) and ``tolerance`` (``calibration.tolerance``),
    on ``replicates`` packings (default ``calibration.replicates``), starting from the previous
    level's micro-properties. ``sample_every`` and ``triaxial_post_peak_drop`` (default: the
    case's ``loading`` values) are the loading keys a fast coarse level needs of its own: at a
    faster rate fewer steps reach the peak (a UCS at 1e-7 and R = 10 sees ~350 samples at
    ``sample_every: 200``, half the quick preset's), and a 10 % stop risks a pre-peak dip taken
    for the peak (the quick preset stops triaxial stages 20 % below the peak).
    """

    resolution: int
    step_strain: float
    tolerance: float
    replicates: int | None = None
    sample_every: int | None = None
    triaxial_post_peak_drop: float | None = None

    REQUIRED: ClassVar[tuple[str, ...]] = ("resolution", "step_strain", "tolerance")

    @classmethod
    def rules(cls) -> dict[str, _Rule]:
        """Each key's rule: that of the case key it stands for."""
        return {
            "resolution": _rules(Packing)["resolution"],
            "step_strain": _rules(Loading)["step_strain"],
            "tolerance": _rules(CalibrationSettings)["tolerance"],
            "replicates": _rules(CalibrationSettings)["replicates"],
            "sample_every": _rules(Loading)["sample_every"],
            "triaxial_post_peak_drop": _rules(Loading)["triaxial_post_peak_drop"],
        }

    @classmethod
    def parse(cls, data: object, path: str) -> Level:
        """A level from its case-file mapping; ``path`` (``calibration.levels[0]``) names it in
        errors."""
        if isinstance(data, Level):
            return data
        keys = tuple(f.name for f in fields(cls))
        mapping = _as_mapping(path, data, f"level keys ({', '.join(keys)})")
        if data is None:
            raise CaseError(
                f"{path} = None: must be a mapping with {', '.join(cls.REQUIRED)}", key=path
            )
        _reject_unknown(path, mapping, keys)
        for key in cls.REQUIRED:
            if key not in mapping:
                rule = cls.rules()[key]
                raise CaseError(
                    f"{path}.{key}: required key is missing (must be "
                    f"{rule.requirement(with_type=True)}, {rule.units})",
                    key=f"{path}.{key}",
                )
        rules = cls.rules()
        values = {
            key: _check(f"{path}.{key}", rules[key], _yaml_number(rules[key], value))
            for key, value in mapping.items()
        }
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        """The case-file mapping (keys left at their default are left out)."""
        return {
            f.name: getattr(self, f.name)
            for f in fields(self)
            if f.name in self.REQUIRED or getattr(self, f.name) is not None
        }


_LEVEL_ORDER: tuple[tuple[str, int, str], ...] = (
    ("resolution", 1, "coarse to fine"),
    ("step_strain", -1, "fast to slow loading"),
    ("tolerance", -1, "loose to tight tolerance"),
)  # (key, +1: must not decrease / -1: must not increase, what the order is)


@dataclass(frozen=True)
class CalibrationSettings(_Section):
    """Automated calibration settings (paper Sect. 4)."""

    SECTION: ClassVar[str] = "calibration"

    tolerance: float = _param(0.03, "float", "relative acceptance tolerance", gt=0, lt=0.5)
    method: str = _param("bisect", "choice", "root finder", choices=CALIBRATION_METHODS)
    max_iterations: int = _param(12, "int", "per pair and pass", ge=3)
    outer_iterations: int = _param(4, "int", "phi_b outer-loop passes", ge=1)
    initial_ten: float = _param(
        1.0e6, "float", "Pa, low sigma_b for the first c_b/sigma_b pair", gt=0
    )
    replicates: int = _param(
        1, "int", "packings every evaluation runs on, seeds seed + k", ge=1, le=SEED_SPAN
    )
    verify_replicates: int = _param(
        3,
        "int",
        "held-out packings of the verification, seeds seed + 1000 + j; 0: off",
        ge=0,
        le=SEED_SPAN,
    )
    levels: tuple[Level, ...] = ()
    """Coarse-to-fine stages (:class:`Level`), in order; the last is the case itself."""

    def _validate(self) -> None:
        raw = self.levels
        if raw is None:
            raw = ()
        if not isinstance(raw, (list, tuple)):
            raise CaseError(
                f"calibration.levels = {_show(raw)}: must be a list of levels, each a mapping "
                f"with {', '.join(Level.REQUIRED)} (optional: replicates, sample_every, "
                "triaxial_post_peak_drop)",
                key="calibration.levels",
            )
        if isinstance(raw, list) and not raw:
            raise CaseError(
                "calibration.levels = []: must list at least one level (or leave the key out)",
                key="calibration.levels",
            )
        levels = tuple(Level.parse(lv, f"calibration.levels[{i}]") for i, lv in enumerate(raw))
        for i in range(1, len(levels)):
            prev, cur = levels[i - 1], levels[i]
            for key, sign, order in _LEVEL_ORDER:
                a, b = getattr(prev, key), getattr(cur, key)
                if sign * (b - a) < 0:
                    raise CaseError(
                        f"calibration.levels[{i}].{key} = {b!r}: must be "
                        f"{'>=' if sign > 0 else '<='} calibration.levels[{i - 1}].{key} = {a!r} "
                        f"(levels go from {order})",
                        key=f"calibration.levels[{i}].{key}",
                    )
            if cur == prev:
                raise CaseError(
                    f"calibration.levels[{i}] = {cur.to_dict()!r}: repeats "
                    f"calibration.levels[{i - 1}] (each level must be finer in resolution, "
                    "step_strain, tolerance or replicates)",
                    key=f"calibration.levels[{i}]",
                )
        object.__setattr__(self, "levels", levels)

    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        out["levels"] = [lv.to_dict() for lv in self.levels]
        if not self.levels:
            del out["levels"]
        return out

    @classmethod
    def from_dict(cls, data: object) -> CalibrationSettings:
        mapping = dict(_as_mapping(cls.SECTION, data, f"{cls.SECTION} keys"))
        levels = mapping.pop("levels", ())
        settings = super().from_dict(mapping)
        return dataclasses.replace(settings, levels=levels)


@dataclass(frozen=True)
class Parallel(_Section):
    """How a calibration's lab tests use MPI ranks (:mod:`fjcal.parallel`).

    ``ranks_per_test = K``: each lab test (or triaxial stage) runs on K ranks, one LAMMPS
    domain-decomposed over them; under ``mpiexec -n N`` (N a multiple of K) N / K tests run side
    by side. With K = 1 every test is a serial LAMMPS on one rank. Results on K > 1 ranks agree
    with the serial ones to round-off before cracking and diverge chaotically after it.
    """

    SECTION: ClassVar[str] = "parallel"

    ranks_per_test: int = _param(1, "int", "MPI ranks per lab test", ge=1)


_SECTIONS: tuple[tuple[str, type[_Section]], ...] = (
    ("packing", Packing),
    ("micro", Micro),
    ("targets", Targets),
    ("loading", Loading),
    ("calibration", CalibrationSettings),
    ("parallel", Parallel),
)
_CASE_KEYS: tuple[str, ...] = ("name", "seed", *(key for key, _ in _SECTIONS), "unchecked")
_SEED_RULE = _Rule("int", "random seed", lo=0)
_DEFAULT_SEED = 20230607


@dataclass(frozen=True)
class Case:
    """One material: packing, micro-properties, targets, loading and calibration settings, and
    the MPI layout of its lab tests.

    ``unchecked`` lists plausibility checks (:mod:`fjcal.plausibility`) the case waives, by
    their names (``packing.density``, ``targets.sigma_c``, ...): the escape hatch for a value
    that is right although it looks like a unit mistake. It changes no number, so it is not
    part of equality; :meth:`to_dict` writes it when it is not empty.

    ``source`` is the file the case was read from and ``given`` the top-level keys that file
    holds (so that a command can tell targets written in the file from the defaults); neither
    is part of equality or :meth:`to_dict`.
    """

    name: str
    seed: int = _DEFAULT_SEED
    packing: Packing = field(default_factory=Packing)
    micro: Micro = field(default_factory=Micro)
    targets: Targets = field(default_factory=Targets)
    loading: Loading = field(default_factory=Loading)
    calibration: CalibrationSettings = field(default_factory=CalibrationSettings)
    parallel: Parallel = field(default_factory=Parallel)
    unchecked: tuple[str, ...] = field(default=(), compare=False)
    source: Path | None = field(default=None, compare=False)
    given: frozenset[str] = field(default=frozenset(_CASE_KEYS), compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise CaseError(
                f"name = {_show(self.name)}: must be a non-empty string of letters, digits, "
                "'.', '_' or '-' starting with a letter or digit (used in file names)",
                key="name",
            )
        object.__setattr__(self, "seed", _check("seed", _SEED_RULE, self.seed))
        for key, cls in _SECTIONS:
            value = getattr(self, key)
            if not isinstance(value, cls):
                raise CaseError(f"{key} = {_show(value)}: must be a {cls.__name__}", key=key)
        object.__setattr__(self, "unchecked", _unchecked(self.unchecked))
        if self.source is not None:
            object.__setattr__(self, "source", Path(self.source))
        object.__setattr__(self, "given", frozenset(self.given))
        self._check_last_level()

    def _check_last_level(self) -> None:
        """The last of ``calibration.levels`` is the case itself: its resolution, step strain,
        tolerance (and replicates, sampling and triaxial stop when it gives them) are the case's
        own."""
        levels = self.calibration.levels
        if not levels:
            return
        last = levels[-1]
        i = len(levels) - 1
        own = {
            "resolution": ("packing.resolution", self.packing.resolution),
            "step_strain": ("loading.step_strain", self.loading.step_strain),
            "tolerance": ("calibration.tolerance", self.calibration.tolerance),
            "replicates": ("calibration.replicates", self.calibration.replicates),
            "sample_every": ("loading.sample_every", self.loading.sample_every),
            "triaxial_post_peak_drop": (
                "loading.triaxial_post_peak_drop",
                self.loading.triaxial_post_peak_drop,
            ),
        }
        for key, (where, value) in own.items():
            mine = getattr(last, key)
            if mine is not None and mine != value:
                raise CaseError(
                    f"calibration.levels[{i}].{key} = {mine!r}: must equal {where} = {value!r} "
                    "(the last level is the case's own specimen, loading and tolerance)",
                    key=f"calibration.levels[{i}].{key}",
                )

    def level_case(self, level: Level) -> Case:
        """The case of one level: its resolution, loading, tolerance and replicates, no levels
        of its own."""
        loading = dataclasses.replace(
            self.loading,
            step_strain=level.step_strain,
            sample_every=level.sample_every or self.loading.sample_every,
            triaxial_post_peak_drop=(
                level.triaxial_post_peak_drop or self.loading.triaxial_post_peak_drop
            ),
        )
        calibration = dataclasses.replace(
            self.calibration,
            tolerance=level.tolerance,
            replicates=level.replicates or self.calibration.replicates,
            levels=(),
        )
        return dataclasses.replace(
            self,
            packing=dataclasses.replace(self.packing, resolution=level.resolution),
            loading=loading,
            calibration=calibration,
        )

    def replicate_seeds(self) -> tuple[int, ...]:
        """Seeds of the ``calibration.replicates`` packings every evaluation runs on: replicate
        ``k`` packs with ``seed + k`` (replicate 0 is the case's own packing)."""
        return tuple(self.seed + k for k in range(self.calibration.replicates))

    def verification_seeds(self) -> tuple[int, ...]:
        """Seeds of the ``calibration.verify_replicates`` held-out packings, never used by the
        calibration: ``seed + SEED_SPAN + j``."""
        return tuple(self.seed + SEED_SPAN + j for j in range(self.calibration.verify_replicates))

    def advisories(self) -> list[tuple[int, str]]:
        """(log level, text) of every valid value that differs from the paper's practice
        (packing and loading) and of every implausible one (:meth:`findings` that are not
        errors), for a command to log once."""
        implausible = [(logging.WARNING, f.text) for f in self.findings() if not f.error]
        return [*self.packing.advisories(), *self.loading.advisories(), *implausible]

    def findings(self) -> list[Any]:
        """The plausibility findings of this case that it does not waive
        (:func:`fjcal.plausibility.check_case`)."""
        from fjcal.plausibility import check_case

        return check_case(self)

    def to_dict(self) -> dict[str, Any]:
        """Plain-type nested mapping; ``case_from_dict(case.to_dict()) == case``."""
        out: dict[str, Any] = {"name": self.name, "seed": self.seed}
        for key, _ in _SECTIONS:
            out[key] = getattr(self, key).to_dict()
        if self.unchecked:
            out["unchecked"] = list(self.unchecked)
        return out


def _unchecked(value: object) -> tuple[str, ...]:
    """``unchecked`` as a tuple of known check names (:data:`fjcal.plausibility.CHECKS`)."""
    from fjcal.plausibility import CHECKS

    if value is None:
        return ()
    if isinstance(value, str) or not isinstance(value, (list, tuple)):
        raise CaseError(
            f"unchecked = {_show(value)}: must be a list of plausibility check names "
            f"(any of: {', '.join(CHECKS)})",
            key="unchecked",
        )
    for name in value:
        if name not in CHECKS:
            raise CaseError(
                f"unchecked = {_show(name)}: not a plausibility check (allowed: "
                f"{', '.join(CHECKS)})",
                key="unchecked",
            )
    return tuple(sorted(set(value)))


# --------------------------------------------------------------------------------------------
# Reading and writing


_MAX_FILE_BYTES = 1 << 20  # a case or micro file is a few kB; refuse anything past 1 MiB


class _AliasRefused(yaml.composer.ComposerError):
    """An anchor or alias in an input file (refused by :class:`_StrictLoader`)."""


class _StrictLoader(yaml.SafeLoader):
    """SafeLoader that rejects duplicate mapping keys, anchors and aliases.

    Anchors (``&name``) and aliases (``*name``, merge keys ``<<: *name`` included) are refused:
    a case file has no use for them, and nested aliases expand exponentially (a "billion
    laughs" file of a few lines would otherwise exhaust memory in the error message alone).
    """

    def compose_node(self, parent: Any, index: Any) -> Any:
        event = self.peek_event()
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None) is not None:
            what = "alias *" if isinstance(event, yaml.AliasEvent) else "anchor &"
            raise _AliasRefused(
                None,
                None,
                f"YAML {what}{event.anchor} is not allowed in fjcal input files (write the "
                "values out)",
                event.start_mark,
            )
        return super().compose_node(parent, index)


def _construct_mapping(loader: _StrictLoader, node: yaml.MappingNode) -> dict[Any, Any]:
    loader.flatten_mapping(node)
    seen: set[Any] = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            duplicate = key in seen
        except TypeError:  # unhashable key; construct_mapping reports it
            continue
        if duplicate:
            raise yaml.constructor.ConstructorError(
                "while constructing a mapping",
                node.start_mark,
                f"found duplicate key {key!r}",
                key_node.start_mark,
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=True)


_StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """A PyYAML error on one line: the problem and where (``line L, column C``)."""
    if isinstance(exc, yaml.MarkedYAMLError):
        parts = [p for p in (exc.context, exc.problem) if p]
        text = "; ".join(" ".join(str(p).split()) for p in parts) or "invalid YAML"
        mark = exc.problem_mark or exc.context_mark
        if mark is not None:
            text += f" (line {mark.line + 1}, column {mark.column + 1})"
        return text
    return " ".join(str(exc).split())


def _read_yaml(path: str | Path) -> tuple[Path, Any]:
    """Parse a YAML file; I/O and syntax problems become CaseError naming the file (one line).

    Refused besides syntax errors: a directory, a file over 1 MiB, text that is not UTF-8,
    anchors and aliases (:class:`_StrictLoader`) and nesting too deep to parse.
    """
    file = Path(path)
    try:
        if file.is_dir():
            raise CaseError(f"{file}: is a directory, not a YAML file")
        size = file.stat().st_size
        if size > _MAX_FILE_BYTES:
            raise CaseError(
                f"{file}: {size} bytes is too large for a case or micro file "
                f"(at most {_MAX_FILE_BYTES} bytes; is it the right file?)"
            )
        with file.open(encoding="utf-8") as stream:  # a named stream: marks cite the file
            data = yaml.load(stream, Loader=_StrictLoader)  # a SafeLoader subclass
    except FileNotFoundError:
        raise CaseError(f"{file}: file not found") from None
    except UnicodeDecodeError as exc:
        raise CaseError(
            f"{file}: not a text file (not UTF-8: {exc.reason} at byte {exc.start})"
        ) from None
    except OSError as exc:
        raise CaseError(f"{file}: cannot read: {exc.strerror or exc}") from None
    except _AliasRefused as exc:
        raise CaseError(f"{file}: {_yaml_problem(exc)}") from None
    except yaml.YAMLError as exc:
        raise CaseError(f"{file}: YAML syntax error: {_yaml_problem(exc)}") from None
    except RecursionError:
        raise CaseError(f"{file}: YAML syntax error: nested too deeply to read") from None
    return file, data


def _with_file(file: Path, exc: CaseError) -> CaseError:
    return CaseError(f"{file}: {exc}", key=exc.key)


def case_from_dict(data: Mapping[str, Any], source: str | Path | None = None) -> Case:
    """Build a validated :class:`Case` from a case-file mapping.

    Parameters
    ----------
    data
        Mapping with ``name`` (required) and optional ``seed``, ``packing``, ``micro``,
        ``targets``, ``loading``, ``calibration``, ``parallel``.
    source
        File the mapping came from, stored in ``Case.source``.

    Raises
    ------
    CaseError
        Missing ``name``, unknown keys, wrong types or values out of range.
    """
    if not isinstance(data, Mapping):
        raise CaseError(
            f"case = {_show(data)}: must be a mapping with keys {', '.join(_CASE_KEYS)}"
        )
    _reject_unknown("", data, _CASE_KEYS)
    if "name" not in data:
        raise CaseError("name: required key is missing (the case name, a string)", key="name")
    sections = {key: cls.from_dict(data.get(key)) for key, cls in _SECTIONS}
    return Case(
        name=data["name"],
        seed=data.get("seed", _DEFAULT_SEED),
        unchecked=data.get("unchecked", ()),
        source=Path(source) if source is not None else None,
        given=frozenset(str(key) for key in data),
        **sections,  # type: ignore[arg-type]
    )


def _refuse_errors(findings: list[Any]) -> None:
    """Raise the first plausibility error among ``findings`` (:mod:`fjcal.plausibility`)."""
    for finding in findings:
        if finding.error:
            raise CaseError(finding.text, key=finding.check)


def load_case(path: str | Path) -> Case:
    """Read and validate a YAML case file.

    Besides the schema, the values are checked for unit mistakes (:mod:`fjcal.plausibility`):
    an impossible value is an error, an implausible one a warning in :meth:`Case.advisories`.

    Raises
    ------
    CaseError
        File missing or unreadable, YAML syntax error, or invalid or impossible content; the
        message starts with the file path.
    """
    file, data = _read_yaml(path)
    if data is None:
        raise CaseError(f"{file}: case file is empty (expected a mapping with a 'name' key)")
    try:
        case = case_from_dict(data, source=file)
        _refuse_errors(case.findings())
    except CaseError as exc:
        raise _with_file(file, exc) from exc
    return case


_CASE_ONLY_KEYS = ("name", "packing", "targets", "loading", "calibration")
"""Top-level keys that make a file a case file (``seed`` and ``micro`` also occur in micro
files and in fjcal's JSON outputs)."""

_NOT_MICRO_FILES: tuple[tuple[frozenset[str], str], ...] = (
    (
        frozenset({"n_particles", "walls", "files"}),
        "a specimen description (specimen.json), not micro-properties",
    ),
    (
        frozenset({"test", "success", "reason"}),
        "a lab-test result (result.json), not micro-properties",
    ),
    (
        frozenset({"converged", "errors", "micro"}),
        (
            "a calibration summary (calibration.json), not micro-properties; its micro-properties "
            "are in micro.yaml beside it"
        ),
    ),
)
"""fjcal outputs that hold a ``micro`` mapping beside other things: refused as micro files."""

_MICRO_FORMS = (
    "a case file (with name:), a file with a micro: mapping (a calibration's "
    "micro.yaml), or a mapping of micro keys (emod, kratio, ten, coh, fa, fric)"
)


@dataclass(frozen=True)
class MicroSource:
    """What a micro-properties file gave (:func:`load_micro_source`).

    Attributes
    ----------
    micro
        The micro-properties.
    case
        The case, when the file is a case file (its loading settings and targets come with
        it); None for a micro file.
    file
        The file read.
    warnings
        One line per implausible micro-property (:func:`fjcal.plausibility.check_micro`; for a
        case file, every implausible value of the case).
    """

    micro: Micro
    case: Case | None
    file: Path
    warnings: tuple[str, ...] = ()


def _micro_mapping(data: Mapping[Any, Any]) -> Mapping[Any, Any]:
    """The micro mapping of a micro file: its ``micro:`` section or the bare micro keys."""
    if "micro" in data:
        section = data["micro"]
        if section is None or (isinstance(section, Mapping) and not section):
            raise CaseError(
                "micro: is empty: the file holds no micro-properties (the defaults "
                "are never taken silently; give the values)",
                key="micro",
            )
        return _as_mapping("micro", section, "micro keys")
    accepted = Micro.keys()  # a classmethod: the field names, not dict.keys()
    if any(key in accepted for key in data):
        return {k: v for k, v in data.items() if k != "unchecked"}
    keys = ", ".join(str(k) for k in list(data)[:8])
    raise CaseError(
        f"holds no micro-properties (top-level keys: {keys}); expected {_MICRO_FORMS}", key="micro"
    )


def load_micro_source(path: str | Path) -> MicroSource:
    """Read micro-properties, and the case when the file is a case file.

    Accepted forms, told apart by their top-level keys:

    * a **case file** (``name``, ``packing``, ``targets``, ``loading`` or ``calibration`` at the
      top): validated whole, as :func:`load_case` does, so that a typo anywhere in it is an
      error naming its key; its ``micro`` section, or the defaults when it has none;
    * a **micro file**: a top-level ``micro:`` mapping (what :func:`dump_micro` writes; other
      top-level keys that are not case keys are ignored), or a bare mapping of micro keys
      (``emod: ...``).

    Refused: a file that is none of these; fjcal outputs that hold a ``micro`` mapping beside
    other things (``specimen.json``, ``result.json``, ``calibration.json``); a ``micro:``
    section that is empty; and impossible values (:mod:`fjcal.plausibility`; a top-level
    ``unchecked:`` list waives checks).

    Raises
    ------
    CaseError
        As above; the message starts with the file path.
    """
    file, data = _read_yaml(path)
    try:
        if not isinstance(data, Mapping):
            raise CaseError(
                f"holds {_show(data)}, not a mapping; expected {_MICRO_FORMS}", key="micro"
            )
        keys = {str(k) for k in data}
        for signature, what in _NOT_MICRO_FILES:
            if signature <= keys:
                raise CaseError(f"is {what}; --micro takes {_MICRO_FORMS}", key="micro")
        if keys & set(_CASE_ONLY_KEYS):
            case = case_from_dict(data, source=file)
            findings = case.findings()
            _refuse_errors(findings)
            warnings = tuple(f.text for f in findings if not f.error)
            return MicroSource(micro=case.micro, case=case, file=file, warnings=warnings)
        micro = Micro.from_dict(_micro_mapping(data))
        from fjcal.plausibility import check_micro

        findings = check_micro(micro, _unchecked(data.get("unchecked")))
        _refuse_errors(findings)
        warnings = tuple(f.text for f in findings if not f.error)
        return MicroSource(micro=micro, case=None, file=file, warnings=warnings)
    except CaseError as exc:
        raise _with_file(file, exc) from exc


def load_micro(path: str | Path) -> Micro:
    """Read micro-properties from a YAML file (:func:`load_micro_source`, its ``micro``).

    Raises
    ------
    CaseError
        File missing, YAML syntax error, not a case or micro file, or invalid or impossible
        micro-properties.
    """
    return load_micro_source(path).micro


def dump_micro(micro: Micro, path: str | Path) -> Path:
    """Write ``micro`` as YAML (a top-level ``micro:`` mapping) that :func:`load_micro` reads.

    Floats are written with round-trip precision, so ``load_micro(dump_micro(m, p)) == m``.

    Returns
    -------
    Path
        The file written.
    """
    file = Path(path)
    header = (
        "# fjcal micro-properties (SI units; angles in degrees)\n"
        f"# phi_g = atan(fric) = {micro.phi_g!r} deg; "
        f"ten_sd = {micro.ten_sd!r} Pa; coh_sd = {micro.coh_sd!r} Pa\n"
    )
    body = yaml.safe_dump({"micro": micro.to_dict()}, sort_keys=False, default_flow_style=False)
    file.write_text(header + body, encoding="utf-8")
    return file
