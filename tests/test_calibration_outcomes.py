"""What a calibration reports when it stops, and what a resume does (issue 9, findings 1 and 5).

On the analytic stub lab (:mod:`stub_lab`). Oracles: the stub's own macro-properties at the
reported micro-properties (computed here, not read from the result), the record file itself,
and the stub's call list (what went to the lab).
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import replace
from pathlib import Path

import pytest
from stub_lab import TARGETS, SyntheticRock, make_case

from fjcal.calibrate import calibrate, read_record
from fjcal.config import load_micro
from fjcal.report import write_report

_SHOWN = ("E", "nu", "sigma_t", "sigma_c", "phi")


def _files(run: Path) -> dict[str, bytes]:
    return {str(p.relative_to(run)): p.read_bytes() for p in sorted(run.rglob("*")) if p.is_file()}


def _assert_one_evaluation_at_the_micro(rock: SyntheticRock, run: Path, absent=()) -> dict:
    """calibration.json shows the macro-properties of one evaluation at its micro-properties:
    the stub's values there, and the record line it names has those micro-properties."""
    summary = json.loads((run / "calibration.json").read_text())
    micro = load_micro(run / "micro.yaml")
    assert micro.to_dict() == summary["micro"]
    truth = rock.macro(micro)
    for key in _SHOWN:
        if key in absent:
            assert key not in summary["macro"] and key not in summary["errors"]
            continue
        assert summary["macro"][key] == pytest.approx(truth[key], rel=1e-12), key
        assert summary["errors"][key] == pytest.approx(
            truth[key] / summary["targets"][key] - 1.0, rel=1e-9, abs=1e-12
        )
    line = read_record(run / "record.jsonl")[summary["macro_eval"]]
    assert line["micro"] == summary["micro"]
    assert line["macro"] == summary["macro"]
    return summary


# ------------------------------------------------------------------------ finding 5


def test_failed_triaxial_in_a_non_final_pass_never_becomes_a_nan_micro_property(tmp_path):
    """The triaxial test fails at the outer evaluation of pass 1 while an inner pair of that pass
    did not converge (soft): the sequence used to start pass 2 with phi_b = nan and end in
    ``bad input: micro.fa = nan``. It stops with flag ``failed`` and a full summary."""
    rock = SyntheticRock(fail_on="triaxial")
    result = calibrate(make_case(max_iterations=5), rock, tmp_path, method="bisect")
    assert result.flag == "failed" and not result.converged
    assert "triaxial" in result.message and "kinetic energy blew up" in result.message
    assert all(math.isfinite(v) for v in result.micro.to_dict().values())
    # the UCS and tension of the failed outer evaluation belong to the reported set; phi has none
    summary = _assert_one_evaluation_at_the_micro(rock, tmp_path, absent=("phi",))
    assert summary["flag"] == "failed" and summary["failed_tests"] == ["triaxial"]
    report = write_report(result, tmp_path / "record.jsonl", tmp_path).read_text()
    assert (
        "NOT converged" in report
        and "| Internal friction angle, phi (deg) | 54.70 | N/A |" in report
    )
    assert "The triaxial test failed in that evaluation" in report


def test_a_failed_inner_pair_reports_the_state_before_it(tmp_path):
    """The tension test fails from the 5th lab call on (iteration 5 of pair (a)): the reported
    micro-properties are the pair's best point (never the failed trial's), and every number
    shown is from one evaluation at them (its UCS and tension from the cache)."""
    rock = SyntheticRock(fail_on="tension", fail_after=4)
    result = calibrate(make_case(), rock, tmp_path, method="bisect")
    assert result.flag == "failed"
    assert result.micro in [micro for micro, _ in rock.calls[:4]]
    _assert_one_evaluation_at_the_micro(rock, tmp_path)


# ------------------------------------------------------------------------ finding 1


@pytest.mark.parametrize(
    ("case", "rock", "method"),
    [
        (replace(make_case(), targets=replace(TARGETS, nu=0.36)), SyntheticRock(), "secant"),
        (make_case(), SyntheticRock(a=0.6, c=2.3), "brent"),
        (make_case(max_iterations=3, outer_iterations=1), SyntheticRock(), "bisect"),
    ],
    ids=["no_root-kratio", "no_root-ratio", "maxiter"],
)
def test_an_early_stop_reports_one_evaluation_at_its_micro_properties(tmp_path, case, rock, method):
    """A calibration that stops early (no_root, maxiter) used to pair its best micro-properties
    with the latest result of each test (kn/ks 1.0 shown with the nu of another kn/ks). The
    summary now comes from one evaluation of all targets at the reported micro-properties (run
    after the stop when none was made there), and names it (``macro_eval``)."""
    result = calibrate(case, rock, tmp_path, method=method)
    assert not result.converged and result.flag in ("no_root", "maxiter")
    summary = _assert_one_evaluation_at_the_micro(rock, tmp_path)
    last = read_record(tmp_path / "record.jsonl")[-1]
    assert last["stage"] == "verify" and set(last["tests"]) == {"ucs", "tension", "triaxial"}
    assert summary["macro_eval"] == last["eval"]


