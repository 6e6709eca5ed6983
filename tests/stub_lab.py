"""The analytic stub lab of the calibration tests (no LAMMPS): :class:`SyntheticRock`.

Its macro-properties are smooth functions of the micro-properties with cross-coupling of the kind
seen in bonded-particle models (the formulas are in ``tests/test_sequence.py``'s docstring); the
helpers build the stub case, compute the true errors at given micro-properties and compare two
``calibration.json`` of the same calibration (:func:`comparable`).
"""

from __future__ import annotations

import hashlib
import json
import math
import random
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from fjcal.config import CalibrationSettings, Case, Micro, Targets

TOL = 0.03
TARGETS = Targets()  # Rewan, Table 4 (already downgraded)
T = TARGETS.effective()


# as fjcal.lab.results: nu is not in UCSResult.MACRO (an impossible one is dropped, the test stands)
_STUB_MACRO = {"ucs": ("E", "sigma_c"), "tension": ("sigma_t",), "triaxial": ("phi",)}


@dataclass(frozen=True)
class StubResult:
    """The shape of fjcal.lab results as the calibration reads them (fjcal.calibrate.Measured)."""

    test: str
    success: bool = True
    reason: str = ""
    E: float = math.nan
    nu: float = math.nan
    sigma_c: float = math.nan
    sigma_ci: float = math.nan
    sigma_cd: float = math.nan
    sigma_t: float = math.nan
    phi: float = math.nan
    m_i: float = math.nan
    run_dir: Path | None = None
    wall_time: float = 60.0

    @property
    def MACRO(self) -> tuple[str, ...]:  # the Measured protocol's name
        return _STUB_MACRO[self.test]

    def macro(self) -> dict[str, float]:
        names = ("E", "nu", "sigma_c", "sigma_ci", "sigma_cd", "sigma_t", "phi", "m_i")
        return {n: getattr(self, n) for n in names if math.isfinite(getattr(self, n))}


class SyntheticRock:
    """Analytic stub lab (see the module docstring); counts its calls.

    Packings: ``scatter[seed][name]`` is the relative offset of property ``name`` on the packing
    of ``seed`` (a stiffer or weaker specimen, the same at every micro-property: what common
    random numbers cancel); ``noise`` the standard deviation of a relative jitter that changes
    with the micro-properties on each packing (a deterministic but chaotic response, like a
    crack path that changes with a bond strength): a standard normal drawn from a hash of
    (seed, property, micro-properties). Both default to 0 (every packing gives the analytic
    values). ``fail_on`` fails that test after ``fail_after`` calls (on the packing of
    ``fail_seed`` only, when given).
    """

    def __init__(
        self,
        a: float = 0.8,
        c: float = 1.48,
        fail_on: str | None = None,
        fail_after: int = 0,
        raise_on_call: int | None = None,
        scatter: Mapping[int, Mapping[str, float]] | None = None,
        noise: float = 0.0,
        interrupt_on_call: int | None = None,
        fail_seed: int | None = None,
    ) -> None:
        self.a, self.c = a, c
        self.calls: list[tuple[Micro, tuple[str, ...]]] = []
        self.seeds_seen: list[tuple[int, ...]] = []
        self.fail_on, self.fail_after, self.fail_seed = fail_on, fail_after, fail_seed
        self.raise_on_call = raise_on_call
        self.interrupt_on_call = interrupt_on_call
        self.scatter = {int(k): dict(v) for k, v in (scatter or {}).items()}
        self.noise = noise

    def macro(self, m: Micro) -> dict[str, float]:
        r = m.coh / m.ten
        return {
            "E": m.emod * 1.3 / (1 + 0.13 * m.kratio) * (1 - 0.04 * math.exp(-m.ten / 2e6)),
            "nu": 0.30 * (m.kratio - 0.6) / (m.kratio + 0.9) * (1 + 0.1 * (m.fa - 45) / 45),
            "sigma_t": m.ten * 0.75 * r / (r + 0.4),
            "sigma_c": self.c
            * m.coh**self.a
            * m.ten ** (1 - self.a)
            * (1 + math.tan(math.radians(m.fa)))
            + 1e6,
            "phi": 22 + 45 * (1 - math.exp(-m.fa / 40)) + 3 * math.log(r),
        }

    def jitter(self, seed: int, name: str, m: Micro) -> float:
        """The standard normal of the packing ``seed``, property ``name`` at ``m``."""
        text = f"{seed}:{name}:" + ",".join(f"{v:.12e}" for v in m.to_dict().values())
        digest = hashlib.sha256(text.encode()).digest()
        return random.Random(int.from_bytes(digest[:8], "big")).gauss(0.0, 1.0)

    def packing_macro(self, m: Micro, seed: int) -> dict[str, float]:
        """The macro-properties the packing of ``seed`` gives at ``m``."""
        d = self.macro(m)
        offsets = self.scatter.get(seed, {})
        return {
            k: v
            * (
                1.0
                + offsets.get(k, 0.0)
                + self.noise * (self.jitter(seed, k, m) if self.noise else 0.0)
            )
            for k, v in d.items()
        }

    def run(
        self, micro: Micro, tests: tuple[str, ...], seeds: tuple[int, ...] = (7,)
    ) -> dict[str, list[StubResult]]:
        self.calls.append((micro, tests))
        self.seeds_seen.append(tuple(seeds))
        if self.raise_on_call is not None and len(self.calls) == self.raise_on_call:
            raise RuntimeError("MPI rank 3 died")
        if self.interrupt_on_call is not None and len(self.calls) == self.interrupt_on_call:
            raise KeyboardInterrupt  # a kill: nothing of this call reaches the record
        out: dict[str, list[StubResult]] = {t: [] for t in tests}
        for seed in seeds:
            d = self.packing_macro(micro, seed)
            for t in tests:
                if (
                    t == self.fail_on
                    and len(self.calls) > self.fail_after
                    and self.fail_seed in (None, seed)
                ):
                    res = StubResult(t, success=False, reason="unstable: kinetic energy blew up")
                elif t == "ucs":
                    res = StubResult(
                        t,
                        E=d["E"],
                        nu=d["nu"],
                        sigma_c=d["sigma_c"],
                        sigma_ci=0.46 * d["sigma_c"],
                        sigma_cd=0.83 * d["sigma_c"],
                    )
                elif t == "tension":
                    res = StubResult(t, sigma_t=d["sigma_t"])
                else:
                    res = StubResult(t, phi=d["phi"], m_i=12.0)
                out[t].append(res)
        return out


def true_errors(rock: SyntheticRock, micro: Micro) -> dict[str, float]:
    d = rock.macro(micro)
    d["ratio"] = d["sigma_c"] / d["sigma_t"]
    return {k: d[k] / T[k] - 1.0 for k in ("E", "nu", "sigma_t", "sigma_c", "ratio", "phi")}


def make_case(**calibration) -> Case:
    """The stub case (seed 7, Rewan targets) with these calibration settings; the held-out
    verification is off unless ``verify_replicates`` is given."""
    calibration.setdefault("verify_replicates", 0)
    return Case(name="stub", seed=7, calibration=CalibrationSettings(**calibration))


def comparable(summary: dict) -> dict:
    """``calibration.json`` without what a resumed run cannot repeat: the wall times, and the lab
    calls of the process that wrote it."""
    out = json.loads(json.dumps(summary))
    out.pop("wall_time")
    out.pop("lab_calls_this_run")
    for lv in out["levels"]:
        lv.pop("wall_time")
    if out.get("verification_run"):
        out["verification_run"].pop("wall_time", None)
    return out
