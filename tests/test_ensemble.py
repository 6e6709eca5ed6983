"""Ensemble calibration (issue 10): replicates, noise-aware acceptance, held-out verification.

On the analytic stub lab (:mod:`stub_lab`) with known per-packing offsets (``scatter``) and a
known noise level (``noise``). Oracles: means, standard errors and standard deviations worked
out here from the offsets (not by the code under test), the stub's analytic values, and the
record file.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import random
from dataclasses import replace

import pytest
from stub_lab import SyntheticRock, comparable, make_case

from fjcal.calibrate import calibrate, evaluation_key, read_record
from fjcal.calibrate.calibrator import Calibrator
from fjcal.calibrate.ensemble import ensemble, verification_statistics
from fjcal.calibrate.solvers import METHODS, make_solver
from fjcal.report import write_report

SEEDS = (7, 8, 9)  # the stub case's seed is 7: replicates 7, 8, 9
# per-packing relative offsets (the same at every micro-property)
SCATTER = {
    7: {"E": -0.02, "sigma_c": 0.01, "sigma_t": 0.00, "nu": 0.03},
    8: {"E": 0.00, "sigma_c": -0.03, "sigma_t": 0.04, "nu": -0.01},
    9: {"E": 0.05, "sigma_c": 0.02, "sigma_t": -0.01, "nu": -0.02},
}


def _sample_sd(xs):
    m = sum(xs) / len(xs)
    return math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1))


def test_ensemble_statistics_by_hand():
    # E: 10, 11, 13 -> mean 34/3, s^2 = (16/9 + 1/9 + 25/9) / 2 = 7/3, SE = sqrt(7/9)
    # strengths: c = 30, 33, 36 (mean 33), t = 3, 3, 4 (mean 10/3); ratio 9.9;
    # z_k = 9.9 (c_k/33 - 3 t_k/10) = 9.9 (10/11 - 9/10, 1 - 9/10, 12/11 - 12/10)
    #     = 0.09, 0.99, -1.08 -> mean 0, s^2 = (0.0081 + 0.9801 + 1.1664) / 2 = 1.0773
    ens = ensemble(
        [
            {"E": 10.0, "sigma_c": 30.0, "sigma_t": 3.0},
            {"E": 11.0, "sigma_c": 33.0, "sigma_t": 3.0},
            {"E": 13.0, "sigma_c": 36.0, "sigma_t": 4.0, "phi": 50.0},
        ]
    )
    assert ens.macro["E"] == pytest.approx(34 / 3, rel=1e-15)
    assert ens.standard_errors["E"] == pytest.approx(math.sqrt(7 / 9), rel=1e-14)
    assert ens.macro["ratio"] == pytest.approx(9.9, rel=1e-14)
    assert ens.standard_errors["ratio"] == pytest.approx(math.sqrt(1.0773 / 3), rel=1e-12)
    assert "phi" not in ens.macro and ens.values["phi"] == [None, None, 50.0]
    assert ens.values["ratio"] == [10.0, 11.0, 9.0]
    one = ensemble([{"E": 0.1 + 0.2, "sigma_c": 3.3, "sigma_t": 0.7}])  # one packing: bit for bit
    assert one.macro == {"E": 0.1 + 0.2, "sigma_c": 3.3, "sigma_t": 0.7, "ratio": 3.3 / 0.7}
    assert set(one.standard_errors.values()) == {None}


def test_verification_statistics_by_hand():
    values = {
        "E": [9.0, 10.0, None, 12.0],
        "sigma_c": [30.0, 36.0, 33.0, None],
        "sigma_t": [3.0, 4.0, 3.0, 3.0],
    }
    targets = {"E": 10.0, "sigma_c": 32.0, "sigma_t": 3.0, "ratio": 10.0, "phi": 50.0}
    st = verification_statistics(values, targets, ("E", "ratio", "phi"))
    assert st["E"]["n"] == 3 and st["E"]["mean"] == pytest.approx(31 / 3)
    assert st["E"]["sd"] == pytest.approx(_sample_sd([9.0, 10.0, 12.0]))
    assert st["E"]["error"] == pytest.approx(31 / 30 - 1)
    # ratio over the packings with both strengths: c 30, 36, 33 / t 3, 4, 3
    assert st["ratio"]["n"] == 3 and st["ratio"]["mean"] == pytest.approx(33 / (10 / 3))
    assert st["ratio"]["sd"] == pytest.approx(_sample_sd([10.0, 9.0, 11.0]))
    assert st["phi"] == {"mean": None, "sd": None, "n": 0, "error": None}


def _hand(rock: SyntheticRock, micro, key: str) -> tuple[float, float]:
    """Mean and standard error of ``key`` over SEEDS at ``micro``, from the offsets."""
    true = rock.macro(micro)[key]
    xs = [true * (1.0 + SCATTER[s].get(key, 0.0)) for s in SEEDS]
    return sum(xs) / 3, _sample_sd(xs) / math.sqrt(3)


@pytest.fixture(scope="module")
def three(tmp_path_factory):
    """A calibration on three packings with known offsets."""
    run = tmp_path_factory.mktemp("three")
    rock = SyntheticRock(scatter=SCATTER)
    result = calibrate(make_case(replicates=3), rock, run, method="secant", tolerance=0.05)
    return result, rock, run


def test_every_evaluation_runs_on_the_same_packings(three):
    result, rock, run = three
    assert result.replicates == SEEDS
    assert set(rock.seeds_seen) == {SEEDS}  # one lab call per evaluation, all packings
    entries = read_record(run / "record.jsonl")
    assert all(e["seeds"] == list(SEEDS) for e in entries)
    summary = json.loads((run / "calibration.json").read_text())
    assert summary["replicates"] == list(SEEDS)
    e = entries[0]
    assert e["key"] == evaluation_key(e["micro"], e["tests"], list(SEEDS))
    per = e["results"]["ucs"]["replicates"]
    assert [p["seed"] for p in per] == list(SEEDS)
    assert [p["key"] for p in per] == [evaluation_key(e["micro"], ("ucs",), s) for s in SEEDS]


def test_record_means_and_standard_errors_against_hand_values(three):
    result, rock, run = three
    from fjcal.config import Micro

    for e in read_record(run / "record.jsonl"):
        micro = Micro.from_dict(e["micro"])
        for key in ("E", "nu", "sigma_c", "sigma_t", "phi"):
            if key not in e["macro"]:
                continue
            mean, se = _hand(rock, micro, key)
            assert e["macro"][key] == pytest.approx(mean, rel=1e-12)
            if key == "phi":  # no offsets: identical packings, zero scatter
                assert e["standard_errors"][key] == pytest.approx(0.0, abs=1e-9)
            else:
                assert e["standard_errors"][key] == pytest.approx(se, rel=1e-9)
            true = rock.macro(micro)[key]
            assert e["values"][key] == pytest.approx(
                [true * (1 + SCATTER[s].get(key, 0.0)) for s in SEEDS], rel=1e-12
            )
            assert e["errors"][key] == pytest.approx(mean / result.targets[key] - 1, rel=1e-9)
    # the accepted result: the error of the mean within tolerance, beside its standard error
    assert result.converged
    final = Micro.from_dict(json.loads((run / "calibration.json").read_text())["micro"])
    for key in ("E", "nu", "sigma_c", "sigma_t", "phi"):
        mean, se = _hand(rock, final, key)
        assert abs(mean / result.targets[key] - 1) <= 0.05
        assert result.standard_errors[key] == pytest.approx(se, rel=1e-9, abs=1e-9)


def test_one_replicate_keeps_the_record_as_it_was(tmp_path):
    """``replicates: 1`` is the calibration it always was: keys with the single seed, one entry
    per test (no ``replicates`` list), unknown standard errors."""
    calibrate(make_case(), SyntheticRock(), tmp_path, method="secant")
    e = read_record(tmp_path / "record.jsonl")[0]
    assert e["key"] == evaluation_key(e["micro"], e["tests"], 7)
    assert "replicates" not in e["results"]["ucs"]
    assert e["results"]["ucs"]["key"] == evaluation_key(e["micro"], ("ucs",), 7)
    assert e["seeds"] == [7] and set(e["standard_errors"].values()) == {None}


def test_standard_error_above_half_the_tolerance_is_named_with_the_fix(tmp_path, caplog):
    """nu scatters by 2.5 % over the three packings (SE 1.45 % of the target > tol/2 = 1 %): the
    log and the report say so and name the fix; E (SE 2.0 %) too, sigma_t's SE 1.5 % too."""
    rock = SyntheticRock(scatter=SCATTER)
    with caplog.at_level(logging.WARNING, logger="fjcal.calibrate"):
        result = calibrate(make_case(replicates=3), rock, tmp_path, method="secant", tolerance=0.02)
    text = caplog.text
    assert "nu: standard error" in text and "exceeds half the tolerance (1.00%)" in text
    assert "use more replicates (calibration.replicates" in text
    assert "a larger resolution (packing.resolution)" in text
    assert text.count("nu: standard error") == 2  # once while running, once at the end
    report = write_report(result, tmp_path / "record.jsonl", tmp_path).read_text()
    assert "**Noise:** nu: standard error" in report
    assert "| Error (%) | SE (%) |" in report
    _, se = _hand(rock, result.micro, "nu")
    assert f"| {100 * se / result.targets['nu']:.2f} |" in report


