"""The paper's calibration pairs as data (Tsang et al. 2023, Table 2 and the order of Fig. 8).

Each :class:`PairSpec` names a micro-property, the macro-property it controls (whose target
scales the micro/macro ratio ``R = micro / target``), the lab tests that measure it, and how a
value of the micro-property enters the sequence's :class:`State`:

==========  ===========  =======  ========================  ==================================
pair        micro        macro    tests                     micro-properties evaluated at R
==========  ===========  =======  ========================  ==================================
(a) ratio   c_b/sigma_b  ratio    ucs, tension              sigma_b = initial_ten,
                                                            c_b = R T sigma_b
(b) kratio  kn/ks        nu       ucs                       kn/ks = R T
(c) emod    E_c          E        ucs                       E_c = R T
(d) ten     sigma_b      sigma_t  tension                   sigma_b = R T,
                                                            c_b = (c_b/sigma_b) R T
(e) coh     c_b          sigma_c  ucs                       c_b = R T (sigma_b fixed)
fa          phi_b        phi      ucs, tension, triaxial    phi_b = R T (the outer loop)
==========  ===========  =======  ========================  ==================================

:data:`INNER` is the order of the inner pairs in every outer pass. Pair (a) always runs at the
low sigma_b ``initial_ten`` and keeps its calibrated c_b/sigma_b in the state; pair (d) keeps
c_b = (c_b/sigma_b) sigma_b. In the first pass of a cold start, where pairs (b) and (c) still
run at ``initial_ten``, pair (a) also sets sigma_b = ``initial_ten`` and c_b accordingly
(:attr:`PairSpec.apply_first`). :func:`paper_start` gives the paper's iteration-1 values
(R = 1 except kn/ks = 1), :func:`cold_state` and :func:`warm_state` the state a calibration
begins from. :func:`diagnose` explains a pair that did not converge and names the likely cause.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

from fjcal.calibrate.solvers import RootResult
from fjcal.config import Micro

__all__ = [
    "INNER",
    "INNER_ORDER",
    "PAIRS",
    "PAIR_RANGE",
    "PHI_B_MAX",
    "PairSpec",
    "State",
    "cold_state",
    "diagnose",
    "paper_start",
    "warm_state",
]

PAIR_RANGE = 20.0
"""An inner pair searches R within ``[x1 / PAIR_RANGE, PAIR_RANGE x1]``: micro-properties
beyond it are not physical for the assembly and their tests tend to fail rather than inform."""

PHI_B_MAX = 89.9
"""Largest bond friction angle phi_b the outer search may try, deg (``micro.fa < 90``)."""


@dataclass(frozen=True)
class State:
    """The micro-properties being calibrated, as they stand between two pairs (Pa, deg).

    ``ratio`` is c_b/sigma_b as last calibrated by pair (a); ``initial_ten`` is
    ``calibration.initial_ten``, the sigma_b at which pair (a) runs.
    """

    emod: float
    kratio: float
    ten: float
    coh: float
    fa: float
    ratio: float
    initial_ten: float

    def at(self, **values: float) -> State:
        """A copy with ``values`` changed."""
        return dataclasses.replace(self, **values)

    def micro(self, base: Micro) -> Micro:
        """``base`` (fixed fric, strength_cov) with this state's micro-properties."""
        return base.replace(
            emod=self.emod, kratio=self.kratio, ten=self.ten, coh=self.coh, fa=self.fa
        )


def _at_initial_ten(s: State, ratio: float) -> State:
    """c_b/sigma_b = ``ratio`` at sigma_b = ``initial_ten``."""
    return s.at(ratio=ratio, ten=s.initial_ten, coh=ratio * s.initial_ten)


