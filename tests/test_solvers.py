"""Tests of fjcal.calibrate.solvers: ask/tell root finders on the micro/macro ratio.

Oracles are worked out by hand (the paper's Eq 6 step, its iteration-3 bracket, bisection
midpoints) or analytically (a secant in log-log space is exact for a power law); iteration
counts are checked against the reference table (doc/solvers.md, Sect. 3.4).
"""

from __future__ import annotations

import dataclasses
import math
import random
import statistics
from collections.abc import Callable

import pytest

from fjcal.calibrate.solvers import MAX_REJECTS, METHODS, RootResult, SolverError, make_solver

TOL = 0.03
LEARN = "learn"  # direction: inferred from the data


def drive(method: str, err: Callable[[float], float], x1: float = 1.0, **kw) -> RootResult:
    """Run a solver to the end on the error function ``err(x) = M(x)/T - 1`` (by default the
    solver learns the response direction from the data, as these tests were written for)."""
    kw.setdefault("direction", LEARN)
    kw.setdefault("tol", TOL)
    kw.setdefault("max_iterations", 30)
    s = make_solver(method, x1, **kw)
    while not s.done:
        x = s.ask()
        s.tell(x, err(x))
    return s.result()


def power(x_star: float, p: float) -> Callable[[float], float]:
    """Relative error of the power-law response M/T = (x/x*)^p (root at x*)."""
    return lambda x: (x / x_star) ** p - 1.0


# ------------------------------------------------------------------------ the paper's opening


@pytest.mark.parametrize("method", METHODS)
def test_iteration_two_is_eq6_linear_scaling(method):
    # M/T = (x/0.5)^0.7 at x1 = 1: e1 = 2^0.7 - 1; Eq 6: x2 = x1 T/M1 = 1 / 2^0.7
    s = make_solver(method, 1.0, direction=LEARN, tol=TOL)
    assert s.ask() == 1.0
    s.tell(1.0, 2.0**0.7 - 1.0)
    assert s.ask() == pytest.approx(2.0**-0.7, rel=1e-14)


def test_bisection_sequence_by_hand():
    # M/T = (x/0.8)^2, x1 = 1: e1 = 0.5625, x2 = 1/1.5625 = 0.64, e2 = 0.64 - 1 = -0.36.
    # Iteration 3: bracket [(1-|e2|) x2, (1+|e2|) x2] = [0.4096, 0.8704]; the root is above x2,
    # so the bracket is [0.64, 0.8704] and x3 = 0.7552 = x2 (1 + |e2|/2).
    # x3: e = (0.944)^2 - 1 = -0.1089 -> [0.7552, 0.8704] -> x4 = 0.8128, e = +0.0323
    # -> [0.7552, 0.8128] -> x5 = 0.784, e = -0.0396 -> [0.784, 0.8128] -> x6 = 0.7984,
    # e = -0.0040: converged.
    r = drive("bisect", power(0.8, 2.0))
    xs = [x for x, _ in r.history]
    assert xs == pytest.approx([1.0, 0.64, 0.7552, 0.8128, 0.784, 0.7984], rel=1e-12)
    assert r.converged and r.flag == "converged"
    assert r.root == pytest.approx(0.7984, rel=1e-12)
    assert r.iterations == r.function_calls == 6
    assert r.error == pytest.approx((0.7984 / 0.8) ** 2 - 1.0, rel=1e-12)


@pytest.mark.parametrize("method", ["secant", "illinois", "brent"])
@pytest.mark.parametrize(("x_star", "p"), [(0.5, 0.7), (2.4, 1.5), (0.4, -1.0), (1.9, -0.7)])
def test_log_log_secant_is_exact_for_a_power_law(method, x_star, p):
    # log(1+e) = p (log x - log x*) is linear in log x: the third point is the root itself
    r = drive(method, power(x_star, p))
    assert r.converged
    assert r.iterations == 3
    assert r.root == pytest.approx(x_star, rel=1e-9)
    assert abs(r.error) < 1e-9


def test_first_point_within_tolerance_costs_one_evaluation():
    for method in METHODS:
        r = drive(method, power(1.02, 1.0))
        assert r.converged and r.iterations == 1 and r.root == 1.0