# ------------------------------------------------------------------------ noise-aware acceptance


def _z(x: float, k: int) -> float:
    digest = hashlib.sha256(f"{k}:{x:.12e}".encode()).digest()
    return random.Random(int.from_bytes(digest[:8], "big")).gauss(0.0, 1.0)


@pytest.mark.parametrize("method", METHODS)
def test_the_solver_does_not_chase_noise(method):
    """A response e(x) = 0.8 ln(x / 1.3) + noise, noise sd 3 % (the standard error of the
    mean), tolerance 1.5 %: told the errors alone (the old acceptance) the solver keeps stepping
    until a lucky evaluation lands within tolerance; told their standard error it stops when the
    next step would change the error by less than one standard error, with flag
    ``noise_limited``, at a point as close to the root as the noise allows."""
    sigma, tol = 0.03, 0.015
    iterations = {False: 0, True: 0}
    flags = {False: [], True: []}
    for k in range(40):
        for aware in (False, True):
            s = make_solver(method, 1.0, direction=1, tol=tol, max_iterations=12)
            while not s.done:
                x = s.ask()
                s.tell(x, 0.8 * math.log(x / 1.3) + sigma * _z(x, k), se=sigma if aware else None)
            r = s.result()
            iterations[aware] += r.iterations
            flags[aware].append(r.flag)
            if aware:
                assert abs(0.8 * math.log(r.root / 1.3)) < tol + 2 * sigma
                if r.flag == "noise_limited":
                    assert "less than the standard error of the mean" in r.message
    assert "noise_limited" not in flags[False]
    assert flags[True].count("noise_limited") >= 10
    assert iterations[True] < 0.75 * iterations[False]


