"""Step rules: how each root finder chooses its next point once the opening is done.

A rule is a small object with five hooks, called by the ask/tell shell
(:class:`fjcal.calibrate.solvers.RootSolver`) with the search's
:class:`~fjcal.calibrate.bracket.Bracket`:

``bracketed(b)``
    The step inside a bracket whose two ends are evaluated (a sign change is bracketed).
``unbracketed(b, far, near)``
    The step while the root lies beyond the assumed end ``far`` (``near`` is the evaluated
    end). Default: the log-log secant root when it lies inside with margin, else ``far`` itself.
``fallback(b)``
    The point used instead of a step that repeats an evaluated point. Default: the geometric
    midpoint.
``replaced(side, was_bracketed)``
    The newest point replaced end ``side``; ``was_bracketed``: both ends were evaluated before.
``told(p)``
    A successful evaluation ``p`` arrived (before the bracket is updated).

:class:`StepRule` holds the defaults; each method overrides what it needs: :class:`Bisect`
(the paper's arithmetic midpoint), :class:`Secant`, :class:`Illinois` and :class:`Brent` (all on
``log x`` vs ``log(1 + e)``). A new method is a new rule plus its name in
:data:`fjcal.config.CALIBRATION_METHODS`.
"""

from __future__ import annotations

import math
from typing import ClassVar

from fjcal.calibrate.bracket import XTOL_LOG, Bracket, End, Point, Side, secant_root

__all__ = ["RULES", "Bisect", "Brent", "Illinois", "Secant", "StepRule"]


class StepRule:
    """The hooks of a root finder's step (see the module docstring), with their defaults."""

    name: ClassVar[str] = ""
    typical_evaluations: ClassVar[int] = 5
    """Evaluations a calibration pair typically costs (for time estimates only)."""

    def bracketed(self, b: Bracket) -> float:  # pragma: no cover - every rule defines it
        raise NotImplementedError

    def unbracketed(self, b: Bracket, far: End, near: End) -> float:
        x_hat = b.extrapolate(far)
        if x_hat is not None and b.inside_margin(x_hat, near, far):
            return b.keep_inside(x_hat)
        return far.x  # expansion probe: evaluate the assumed end

    def fallback(self, b: Bracket) -> float:
        return b.geo_mid()

    def replaced(self, side: Side, was_bracketed: bool) -> None:
        """No state to update by default."""

    def told(self, p: Point) -> None:
        """No state to update by default."""


class Bisect(StepRule):
    """The paper's bisection: arithmetic midpoint of the bracket from iteration 3 on."""

    name: ClassVar[str] = "bisect"
    typical_evaluations: ClassVar[int] = 6

    def unbracketed(self, b: Bracket, far: End, near: End) -> float:
        # a flat response gives no estimate of the root: probe the assumed end instead
        if b.extrapolate(far) is None:
            return far.x
        return b.arith_mid()

    def bracketed(self, b: Bracket) -> float:
        return b.arith_mid()

    def fallback(self, b: Bracket) -> float:
        return b.arith_mid()


class Secant(StepRule):
    """Safeguarded secant on ``log x`` vs ``log(1 + e)``, kept inside the bracket."""

    name: ClassVar[str] = "secant"
    typical_evaluations: ClassVar[int] = 4

    def bracketed(self, b: Bracket) -> float:
        # bisect when the bracket has not halved (in log x) over the last two steps
        if len(b.widths) >= 2 and b.log_width() > 0.5 * b.widths[-2]:
            return b.geo_mid()
        sec = secant_root(b.points[-2], b.points[-1])
        if sec is None:
            return b.geo_mid()
        assert b.lo is not None and b.hi is not None
        x = sec[0]
        if not b.lo.x < x < b.hi.x:
            return b.geo_mid()
        return b.keep_inside(x)


