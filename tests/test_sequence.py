"""Tests of the calibration sequence, record/resume and report against a synthetic rock.

The stub lab is an analytic "rock" (no LAMMPS) whose macro-properties are smooth functions of
the micro-properties with cross-coupling of the kind seen in bonded-particle models::

    r       = coh / ten                                   (bond cohesion / tensile strength)
    E       = emod * 1.3 / (1 + 0.13 kratio) * (1 - 0.04 exp(-ten / 2 MPa))
    nu      = 0.30 (kratio - 0.6) / (kratio + 0.9) * (1 + 0.1 (fa - 45) / 45)  (saturates at 0.3)
    sigma_t = ten * 0.75 r / (r + 0.4)                    (cohesion caps the tensile strength)
    sigma_c = C coh^a ten^(1-a) (1 + tan fa) + 1 MPa      (a = 0.8, C = 1.48; friction floor)
    phi     = 22 + 45 (1 - exp(-fa / 40)) + 3 ln r        (deg)
    sigma_ci = 0.46 sigma_c, sigma_cd = 0.83 sigma_c      (Tsang et al. 2023, Sect. 5.2)

With the Rewan targets (Table 4) it has a solution near the paper's Table 5. With a = 0.6,
C = 2.3 the ratio sigma_c/|sigma_t| at sigma_b = 1 MPa has a minimum (11.2) above the target
(10.8): the sequence must stop on the first pair with a clear message.

Oracles: the stub's own analytic macro-properties at the returned micro-properties (the result's
numbers are not trusted), the paper's Table 4/5 values (for the report tables), the rules of the
sequence (Fig. 8, Eq 6, R = 1 starts), and the record itself for the resume call counts.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import replace
from pathlib import Path

import pytest
from stub_lab import TARGETS, TOL, StubResult, SyntheticRock, T, make_case, true_errors

from fjcal.calibrate import (
    INNER_ORDER,
    METHODS,
    PAIRS,
    CalibrationResult,
    RecordError,
    calibrate,
    evaluation_key,
    read_record,
)
from fjcal.config import CalibrationSettings, Micro, load_micro
from fjcal.report import rewrite_report, table4, table5, write_report


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, tuple[CalibrationResult, SyntheticRock, Path]]:
    """One full calibration per method (shared by several tests)."""
    out = {}
    for method in METHODS:
        rock = SyntheticRock()
        d = tmp_path_factory.mktemp(method)
        out[method] = (calibrate(make_case(), rock, d, method=method), rock, d)
    return out


# ------------------------------------------------------------------------ convergence


@pytest.mark.parametrize("method", METHODS)
def test_sequence_converges_all_targets(runs, method):
    result, rock, _ = runs[method]
    assert result.converged and result.flag == "converged", result.message
    errors = true_errors(rock, result.micro)  # independent of the result's own numbers
    assert all(abs(e) <= TOL for e in errors.values()), errors
    for key, e in result.errors.items():
        assert e == pytest.approx(errors[key], rel=1e-9, abs=1e-12)
    # fixed micro-properties: fric = tan(phi_j), strength_cov from the case
    assert result.micro.fric == pytest.approx(math.tan(math.radians(TARGETS.phi_j)))
    assert result.micro.strength_cov == 0.0
    assert result.method == method and result.tolerance == TOL and result.seed == 7


def test_interpolating_methods_need_fewer_evaluations_than_bisection(runs):
    bisect = runs["bisect"][0].iterations
    for method in ("secant", "brent", "illinois"):
        assert runs[method][0].iterations < bisect


# ------------------------------------------------------------------------ the paper's sequence


def _pair_order(entries: list[dict]) -> list[tuple[int, str, str]]:
    order: list[tuple[int, str, str]] = []
    for e in entries:
        item = (e["pass"], e["stage"], e["pair"])
        if not order or order[-1] != item:
            order.append(item)
    return order


@pytest.mark.parametrize("method", ["bisect", "brent"])
def test_recorded_pair_order_is_the_papers(runs, method):
    result, _, d = runs[method]
    entries = read_record(d / "record.jsonl")
    assert len(entries) == result.iterations
    order = _pair_order(entries)
    passes = max(p for p, stage, _ in order if stage == "inner")
    expected = []
    for k in range(1, passes + 1):
        expected += [(k, "inner", name) for name in INNER_ORDER] + [(k, "outer", "fa")]
    assert order[: len(expected)] == expected
    tail = order[len(expected) :]
    assert tail in (
        [],
        [(passes, "final", "coh")],
        [(passes, "final", "coh"), (passes, "verify", "verify")],
    )
    assert [e["eval"] for e in entries] == list(range(len(entries)))


def test_pair_micro_properties_follow_the_rules(runs):
    _, _, d = runs["bisect"]
    entries = read_record(d / "record.jsonl")
    first = {}
    for e in entries:
        first.setdefault((e["pass"], e["stage"], e["pair"]), e)
    # iteration 1 of the first pass: micro = 1.0 x target, except kn/ks = 1
    m = first[(1, "inner", "ratio")]["micro"]
    assert m["coh"] / m["ten"] == pytest.approx(T["ratio"])
    assert first[(1, "inner", "kratio")]["micro"]["kratio"] == pytest.approx(1.0)
    assert first[(1, "inner", "emod")]["micro"]["emod"] == pytest.approx(T["E"])
    assert first[(1, "inner", "ten")]["micro"]["ten"] == pytest.approx(T["sigma_t"])
    assert first[(1, "inner", "coh")]["micro"]["coh"] == pytest.approx(T["sigma_c"])
    assert first[(1, "inner", "ratio")]["micro"]["fa"] == pytest.approx(T["phi"])
    initial_ten = CalibrationSettings().initial_ten
    for e in entries:
        mi = e["micro"]
        assert mi["fric"] == pytest.approx(math.tan(math.radians(27.8)))
        if e["pair"] == "ratio":  # c_b/sigma_b pair at the low sigma_b
            assert mi["ten"] == initial_ten
    # sigma_b pair keeps c_b proportional; c_b pair keeps sigma_b fixed
    for k in {e["pass"] for e in entries}:
        ratio_entries = [e for e in entries if e["pass"] == k and e["pair"] == "ratio"]
        calibrated = ratio_entries[-1]["micro"]["coh"] / ratio_entries[-1]["micro"]["ten"]
        for e in entries:
            if e["pass"] == k and e["pair"] == "ten":
                assert e["micro"]["coh"] / e["micro"]["ten"] == pytest.approx(calibrated)
        tens = {e["micro"]["ten"] for e in entries if e["pass"] == k and e["pair"] == "coh"}
        assert len(tens) == 1


def test_second_iteration_is_eq6(runs):
    _, _, d = runs["illinois"]
    entries = read_record(d / "record.jsonl")
    by_pair: dict[tuple, list[dict]] = {}
    for e in entries:
        if e["stage"] == "inner":
            by_pair.setdefault((e["pass"], e["pair"]), []).append(e)
    checked = 0
    for its in by_pair.values():
        if len(its) >= 2:
            r1, r2 = its[0], its[1]
            # R2 = R1 T / M1
            assert r2["R"] == pytest.approx(r1["R"] * r1["target"] / r1["macro_value"], rel=1e-12)
            checked += 1
    assert checked >= 5


def test_pair_within_tolerance_in_a_later_pass_costs_one_evaluation(runs):
    result, _, _ = runs["secant"]
    later = [p for p in result.pairs if p.pass_index >= 2 and p.stage == "inner"]
    assert later
    one = 0
    for p in later:
        first_error = p.result.history[0][1]
        if abs(first_error) <= TOL:
            assert p.result.iterations == 1
            one += 1
        else:
            assert p.result.iterations >= 2
    assert one >= 1


# ------------------------------------------------------------------------ failures


def test_ratio_minimum_above_target_stops_with_clear_message(tmp_path):
    rock = SyntheticRock(a=0.6, c=2.3)
    result = calibrate(make_case(), rock, tmp_path, method="brent")
    assert not result.converged and result.flag == "no_root"
    assert "c_b/sigma_b <-> sigma_c/|sigma_t|" in result.message
    assert "reduce N_r or g_i/D_avg (B_CN)" in result.message
    entries = read_record(tmp_path / "record.jsonl")
    # in passes before the last the sequence goes on with the best ratio (the next phi_b may
    # make the target reachable); the last pass stops at the ratio pair
    final = max(e["pass"] for e in entries)
    last = [e for e in entries if e["pass"] == final and e["pair"] == "ratio"]
    assert last
    lowest = min(e["macro"]["ratio"] for e in last)
    assert lowest > T["ratio"]
    assert (
        f"minimum sigma_c/|sigma_t| ({lowest:.4g}) is above the target ({T['ratio']:.4g})"
        in result.message
    )
    assert (tmp_path / "calibration.json").is_file()
    summary = json.loads((tmp_path / "calibration.json").read_text())
    assert summary["converged"] is False and summary["flag"] == "no_root"


def test_unreachable_nu_names_kratio_saturation(tmp_path):
    # the stub's nu < 0.30 (1 + 0.1 (fa-45)/45) <= ~0.32: a target of 0.36 is out of reach
    case = replace(make_case(), targets=replace(TARGETS, nu=0.36))
    result = calibrate(case, SyntheticRock(), tmp_path, method="secant")
    assert result.flag == "no_root"
    assert "kn/ks <-> nu" in result.message and "nu saturates" in result.message


def test_failed_lab_run_stops_with_reason(tmp_path):
    rock = SyntheticRock(fail_on="tension", fail_after=4)
    result = calibrate(make_case(), rock, tmp_path, method="bisect")
    assert result.flag == "failed" and not result.converged
    assert "unstable: kinetic energy blew up" in result.message
    entries = read_record(tmp_path / "record.jsonl")
    # the failed evaluation is recorded; the closing evaluation of all targets at the reported
    # micro-properties (the failed pair's best point) follows it
    assert entries[-2]["success"] is False
    assert entries[-1]["stage"] == "verify" and entries[-1]["micro"] == result.micro.to_dict()


def test_lab_exception_is_a_failed_evaluation(tmp_path):
    result = calibrate(make_case(), SyntheticRock(raise_on_call=3), tmp_path, method="secant")
    assert result.flag == "failed" and "MPI rank 3 died" in result.message


def test_drift_beyond_tolerance_is_reported(tmp_path):
    # at 1 % the stub's coupling (c_b changes |sigma_t| through c_b/sigma_b after the sigma_b
    # pair) leaves some targets out of tolerance: not converged, and the message names exactly
    # the properties whose (independently computed) error exceeds the tolerance
    rock = SyntheticRock()
    result = calibrate(
        make_case(max_iterations=20), rock, tmp_path, method="secant", tolerance=0.01
    )
    errors = true_errors(rock, result.micro)
    bad = sorted(k for k, e in errors.items() if abs(e) > 0.01)
    assert bad, errors
    assert not result.converged and result.flag == "out_of_tolerance"
    for key in ("E", "nu", "sigma_t", "sigma_c", "ratio", "phi"):
        assert (f"{key} {errors[key]:+.2%}" in result.message) == (key in bad)


def test_non_root_rank_writes_nothing(runs, tmp_path):
    ref = runs["secant"][0]
    out = tmp_path / "rank1"
    result = calibrate(make_case(), SyntheticRock(), out, method="secant", is_root=False)
    assert result.micro == ref.micro and result.iterations == ref.iterations
    assert not out.exists() or not any(out.iterdir())


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="method"):
        calibrate(make_case(), SyntheticRock(), tmp_path / "a", method="newton")
    with pytest.raises(ValueError, match="tolerance"):
        calibrate(make_case(), SyntheticRock(), tmp_path / "b", tolerance=0.7)


# ------------------------------------------------------------------------ record and resume


def test_record_files_and_summary(runs):
    result, _, d = runs["brent"]
    lines = (d / "record.jsonl").read_text().splitlines()
    csv_lines = (d / "record.csv").read_text().splitlines()
    assert len(csv_lines) == len(lines) + 1 == result.iterations + 1
    entry = json.loads(lines[0])
    for key in (
        "pass",
        "pair",
        "iteration",
        "micro",
        "macro",
        "errors",
        "run_dir",
        "wall_time",
        "timestamp",
    ):
        assert key in entry
    summary = json.loads((d / "calibration.json").read_text())
    for key in (
        "converged",
        "errors",
        "iterations",
        "wall_time",
        "method",
        "tolerance",
        "micro",
        "macro",
        "targets",
        "seed",
        "flag",
        "message",
    ):
        assert key in summary
    assert set(summary["errors"]) == {"E", "nu", "sigma_t", "sigma_c", "ratio", "phi"}
    assert summary["converged"] is True and summary["iterations"] == result.iterations
    assert load_micro(d / "micro.yaml") == result.micro
    # each evaluation's wall time is the stub's, 0 for cache hits; the total is their sum
    assert summary["wall_time"] == pytest.approx(sum(json.loads(x)["wall_time"] for x in lines))


def test_existing_record_needs_resume(runs):
    _, _, d = runs["bisect"]
    with pytest.raises(RecordError, match="resume"):
        calibrate(make_case(), SyntheticRock(), d, method="bisect")


def test_evaluation_key_is_stable():
    values = {"emod": 1.0e10, "kratio": 2.84, "ten": 4.47e6}
    k = evaluation_key(values, ("ucs", "tension"), 7)
    assert k == evaluation_key(dict(reversed(list(values.items()))), ("tension", "ucs"), 7)
    assert k == evaluation_key({**values, "emod": 1.0e10 * (1 + 1e-14)}, ("ucs", "tension"), 7)
    assert k != evaluation_key({**values, "emod": 1.0e10 * (1 + 1e-9)}, ("ucs", "tension"), 7)
    assert k != evaluation_key(values, ("ucs",), 7)
    assert k != evaluation_key(values, ("ucs", "tension"), 8)


@pytest.mark.parametrize("method", ["bisect", "brent"])
def test_resume_after_truncation_reproduces_the_result(runs, tmp_path, caplog, method):
    ref, _, d = runs[method]
    lines = (d / "record.jsonl").read_text().splitlines(keepends=True)
    entries = [json.loads(x) for x in lines]
    n = len(lines)
    for cut, corrupt in ((0, False), (5, True), (n // 2, False), (n - 1, True), (n, False)):
        run = tmp_path / f"cut{cut}"
        run.mkdir()
        text = "".join(lines[:cut])
        if corrupt:  # killed in the middle of writing line `cut`
            text += lines[cut][: len(lines[cut]) // 2]
        (run / "record.jsonl").write_text(text)
        rock = SyntheticRock()
        with caplog.at_level(logging.WARNING, logger="fjcal.calibrate"):
            caplog.clear()
            res = calibrate(make_case(), rock, run, method=method, resume=True)
        assert res.micro == ref.micro
        assert res.iterations == ref.iterations and res.flag == ref.flag
        assert res.errors == ref.errors
        replayed = sum(e["wall_time"] for e in entries[:cut])  # recorded times are reused
        assert res.wall_time >= replayed
        # the lab is called only for the evaluations after the cut that called it originally;
        # lab_calls counts those of the killed run too
        expected_calls = sum(1 for e in entries[cut:] if not e["cached"])
        assert len(rock.calls) == res.lab_calls_this_run == expected_calls
        assert res.lab_calls == ref.lab_calls
        if corrupt:
            assert any("truncated last line" in r.getMessage() for r in caplog.records)
        resumed = read_record(run / "record.jsonl")
        assert [e["key"] for e in resumed] == [e["key"] for e in entries]
        assert len((run / "record.csv").read_text().splitlines()) == n + 1


def test_progress_callback_and_logging(tmp_path, caplog):
    seen = []
    with caplog.at_level(logging.INFO, logger="fjcal.calibrate"):
        result = calibrate(
            make_case(), SyntheticRock(), tmp_path, method="secant", progress=seen.append
        )
    assert len(seen) == result.iterations
    assert [p.evaluations for p in seen] == list(range(1, result.iterations + 1))
    assert seen[0].pair == "ratio" and seen[0].iteration == 1
    assert seen[0].error == pytest.approx(seen[0].macro_value / seen[0].target - 1)
    text = caplog.text
    assert "pass 1 inner kratio it 1" in text and "remaining" in text


# ------------------------------------------------------------------------ report


def test_report_tables_match_the_paper():
    # paper Tables 4 and 5 (Rewan): errors and R recomputed from the published values
    macro = {
        "nu": 0.193,
        "E": 9.69e9,
        "sigma_t": 2.94e6,
        "sigma_c": 32.47e6,
        "ratio": 11.01,
        "phi": 56.01,
    }
    targets = {**T, "phi_j": 27.8}
    summary = {
        "targets": targets,
        "macro": macro,
        "errors": {k: macro[k] / targets[k] - 1 for k in macro},
        "micro": Micro().to_dict(),  # the defaults are the paper's Table 5
    }
    t4 = table4(summary)
    for text in (
        "+1.58",
        "-0.10",
        "-2.00",
        "+0.22",
        "+1.94",
        "+2.39",
        "| 9.70 | 9.69 |",
        "| 32.40 | 32.47 |",
    ):
        assert text in t4, text
    t5 = table5(summary)
    for text in (
        "| 2.84 | 14.95 |",
        "| 10.20 | 1.05 |",
        "| 4.47 | 1.49 |",
        "| 14.28 | 0.44 |",
        "| 3.19 | 0.30 |",
        "| 42.97 | 0.79 |",
        "27.80 (mu = 0.53) | 1.00 |",
    ):
        assert text in t5, text


def test_report_written_with_tables_plot_and_damage(runs, tmp_path):
    result, rock, d = runs["bisect"]
    m = rock.macro(result.micro)
    ucs = StubResult(
        "ucs", sigma_c=m["sigma_c"], sigma_ci=0.46 * m["sigma_c"], sigma_cd=0.83 * m["sigma_c"]
    )
    path = write_report(result, d / "record.jsonl", tmp_path, ucs_result=ucs)
    text = path.read_text()
    assert path.name == "report.md"
    assert "Table 4" in text and "Table 5" in text
    assert "| Laboratory property | Target value | Calibrated value | Error (%) |" in text
    assert "| Micro-property | Calibrated value | Micro-macro ratio, R |" in text
    assert "| Crack initiation, sigma_ci | " in text and "| 0.46 |" in text and "| 0.83 |" in text
    png = tmp_path / "calibration-record.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "calibration-record.png" in text
    # rebuilt from the run directory's files alone
    again = rewrite_report(d)
    assert "Table 5" in again.read_text() and (d / "calibration-record.png").is_file()


# ------------------------------------------------------------------------ warm start


def test_warm_start_from_a_calibration_costs_fewer_evaluations(runs, tmp_path):
    """Starting from a converged set, every first-pass pair starts at that set's R (within
    tolerance: one evaluation each) and phi_b at its phi_b; a perturbed start still converges
    to within tolerance of the stub's true macro-properties."""
    cold, _, _ = runs["secant"]
    rock = SyntheticRock()
    warm = calibrate(make_case(), rock, tmp_path / "warm", method="secant", start=cold.micro)
    assert warm.converged
    assert warm.start == cold.micro
    assert warm.iterations < cold.iterations
    first = rock.calls[0][0]
    assert first.coh / first.ten == pytest.approx(cold.micro.coh / cold.micro.ten, rel=1e-12)
    assert first.ten == make_case().calibration.initial_ten  # ratio pair at the low sigma_b
    assert first.fa == pytest.approx(cold.micro.fa, rel=1e-12)
    entries = read_record(tmp_path / "warm" / "record.jsonl")
    kr = next(e for e in entries if e["pair"] == "kratio")  # first iteration: the start's values
    assert kr["micro"]["kratio"] == pytest.approx(cold.micro.kratio, rel=1e-12)
    assert kr["micro"]["ten"] == pytest.approx(cold.micro.ten, rel=1e-12)
    summary = json.loads((tmp_path / "warm" / "calibration.json").read_text())
    assert summary["start"]["emod"] == cold.micro.emod
    text = write_report(warm, tmp_path / "warm" / "record.jsonl", tmp_path / "warm").read_text()
    assert f"Warm start (`--start`): E_c {cold.micro.emod / 1e9:.3g} GPa" in text

    off = replace(
        cold.micro,
        emod=1.3 * cold.micro.emod,
        ten=0.8 * cold.micro.ten,
        coh=0.9 * cold.micro.coh,
        fa=cold.micro.fa - 6.0,
    )
    rock2 = SyntheticRock()
    res = calibrate(make_case(), rock2, tmp_path / "off", method="bisect", start=off)
    assert res.converged
    assert all(abs(e) <= TOL for e in true_errors(rock2, res.micro).values())