def test_without_noise_the_standard_error_changes_nothing():
    """A small standard error (below tol/2) leaves a smooth search exactly as it was."""
    for method in METHODS:
        runs = []
        for se in (None, 0.004):
            s = make_solver(method, 1.0, direction=1, tol=0.01, max_iterations=20)
            while not s.done:
                x = s.ask()
                s.tell(x, (x / 1.7) ** 0.9 - 1.0, se=se)
            runs.append(s.result())
        assert runs[0].history == runs[1].history and runs[1].converged, method


def test_a_noisy_calibration_stops_with_the_flag_instead_of_chasing(tmp_path, monkeypatch):
    """Four packings whose response jitters by 3 % (SE about 1.5 %) and a 1.5 % tolerance: with
    the standard errors hidden from the solvers (the old acceptance) the bisection chases the
    noise until a pair runs out of iterations; with them it ends the unresolvable pairs with
    flag ``noise_limited`` in far fewer evaluations, and says why."""
    case = make_case(replicates=4, max_iterations=12)
    new = calibrate(
        case, SyntheticRock(noise=0.03), tmp_path / "new", method="bisect", tolerance=0.015
    )
    monkeypatch.setattr(Calibrator, "relative_se", lambda self, ev, key, target=None: None)
    old = calibrate(
        case, SyntheticRock(noise=0.03), tmp_path / "old", method="bisect", tolerance=0.015
    )
    assert old.flag == "maxiter"
    assert not any(p.result.flag == "noise_limited" for p in old.pairs)
    assert new.flag == "noise_limited"
    assert sum(p.result.flag == "noise_limited" for p in new.pairs) >= 3
    assert new.iterations < 0.6 * old.iterations
    assert "cannot resolve the tolerance" in new.message
    assert "use more replicates (calibration.replicates)" in new.message


