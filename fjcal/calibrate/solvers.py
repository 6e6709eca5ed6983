"""Ask/tell root finders for one micro/macro calibration pair.

Each evaluation of the objective is a DEM lab run that takes minutes, must be recorded and must
survive a restart, so the solvers never call the objective themselves. They are state machines::

    solver = make_solver("brent", x1=1.0, direction=+1, tol=0.03, max_iterations=12)
    while not solver.done:
        x = solver.ask()                  # the next micro/macro ratio R to evaluate
        solver.tell(x, macro(x) / target - 1.0)
    result = solver.result()              # RootResult, shaped like scipy's RootResults

``x`` is the micro/macro ratio ``R`` of the paper (any positive variable works) and the told
value is the signed relative error ``e = M(x)/T - 1``. The solver stops as soon as
``|e| <= tol``. Replaying the same tells reproduces the same asks, which is what makes a recorded
calibration resumable.

How a solver is built: a :class:`RootSolver` (this module: the ask/tell shell, its history and
the stop rules ``converged``, ``maxiter`` and ``failed``) drives a
:class:`~fjcal.calibrate.bracket.Bracket` (:mod:`fjcal.calibrate.bracket`: the opening, the
bracket's ends, widening, and the ``no_root``/``stalled`` diagnostics) with the step rule of its
method (:mod:`fjcal.calibrate.rules`). :func:`make_solver` picks the rule by name and passes its
options through, as :func:`scipy.optimize.root_scalar` does.

Opening (shared by all methods, Tsang et al. 2023, Sect. 4.1):

1. iteration 1 at ``x1`` given by the caller (``R = 1``, or ``kn/ks = 1``);
2. iteration 2 by Eq 6, linear scaling: ``x2 = x1 / (1 + e1)`` (``R2 = R1 T / M1``);
3. from iteration 3 the bracket is ``[(1 - |e2|) x2, (1 + |e2|) x2]`` (the lower factor is
   kept positive: ``max(1 - |e2|, 1 / (1 + 2 |e2|))``). Its ends are *assumed* until evaluated.

The response is assumed monotone, and its direction is given by the caller: ``direction=+1``
when the macro-property rises with ``x`` (the calibration sequence always passes +1: every
macro-property of the paper's Table 2 rises with its micro-property), ``-1`` when it falls, or
``"learn"`` to infer it from the data (and revise it while no sign change is bracketed; near a
weak response two noisy evaluations can suggest the wrong slope, which is why the sequence does
not learn). While no sign change of the error has been seen, the root lies beyond one assumed
end. When the log-log secant through the two evaluated points nearest that end extrapolates to
a root outside the bracket (or the response looks flat or contradicts the direction), the
bracket is widened geometrically (the log distance from the nearest evaluated point to the
assumed end is at least doubled, and taken past the extrapolated root), and a note
``"bracket widened ..."`` is recorded. Widening stops at the admissible bounds
``[lower, upper]`` or after ``max_widenings`` doublings; the end is then evaluated and, if the
error still has the same sign there, the solver stops with flag ``"no_root"`` (the response
saturates before the target: the target is out of reach). A response that turns back before
reaching the target (an interior minimum of ``|e|`` with all errors of one sign, e.g. the minimum
sigma_c/|sigma_t| of an assembly above the target) is tested once beyond the weaker side and then
also ends with ``"no_root"``. A flat response (no usable slope) is probed at the assumed end.

Methods after the opening:

``bisect``
    The paper's bisection: arithmetic midpoint of the bracket.
``secant``
    Secant steps on ``log x`` vs ``log(1 + e)`` (exact in one step for a power law), kept inside
    the bracket; a geometric bisection step is taken whenever a step would leave the bracket or
    the bracket stops halving.
``illinois``
    Secant extrapolation until a sign change is bracketed, then regula falsi on ``log x`` vs
    ``log(1 + e)`` with the Illinois modification (the retained end's value is halved when the
    same end is retained twice running).
``brent``
    Secant extrapolation until a sign change is bracketed, then a step-wise Brent-Dekker
    (inverse quadratic interpolation, secant, bisection fallback) on ``log x`` vs ``log(1 + e)``.

Noise. When the told error is the mean of several packings, :meth:`RootSolver.tell` takes its
standard error ``se`` too, and the solver does not chase noise: a step it would ask for that the
noise cannot resolve ends the search at its best point with flag ``"noise_limited"``. The step
to ``x`` is *unresolvable* when the change of the error it is expected to make,
``|g| |ln(x / x_n)|``, is smaller than the standard error ``se_n`` of the error at ``x_n``, the
evaluated point nearest to ``x`` in ``ln x``. ``g`` is the pair's local slope ``de / d ln x``:
the least-squares slope of the errors on ``ln x`` over the search's evaluations (they gather
around the root as the search goes on; a power-law response, as every pair of Table 2 is near
its target, has one slope). No judgement is made before two distinct points are evaluated,
without a standard error (one packing: the search is the one it always was), or while the slope
is zero or, with a known direction, of the wrong sign (the bracket's own flat-response and
no-root rules apply there). With ``se < tol / 2`` a step aimed at an error larger than the
tolerance always moves the error by more than ``se``, so the rule only ends searches whose
tolerance the noise makes unreachable.

Flags: ``"converged"``, ``"maxiter"`` (``max_iterations`` evaluations without convergence),
``"failed"`` (a NaN or failed evaluation; the reason is kept, the solver never continues),
``"no_root"`` (the target is not reachable), ``"stalled"`` (a sign change is bracketed but the
bracket collapsed without ``|e| <= tol``: the response jumps over the target, or the scatter
between runs exceeds the tolerance) and ``"noise_limited"`` (the next step is smaller than the
noise of the mean can resolve).

The method names are :data:`fjcal.config.CALIBRATION_METHODS` (the case schema's list, re-exported
here as :data:`METHODS`), and the default ``tol`` and ``max_iterations`` are those of
:class:`fjcal.config.CalibrationSettings`, where the calibration's tolerance range is checked.

Size: about 590 lines, over the house's ~500, of which about 220 are docstrings (each
rule's equations, the noise and rejection rules); the search state is in
:mod:`fjcal.calibrate.bracket` and the step rules in :mod:`fjcal.calibrate.rules`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from fjcal.calibrate.bracket import Bracket, Direction, Point, fmt
from fjcal.calibrate.rules import RULES, StepRule
from fjcal.config import CALIBRATION_METHODS, CalibrationSettings

__all__ = [
    "FLAGS",
    "METHODS",
    "Direction",
    "Flag",
    "RootResult",
    "RootSolver",
    "SolverError",
    "make_solver",
]

METHODS: tuple[str, ...] = CALIBRATION_METHODS
"""Solver names accepted by :func:`make_solver` (the case schema's list)."""

Flag = Literal["converged", "maxiter", "failed", "no_root", "stalled", "noise_limited"]
"""Final state of a solver (``RootResult.flag``)."""

FLAGS: tuple[Flag, ...] = ("converged", "maxiter", "failed", "no_root", "stalled", "noise_limited")
"""The values of :data:`Flag`."""

_DEFAULTS = CalibrationSettings()
_SPAN = 1.0e3  # default admissible range: [x1 / _SPAN, x1 * _SPAN]
MAX_REJECTS = 3  # rejections in a row (RootSolver.reject) before a search stops as failed


class SolverError(ValueError):
    """Invalid solver input: unknown method, bad start value or bounds, a mismatched tell."""


@dataclass(frozen=True)
class RootResult:
    """Outcome of one root search, shaped like :class:`scipy.optimize.RootResults`.

    Attributes
    ----------
    root
        The converged ``x``; when not converged, the evaluated ``x`` with the smallest
        ``|error|`` (``nan`` if nothing was evaluated successfully).
    iterations
        Evaluations made (each iteration is one evaluation).
    function_calls
        Evaluations made (equal to ``iterations``; kept for scipy compatibility).
    converged
        ``flag == "converged"``.
    flag
        One of :data:`FLAGS`.
    method
        One of :data:`METHODS`.
    history
        ``(x, error)`` of every evaluation in order (``error`` is ``nan`` for a failed one).
    error
        Signed relative error at ``root``.
    message
        Human-readable explanation of the flag.
    notes
        Events of the search (bracket set, widened, direction learned ...).
    """

    root: float
    iterations: int
    function_calls: int
    converged: bool
    flag: Flag
    method: str
    history: tuple[tuple[float, float], ...]
    error: float = math.nan
    message: str = ""
    notes: tuple[str, ...] = ()


class RootSolver:
    """The ask/tell shell: history, notes and stop rules around a bracket and a step rule.

    Use :func:`make_solver`, which picks the rule by method name.

    Parameters
    ----------
    rule
        The method's step rule (:mod:`fjcal.calibrate.rules`); one instance per solver.
    x1
        First evaluation point (> 0).
    direction
        ``+1`` (the response rises with ``x``), ``-1`` (it falls) or ``"learn"`` (inferred
        from the data). Required: the calibration sequence passes +1 for every pair.
    tol
        Stop when ``|error| <= tol`` (relative, > 0; default ``calibration.tolerance``'s).
    max_iterations
        Evaluations allowed before stopping with flag ``"maxiter"`` (>= 1; default
        ``calibration.max_iterations``').
    lower, upper
        Admissible range of ``x``; default ``[x1 / 1000, x1 * 1000]``. Widening stops there.
    max_widenings
        Doublings of the bracket (in log x) allowed before the root is declared out of reach.
    """

    def __init__(
        self,
        rule: StepRule,
        x1: float,
        *,
        direction: Direction,
        tol: float = _DEFAULTS.tolerance,
        max_iterations: int = _DEFAULTS.max_iterations,
        lower: float | None = None,
        upper: float | None = None,
        max_widenings: int = 8,
    ) -> None:
        x1 = float(x1)
        if not (math.isfinite(x1) and x1 > 0.0):
            raise SolverError(f"x1 = {x1!r}: must be a finite number > 0 (micro/macro ratio)")
        tol = float(tol)
        if not (math.isfinite(tol) and tol > 0.0):
            raise SolverError(f"tol = {tol!r}: must be a finite number > 0 (relative error)")
        if isinstance(max_iterations, bool) or int(max_iterations) != max_iterations:
            raise SolverError(f"max_iterations = {max_iterations!r}: must be an integer >= 1")
        if max_iterations < 1:
            raise SolverError(f"max_iterations = {max_iterations!r}: must be an integer >= 1")
        if int(max_widenings) != max_widenings or max_widenings < 0:
            raise SolverError(f"max_widenings = {max_widenings!r}: must be an integer >= 0")
        lo = x1 / _SPAN if lower is None else float(lower)
        hi = x1 * _SPAN if upper is None else float(upper)
        if not (math.isfinite(lo) and lo > 0.0 and math.isfinite(hi) and lo <= x1 <= hi):
            raise SolverError(
                f"bounds [lower, upper] = [{lo!r}, {hi!r}]: must be finite with "
                f"0 < lower <= x1 = {x1!r} <= upper"
            )
        if direction not in (1, -1, "learn") or isinstance(direction, bool):
            raise SolverError(
                f"direction = {direction!r}: must be +1, -1 or 'learn' (from the data)"
            )
        self._rule = rule
        self._tol = tol
        self._max_iterations = int(max_iterations)
        self._history: list[tuple[float, float]] = []
        self._notes: list[str] = []
        self._b = Bracket(
            x1=x1,
            tol=tol,
            lower=lo,
            upper=hi,
            max_widenings=int(max_widenings),
            direction=direction,
            note=self._note,
            on_replace=rule.replaced,
        )
        self._flag: Flag | None = None
        self._message = ""
        self._next: float | None = x1
        self._asked: float | None = None
        self._reject_lo: float | None = None  # the nearest rejected points (see reject())
        self._reject_hi: float | None = None

    # ------------------------------------------------------------------ public interface

    @property
    def method(self) -> str:
        """The method's name (its step rule's)."""
        return self._rule.name

    @property
    def done(self) -> bool:
        """True once the solver has stopped (see :attr:`flag`)."""
        return self._flag is not None

    @property
    def flag(self) -> Flag | None:
        """Final flag, or ``None`` while running."""
        return self._flag

    @property
    def tol(self) -> float:
        """Stop tolerance on ``|error|``."""
        return self._tol

    @property
    def history(self) -> tuple[tuple[float, float], ...]:
        """``(x, error)`` of every evaluation told so far."""
        return tuple(self._history)

    @property
    def notes(self) -> tuple[str, ...]:
        """Events of the search so far."""
        return tuple(self._notes)

    @property
    def bracket(self) -> tuple[float, float] | None:
        """Current ``(low, high)`` bracket, ``None`` before iteration 3."""
        if self._b.lo is None or self._b.hi is None:
            return None
        return (self._b.lo.x, self._b.hi.x)

    def ask(self) -> float:
        """The next ``x`` to evaluate (the same value again until it is told).

        Raises
        ------
        RuntimeError
            If the solver is done.
        """
        if self.done:
            raise RuntimeError(f"{self.method} solver is done (flag {self._flag}); call result()")
        if self._next is None:  # pragma: no cover - internal invariant
            raise RuntimeError(f"{self.method} solver has no next point")
        self._asked = self._next
        return self._asked

    def tell(
        self, x: float, value: float | None, *, reason: str = "", se: float | None = None
    ) -> None:
        """Report the signed relative error ``value = M(x)/T - 1`` at the asked ``x``.

        Parameters
        ----------
        x
            The value returned by :meth:`ask`.
        value
            Signed relative error; ``None`` or NaN means the evaluation failed.
        reason
            Why the evaluation failed (kept in the message), if it did.
        se
            Standard error of ``value`` (``M`` the mean of several packings), or None when
            unknown; see the noise rule in the module docstring.

        Raises
        ------
        RuntimeError
            If the solver is done or nothing was asked.
        SolverError
            If ``x`` is not the asked value.
        """
        if self.done:
            raise RuntimeError(f"{self.method} solver is done (flag {self._flag})")
        if self._asked is None:
            raise RuntimeError(f"{self.method} solver: tell() called before ask()")
        if not math.isclose(float(x), self._asked, rel_tol=1e-9, abs_tol=0.0):
            raise SolverError(
                f"tell(x={x!r}): does not match the pending ask() value {self._asked!r}"
            )
        x = self._asked
        self._asked = None
        self._next = None
        v = math.nan if value is None else float(value)
        n = len(self._history) + 1
        self._history.append((x, v))
        if not math.isfinite(v):
            why = reason or f"the error at x={fmt(x)} is {v!r}"
            self._finish(
                "failed",
                f"iteration {n}: evaluation at x={fmt(x)} failed: {why}; solver cannot continue",
            )
            return
        noise = float(se) if se is not None and math.isfinite(se) and se > 0.0 else None
        p = Point(x, v, len(self._b.points), noise)
        self._b.points.append(p)
        if abs(v) <= self._tol:
            self._finish(
                "converged",
                f"converged at x={fmt(x)} after {n} evaluations (error {v:+.3%}, "
                f"tolerance {self._tol:.3%})",
            )
            return
        if n >= self._max_iterations:
            best = self._b.best()
            self._finish(
                "maxiter",
                f"not converged after {n} evaluations (max_iterations); best x={fmt(best.x)} "
                f"with error {best.e:+.3%} (tolerance {self._tol:.3%})",
            )
            return
        nxt = self._plan(p)
        if self._b.stopped is not None:
            self._finish(*self._b.stopped)
        elif nxt is not None and (why := self._unresolvable(nxt)) is not None:
            self._finish("noise_limited", why)
        else:
            self._next = self._inside_valid(nxt)

    def _inside_valid(self, x: float | None) -> float | None:
        """``x``, or, when it lies at or beyond a rejected point (:meth:`reject`), the point
        halfway (in ln x) from the nearest evaluated point on the valid side to the rejected
        one."""
        if x is None:
            return None
        xs = [q.x for q in self._b.points]
        if self._reject_hi is not None and x >= self._reject_hi:
            inner = max((v for v in xs if v < self._reject_hi), default=None)
            if inner is not None:
                return math.sqrt(inner * self._reject_hi)
        if self._reject_lo is not None and x <= self._reject_lo:
            inner = min((v for v in xs if v > self._reject_lo), default=None)
            if inner is not None:
                return math.sqrt(inner * self._reject_lo)
        return x

    def fail(self, x: float, reason: str) -> None:
        """Report that the evaluation at the asked ``x`` failed (flag ``"failed"``)."""
        self.tell(x, math.nan, reason=reason)

    def reject(self, x: float, reason: str) -> None:
        """Report that the lab ran at the asked ``x`` but its macro-property cannot be measured
        there (e.g. a Poisson's ratio outside the physical range): the admissible range ends
        before ``x``.

        The range's bound on that side of the best point moves to ``x``, and from now on a
        step to ``x`` or beyond becomes the point halfway (in ln x) from the nearest evaluated
        point to ``x``, so the search goes on inside the range where the property exists.
        Without a successful point yet, or after :data:`MAX_REJECTS` rejections in a row, the
        search stops with flag ``"failed"``; the rejection counts as an evaluation
        (``max_iterations``).
        """
        if (
            self.done
            or self._asked is None
            or not math.isclose(float(x), self._asked, rel_tol=1e-9, abs_tol=0.0)
        ):
            self.tell(x, math.nan, reason=reason)  # raises the usual errors
            return
        points = self._b.points
        run = 0
        for _, e in reversed(self._history):
            if math.isfinite(e):
                break
            run += 1
        if not points or run + 1 >= MAX_REJECTS:
            self.tell(x, math.nan, reason=reason)
            return
        x = self._asked
        self._asked = None
        self._next = None
        self._history.append((x, math.nan))
        n = len(self._history)
        best = self._b.best()
        if n >= self._max_iterations:
            self._finish(
                "maxiter",
                f"not converged after {n} evaluations (max_iterations; the last: {reason}); best "
                f"x={fmt(best.x)} with error {best.e:+.3%} (tolerance {self._tol:.3%})",
            )
            return
        if x > best.x:
            self._reject_hi = x if self._reject_hi is None else min(self._reject_hi, x)
            self._b.upper = min(self._b.upper, x)
        else:
            self._reject_lo = x if self._reject_lo is None else max(self._reject_lo, x)
            self._b.lower = max(self._b.lower, x)
        self._next = self._inside_valid(x)
        self._note(
            f"x={fmt(x)} rejected ({reason}): the range ends there; next x={fmt(self._next)}, "
            f"halfway from the best x={fmt(best.x)}"
        )

    def result(self) -> RootResult:
        """The outcome of the search.

        Raises
        ------
        RuntimeError
            If the solver is not done yet.
        """
        if self._flag is None:
            raise RuntimeError(
                f"{self.method} solver is still running: result() is available once done"
            )
        n = len(self._history)
        points = self._b.points
        if self._flag == "converged":
            root, err = points[-1].x, points[-1].e
        elif points:
            best = self._b.best()
            root, err = best.x, best.e
        else:
            root, err = math.nan, math.nan
        return RootResult(
            root=root,
            iterations=n,
            function_calls=n,
            converged=self._flag == "converged",
            flag=self._flag,
            method=self.method,
            history=tuple(self._history),
            error=err,
            message=self._message,
            notes=tuple(self._notes),
        )

    # ------------------------------------------------------------------ internals

    def _finish(self, flag: Flag, message: str) -> None:
        self._flag = flag
        self._message = message
        self._next = None

    def _note(self, text: str) -> None:
        self._notes.append(f"iteration {len(self._history)}: {text}")

    def _plan(self, p: Point) -> float | None:
        """The next x after the successful, non-final evaluation ``p`` (None: the search stops,
        with the reason in ``Bracket.stopped``)."""
        b, rule = self._b, self._rule
        rule.told(p)
        if len(b.points) == 1:
            return b.opening(p)
        if len(b.points) == 2:
            b.set_up()
        else:
            b.place(p)
        if b.stopped:
            return None
        if len(b.points) >= 3 and not b.sign_change:
            turn = b.turning_point()
            if b.stopped or turn is not None:
                return turn
        b.check_widening()
        if b.stopped:
            return None
        return b.finalise(self._propose(), lambda: rule.fallback(b))

    def _slope(self) -> float | None:
        """The pair's local slope ``de / d ln x``: least squares over the evaluated points (None
        before two distinct points)."""
        pts = self._b.points
        mu = math.fsum(p.u for p in pts) / len(pts)
        me = math.fsum(p.e for p in pts) / len(pts)
        sxx = math.fsum((p.u - mu) ** 2 for p in pts)
        if sxx <= 0.0:
            return None
        return math.fsum((p.u - mu) * (p.e - me) for p in pts) / sxx

    def _unresolvable(self, x: float) -> str | None:
        """Why the step to ``x`` is below what the noise of the mean can resolve, or None."""
        near = min(self._b.points, key=lambda q: abs(math.log(x / q.x)))
        if near.se is None:
            return None
        g = self._slope()
        if g is None or g == 0.0 or (self._b.direction != 0 and g * self._b.direction < 0.0):
            return None
        step = abs(math.log(x / near.x))
        change = abs(g) * step
        if change >= near.se:
            return None
        best = self._b.best()
        return (
            f"noise limited: the next step, x={fmt(x)}, is {step:.3g} in ln x from the "
            f"evaluated x={fmt(near.x)}; at the local slope de/d(ln x) = {g:+.3g} it would "
            f"change the error by {change:.3%}, less than the standard error of the mean there "
            f"({near.se:.3%}); best x={fmt(best.x)} with error {best.e:+.3%} (tolerance "
            f"{self._tol:.3%})"
        )

    def _propose(self) -> float:
        """Next x: a pinned end first, then the rule's step before or inside a bracket."""
        state = self._b.assumed()
        if state is not None:
            _, far, near = state
            if self._b.pinned:
                return far.x
            return self._rule.unbracketed(self._b, far, near)
        return self._rule.bracketed(self._b)


def make_solver(method: str, x1: float = 1.0, **options: Any) -> RootSolver:
    """Create an ask/tell root finder.

    Parameters
    ----------
    method
        One of :data:`METHODS`: ``"bisect"``, ``"secant"``, ``"brent"`` or ``"illinois"``.
    x1
        First evaluation point (> 0), e.g. ``R = 1``.
    **options
        Passed to :class:`RootSolver`: ``direction`` (required: ``+1``, ``-1`` or
        ``"learn"``), ``tol``, ``max_iterations``, ``lower``, ``upper``, ``max_widenings``.

    Raises
    ------
    SolverError
        On an unknown method or invalid parameters.
    """
    try:
        rule = RULES[method]
    except KeyError:
        raise SolverError(
            f"method = {method!r}: unknown solver (allowed: {', '.join(METHODS)})"
        ) from None
    return RootSolver(rule(), x1, **options)
