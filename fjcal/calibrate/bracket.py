"""The bracket of one root search: its ends, widening, and the diagnostics that end a search.

A :class:`Bracket` holds what a root finder knows about the signed relative error ``e(x)``: the
evaluated :class:`Point` s, the ends ``[lo, hi]`` (an :class:`End` is *evaluated* or only
*assumed*), the response direction and the admissible bounds. It carries out the part of the
search that is the same for every method (:mod:`fjcal.calibrate.solvers` describes it in
full):

* :meth:`Bracket.opening` (iteration 2, Eq 6) and :meth:`Bracket.set_up` (the paper's
  iteration-3 bracket);
* :meth:`Bracket.place`: an evaluated point replaces an end, moves the bracket on past an
  assumed end, or (with a learned direction) rebuilds it;
* :meth:`Bracket.check_widening`: geometric widening towards an extrapolated root;
* :meth:`Bracket.turning_point`: a response that turns back before reaching the target;
* :meth:`Bracket.finalise`: bounds, repeated points and a collapsed bracket.

A search that cannot go on sets :attr:`Bracket.stopped` to ``(flag, message)`` with flag
``"no_root"`` or ``"stalled"``; the message says why. The steps inside the bracket are the
step rules' (:mod:`fjcal.calibrate.rules`), which read the bracket through its public
helpers (:meth:`~Bracket.geo_mid`, :meth:`~Bracket.keep_inside`, :meth:`~Bracket.extrapolate`
...).

Everything works on ``u = log x`` and ``f = log(1 + e)``, in which a power-law response is a
straight line.

Size: about 560 lines, over the house's ~500, because the bracket is one state machine whose
moves (placing a point, moving on, widening, pinning, the turn test) share its invariants (the
ends, the pinned flag, the widening count); split over files they would be harder to check.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

__all__ = ["Bracket", "Direction", "End", "Point", "Side", "secant_root"]

Direction = Literal[1, -1, "learn"]
"""Response direction given to a solver: ``+1`` increasing, ``-1`` decreasing, ``"learn"`` from
the data."""

Side = Literal["lo", "hi"]

F_FLOOR = 1e-12  # 1 + e is floored here before taking log(1 + e) (M <= 0 stays negative)
XTOL_LOG = 1e-10  # a bracket narrower than this in log x has collapsed
_MARGIN = 1.25  # widen until the assumed end lies 25 % (in log x) beyond the extrapolated root
_INSIDE = 0.01  # interpolated steps keep 1 % of the bracket's log width from either end
_DUPLICATE = 1e-12  # relative distance below which two x are the same point
_TURN_EXCESS = 0.5  # a turn needs points on both sides this many tolerances above the minimum
_FLAT = 0.05  # a change of e across the sampled range below this many tolerances is no slope


@dataclass(frozen=True)
class Point:
    """One successful evaluation: ``x`` and signed relative error ``e``; ``index`` counts from 0."""

    x: float
    e: float
    index: int

    @property
    def u(self) -> float:
        """``log x``."""
        return math.log(self.x)

    @property
    def f(self) -> float:
        """``log(1 + e)`` with ``1 + e`` floored at a tiny positive value (keeps the sign)."""
        return math.log(max(1.0 + self.e, F_FLOOR))


@dataclass
class End:
    """A bracket end: an evaluated point (``point``) or an assumed position (``point is None``)."""

    x: float
    point: Point | None = None

    @property
    def verified(self) -> bool:
        return self.point is not None

    @property
    def e_value(self) -> float:
        """Error at this end (0 for an assumed end)."""
        return self.point.e if self.point is not None else 0.0


def fmt(x: float) -> str:
    """``x`` as shown in notes and messages."""
    return f"{x:.6g}"


def secant_root(p: Point, q: Point) -> tuple[float, float] | None:
    """Root and slope of the log-log secant through ``p`` and ``q`` (``None`` if undefined)."""
    if p.x == q.x or 1.0 + p.e <= 0.0 or 1.0 + q.e <= 0.0:
        return None
    slope = (q.f - p.f) / (q.u - p.u)
    if slope == 0.0 or not math.isfinite(slope):
        return None
    u = p.u - p.f / slope
    if not -700.0 < u < 700.0:
        return None
    return math.exp(u), slope


class Bracket:
    """What one search knows: points, ends, direction, bounds; the shared moves and diagnostics.

    Parameters
    ----------
    x1
        First evaluation point (validated by the solver).
    tol
        The solver's stop tolerance on ``|e|`` (scales the flat-response and turn tests).
    lower, upper
        Admissible range of ``x``.
    max_widenings
        Geometric widenings allowed before the assumed end is evaluated as the last resort.
    direction
        ``+1``/``-1``, or ``"learn"`` to infer it from the data (and revise it while no sign
        change is bracketed).
    note
        Receives the events of the search ("bracket set ...", "bracket widened ...").
    on_replace
        Called with ``(side, was_bracketed)`` when the newest point replaces an end of a
        bracket (the Illinois rule weights the retained end).
    """

    def __init__(
        self,
        *,
        x1: float,
        tol: float,
        lower: float,
        upper: float,
        max_widenings: int,
        direction: Direction,
        note: Callable[[str], None],
        on_replace: Callable[[Side, bool], None],
    ) -> None:
        self._x1 = x1
        self._tol = tol
        self.lower = lower
        self.upper = upper
        self._max_widenings = max_widenings
        self._learn = direction == "learn"
        self._direction = 0 if direction == "learn" else int(direction)
        self._note = note
        self._on_replace = on_replace
        self.points: list[Point] = []
        self.lo: End | None = None
        self.hi: End | None = None
        self.sign_change = False
        self.pinned = False
        self.widths: list[float] = []
        self.stopped: tuple[Literal["no_root", "stalled"], str] | None = None
        self._turn_probed = False
        self._widenings = 0

    # ------------------------------------------------------------------ helpers for rules

    def log_width(self) -> float:
        assert self.lo is not None and self.hi is not None
        return math.log(self.hi.x / self.lo.x)

    def keep_inside(self, x: float) -> float:
        """``x`` moved at least 1 % of the bracket's log width away from either end."""
        assert self.lo is not None and self.hi is not None
        u0, u1 = math.log(self.lo.x), math.log(self.hi.x)
        m = _INSIDE * (u1 - u0)
        return math.exp(min(max(math.log(x), u0 + m), u1 - m))

    def arith_mid(self) -> float:
        assert self.lo is not None and self.hi is not None
        return 0.5 * (self.lo.x + self.hi.x)

    def geo_mid(self) -> float:
        assert self.lo is not None and self.hi is not None
        return math.sqrt(self.lo.x * self.hi.x)

    def clamp(self, x: float) -> float:
        return min(max(x, self.lower), self.upper)

    def best(self) -> Point:
        """The evaluated point with the smallest ``|e|``."""
        return min(self.points, key=lambda p: abs(p.e))

    def assumed(self) -> tuple[Side, End, End] | None:
        """``(side, assumed end, verified near end)`` while no sign change is bracketed."""
        lo, hi = self.lo, self.hi
        assert lo is not None and hi is not None
        if lo.verified and hi.verified:
            return None
        if not lo.verified and not hi.verified:  # pragma: no cover - x2 always verifies one
            return None
        return ("lo", lo, hi) if not lo.verified else ("hi", hi, lo)

    def extrapolate(self, far: End) -> float | None:
        """Root of the log-log secant through the two points nearest the assumed end ``far``."""
        pts = sorted(self.points, key=lambda q: abs(math.log(q.x / far.x)))
        for i, p in enumerate(pts):
            for q in pts[i + 1 :]:
                if q.x != p.x:
                    sec = secant_root(p, q)
                    if sec is None or (sec[1] > 0) != (self._direction > 0):
                        return None
                    return sec[0]
        return None

    @staticmethod
    def inside_margin(x: float, near: End, far: End) -> bool:
        """True when ``x`` lies between ``near`` and ``far`` with the widening margin to spare."""
        d_far = math.log(far.x / near.x)
        d_x = math.log(x / near.x)
        return d_far != 0.0 and d_x / d_far > 0.0 and abs(d_far) >= _MARGIN * abs(d_x)

    # ------------------------------------------------------------------ the opening

    def opening(self, p: Point) -> float | None:
        """Iteration 2, Eq 6: ``x2 = x1 / (1 + e1)``."""
        if 1.0 + p.e > 0.0:
            x2 = p.x / (1.0 + p.e)
        else:
            x2 = 2.0 * p.x
            self._note("macro-property <= 0 at iteration 1: Eq 6 undefined, x doubled")
        x2c = self.clamp(x2)
        if x2c != x2:
            self._note(f"Eq 6 step x={fmt(x2)} clamped to the bound {fmt(x2c)}")
        if math.isclose(x2c, p.x, rel_tol=_DUPLICATE):
            self._stop(
                "no_root",
                f"no root: iteration 1 is at the bound x={fmt(p.x)} with error {p.e:+.3%} and "
                "the Eq 6 step leaves the admissible range",
            )
            return None
        return x2c

    def set_up(self) -> None:
        """Iteration 3: ``[(1 - |e2|) x2, (1 + |e2|) x2]`` with x1 and x2 placed in it."""
        p1, p2 = self.points
        self._learn_direction()
        s = abs(p2.e)
        lo = self.clamp(max(1.0 - s, 1.0 / (1.0 + 2.0 * s)) * p2.x)
        hi = self.clamp((1.0 + s) * p2.x)
        self.lo, self.hi = End(lo), End(hi)
        self._note(f"bracket set to [{fmt(lo)}, {fmt(hi)}] from e2 = {p2.e:+.3%}")
        for q in (p2, p1):
            self._update(q, init=True)

    def place(self, p: Point) -> None:
        """Place the newest point (from iteration 3 on); a revised direction rebuilds."""
        if not self.sign_change and self._learn_direction():
            self._rebuild()
        else:
            self._update(p)

    # ------------------------------------------------------------------ direction

    def _root_above(self, p: Point) -> bool:
        """True when the root lies at larger x than ``p``."""
        return self._direction * p.e < 0.0

    def _learn_direction(self) -> bool:
        """Update the response direction from the data; True if it changed sign."""
        if not self._learn:
            return False
        pts = self.points
        pos = [p.u for p in pts if p.e > 0.0]
        neg = [p.u for p in pts if p.e < 0.0]
        if pos and neg:
            d = 1 if sum(pos) / len(pos) > sum(neg) / len(neg) else -1
        else:
            # least-squares slope of e on log x; a change of e across the sampled range below
            # 0.05 tol is no evidence (a flat response): keep the current direction, or
            # "increasing" (the assumption behind Eq 6) if there is none yet
            mu = sum(p.u for p in pts) / len(pts)
            me = sum(p.e for p in pts) / len(pts)
            sxx = sum((p.u - mu) ** 2 for p in pts)
            slope = sum((p.u - mu) * (p.e - me) for p in pts) / sxx if sxx > 0.0 else 0.0
            span = max(p.u for p in pts) - min(p.u for p in pts)
            if abs(slope) * span <= _FLAT * self._tol:
                d = self._direction or 1
            else:
                d = 1 if slope > 0.0 else -1
        changed = self._direction != 0 and d != self._direction
        if self._direction == 0 or changed:
            word = "increasing" if d > 0 else "decreasing"
            self._note(("direction revised: " if changed else "response learned as ") + word)
        self._direction = d
        return changed

    def _rebuild(self) -> None:
        """Re-derive the bracket from all points after the direction was revised."""
        above = [p for p in self.points if self._root_above(p)]
        below = [p for p in self.points if not self._root_above(p)]
        if above and below:  # cannot happen without a sign change; kept for safety
            lo, hi = max(above, key=lambda p: p.x), min(below, key=lambda p: p.x)
            self.lo, self.hi = End(lo.x, lo), End(hi.x, hi)
            self.sign_change = True
        elif above:
            near = max(above, key=lambda p: p.x)
            span = 1.0 + max(abs(near.e), self._tol)
            self.lo, self.hi = End(near.x, near), End(self.clamp(near.x * span))
        else:
            near = min(below, key=lambda p: p.x)
            span = 1.0 + max(abs(near.e), self._tol)
            self.lo, self.hi = End(self.clamp(near.x / span)), End(near.x, near)
        self.pinned = False
        self._note(f"bracket rebuilt: [{fmt(self.lo.x)}, {fmt(self.hi.x)}]")

    # ------------------------------------------------------------------ placing a point

    def _update(self, p: Point, *, init: bool = False) -> None:
        """Place the evaluated point ``p`` in the bracket.

        A point beyond an assumed end, on the far side of the root, replaces that end (it
        brackets the root for certain), except while the paper's iteration-3 bracket is set up
        (``init``): there the assumed ends are kept, as in the paper.
        """
        lo, hi = self.lo, self.hi
        assert lo is not None and hi is not None
        was_bracketed = lo.verified and hi.verified
        if self._root_above(p):
            if p.x >= hi.x:
                if hi.verified:  # contradicts a verified end: non-monotone data
                    self._stop_nonmonotone(p, hi)
                    return
                self._beyond_assumed_end(p, side="hi")
                return
            if p.x >= lo.x or not (lo.verified or init):  # inside, or beyond an assumed end
                self.lo = End(p.x, p)
                self._on_replace("lo", was_bracketed)
        else:
            if p.x <= lo.x:
                if lo.verified:
                    self._stop_nonmonotone(p, lo)
                    return
                self._beyond_assumed_end(p, side="lo")
                return
            if p.x <= hi.x or not (hi.verified or init):
                self.hi = End(p.x, p)
                self._on_replace("hi", was_bracketed)
        if self.lo.verified and self.hi.verified and not self.sign_change:
            self.sign_change = True
            self.pinned = False
            if not init:
                self._note(f"sign change bracketed in [{fmt(self.lo.x)}, {fmt(self.hi.x)}]")

    def _beyond_assumed_end(self, p: Point, side: Side) -> None:
        """``p`` was evaluated at (or beyond) the assumed end and the root is still beyond it."""
        if self.pinned:
            bound = self.upper if side == "hi" else self.lower
            where = (
                "the admissible bound"
                if math.isclose(p.x, bound, rel_tol=1e-12)
                else f"the widest bracket end (after {self._widenings} widenings)"
            )
            xs = [q.x for q in self.points]
            best = self.best()
            self._stop(
                "no_root",
                f"no root: the error keeps its sign ({'+' if p.e > 0 else '-'}) over x in "
                f"[{fmt(min(xs))}, {fmt(max(xs))}]; at {where} x={fmt(p.x)} the error is "
                f"{p.e:+.3%} (smallest |error| {best.e:+.3%} at x={fmt(best.x)}): the target "
                "is not reachable",
            )
            return
        # move the bracket on: p becomes the near end, the assumed end goes as far beyond p
        # as p is beyond the old near end (a geometric expansion, counted as a widening)
        near = self.lo if side == "hi" else self.hi
        assert near is not None
        ref = near.x if near.verified and near.x != p.x else self._x1
        step = (
            p.x / ref
            if ref != p.x
            else (1.0 + max(abs(p.e), self._tol)) ** (1 if side == "hi" else -1)
        )
        if (step > 1.0) != (side == "hi"):
            step = 1.0 / step
        bound = self.upper if side == "hi" else self.lower
        far = self.clamp(p.x * step)
        if math.isclose(far, bound, rel_tol=1e-12) or math.isclose(far, p.x, rel_tol=1e-12):
            far = bound
            self.pinned = True
        self._widenings += 1
        if side == "hi":
            self.lo, self.hi = End(p.x, p), End(far)
        else:
            self.lo, self.hi = End(far), End(p.x, p)
        if math.isclose(far, p.x, rel_tol=1e-12):  # p itself is at the bound
            self.pinned = True
            self._beyond_assumed_end(p, side)
            return
        self._note(
            f"root beyond x={fmt(p.x)}: bracket moved on to [{fmt(self.lo.x)}, "
            f"{fmt(self.hi.x)}]" + (f" (pinned at the bound {fmt(bound)})" if self.pinned else "")
        )

    # ------------------------------------------------------------------ widening

    def check_widening(self) -> None:
        """Widen the bracket when the evidence places the root beyond its assumed end."""
        state = self.assumed()
        if state is None or self.pinned:
            return
        side, far, near = state
        x_hat = self.extrapolate(far)
        if x_hat is not None and self.inside_margin(x_hat, near, far):
            return
        if x_hat is None:
            reason = "response flat or opposite to the learned direction"
        else:
            reason = f"log-log secant extrapolates to x={fmt(x_hat)}, beyond the bracket"
        bound = self.upper if side == "hi" else self.lower
        count = 0
        while True:
            if self._widenings >= self._max_widenings:
                self.pinned = True
                self._note(
                    f"widening limit ({self._max_widenings}) reached; evaluating the assumed "
                    f"end x={fmt(far.x)}"
                )
                return
            # double the log distance; jump at once past an extrapolated root (with margin),
            # and never by less than the near end's own error
            d_far = abs(math.log(far.x / near.x))
            d_new = max(2.0 * d_far, math.log(1.0 + max(abs(near.e_value), self._tol)))
            if x_hat is not None:
                d_new = max(d_new, 1.5 * abs(math.log(x_hat / near.x)))
            d_new = min(d_new, abs(math.log(bound / near.x)))  # never past the bound
            new = near.x * math.exp(d_new if side == "hi" else -d_new)
            beyond = [
                q
                for q in self.points
                if (q.x > far.x if side == "hi" else q.x < far.x)
                and self._root_above(q) == (side == "lo")
            ]
            if beyond:
                cap = min(beyond, key=lambda q: abs(math.log(q.x / far.x)))
                if (new >= cap.x) if side == "hi" else (new <= cap.x):
                    end = End(cap.x, cap)
                    if side == "hi":
                        self.hi = end
                    else:
                        self.lo = end
                    self.sign_change = True
                    assert self.lo is not None and self.hi is not None
                    self._note(
                        f"bracket widened to the evaluated point x={fmt(cap.x)} "
                        f"({reason}): [{fmt(self.lo.x)}, {fmt(self.hi.x)}]"
                    )
                    return
            if (new >= bound) if side == "hi" else (new <= bound):
                new = bound
                self.pinned = True
            far.x = new
            self._widenings += 1
            count += 1
            if self.pinned or x_hat is None or self.inside_margin(x_hat, near, far):
                break
        lo, hi = self.lo, self.hi
        assert lo is not None and hi is not None
        pinned = f"; pinned at the bound {fmt(bound)}" if self.pinned else ""
        self._note(f"bracket widened x{count} to [{fmt(lo.x)}, {fmt(hi.x)}] ({reason}){pinned}")

    # ------------------------------------------------------------------ diagnostics

    def turning_point(self) -> float | None:
        """Detect a response that turns back before reaching the target (non-monotone).

        While every error has the same sign, an interior minimum of ``|e|`` over the points
        sorted by x (with points on both sides larger by more than ``tol / 2``) suggests an
        extremum of the response that misses the target. Scatter can fake one, so it is tested
        first: the next point goes beyond the farthest point on the side whose evidence for the
        turn is weakest. If the turn is still there after that point, the search stops with
        flag ``"no_root"``. Returns the test point, or ``None``.
        """
        pts = sorted(self.points, key=lambda q: q.x)
        turn = None
        if not min(q.e for q in pts) < 0.0 < max(q.e for q in pts):
            i = min(range(len(pts)), key=lambda j: abs(pts[j].e))
            if 0 < i < len(pts) - 1:
                level = abs(pts[i].e) + _TURN_EXCESS * self._tol
                if max(abs(q.e) for q in pts[:i]) > level < max(abs(q.e) for q in pts[i + 1 :]):
                    turn = i
        if turn is None:
            self._turn_probed = False
            return None
        b = pts[turn]
        xs = [q.x for q in pts]
        if self._turn_probed:
            self._stop(
                "no_root",
                f"no root: the response turns back without reaching the target: the error "
                f"keeps its sign ({'+' if b.e > 0 else '-'}) over x in [{fmt(min(xs))}, "
                f"{fmt(max(xs))}] and its magnitude is smallest, {b.e:+.3%}, at "
                f"x={fmt(b.x)} (an extremum of the response between x={fmt(pts[turn - 1].x)} "
                f"and x={fmt(pts[turn + 1].x)}): the target is not reachable",
            )
            return None
        self._turn_probed = True
        # test the side whose evidence for the turn is weakest (most likely scatter)
        left = max(abs(q.e) for q in pts[:turn])
        right = max(abs(q.e) for q in pts[turn + 1 :])
        far = pts[-1] if right <= left else pts[0]
        step = max(far.x / b.x, b.x / far.x, 1.0 + 2.0 * (abs(b.e) + self._tol))
        x = self.clamp(far.x * (step if far.x > b.x else 1.0 / step))
        if any(math.isclose(x, q.x, rel_tol=_DUPLICATE) for q in pts):  # far is at the bound
            self._turn_probed = True
            return self.turning_point()
        self._note(
            f"response seems to turn back (smallest |error| {b.e:+.3%} at x={fmt(b.x)}); "
            f"testing beyond x={fmt(far.x)} at x={fmt(x)}"
        )
        return x

    def finalise(self, x: float, fallback: Callable[[], float]) -> float | None:
        """Clamp a proposed ``x``; replace a repeated point by ``fallback()``; detect collapse."""
        if self.sign_change and self.log_width() < XTOL_LOG:
            self._collapse()
            return None
        x = self.clamp(x)
        if any(math.isclose(x, p.x, rel_tol=_DUPLICATE) for p in self.points):
            x = self.clamp(fallback())
            if any(math.isclose(x, p.x, rel_tol=_DUPLICATE) for p in self.points):
                if self.sign_change:
                    self._collapse()
                else:
                    best = self.best()
                    xs = [p.x for p in self.points]
                    self._stop(
                        "no_root",
                        f"no root: the error keeps its sign ({'+' if best.e > 0 else '-'}) over "
                        f"x in [{fmt(min(xs))}, {fmt(max(xs))}] and the search cannot widen "
                        f"further (smallest |error| {best.e:+.3%} at x={fmt(best.x)}; the "
                        "response is flat or non-monotone): the target is not reachable",
                    )
                return None
        self.widths.append(self.log_width())
        return x

    def _collapse(self) -> None:
        lo, hi = self.lo, self.hi
        assert lo is not None and hi is not None
        e_lo = lo.point.e if lo.point else math.nan
        e_hi = hi.point.e if hi.point else math.nan
        self._stop(
            "stalled",
            f"bracket collapsed to [{fmt(lo.x)}, {fmt(hi.x)}] with errors {e_lo:+.3%} and "
            f"{e_hi:+.3%} (tolerance {self._tol:.3%}): the response jumps over the target "
            "(discontinuous, or scatter between runs larger than the tolerance)",
        )

    def _stop_nonmonotone(self, p: Point, end: End) -> None:
        assert end.point is not None
        self._stop(
            "stalled",
            f"non-monotone response: x={fmt(p.x)} (error {p.e:+.3%}) and x={fmt(end.x)} "
            f"(error {end.point.e:+.3%}) disagree on the side of the root; the scatter between "
            "runs may exceed the tolerance",
        )

    def _stop(self, flag: Literal["no_root", "stalled"], message: str) -> None:
        self.stopped = (flag, message)