# ------------------------------------------------------------------------ held-out verification


def test_held_out_verification_on_unseen_packings(tmp_path):
    """Three further packings (seeds 1007-1009, never used by the calibration) at the final
    micro-properties: mean, sd, n and error of every property against the targets, in
    calibration.json and beside Table 4."""
    held = {
        1007: {"E": 0.03, "sigma_c": -0.05},
        1008: {"E": -0.01, "sigma_c": -0.02},
        1009: {"E": 0.04, "sigma_c": -0.08},
    }
    rock = SyntheticRock(scatter={**SCATTER, **held})
    result = calibrate(
        make_case(replicates=3, verify_replicates=3),
        rock,
        tmp_path,
        method="secant",
        tolerance=0.05,
    )
    assert result.converged
    assert rock.seeds_seen[-1] == (1007, 1008, 1009)
    assert all(s == SEEDS for s in rock.seeds_seen[:-1])
    summary = json.loads((tmp_path / "calibration.json").read_text())
    assert summary["verification_run"]["seeds"] == [1007, 1008, 1009]
    assert summary["verification_run"]["failed"] == {}
    truth = rock.macro(result.micro)
    for key in ("E", "sigma_c", "nu", "sigma_t", "phi"):
        xs = [truth[key] * (1 + held[s].get(key, 0.0)) for s in (1007, 1008, 1009)]
        v = summary["verification"][key]
        assert v["n"] == 3
        assert v["mean"] == pytest.approx(sum(xs) / 3, rel=1e-12)
        assert v["error"] == pytest.approx(sum(xs) / 3 / result.targets[key] - 1, rel=1e-9)
        if key in ("E", "sigma_c"):
            assert v["sd"] == pytest.approx(_sample_sd(xs), rel=1e-9)
        else:
            assert v["sd"] == pytest.approx(0.0, abs=1e-6 * truth[key])
    assert summary["verification"]["ratio"]["n"] == 3
    assert summary["errors"] == result.errors  # the calibration's own errors are unchanged
    line = read_record(tmp_path / "verification.jsonl")
    assert len(line) == 1 and line[0]["seeds"] == [1007, 1008, 1009]
    report = write_report(result, tmp_path / "record.jsonl", tmp_path).read_text()
    assert "| Held-out mean | Held-out sd (n) | Held-out error (%) |" in report
    e = summary["verification"]["E"]
    assert (
        f"| {e['mean'] / 1e9:.2f} | {e['sd'] / 1e9:.3f} (3) | {100 * e['error']:+.2f} |" in report
    )
    assert "never used (seeds 1007, 1008, 1009)" in report


def test_a_failed_held_out_packing_is_named_and_left_out(tmp_path):
    rock = SyntheticRock(fail_on="tension", fail_after=0, fail_seed=1008)
    result = calibrate(
        make_case(verify_replicates=3), rock, tmp_path, method="secant", tolerance=0.05
    )
    assert result.converged
    assert result.verification["sigma_t"]["n"] == 2 and result.verification["E"]["n"] == 3
    assert result.verification["ratio"]["n"] == 2
    assert "1008" in result.verification_run["failed"]
    assert "kinetic energy" in result.verification_run["failed"]["1008"]


def test_verification_off_and_skipped(tmp_path):
    off = calibrate(make_case(verify_replicates=0), SyntheticRock(), tmp_path / "off")
    assert off.verification is None and off.verification_run is None
    assert not (tmp_path / "off" / "verification.jsonl").exists()
    # a calibration that did not converge is verified too: its micro-properties are what it
    # reports, and the held-out figures say what they give
    rock = SyntheticRock(a=0.6, c=2.3)
    no_root = calibrate(make_case(verify_replicates=2), rock, tmp_path / "no", method="brent")
    assert no_root.flag == "no_root" and no_root.verification["E"]["n"] == 2
    assert rock.seeds_seen[-1] == (1007, 1008)
    # a failed triaxial at the reported micro-properties: the held-out packings are not tried
    rock = SyntheticRock(fail_on="triaxial")
    failed = calibrate(make_case(verify_replicates=2), rock, tmp_path / "failed")
    assert failed.flag == "failed" and failed.verification is None
    assert failed.failed_tests == ("triaxial",)
    assert failed.verification_run == {
        "seeds": [1007, 1008],
        "skipped": "the triaxial test failed at the calibrated micro-properties (evaluation "
        f"{failed.macro_eval}, flag failed); the held-out packings would fail it too",
    }
    assert all(s == (7,) for s in rock.seeds_seen)