def test_without_start_the_first_iteration_is_the_papers(runs):
    _, rock, _ = runs["bisect"]
    first = rock.calls[0][0]
    assert first.coh / first.ten == pytest.approx(T["ratio"], rel=1e-12)  # R = 1
    assert first.fa == pytest.approx(T["phi"], rel=1e-12)
    assert rock.calls[1][0].kratio == 1.0


def test_cli_keeps_the_warm_start_for_resume(tmp_path):
    """``--start`` is copied to RUN/start.yaml; ``--resume`` without it continues from the same
    start, a different one is refused by name, and an existing run is not overwritten."""
    from fjcal.cli import _warm_start
    from fjcal.config import CaseError, dump_micro

    m = Micro().replace(emod=12.5e9, fa=40.0)
    src = dump_micro(m, tmp_path / "quick.yaml")
    run = tmp_path / "run"
    assert _warm_start(src, run, resume=False, write=True) == m
    assert load_micro(run / "start.yaml") == m
    assert _warm_start(None, run, resume=True, write=True) == m
    assert _warm_start(src, run, resume=True, write=True) == m
    other = dump_micro(m.replace(fa=41.0), tmp_path / "other.yaml")
    with pytest.raises(CaseError, match=r"--start .*differs from the warm start"):
        _warm_start(other, run, resume=True, write=True)
    (run / "record.jsonl").write_text("")  # an existing run without --resume: left alone
    assert _warm_start(other, run, resume=False, write=True).fa == 41.0
    assert load_micro(run / "start.yaml") == m
    assert _warm_start(None, tmp_path / "cold", resume=False, write=True) is None
    assert not (tmp_path / "cold").exists()