def test_a_converged_calibration_adds_no_evaluation(tmp_path):
    """A converged calibration already ends on an evaluation of all targets at its
    micro-properties: no extra evaluation is made, and the summary names that one."""
    rock = SyntheticRock()
    result = calibrate(make_case(), rock, tmp_path, method="secant")
    assert result.converged
    entries = read_record(tmp_path / "record.jsonl")
    assert len(entries) == result.iterations
    summary = _assert_one_evaluation_at_the_micro(rock, tmp_path)
    assert summary["macro_eval"] == len(entries) - 1


def test_the_provisional_summary_shows_one_evaluation(tmp_path):
    """While running, calibration.json shows the micro-properties and the macro-properties of
    the evaluation just made (not a mixture of the latest value of every test)."""
    seen = []

    def peek(_):
        seen.append(json.loads((tmp_path / "calibration.json").read_text()))

    rock = SyntheticRock()
    calibrate(make_case(), rock, tmp_path, method="brent", progress=peek)
    entries = read_record(tmp_path / "record.jsonl")
    for summary, entry in zip(seen, entries, strict=False):
        assert summary["micro"] == entry["micro"]
        assert summary["macro"] == entry["macro"]
        assert summary["macro_eval"] == entry["eval"]


# ------------------------------------------------------------------------ resume


@pytest.mark.parametrize(
    ("rock", "kwargs"),
    [(SyntheticRock, {}), (lambda: SyntheticRock(fail_on="tension", fail_after=4), {})],
    ids=["converged", "failed"],
)
def test_resume_of_a_finished_calibration_does_nothing_but_say_so(tmp_path, caplog, rock, kwargs):
    """``--resume`` of a finished calibration (converged, or stopped by a failed evaluation) runs
    nothing, appends no record line and rewrites no file; it returns the finished result."""
    first = calibrate(make_case(), rock(), tmp_path, method="bisect")
    before = _files(tmp_path)
    again = rock()
    with caplog.at_level(logging.INFO, logger="fjcal.calibrate"):
        res = calibrate(make_case(), again, tmp_path, method="bisect", resume=True)
    assert again.calls == []
    assert _files(tmp_path) == before
    assert "already finished" in caplog.text and "nothing to do" in caplog.text
    assert res.already_finished
    assert res.to_dict() == first.to_dict()


def test_lab_calls_count_every_run(tmp_path):
    """``lab_calls`` counts the lab calls of the whole calibration, resumed runs included;
    ``lab_calls_this_run`` those of the process that returned the result."""
    ref_dir = tmp_path / "ref"
    ref = calibrate(make_case(), SyntheticRock(), ref_dir, method="brent")
    lines = (ref_dir / "record.jsonl").read_text().splitlines(keepends=True)
    assert (
        ref.lab_calls
        == ref.lab_calls_this_run
        == sum(1 for x in lines if not json.loads(x)["cached"])
    )
    cut = len(lines) // 2
    run = tmp_path / "cut"
    run.mkdir()
    (run / "record.jsonl").write_text("".join(lines[:cut]))
    rock = SyntheticRock()
    res = calibrate(make_case(), rock, run, method="brent", resume=True)
    assert res.lab_calls == ref.lab_calls
    assert res.lab_calls_this_run == len(rock.calls) < ref.lab_calls
    summary = json.loads((run / "calibration.json").read_text())
    assert summary["lab_calls"] == ref.lab_calls
    assert summary["lab_calls_this_run"] == len(rock.calls)


# ------------------------------------------------------------------------ resume of another case


def _with(case, **sections):
    """``case`` with some keys of its sections changed: ``_with(c, targets={"E": 1e10})``."""
    changed = {}
    for name, values in sections.items():
        changed[name] = replace(getattr(case, name), **values)
    return replace(case, **changed)


def _levels(case):
    from fjcal.config import Level

    levels = (Level(10, 1.0e-7, 0.05), Level(20, 1.1e-8, 0.03))
    return _with(case, calibration={"levels": levels})


_OTHER_CASES = {
    "targets": (lambda c: _with(c, targets={"E": 9.0e9}), {}, "targets.E"),
    "method": (lambda c: c, {"method": "brent"}, "calibration.method"),
    "tolerance": (lambda c: c, {"tolerance": 0.05}, "calibration.tolerance"),
    "replicates": (lambda c: _with(c, calibration={"replicates": 3}), {}, "calibration.replicates"),
    "levels": (_levels, {}, "calibration.levels"),
    "seed": (lambda c: replace(c, seed=8), {}, "seed"),
    "loading": (lambda c: _with(c, loading={"step_strain": 2.0e-8}), {}, "loading.step_strain"),
    "packing": (lambda c: _with(c, packing={"rmul": 0.6}), {}, "packing.rmul"),
}