def test_cli_replicates_is_checked_by_the_case_schema(capsys):
    from fjcal.cli import build_parser

    with pytest.raises(SystemExit) as exit_:
        build_parser().parse_args(["calibrate", "c.yaml", "--out", "o", "--replicates", "0"])
    assert exit_.value.code == 2
    assert "calibration.replicates = 0: must be an integer in [1, 1000]" in capsys.readouterr().err
    args = build_parser().parse_args(["calibrate", "c.yaml", "--out", "o", "--replicates", "3"])
    assert args.replicates == 3


# ------------------------------------------------------------------------ levels


def _levels_case(**calibration):
    """The stub case with two levels: R = 10 at 1e-7 and 5 % on one packing, then the case
    itself (R = 20, 1.1e-8, 3 %) on ``replicates`` packings."""
    from dataclasses import replace

    from fjcal.config import Level

    calibration.setdefault("replicates", 2)
    case = make_case(**calibration)
    levels = (Level(10, 1.0e-7, 0.05, replicates=1, sample_every=100), Level(20, 1.1e-8, 0.03))
    return replace(case, calibration=replace(case.calibration, levels=levels))


class ResolutionRock(SyntheticRock):
    """The stub whose strength depends on the resolution of the level's specimen (a coarser
    specimen is 8 % stronger in compression, 4 % stiffer): the levels find different sets."""

    def __init__(self, resolution: int, **kw):
        factor = 1.0 + 0.08 * (20 - resolution) / 10
        super().__init__(c=1.48 * factor, **kw)
        self.stiff = 1.0 + 0.04 * (20 - resolution) / 10

    def macro(self, m):
        d = super().macro(m)
        d["E"] *= self.stiff
        return d


def _factory(made: dict, **kw):
    def lab_for(level_case, level_dir):
        rock = made.setdefault(
            level_dir.name, ResolutionRock(level_case.packing.resolution, scatter=SCATTER, **kw)
        )
        return rock

    return lab_for


def test_levels_chain_each_from_the_previous_result(tmp_path):
    made: dict = {}
    case = _levels_case()
    result = calibrate(case, _factory(made), tmp_path, method="secant")
    coarse, fine = made["level-1"], made["level-2"]
    assert set(coarse.seeds_seen) == {(7,)} and set(fine.seeds_seen) == {(7, 8)}
    one = json.loads((tmp_path / "level-1" / "calibration.json").read_text())
    two = json.loads((tmp_path / "level-2" / "calibration.json").read_text())
    assert one["converged"] and two["converged"] and result.converged
    # level 2 starts from level 1's result (its first kn/ks, E_c, phi_b are level 1's)
    first = read_record(tmp_path / "level-2" / "record.jsonl")
    kr = next(e for e in first if e["pair"] == "kratio")
    assert kr["micro"]["kratio"] == one["micro"]["kratio"]
    assert kr["micro"]["emod"] == one["micro"]["emod"]
    assert first[0]["micro"]["fa"] == one["micro"]["fa"]
    assert two["start"] == one["micro"]
    assert one["micro"] != two["micro"]  # the resolutions give different sets
    # each level's numbers are its own: level 1 on one packing, level 2 on two
    assert one["replicates"] == [7] and two["replicates"] == [7, 8]
    summary = json.loads((tmp_path / "calibration.json").read_text())
    assert summary["micro"] == two["micro"] and summary["errors"] == two["errors"]
    assert summary["iterations"] == one["iterations"] + two["iterations"]
    assert summary["lab_calls"] == one["lab_calls"] + two["lab_calls"]
    assert summary["start"] is None
    assert [lv["dir"] for lv in summary["levels"]] == ["level-1", "level-2"]
    assert [(lv["resolution"], lv["step_strain"], lv["tolerance"]) for lv in summary["levels"]] == [
        (10, 1.0e-7, 0.05),
        (20, 1.1e-8, 0.03),
    ]
    assert summary["levels"][0]["micro"] == one["micro"]
    assert all(e["level"] == 2 for e in first)
    # a cold level-2 calibration alone needs more evaluations than the fine level of the chain
    cold = calibrate(
        make_case(replicates=2),
        ResolutionRock(20, scatter=SCATTER),
        tmp_path / "cold",
        method="secant",
    )
    assert two["iterations"] < cold.iterations
    from fjcal.report import rewrite_report

    text = rewrite_report(tmp_path).read_text()
    assert "## Levels" in text and "| 1 | level-1 | 10 | 1e-07 | 5.00 | 1 |" in text
    assert "| 2 | level-2 | 20 | 1.1e-08 | 3.00 | 2 |" in text


