"""Typed results of the lab tests (the shapes the calibration consumes).

Every result is a frozen dataclass. A failed or unstable run has ``success = False``, a
``reason`` saying why, and NaN for every macro-property: it is never reported as a number.
``to_dict()`` gives the JSON-ready mapping written to ``RUN/result.json`` (SI units, angles in
degrees, NaN as ``null``, the micro-properties and loading settings as nested mappings).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar

from fjcal.config import Loading, Micro

__all__ = [
    "TensionResult",
    "TestResult",
    "TriaxialResult",
    "TriaxialStageResult",
    "UCSResult",
    "read_result",
    "result_from_dict",
    "write_result",
]

NAN = math.nan


def _plain(value: Any, base: Path | None = None) -> Any:
    """JSON-ready copy: NaN/inf -> None, Path -> str (relative to ``base`` when given), tuples
    -> lists, nested results -> dicts."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Path):
        if base is not None:
            return Path(os.path.relpath(Path(value).resolve(), Path(base).resolve())).as_posix()
        return str(value)
    if isinstance(value, (Micro, Loading)):
        return value.to_dict()
    if isinstance(value, TestResult):
        return value.to_dict(inputs=False, base=base)
    if isinstance(value, (list, tuple)):
        return [_plain(v, base) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v, base) for k, v in value.items()}
    if hasattr(value, "item") and callable(value.item):  # numpy scalars
        return _plain(value.item())
    return value


@dataclass(frozen=True, kw_only=True)
class TestResult:
    """What every lab test reports.

    Attributes
    ----------
    test
        ``"ucs"``, ``"tension"`` or ``"triaxial"``.
    success
        True when the test reached its peak and the measurements could be made.
    reason
        ``""`` on success; otherwise why it failed (no peak, unstable, wall limit, ...).
    seed
        The seed recorded with the run (specimen seed unless given).
    micro, loading
        The inputs.
    run_dir
        Directory holding the deck, its outputs and ``result.json`` (None if nothing was run).
    wall_time
        Seconds.
    steps
        Timesteps run (the deck's final step).
    dt, t_crit
        Timestep and critical timestep, s.
    status
        The deck's own status word (``peak``, ``no_peak``, ``unstable``, ``wall_limit``,
        ``not_seated``, ``error``).
    """

    __test__: ClassVar[bool] = False  # not a pytest test class

    test: str
    success: bool
    reason: str
    seed: int
    micro: Micro
    loading: Loading
    run_dir: Path | None
    wall_time: float
    steps: int = 0
    dt: float = NAN
    t_crit: float = NAN
    status: str = ""

    MACRO: ClassVar[tuple[str, ...]] = ()
    """Macro-properties the calibration needs from this test (a successful run has them)."""
    MACRO_EXTRA: ClassVar[tuple[str, ...]] = ()
    """Macro-properties reported beside them when finite."""
    _PREFIXED: ClassVar[frozenset[str]] = frozenset({"cracks_tensile", "cracks_shear"})

    def macro(self) -> dict[str, float]:
        """The finite macro-properties of :attr:`MACRO` and :attr:`MACRO_EXTRA` by record name.

        Crack counts, which several tests report, are named ``<test>.cracks_tensile`` and
        ``<test>.cracks_shear``; every other name is the field name.
        """
        out: dict[str, float] = {}
        for name in (*self.MACRO, *self.MACRO_EXTRA):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                continue
            if math.isfinite(float(value)):
                key = f"{self.test}.{name}" if name in self._PREFIXED else name
                out[key] = float(value)
        return out

    def to_dict(self, *, inputs: bool = True, base: str | Path | None = None) -> dict[str, Any]:
        """JSON-ready mapping of every field (``inputs=False`` drops micro and loading).

        ``base``: write paths (``run_dir``, of the stages too) relative to this folder, as
        ``result.json`` does (relative to the folder it is in), so that a run folder moved or
        rerun elsewhere gives the same file.
        """
        out: dict[str, Any] = {}
        root = Path(base) if base is not None else None
        for f in fields(self):
            if not inputs and f.name in ("micro", "loading"):
                continue
            out[f.name] = _plain(getattr(self, f.name), root)
        return out