def test_every_pair_searches_in_its_known_direction(runs):
    """Every macro-property of Table 2 rises with its micro-property: the sequence gives the
    solvers that direction instead of letting them learn it (no "learned"/"revised" notes)."""
    assert {spec.direction for spec in PAIRS.values()} == {1}
    for result, _, _ in runs.values():
        for p in result.pairs:
            assert not any("learned" in n or "revised" in n for n in p.result.notes), p


def test_a_noisy_flat_response_does_not_turn_the_search_around():
    """The cold Rewan run at R = 20: phi_b 54.7 -> phi +6.20 %, phi_b 51.5 -> phi +6.52 % (weak
    response, noise larger than the change). Learning the direction from these two points says
    "decreasing" and steps phi_b up; with the known direction the search goes down."""
    from fjcal.calibrate.solvers import make_solver

    for method in METHODS:
        learned = make_solver(method, 1.0, tol=TOL, upper=89.9 / 54.7, direction="learn")
        known = make_solver(method, 1.0, tol=TOL, upper=89.9 / 54.7, direction=1)
        for s in (learned, known):
            assert s.ask() == 1.0
            s.tell(1.0, 0.0620)
            x2 = s.ask()
            assert x2 < 1.0
            s.tell(x2, 0.0652)
        assert learned.ask() > 1.0, method  # the old behaviour this guards against
        assert known.ask() < x2, method