def test_linear_response_converges_at_iteration_two():
    # Eq 6 is exact for M proportional to x
    r = drive("bisect", power(3.7, 1.0))
    assert r.converged and r.iterations == 2
    assert r.root == pytest.approx(3.7, rel=1e-12)


# ------------------------------------------------------------------------ bracket widening


def test_bracket_widened_when_root_lies_outside():
    # p = 0.5, x* = 1/2.25: e1 = 0.5, x2 = 2/3, e2 = 0.2247; the paper's bracket
    # [(1 - 0.2247) 2/3, ...] = [0.517, ...] does not contain x* = 0.444
    r = drive("bisect", power(1 / 2.25, 0.5))
    assert r.converged
    assert any("bracket widened" in n for n in r.notes)
    assert min(x for x, _ in r.history) < (1 - 0.2247) * 2 / 3


@pytest.mark.parametrize("method", METHODS)
def test_decreasing_response_direction_is_learned(method):
    # M/T = 2/x: Eq 6 moves away from the root (x2 = 0.5); the direction is learned
    r = drive(method, power(2.0, -1.0))
    assert r.converged
    assert abs(r.root / 2.0 - 1.0) <= 1.01 * TOL  # |M/T - 1| <= tol with M/T = 2/x
    assert any("decreasing" in n for n in r.notes)


# ------------------------------------------------------------------------ cost (reference table)


def _ensemble(method: str, sign: int, noise: float, tol: float, seed: int = 7):
    rng = random.Random(seed)
    counts, flags, true_errors = [], [], []
    for _ in range(120):
        x_star = math.exp(rng.uniform(math.log(0.35), math.log(2.8)))
        p = sign * rng.choice([0.7, 1.0, 1.5])

        def err(x: float, x_star=x_star, p=p) -> float:
            return (x / x_star) ** p * (1.0 + noise * rng.gauss(0.0, 1.0)) - 1.0

        r = drive(method, err, tol=tol)
        counts.append(r.iterations)
        flags.append(r.flag)
        true_errors.append((r.root / x_star) ** p - 1.0)
    return counts, flags, true_errors


@pytest.mark.parametrize("sign", [1, -1])
def test_iteration_counts_match_reference_table(sign):
    # doc/solvers.md Sect. 3.4 (noise 0, tol 3 %): fjcal's bisection needs 3 evaluations in the
    # median (5 in the 90th percentile), the others 3 (3); the bounds here are looser, those of
    # textbook versions on a fixed bracket (bisection 6-8, secant/Illinois/Brent 3-5)
    bisect, flags, _ = _ensemble("bisect", sign, 0.0, TOL)
    assert set(flags) == {"converged"}
    assert statistics.median(bisect) <= 7 and max(bisect) <= 9
    for method in ("secant", "illinois", "brent"):
        counts, flags, _ = _ensemble(method, sign, 0.0, TOL)
        assert set(flags) == {"converged"}
        assert statistics.median(counts) <= 4 and max(counts) <= 5
        assert statistics.mean(counts) < statistics.mean(bisect)


@pytest.mark.parametrize("method", METHODS)
def test_noisy_objective_converges(method):
    # 1 % scatter between runs, 3 % tolerance: every search converges, in few evaluations,
    # and the noise-free error at the returned root is within tol + 4 sigma
    counts, flags, true_errors = _ensemble(method, 1, 0.01, TOL, seed=11)
    assert set(flags) == {"converged"}
    assert max(abs(e) for e in true_errors) <= TOL + 4 * 0.01
    limit = 7 if method == "bisect" else 4
    assert statistics.median(counts) <= limit and max(counts) <= 12


@pytest.mark.parametrize("method", METHODS)
def test_smooth_non_power_response(method):
    # nu-like saturating response: nu(k) = 0.30 (k - 0.6)/(k + 0.9), target 0.19:
    # root k* = (0.6 * 0.3 + 0.9 * 0.19)/(0.3 - 0.19) = 3.1909, start k = 1 (x1 = 1/0.19)
    def err(x: float) -> float:
        k = x * 0.19
        return 0.30 * (k - 0.6) / (k + 0.9) / 0.19 - 1.0

    r = drive(method, err, x1=1 / 0.19)
    assert r.converged and abs(r.error) <= TOL
    k_star = (0.6 * 0.3 + 0.9 * 0.19) / (0.3 - 0.19)
    assert r.root * 0.19 == pytest.approx(k_star, rel=0.1)
    assert r.iterations <= (8 if method == "bisect" else 5)