@dataclass(frozen=True, kw_only=True)
class UCSResult(TestResult):
    """Unconfined compression (paper Table 1; Sect. 5.2 for the damage thresholds).

    Attributes
    ----------
    E, nu
        Young's modulus (Pa) and Poisson's ratio: least-squares averages over 0-50 % of the
        peak (:func:`fjcal.measure.average_modulus`, :func:`~fjcal.measure.average_poisson`).
        E from the platens, nu from the measurement-region strains.
    E_secant, nu_secant
        Secant values at 50 % of the peak.
    E_tangent, nu_tangent
        Tangent values around 50 % of the peak.
    sigma_c
        Peak axial stress (platens), Pa.
    peak_strain
        Axial strain at the peak.
    sigma_ci
        Crack-initiation stress, Pa: end of the linear lateral-strain response up to sigma_cd
        (:func:`fjcal.measure.crack_initiation_lsr`, Nicksiar & Martin 2012), the onset of
        systematic cracking (NaN without sigma_cd).
    sigma_ci_ratio
        First perturbation of ``|delta eps_ratio|``, Pa (:func:`fjcal.measure.
        crack_initiation_stress`): the first discrete event (a start-of-loading transient, a
        disc meeting a platen, the first crack burst), not the onset of systematic cracking.
    sigma_ci_cracks
        Crack-count onset stress, Pa (first cracks, beside sigma_ci).
    sigma_cd
        Crack-damage stress at the volumetric-strain reversal, Pa (NaN without reversal).
    cracks_tensile, cracks_shear
        Element failures from the start of loading to the peak.
    shear_crack_share
        ``cracks_shear / (cracks_tensile + cracks_shear)`` at the peak.
    cracks_tensile_end, cracks_shear_end
        Element failures from the start of loading to the end of the test.
    invalid
        Measurements dropped as impossible, and why (``""``: none): a Poisson's ratio outside
        ``-1 < nu < 1`` is NaN (:func:`fjcal.lab.ucs.drop_impossible_poisson`); the test stands
        on E and sigma_c.

    ``nu`` is not in :attr:`MACRO` (what every successful UCS has) but in
    :attr:`MACRO_EXTRA`: an impossible ratio is dropped without failing the platen
    measurements.
    """

    MACRO: ClassVar[tuple[str, ...]] = ("E", "sigma_c")
    MACRO_EXTRA: ClassVar[tuple[str, ...]] = (
        "nu",
        "sigma_ci",
        "sigma_cd",
        "E_tangent",
        "nu_tangent",
        "shear_crack_share",
        "cracks_tensile",
        "cracks_shear",
    )

    test: str = "ucs"
    E: float = NAN
    nu: float = NAN
    E_secant: float = NAN
    nu_secant: float = NAN
    E_tangent: float = NAN
    nu_tangent: float = NAN
    sigma_c: float = NAN
    peak_strain: float = NAN
    sigma_ci: float = NAN
    sigma_ci_ratio: float = NAN
    sigma_ci_cracks: float = NAN
    sigma_cd: float = NAN
    cracks_tensile: int = 0
    cracks_shear: int = 0
    shear_crack_share: float = NAN
    cracks_tensile_end: int = 0
    cracks_shear_end: int = 0
    invalid: str = ""


@dataclass(frozen=True, kw_only=True)
class TensionResult(TestResult):
    """Direct tension.

    Attributes
    ----------
    sigma_t
        Uniaxial tensile strength, positive magnitude (peak measurement-region stress), Pa.
    peak_strain
        Axial (grip) strain at the peak, tension positive.
    cracks_tensile, cracks_shear
        Element failures from the start of loading to the peak.
    cracks_tensile_end, cracks_shear_end
        To the end of the test.
    """

    MACRO: ClassVar[tuple[str, ...]] = ("sigma_t",)
    MACRO_EXTRA: ClassVar[tuple[str, ...]] = ("cracks_tensile", "cracks_shear")

    test: str = "tension"
    sigma_t: float = NAN
    peak_strain: float = NAN
    cracks_tensile: int = 0
    cracks_shear: int = 0
    cracks_tensile_end: int = 0
    cracks_shear_end: int = 0


@dataclass(frozen=True, kw_only=True)
class TriaxialStageResult(TestResult):
    """One confined compression test.

    Attributes
    ----------
    sigma3
        Target confining stress, Pa.
    sigma3_measured
        Mean lateral wall stress at the peak, Pa.
    sigma1
        Axial (platen) stress at the deviator peak, Pa.
    deviator
        Peak deviator stress ``sigma1 - sigma3_wall``, Pa.
    peak_strain
        Axial strain at the peak.
    servo_max_deviation
        Largest ``|sigma_wall - sigma3| / max(sigma3, seating)`` of either lateral wall over the
        samples from the start of loading to the peak.
    servo_max_deviation_end
        The same to the end of the test.
    servo_mean_deviation
        Mean of that deviation over the samples from the start of loading to the peak (the
        maximum is set by short stress bursts when a few discs touch a wall).
    servo_max_deviation_mean
        Largest deviation, to the peak, of the wall stresses averaged over every interval
        between samples (``loading.sample_every`` steps): what the specimen feels on the
        loading time scale, without the single-step bursts of cracking events.
    servo_within_tolerance
        Share of the samples to the peak with a deviation within ``loading.servo_tolerance``.
    cracks_tensile, cracks_shear
        Element failures from the start of loading to the peak.
    """

    test: str = "triaxial"
    sigma3: float = NAN
    sigma3_measured: float = NAN
    sigma1: float = NAN
    deviator: float = NAN
    peak_strain: float = NAN
    servo_max_deviation: float = NAN
    servo_max_deviation_end: float = NAN
    servo_mean_deviation: float = NAN
    servo_max_deviation_mean: float = NAN
    servo_within_tolerance: float = NAN
    cracks_tensile: int = 0
    cracks_shear: int = 0