class Illinois(StepRule):
    """Regula falsi with the Illinois modification on ``log x`` vs ``log(1 + e)``: the
    retained end's value is halved when the same end is retained twice running."""

    name: ClassVar[str] = "illinois"
    typical_evaluations: ClassVar[int] = 4

    def __init__(self) -> None:
        self._weight: dict[Side, float] = {"lo": 1.0, "hi": 1.0}
        self._last: Side | None = None

    def replaced(self, side: Side, was_bracketed: bool) -> None:
        if not was_bracketed:
            return
        other: Side = "hi" if side == "lo" else "lo"
        self._weight[side] = 1.0
        if self._last == side:  # the other end retained twice running: halve its value
            self._weight[other] *= 0.5
        self._last = side

    def bracketed(self, b: Bracket) -> float:
        lo, hi = b.lo, b.hi
        assert lo is not None and hi is not None and lo.point and hi.point
        f_lo = self._weight["lo"] * lo.point.f
        f_hi = self._weight["hi"] * hi.point.f
        if f_hi == f_lo:
            return b.geo_mid()
        u = (lo.point.u * f_hi - hi.point.u * f_lo) / (f_hi - f_lo)
        x = math.exp(u)
        if not lo.x < x < hi.x:
            return b.geo_mid()
        return x


class Brent(StepRule):
    """Step-wise Brent-Dekker on ``log x`` vs ``log(1 + e)`` once a sign change is bracketed.

    The state ``(a, b, c, fa, fb, fc, d, e)`` follows Brent's ``zeroin`` (as in Numerical
    Recipes' ``zbrent``): ``b`` is the best point, ``[b, c]`` brackets the root, ``a`` is the
    previous ``b``; each step tries inverse quadratic interpolation (or the secant when only two
    distinct points are known) and falls back to bisection when the step is not small enough.
    """

    name: ClassVar[str] = "brent"
    typical_evaluations: ClassVar[int] = 4

    def __init__(self) -> None:
        self._zs: dict[str, float] | None = None
        self._pending_b: float | None = None

    def told(self, p: Point) -> None:
        if self._zs is not None and self._pending_b is not None:
            self._zs["b"], self._zs["fb"] = p.u, p.f
            self._pending_b = None

    def bracketed(self, b: Bracket) -> float:
        lo, hi = b.lo, b.hi
        assert lo is not None and hi is not None and lo.point and hi.point
        if self._zs is None:
            older, newer = sorted((lo.point, hi.point), key=lambda q: q.index)
            self._zs = {
                "a": older.u,
                "fa": older.f,
                "b": newer.u,
                "fb": newer.f,
                "c": newer.u,
                "fc": newer.f,
                "d": 0.0,
                "e": 0.0,
            }
        z = self._zs
        if (z["fb"] > 0.0) == (z["fc"] > 0.0):
            z["c"], z["fc"] = z["a"], z["fa"]
            z["d"] = z["e"] = z["b"] - z["a"]
        if abs(z["fc"]) < abs(z["fb"]):
            z["a"], z["b"], z["c"] = z["b"], z["c"], z["b"]
            z["fa"], z["fb"], z["fc"] = z["fb"], z["fc"], z["fb"]
        tol1 = 4.0 * 2.2e-16 * abs(z["b"]) + 0.5 * XTOL_LOG
        xm = 0.5 * (z["c"] - z["b"])
        if abs(xm) <= tol1:
            return math.exp(z["b"])  # collapsed: Bracket.finalise sees a duplicate and stops
        if abs(z["e"]) >= tol1 and abs(z["fa"]) > abs(z["fb"]):
            s = z["fb"] / z["fa"]
            if z["a"] == z["c"]:  # secant
                p = 2.0 * xm * s
                q = 1.0 - s
            else:  # inverse quadratic interpolation
                q = z["fa"] / z["fc"]
                r = z["fb"] / z["fc"]
                p = s * (2.0 * xm * q * (q - r) - (z["b"] - z["a"]) * (r - 1.0))
                q = (q - 1.0) * (r - 1.0) * (s - 1.0)
            if p > 0.0:
                q = -q
            p = abs(p)
            min1 = 3.0 * xm * q - abs(tol1 * q)
            min2 = abs(z["e"] * q)
            if 2.0 * p < min(min1, min2):
                z["e"], z["d"] = z["d"], p / q
            else:
                z["d"] = xm
                z["e"] = z["d"]
        else:
            z["d"] = xm
            z["e"] = z["d"]
        z["a"], z["fa"] = z["b"], z["fb"]
        step = z["d"] if abs(z["d"]) > tol1 else math.copysign(tol1, xm)
        self._pending_b = z["b"] + step
        return math.exp(self._pending_b)


RULES: dict[str, type[StepRule]] = {rule.name: rule for rule in (Bisect, Secant, Brent, Illinois)}
"""The step rule of each method by name (the names: :data:`fjcal.config.CALIBRATION_METHODS`)."""