@dataclass(frozen=True)
class PairSpec:
    """One micro/macro calibration pair (paper Table 2).

    ``name`` is also the :class:`State` field the pair calibrates; ``macro_name`` is the key of
    the macro-property in the lab results and in the targets (whose value is the scale ``T`` of
    ``R``). ``apply(state, value)`` puts a value of the micro-property (``R T``) into the state;
    ``trial(state, R, T)``, when given, is the state a trial ``R`` is evaluated at (default:
    ``apply(state, R * T)``; the two differ where the evaluation order of the products matters
    for reproducing a recorded calibration bit for bit). ``apply_first`` replaces ``apply`` in
    the first pass of a cold start.
    """

    name: str
    micro_name: str
    macro_name: str
    tests: tuple[str, ...]
    label: str
    apply: Callable[[State, float], State]
    trial: Callable[[State, float, float], State] | None = None
    apply_first: Callable[[State, float], State] | None = None
    direction: int = 1
    """+1: the macro-property rises with the micro-property (every pair of Table 2 does). The
    solvers take it as known instead of learning it from the data: near the target, two noisy
    evaluations can suggest the opposite slope (phi responds weakly to phi_b) and send the
    search the wrong way."""

    def trial_state(self, state: State, x: float, scale: float) -> State:
        """The state at which ``R = x`` is evaluated."""
        if self.trial is not None:
            return self.trial(state, x, scale)
        return self.apply(state, x * scale)


# fmt: off
INNER: tuple[PairSpec, ...] = (
    # (a) always at sigma_b = initial_ten; in the first pass of a cold start c_b follows it
    PairSpec("ratio", "coh/ten", "ratio", ("ucs", "tension"), "c_b/sigma_b <-> sigma_c/|sigma_t|",
             apply=lambda s, v: s.at(ratio=v),
             trial=lambda s, x, scale: _at_initial_ten(s, x * scale),
             apply_first=_at_initial_ten),
    PairSpec("kratio", "kratio", "nu", ("ucs",), "kn/ks <-> nu",
             apply=lambda s, v: s.at(kratio=v)),
    PairSpec("emod", "emod", "E", ("ucs",), "E_c <-> E",
             apply=lambda s, v: s.at(emod=v)),
    # (d) c_b keeps the calibrated c_b/sigma_b
    PairSpec("ten", "ten", "sigma_t", ("tension",), "sigma_b <-> |sigma_t|",
             apply=lambda s, v: s.at(ten=v, coh=s.ratio * v),
             trial=lambda s, x, scale: s.at(ten=x * scale, coh=s.ratio * x * scale)),
    PairSpec("coh", "coh", "sigma_c", ("ucs",), "c_b <-> sigma_c",
             apply=lambda s, v: s.at(coh=v)),
)
"""The inner pairs in the order of each outer pass (Fig. 8)."""

PAIRS: dict[str, PairSpec] = {
    **{spec.name: spec for spec in INNER},
    "fa": PairSpec("fa", "fa", "phi", ("ucs", "tension", "triaxial"), "phi_b <-> phi",
                   apply=lambda s, v: s.at(fa=v)),
}
# fmt: on
"""The calibration pairs by name (the inner ones and the outer ``fa``)."""

INNER_ORDER: tuple[str, ...] = tuple(spec.name for spec in INNER)
"""Names of the inner pairs in order."""


def paper_start(targets: dict[str, float], initial_ten: float) -> State:
    """The paper's iteration-1 values: R = 1 (micro = target) for every pair, kn/ks = 1."""
    t = targets
    return State(
        emod=t["E"],
        kratio=1.0,
        ten=t["sigma_t"],
        coh=t["sigma_c"],
        fa=t["phi"],
        ratio=t["ratio"],
        initial_ten=initial_ten,
    )


def cold_state(targets: dict[str, float], initial_ten: float) -> State:
    """The state before the first pair of a cold start: sigma_b = ``initial_ten`` and
    c_b = (sigma_c/|sigma_t|) sigma_b, the other micro-properties at their iteration-1 values."""
    t = targets
    return State(
        emod=t["E"],
        kratio=1.0,
        ten=initial_ten,
        coh=t["ratio"] * initial_ten,
        fa=t["phi"],
        ratio=t["ratio"],
        initial_ten=initial_ten,
    )


def warm_state(start: Micro, initial_ten: float) -> State:
    """The state of a warm start: the start's micro-properties and its c_b/sigma_b."""
    return State(
        emod=start.emod,
        kratio=start.kratio,
        ten=start.ten,
        coh=start.coh,
        fa=start.fa,
        ratio=start.coh / start.ten,
        initial_ten=initial_ten,
    )