@dataclass(frozen=True, kw_only=True)
class TriaxialResult(TestResult):
    """A series of confined tests and the fitted envelopes (paper Table 1).

    Attributes
    ----------
    sigma3, sigma1
        Confining stress and peak axial stress of each stage, Pa.
    sigma_c
        The UCS used to set ``sigma3_max``, Pa (NaN when the confining stresses were given).
    sigma_c_source
        Where ``sigma_c`` came from (``"ucs result"``, ``"UCS test run in ucs"``, or what the
        caller named, e.g. ``"--sigma-c"`` or ``"targets.sigma_c of RUN/case.yaml"``); ``""``
        when none was used.
    sigma3_max
        Largest confining stress, Pa (``sigma3_max_ratio * sigma_c``).
    m_i, sigma_ci_hb, hb_r2, hb_method
        Intact Hoek-Brown fit (s = 1, a = 0.5): constant, envelope UCS (Pa), r^2, and how it was
        fitted (``"regression"``, Hoek's; ``"least_squares"`` on sigma1 when the regression's
        intercept is not positive: :func:`fjcal.measure.hoek_brown_fit`).
    phi, c_hb
        Equivalent Mohr-Coulomb friction angle (deg) and cohesion (Pa) of the Hoek-Brown fit
        over ``0..sigma3_max`` (Hoek, Carranza-Torres & Corkum 2002): the calibration's phi.
    phi_mc, c_mc, mc_r2
        Linear Mohr-Coulomb fit of the same points (deg, Pa, r^2).
    servo_max_deviation, servo_max_deviation_mean
        Largest pre-peak servo deviation over the confined stages (sigma3 > 0), per sample and
        of the interval means (see :class:`TriaxialStageResult`).
    servo_within_tolerance
        The smallest share of pre-peak samples within the servo tolerance over those stages.
    stages
        The stage results.
    """

    MACRO: ClassVar[tuple[str, ...]] = ("phi",)
    MACRO_EXTRA: ClassVar[tuple[str, ...]] = (
        "m_i",
        "sigma_ci_hb",
        "phi_mc",
        "c_mc",
        "servo_max_deviation",
    )

    test: str = "triaxial"
    sigma3: tuple[float, ...] = ()
    sigma1: tuple[float, ...] = ()
    sigma_c: float = NAN
    sigma_c_source: str = ""
    sigma3_max: float = NAN
    m_i: float = NAN
    sigma_ci_hb: float = NAN
    hb_r2: float = NAN
    hb_method: str = ""
    phi: float = NAN
    c_hb: float = NAN
    phi_mc: float = NAN
    c_mc: float = NAN
    mc_r2: float = NAN
    servo_max_deviation: float = NAN
    servo_max_deviation_mean: float = NAN
    servo_within_tolerance: float = NAN
    stages: tuple[TriaxialStageResult, ...] = field(default=())


def write_result(result: TestResult, path: str | Path) -> Path:
    """Write ``result.to_dict()`` as JSON (NaN as null), its paths relative to the folder of
    ``path`` (``"run_dir": "."`` for a result in its own run folder)."""
    file = Path(path)
    text = json.dumps(result.to_dict(base=file.parent), indent=2) + "\n"
    file.write_text(text, encoding="utf-8")
    return file


def _result_class(data: dict[str, Any]) -> type[TestResult]:
    test = data.get("test")
    if test == "ucs":
        return UCSResult
    if test == "tension":
        return TensionResult
    if test == "triaxial":
        return TriaxialResult if "stages" in data else TriaxialStageResult
    raise ValueError(f"test = {test!r}: not a lab result (ucs, tension, triaxial)")


def result_from_dict(data: dict[str, Any], base: str | Path | None = None) -> TestResult:
    """The typed result that ``to_dict()`` produced (null -> NaN); inverse of :meth:`to_dict`.
    A relative ``run_dir`` is taken relative to ``base`` (the folder of the file read)."""
    cls = _result_class(data)
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        if f.name not in data:
            continue
        value = data[f.name]
        if f.name == "micro":
            value = Micro.from_dict(value)
        elif f.name == "loading":
            value = Loading.from_dict(value)
        elif f.name == "run_dir":
            if value is not None:
                value = Path(value)
                if base is not None and not value.is_absolute():
                    value = Path(os.path.normpath(Path(base) / value))
        elif f.name == "stages":
            value = tuple(
                result_from_dict(
                    {"micro": data.get("micro"), "loading": data.get("loading"), **s}, base
                )
                for s in value
            )
        elif f.name in ("sigma3", "sigma1") and isinstance(value, list):
            value = tuple(NAN if v is None else float(v) for v in value)
        elif value is None:
            value = NAN
        kwargs[f.name] = value
    return cls(**kwargs)


def read_result(path: str | Path) -> TestResult:
    """Read a ``result.json`` written by :func:`write_result` back into its typed result."""
    file = Path(path)
    return result_from_dict(json.loads(file.read_text(encoding="utf-8")), file.parent.resolve())