def test_illinois_handles_a_stiff_convex_response():
    # log(1+e) = (exp(3 (u - u*)) - 1)/3 in u = log x (convex): plain regula falsi keeps
    # one end for many steps; Illinois halves it and converges quickly
    u_star = math.log(1.6)

    def err(x: float) -> float:
        return math.exp((math.exp(3.0 * (math.log(x) - u_star)) - 1.0) / 3.0) - 1.0

    for method in ("illinois", "brent", "secant"):
        r = drive(method, err, tol=0.01)
        assert r.converged and abs(r.error) <= 0.01
        assert r.iterations <= 10


@pytest.mark.parametrize("case", ["convex", "sigmoid"])
def test_bracketed_phase_converges_superlinearly(case):
    # a tight tolerance (1e-7) exercises the post-bracket steps: Brent's inverse quadratic
    # interpolation and Illinois' regula falsi need about a third of bisection's evaluations
    # (bisection gains one bit per step: ~log2(range/1e-7) ~ 20)
    u_star = math.log(1.6)
    err = {
        "convex": lambda x: math.exp((math.exp(3.0 * (math.log(x) - u_star)) - 1.0) / 3.0) - 1.0,
        "sigmoid": lambda x: 0.5 * math.tanh(5.0 * (x - 1.37)),
    }[case]
    root = {"convex": 1.6, "sigmoid": 1.37}[case]
    counts = {}
    for method in METHODS:
        r = drive(method, err, tol=1e-7, max_iterations=60)
        assert r.converged and r.root == pytest.approx(root, rel=1e-6)
        counts[method] = r.iterations
    assert counts["bisect"] >= 18
    assert counts["brent"] <= 10 and counts["illinois"] <= 12 and counts["secant"] <= 14
    assert 2 * counts["brent"] <= counts["bisect"]


# ------------------------------------------------------------------------ failures


@pytest.mark.parametrize("method", METHODS)
def test_saturating_response_gives_no_root(method):
    # the error never falls below +20 % (e.g. the assembly's minimum sigma_c/|sigma_t| is
    # above the target): the search widens to the lower bound x1/1000, evaluates it, stops
    r = drive(method, lambda x: 0.2 + 0.3 * x)
    assert r.flag == "no_root" and not r.converged
    assert r.history[-1][0] == pytest.approx(1e-3)
    assert r.root == pytest.approx(1e-3) and r.error == pytest.approx(0.2003)
    assert "not reachable" in r.message and "+20.030%" in r.message
    assert r.iterations <= 8


@pytest.mark.parametrize("method", METHODS)
def test_root_beyond_the_upper_bound_gives_no_root(method):
    # phi(fa) = 22 + 45 (1 - exp(-fa/40)) < 67 deg for fa < 90 deg; target 75 deg,
    # x = fa/75 with the bound x <= 89.9/75: pinned at the bound, error still negative
    upper = 89.9 / 75.0

    def err(x: float) -> float:
        return (22.0 + 45.0 * (1.0 - math.exp(-75.0 * x / 40.0))) / 75.0 - 1.0

    r = drive(method, err, upper=upper)
    assert r.flag == "no_root"
    assert r.history[-1][0] == pytest.approx(upper)
    assert r.error == pytest.approx(err(upper))
    assert "bound" in r.message


@pytest.mark.parametrize("method", METHODS)
def test_response_turning_back_gives_no_root(method):
    # U-shaped response with its minimum (+10 %) above the target, at x = 0.1
    r = drive(method, lambda x: 0.10 + 0.5 * math.log(x / 0.1) ** 2)
    assert r.flag == "no_root"
    assert "turns back" in r.message
    assert r.error == pytest.approx(0.10, abs=0.02)
    assert r.iterations <= 12