# ------------------------------------------------------------------------ diagnosis

_SHOW = {
    "ratio": "sigma_c/|sigma_t|",
    "coh/ten": "c_b/sigma_b",
    "sigma_t": "|sigma_t|",
    "kratio": "kn/ks",
    "emod": "E_c",
    "ten": "sigma_b",
    "coh": "c_b",
    "fa": "phi_b",
}  # names in messages

# what to change when a pair's target is out of reach, by pair: (macro-property too high, too low)
_NO_ROOT_CAUSE: dict[str, tuple[str, str]] = {
    "ratio": ("reduce N_r or g_i/D_avg (B_CN)", "increase N_r or g_i/D_avg (B_CN)"),
    "kratio": (
        (
            "nu at the smallest kn/ks is still too high; increase B_CN (g_i/D_avg) or check "
            "the nu target"
        ),
        (
            "nu saturates with kn/ks; change the microstructure (lower B_CN via g_i/D_avg, or "
            "the radius multiplier lambda) or check the nu target"
        ),
    ),
    "emod": ("E does not follow E_c; check the E measurement (strain range, platen seating)",) * 2,
    "ten": (
        (
            "|sigma_t| is capped by the bond cohesion: the calibrated c_b/sigma_b is too low "
            "for this assembly (check the c_b/sigma_b pair and N_r)"
        ),
    )
    * 2,
    "coh": (
        (
            "sigma_c is controlled by sigma_b and phi_b rather than c_b here; check phi_b, the "
            "c_b/sigma_b ratio and N_r"
        ),
    )
    * 2,
    "fa": (
        (
            "phi is limited by the grain friction phi_g (mu = tan phi_j) and N_r more than by "
            "phi_b; check phi_j, N_r and the triaxial sigma_3 range"
        ),
    )
    * 2,
}


def diagnose(
    spec: PairSpec, r: RootResult, target: float, scale: float, pass_index: int, stage: str
) -> str:
    """Message for a pair that did not converge, naming the likely cause."""
    where = f"pair {spec.label} ({spec.name}, pass {pass_index}{', ' + stage if stage else ''})"
    pts = [(x * scale, target * (1.0 + e)) for x, e in r.history if math.isfinite(e)]
    if r.flag == "failed":
        return f"{where}: a lab evaluation failed at iteration {r.iterations}: {r.message}"
    if not pts:
        return f"{where}: {r.message}"
    mi = _SHOW.get(spec.micro_name, spec.micro_name)
    ma = _SHOW.get(spec.macro_name, spec.macro_name)
    m_lo = min(pts, key=lambda p: p[1])
    m_hi = max(pts, key=lambda p: p[1])
    best_micro, best_macro = r.root * scale, target * (1.0 + r.error)
    reached = (
        f"{ma} reached {m_lo[1]:.4g} to {m_hi[1]:.4g} for {mi} "
        f"from {min(p[0] for p in pts):.4g} to {max(p[0] for p in pts):.4g}"
    )
    if r.flag == "maxiter":
        return (
            f"{where}: not converged in {r.iterations} iterations (best {mi} = "
            f"{best_micro:.4g} gives {ma} = {best_macro:.4g}, target {target:.4g}, "
            f"error {r.error:+.2%}); increase calibration."
            f"{'outer_iterations' if spec.name == 'fa' else 'max_iterations'} or the tolerance "
            "(scatter between runs larger than the tolerance also prevents convergence)"
        )
    if r.flag == "stalled":
        return (
            f"{where}: {r.message}; {reached}. Use a tolerance of at least twice the "
            "run-to-run scatter, or a finer model resolution"
        )
    # no_root: the target is beyond what the assembly can reach
    too_high = r.error > 0  # the macro-property stays above the target
    extreme = m_lo[1] if too_high else m_hi[1]
    word = "minimum" if too_high else "maximum"
    side = "above" if too_high else "below"
    cause = _NO_ROOT_CAUSE[spec.name][0 if too_high else 1]
    return (
        f"{where}: cannot converge: the assembly's {word} {ma} ({extreme:.4g}) "
        f"is {side} the target ({target:.4g}); {reached}: {cause}"
    )