def test_provisional_summary_is_the_result_mapping(tmp_path):
    """While running, calibration.json holds the same keys in the same order as the final one,
    without ``start`` and ``pairs``, with flag "running" and the evaluations so far."""
    seen = []

    def peek(p):
        seen.append((p.evaluations, json.loads((tmp_path / "calibration.json").read_text())))

    result = calibrate(make_case(), SyntheticRock(), tmp_path, method="brent", progress=peek)
    final = json.loads((tmp_path / "calibration.json").read_text())
    assert list(final)[-2:] == ["start", "pairs"]
    for evaluations, summary in seen:
        assert list(summary) == list(final)[:-2]
        assert summary["flag"] == "running" and summary["converged"] is False
        assert summary["iterations"] == evaluations
        assert summary["message"].startswith("running: ")
    assert result.converged  # the last provisional summary was written at the final set
    assert seen[-1][1]["micro"] == result.micro.to_dict()


def test_calibration_report_from_the_python_api(runs, tmp_path):
    """write_calibration_report runs the UCS at the calibrated micro-properties through the
    calibration's lab and writes the report with its damage section; a lab that fails there
    still gets its report (without that UCS), and a non-root rank takes part but writes nothing."""
    import shutil

    from fjcal.report import write_calibration_report

    result, _, d = runs["bisect"]
    run = tmp_path / "run"
    shutil.copytree(d, run)
    rock = SyntheticRock()
    path = write_calibration_report(result, rock, run)
    assert rock.calls == [(result.micro, ("ucs",))]
    text = path.read_text()
    assert path == run / "report.md" and "Table 5" in text
    assert "From the UCS test at the calibrated micro-properties" in text
    sc = rock.macro(result.micro)["sigma_c"]
    assert f"| Crack initiation, sigma_ci | {0.46 * sc / 1e6:.2f} | 0.46 |" in text
    assert not (run / "damage.png").exists()  # the stub keeps no run outputs to plot

    failing = SyntheticRock(raise_on_call=1)
    text = write_calibration_report(result, failing, run).read_text()
    assert "From the last UCS test of the calibration" in text

    other = tmp_path / "rank1"
    shutil.copytree(d, other)
    (other / "report.md").unlink(missing_ok=True)
    rank1 = SyntheticRock()
    assert write_calibration_report(result, rank1, other, is_root=False) is None
    assert len(rank1.calls) == 1 and not (other / "report.md").exists()


def test_cli_tolerance_is_checked_by_the_case_schema(capsys):
    from fjcal.cli import build_parser

    for bad in ("0.7", "0", "nan"):
        with pytest.raises(SystemExit) as exit_:
            build_parser().parse_args(["calibrate", "case.yaml", "--out", "o", "--tolerance", bad])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert "calibration.tolerance" in err and "(0, 0.5)" in err, err
    args = build_parser().parse_args(["calibrate", "c.yaml", "--out", "o", "--tolerance", "0.05"])
    assert args.tolerance == 0.05