@pytest.mark.parametrize("method", METHODS)
def test_nan_evaluation_fails_with_reason(method):
    s = make_solver(method, 1.0, direction=LEARN, tol=TOL)
    s.tell(s.ask(), 0.5)
    x = s.ask()
    s.tell(x, math.nan)
    assert s.done
    r = s.result()
    assert r.flag == "failed" and not r.converged
    assert "nan" in r.message.lower() and "cannot continue" in r.message
    assert math.isnan(r.history[-1][1]) and r.iterations == 2
    assert r.root == 1.0  # the best successful evaluation
    with pytest.raises(RuntimeError):
        s.ask()


def test_failed_run_reason_is_kept():
    s = make_solver("brent", 1.0, direction=LEARN)
    s.fail(s.ask(), "ucs: no peak before max_strain")
    r = s.result()
    assert r.flag == "failed" and "no peak before max_strain" in r.message
    assert math.isnan(r.root)


@pytest.mark.parametrize("method", METHODS)
def test_max_iterations(method):
    # a steep sigmoid (root at 1.37): three evaluations are not enough for any method
    r = drive(method, lambda x: 0.5 * math.tanh(5.0 * (x - 1.37)), max_iterations=3)
    assert r.flag == "maxiter" and not r.converged and r.iterations == 3
    best = min(r.history, key=lambda h: abs(h[1]))
    assert (r.root, r.error) == best


# ------------------------------------------------------------------------ interface