@pytest.mark.parametrize("state", ["finished", "killed"])
@pytest.mark.parametrize("what", list(_OTHER_CASES))
def test_resume_with_another_case_is_refused_touching_nothing(tmp_path, what, state):
    """``--resume`` with another case (packing, targets, method, tolerance, levels, replicates,
    seed, loading) is refused with the key and both values before anything is run or written,
    whether the calibration there finished or was killed."""
    from fjcal.config import CaseError

    case = make_case(replicates=2)
    rock = SyntheticRock(interrupt_on_call=6 if state == "killed" else None)
    if state == "killed":
        with pytest.raises(KeyboardInterrupt):
            calibrate(case, rock, tmp_path, method="secant")
    else:
        calibrate(case, rock, tmp_path, method="secant")
    assert (tmp_path / "case.yaml").is_file()
    before = _files(tmp_path)
    change, overrides, key = _OTHER_CASES[what]
    other = SyntheticRock()
    with pytest.raises(CaseError) as info:
        calibrate(change(case), other, tmp_path, resume=True, **{"method": "secant", **overrides})
    message = str(info.value)
    assert "differs from the one this calibration began with" in message
    assert key in message and "there" in message and "now" in message
    assert "\n" not in message
    assert other.calls == [] and _files(tmp_path) == before
    # the same case resumes
    calibrate(case, SyntheticRock(), tmp_path, method="secant", resume=True)


def test_cli_resume_with_another_case_exits_2_and_touches_nothing(tmp_path, caplog):
    import yaml

    from fjcal.cli import main

    case = make_case()
    run = tmp_path / "run"
    calibrate(case, SyntheticRock(), run, method="bisect")
    before = _files(run)
    other = tmp_path / "other.yaml"
    data = case.to_dict()
    data["targets"]["nu"] = 0.2
    other.write_text(yaml.safe_dump(data))
    with caplog.at_level(logging.ERROR, logger="fjcal"):
        code = main(["calibrate", str(other), "--out", str(run), "--resume", "--method", "bisect"])
    assert code == 2
    errors = [r.getMessage() for r in caplog.records if r.levelno >= logging.ERROR]
    assert len(errors) == 1 and "targets.nu: 0.19 there, 0.2 now" in errors[0]
    assert _files(run) == before
    # the recorded case is the one the calibration ran: the case with its overrides
    recorded = yaml.safe_load((run / "case.yaml").read_text())
    assert recorded == {
        **case.to_dict(),
        "calibration": {**case.to_dict()["calibration"], "method": "bisect"},
    }


def test_record_paths_are_relative_to_the_run_directory(tmp_path):
    """A lab that reports its runs inside the run directory: the record keeps paths relative to
    it, so a moved or copied run reads the same."""

    class Where(SyntheticRock):
        def run(self, micro, tests, seeds=(7,)):
            out = super().run(micro, tests, seeds)
            return {
                t: [
                    replace(r, run_dir=tmp_path / "evals" / t / str(s))
                    for r, s in zip(rs, seeds, strict=True)
                ]
                for t, rs in out.items()
            }

    calibrate(make_case(replicates=2), Where(), tmp_path, method="secant")
    e = read_record(tmp_path / "record.jsonl")[0]
    assert e["run_dir"] == "evals/ucs/7"
    assert e["results"]["ucs"]["replicates"][1]["run_dir"] == "evals/ucs/8"


# ------------------------------------------------------------------------ an impossible nu


class _NuDroppedOnce(SyntheticRock):
    """The stub, but the UCS at the second kn/ks value tried (its first step) succeeds without
    a Poisson's ratio, as fjcal.lab drops an impossible one (the README main job's case: the
    secant's first kn/ks step at a low tensile strength gave nu = 1.1)."""

    def __init__(self) -> None:
        super().__init__()
        self.dropped: list[float] = []

    def run(self, micro, tests, seeds=(7,)):
        out = super().run(micro, tests, seeds)
        kratios = []
        for m, _ in self.calls:
            if m.kratio not in kratios:
                kratios.append(m.kratio)
        if "ucs" in out and len(kratios) == 2 and micro.kratio == kratios[1] and not self.dropped:
            self.dropped.append(micro.kratio)
            out["ucs"] = [replace(r, nu=math.nan) for r in out["ucs"]]
        return out


@pytest.mark.parametrize("method", ["bisect", "secant"])
def test_an_impossible_nu_is_a_rejected_point_not_the_end(tmp_path, method):
    """A UCS that ran but whose nu was dropped as impossible does not stop the calibration
    (it did: 'no nu in the results; solver cannot continue'): the kn/ks search rejects that
    point, steps back inside, and the calibration converges; the rejected point is in the
    record as an evaluation without nu and never becomes the reported micro-properties."""
    rock = _NuDroppedOnce()
    result = calibrate(make_case(), rock, tmp_path, method=method)
    assert rock.dropped, "the stub never dropped a nu: the test tests nothing"
    assert result.converged, result.message
    assert result.micro.kratio != rock.dropped[0]
    lines = read_record(tmp_path / "record.jsonl")
    hit = [ln for ln in lines if ln["micro"]["kratio"] == rock.dropped[0] and "ucs" in ln["tests"]]
    assert hit and all("nu" not in ln["macro"] for ln in hit[:1])
    _assert_one_evaluation_at_the_micro(rock, tmp_path)