@pytest.fixture(scope="module")
def levels_ref(tmp_path_factory):
    run = tmp_path_factory.mktemp("levels-ref")
    made: dict = {}
    calibrate(_levels_case(verify_replicates=2), _factory(made), run, method="brent")
    calls = {name: len(rock.calls) for name, rock in made.items()}
    return json.loads((run / "calibration.json").read_text()), calls


@pytest.mark.parametrize("where", ["level-1", "level-2", "verification"])
def test_resume_mid_level_and_mid_replicates_gives_the_identical_calibration(
    tmp_path, levels_ref, where
):
    """Killed in the middle of a level (or of the held-out verification) while its packings run,
    then resumed: the same calibration.json (but wall times), no lab call repeated."""
    ref, calls = levels_ref
    run = tmp_path / "run"
    kill_at = {
        "level-1": ("level-1", calls["level-1"] // 2),
        "level-2": ("level-2", calls["level-2"] // 2),
        "verification": ("level-2", calls["level-2"]),
    }[where]
    made: dict = {
        kill_at[0]: ResolutionRock(
            20 if kill_at[0] == "level-2" else 10, scatter=SCATTER, interrupt_on_call=kill_at[1]
        )
    }
    with pytest.raises(KeyboardInterrupt):
        calibrate(_levels_case(verify_replicates=2), _factory(made), run, method="brent")
    assert json.loads((run / "calibration.json").read_text())["flag"] == "running"
    again: dict = {}
    result = calibrate(
        _levels_case(verify_replicates=2), _factory(again), run, method="brent", resume=True
    )
    summary = json.loads((run / "calibration.json").read_text())
    assert comparable(summary) == comparable(ref)
    assert result.lab_calls == ref["lab_calls"]
    # only what the kill lost is run again: the sequence's calls of this run, and the
    # verification's one call
    assert sum(len(r.calls) for r in again.values()) == summary["lab_calls_this_run"] + 1
    if where in ("level-2", "verification"):
        assert "level-1" not in again  # a finished level is read back, its lab never made
    if where == "verification":
        assert summary["lab_calls_this_run"] == 0


class _NoNu(SyntheticRock):
    """The stub with every Poisson's ratio dropped as impossible (the UCS stands on E and
    sigma_c, as fjcal.lab's UCSResult does)."""

    def run(self, micro, tests, seeds=(7,)):
        out = super().run(micro, tests, seeds)
        if "ucs" in out:
            out["ucs"] = [replace(r, nu=math.nan) for r in out["ucs"]]
        return out


def test_a_dropped_nu_does_not_skip_the_held_out_packings(tmp_path):
    """nu dropped at the reported micro-properties (its test stood): the held-out packings are
    still run (they may measure it) and every other property is verified; a failed test, by
    contrast, skips them (test_verification_off_and_skipped)."""
    rock = _NoNu()
    result = calibrate(make_case(verify_replicates=2), rock, tmp_path, method="secant")
    assert result.flag == "failed" and "nu" in result.message
    assert result.failed_tests == ()  # the UCS stood, without its nu
    assert rock.seeds_seen[-1] == (1007, 1008)
    assert result.verification["nu"]["n"] == 0 and result.verification["nu"]["mean"] is None
    assert result.verification["E"]["n"] == 2 and result.verification["sigma_t"]["n"] == 2