def test_result_is_frozen_and_scipy_shaped():
    r = drive("secant", power(0.5, 0.7))
    for name in ("root", "iterations", "function_calls", "converged", "flag", "method", "history"):
        assert hasattr(r, name)
    assert r.method == "secant" and isinstance(r.history, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.root = 2.0  # type: ignore[misc]


def test_replaying_the_same_tells_reproduces_the_asks():
    # resumability: the solver is a deterministic function of what it was told
    err = power(0.61, 0.8)
    for method in METHODS:
        first = drive(method, err)
        s = make_solver(method, 1.0, direction=LEARN, tol=TOL, max_iterations=30)
        for x, e in first.history:
            assert s.ask() == x
            s.tell(x, e)
        assert s.result() == first


def test_bad_input_is_rejected():
    with pytest.raises(SolverError, match=r"unknown solver.*bisect, secant, brent, illinois"):
        make_solver("newton", 1.0, direction=LEARN)
    with pytest.raises(SolverError, match="x1"):
        make_solver("bisect", 0.0, direction=LEARN)
    with pytest.raises(SolverError, match="tol"):
        make_solver("bisect", 1.0, direction=LEARN, tol=0.0)
    with pytest.raises(SolverError, match="max_iterations"):
        make_solver("bisect", 1.0, direction=LEARN, max_iterations=0)
    with pytest.raises(SolverError, match="bounds"):
        make_solver("bisect", 1.0, direction=LEARN, lower=2.0)
    s = make_solver("bisect", 1.0, direction=LEARN)
    with pytest.raises(RuntimeError, match="before ask"):
        s.tell(1.0, 0.5)
    s.ask()
    with pytest.raises(SolverError, match="does not match"):
        s.tell(1.5, 0.5)


# ------------------------------------------------------------------------ composition


def test_every_method_has_a_step_rule_and_one_list():
    from fjcal.calibrate.rules import RULES
    from fjcal.config import CALIBRATION_METHODS, CalibrationSettings

    assert METHODS is CALIBRATION_METHODS  # the case schema's list, not a copy
    assert set(RULES) == set(METHODS)
    assert all(RULES[name].name == name for name in METHODS)
    s = make_solver("bisect", 1.0, direction=1)
    assert s.tol == CalibrationSettings().tolerance  # the default is the case default


def test_direction_is_required_and_options_pass_through():
    with pytest.raises(TypeError, match="direction"):
        make_solver("bisect", 1.0)
    with pytest.raises(SolverError, match="direction"):
        make_solver("bisect", 1.0, direction=0)
    with pytest.raises(TypeError, match="xtol"):
        make_solver("bisect", 1.0, direction=1, xtol=1e-3)  # not an option of these solvers
    s = make_solver("secant", 1.0, direction=-1, tol=0.2, max_iterations=2, max_widenings=0)
    assert s.tol == 0.2


def test_result_before_done_raises():
    s = make_solver("brent", 1.0, direction=1)
    with pytest.raises(RuntimeError, match="running"):
        s.result()
    s.tell(s.ask(), 0.5)
    with pytest.raises(RuntimeError, match="running"):
        s.result()


def test_step_rules_on_a_hand_made_bracket():
    # M/T = (x/0.8)^2 evaluated at x = 1 and x = 0.5: the bracket [0.5, 1] holds the root 0.8.
    # In log x vs log(1 + e) the response is the straight line f = 2 (u - log 0.8), so every
    # interpolating rule lands on 0.8 in one step; bisection takes the midpoint 0.75.
    from fjcal.calibrate.bracket import Bracket, End, Point
    from fjcal.calibrate.rules import RULES

    def bracket() -> Bracket:
        b = Bracket(
            x1=1.0,
            tol=TOL,
            lower=1e-3,
            upper=1e3,
            max_widenings=8,
            direction=1,
            note=lambda _: None,
            on_replace=lambda *_: None,
        )
        p1, p2 = Point(1.0, 1.0 / 0.64 - 1.0, 0), Point(0.5, 0.25 / 0.64 - 1.0, 1)
        b.points = [p1, p2]
        b.lo, b.hi, b.sign_change = End(0.5, p2), End(1.0, p1), True
        return b

    assert RULES["bisect"]().bracketed(bracket()) == 0.75
    for name in ("secant", "illinois", "brent"):
        assert RULES[name]().bracketed(bracket()) == pytest.approx(0.8, rel=1e-12), name
    # the fallback for a repeated point: bisection's arithmetic, the others' geometric midpoint
    assert RULES["bisect"]().fallback(bracket()) == 0.75
    assert RULES["secant"]().fallback(bracket()) == pytest.approx(math.sqrt(0.5))


@pytest.mark.parametrize("method", METHODS)
def test_a_rejected_point_ends_the_range_and_the_search_goes_on_inside(method):
    """The lab ran but the property is not measurable (a UCS whose nu is dropped as impossible,
    here for x >= 6): e(x) = 0.01 x^3 - 0.85 (root 0.85^(1/3) * 100^(1/3) = 4.397). Every
    method's opening step from x = 1 lands at 6.25; the rejection moves the range's upper end
    there and the next steps at or beyond it become the point halfway in ln x from the
    nearest evaluated point (2.5 first: sqrt(1 * 6.25)); the search converges inside, and
    never asks for 6.25 or more again."""
    root = (0.85 / 0.01) ** (1.0 / 3.0)
    s = make_solver(method, 1.0, direction=LEARN, tol=0.01, max_iterations=20)
    asked = []
    while not s.done:
        x = s.ask()
        asked.append(x)
        if x >= 6.0:
            s.reject(x, "no valid nu")
        else:
            s.tell(x, 0.01 * x**3 - 0.85)
    r = s.result()
    assert asked[1] == pytest.approx(6.25) and asked[2] == pytest.approx(2.5)
    assert sum(x >= 6.0 for x in asked) == 1
    assert r.converged and abs(0.01 * r.root**3 - 0.85) <= 0.01
    assert r.root == pytest.approx(root, rel=0.01)
    assert math.isnan(r.history[1][1]) and r.iterations == len(asked)
    assert any("rejected (no valid nu)" in n for n in r.notes)


def test_rejections_stop_the_search_when_nothing_is_valid():
    """A rejection before any successful point, or MAX_REJECTS in a row, stops with 'failed'."""
    s = make_solver("secant", 1.0, direction=LEARN)
    s.reject(s.ask(), "no valid nu")
    assert s.done and s.result().flag == "failed" and "no valid nu" in s.result().message
    s = make_solver("secant", 1.0, direction=LEARN, max_iterations=20)
    s.tell(s.ask(), -0.5)
    for _ in range(MAX_REJECTS):
        assert not s.done
        s.reject(s.ask(), "no valid nu")
    r = s.result()
    assert r.flag == "failed" and r.root == 1.0 and r.iterations == 1 + MAX_REJECTS
