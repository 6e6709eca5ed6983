"""Lab results that never misreport (issue 9): impossible measurements are failed tests,
servo statistics only for confined stages, result.json paths relative to the run folder (reruns
identical), progress lines while a test runs, and the check of a calibration that reproduces
its numbers with one command.

The pure tests use synthetic time series. The LAMMPS tests pack one tiny specimen (R = 8, about
140 discs) and run each test in a few seconds at a fast rate.
"""

from __future__ import annotations

import json
import logging
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from fjcal.config import Loading, Micro, Targets, case_from_dict, dump_micro
from fjcal.lab import (
    TriaxialResult,
    TriaxialStageResult,
    UCSResult,
    measure_ucs,
    write_result,
)
from fjcal.lab.progress import ProgressWatcher, expected_peak_strain
from fjcal.lab.results import read_result
from fjcal.lab.triaxial import impossible_stage, stage_values
from fjcal.lab.ucs import drop_impossible_poisson, impossible_ucs

MICRO = Micro()
LOADING = Loading()


def _ucs_series(nu: float, n: int = 200) -> dict[str, np.ndarray]:
    """A linear UCS curve (E = 8 GPa) with a lateral strain of ``-nu`` times the axial."""
    ea = np.linspace(0.0, 2.5e-3, n)
    sa = 8e9 * ea
    sa[-20:] = sa[-21] * np.linspace(1.0, 0.7, 20)
    return {
        "axial_stress": sa,
        "axial_strain": ea,
        "axial_strain_region": ea,
        "lateral_strain": -nu * ea,
        "volumetric_strain": ea * (1 - nu),
        "cracks_tensile": np.zeros(n),
        "cracks_shear": np.zeros(n),
    }


# ------------------------------------------------------------------ impossible measurements


@pytest.mark.parametrize(
    ("nu", "impossible"),
    [(0.25, False), (0.88, False), (2.2, True), (4.0, True), (-1.5, True), (-0.5, False)],
)
def test_poissons_ratio_outside_the_2d_bounds_is_dropped(nu: float, impossible: bool) -> None:
    """The issue's R = 8 measurements (nu 2.2-4.0) were fed to the solvers as results; now an
    impossible ratio is NaN (absent from macro()) with the reason, E and sigma_c stand."""
    values = measure_ucs(_ucs_series(nu))
    assert values["nu"] == pytest.approx(nu, rel=1e-9)
    kept, note = drop_impossible_poisson(values)
    assert bool(note) is impossible
    assert kept["E"] == values["E"] and kept["sigma_c"] == values["sigma_c"]
    result = UCSResult(
        success=True,
        reason="",
        seed=1,
        micro=MICRO,
        loading=LOADING,
        run_dir=None,
        wall_time=1.0,
        invalid=note,
        **kept,
    )
    if impossible:
        assert math.isnan(kept["nu"]) and math.isnan(kept["nu_secant"])
        assert f"nu = {nu:.4g}" in note and "outside -1 < nu < 1" in note
        assert "nu" not in result.macro() and "nu_tangent" not in result.macro()
    else:
        assert kept["nu"] == values["nu"] and result.macro()["nu"] == values["nu"]
    assert impossible_ucs(kept) == ""  # the platen measurements are fine


def test_non_positive_modulus_or_strength_fails_the_test() -> None:
    assert "E = -1e+09 Pa must be > 0" in impossible_ucs({"E": -1e9, "nu": 0.2, "sigma_c": 1e7})
    assert "sigma_c = 0 Pa must be > 0" in impossible_ucs({"E": 1e9, "nu": 0.2, "sigma_c": 0.0})
    assert "E = nan" in impossible_ucs({"E": math.nan, "nu": 0.2, "sigma_c": 1e7})


def _stage_series(q_peak: float) -> dict[str, np.ndarray]:
    q = np.array([0.0, 0.5, 1.0, 0.8]) * q_peak
    return {
        "deviator_stress": q,
        "axial_stress": q + 2e6,
        "lateral_stress": np.full(4, 2e6),
        "axial_strain": np.arange(4) * 1e-3,
        "servo_deviation": np.array([0.001, 2.04, 0.002, 0.03]),
        "cracks_tensile": np.zeros(4),
        "cracks_shear": np.zeros(4),
    }


def test_servo_statistics_only_for_confined_stages() -> None:
    """At sigma3 = 0 the issue's stage reported "deviation max 2.04, 51.7 % within tolerance":
    meaningless without a confinement; NaN now, and the series result ignores that stage."""
    free = stage_values(_stage_series(30e6), 2, 0.0, 0.01)
    assert all(
        math.isnan(free[k])
        for k in (
            "servo_max_deviation",
            "servo_within_tolerance",
            "servo_mean_deviation",
            "servo_max_deviation_end",
        )
    )
    confined = stage_values(_stage_series(30e6), 2, 2e6, 0.01)
    assert confined["servo_max_deviation"] == 2.04
    assert confined["servo_within_tolerance"] == pytest.approx(2 / 3)


def test_a_stage_without_deviator_is_impossible() -> None:
    assert impossible_stage(stage_values(_stage_series(30e6), 2, 2e6, 0.01)) == ""
    reason = impossible_stage({"deviator": -1e5, "sigma1": 1.9e6, "sigma3_measured": 2e6})
    assert "deviator stress at the peak = -100000 Pa must be > 0" in reason


# ------------------------------------------------------------------------ relative paths


def test_result_json_paths_are_relative_to_the_run_folder(tmp_path: Path) -> None:
    run = tmp_path / "tri"
    stages = tuple(
        TriaxialStageResult(
            success=True,
            reason="",
            seed=1,
            micro=MICRO,
            loading=LOADING,
            run_dir=run / f"stage{k:02d}",
            wall_time=1.0,
            sigma3=s3,
        )
        for k, s3 in enumerate((0.0, 1e6))
    )
    result = TriaxialResult(
        success=True,
        reason="",
        seed=1,
        micro=MICRO,
        loading=LOADING,
        run_dir=run,
        wall_time=2.0,
        stages=stages,
        sigma3=(0.0, 1e6),
    )
    run.mkdir()
    write_result(result, run / "result.json")
    data = json.loads((run / "result.json").read_text())
    assert data["run_dir"] == "." and [s["run_dir"] for s in data["stages"]] == [
        "stage00",
        "stage01",
    ]
    assert str(tmp_path) not in (run / "result.json").read_text()
    moved = tmp_path / "moved"
    run.rename(moved)
    back = read_result(moved / "result.json")
    assert back.run_dir == moved.resolve()
    assert [s.run_dir for s in back.stages] == [
        moved.resolve() / "stage00",
        moved.resolve() / "stage01",
    ]
    ucs = UCSResult(
        success=True,
        reason="",
        seed=1,
        micro=MICRO,
        loading=LOADING,
        run_dir=tmp_path / "elsewhere",
        wall_time=1.0,
    )
    write_result(ucs, moved / "ucs.json")
    assert json.loads((moved / "ucs.json").read_text())["run_dir"] == "../elsewhere"


# ---------------------------------------------------------------------------- progress


def _series_file(path: Path, rows: list[tuple[float, ...]]) -> None:
    with path.open("a") as stream:
        if stream.tell() == 0:
            stream.write("step,axial_strain,axial_stress,cracks_tensile,cracks_shear\n")
        for row in rows:
            stream.write(",".join(f"{v:.10g}" for v in row) + "\n")


def test_progress_line_reports_strain_stress_cracks_and_eta(tmp_path: Path, monkeypatch) -> None:
    series = tmp_path / "timeseries.csv"
    clock = [100.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    watch = ProgressWatcher(
        series, label="ucs", interval=15.0, expected=2e-3, max_strain=0.05, drop=0.2
    )
    assert not watch.poll() and "setting up" in watch.line()
    _series_file(series, [(1000, 1e-4, 1e6, 0, 0), (2000, 2e-4, 2e6, 1, 0)])
    clock[0] = 110.0
    assert watch.poll()
    _series_file(series, [(3000, 3e-4, 3e6, 2, 0), (4000, 4e-4, 4e6, 5, 1)])
    with series.open("a") as stream:
        stream.write("5000,5e-4,")  # a row being written: not read yet
    clock[0] = 120.0
    watch.poll()
    line = watch.line()
    assert "ucs: step 4000, axial strain 0.0004 (expected peak near 0.002 from the targets)" in line
    assert "stress 4e+06 Pa (peak so far 4e+06 Pa at 0.0004)" in line
    assert "cracks 5 tensile + 1 shear" in line
    # 2e-4 strain in 10 s: 1.6e-3 to go takes 80 s
    assert "ETA 80 s to the expected peak" in line and "20 s so far" in line
    with series.open("a") as stream:
        stream.write("6e6,0,0\n")
    _series_file(series, [(6000, 6e-4, 5.4e6, 9, 2)])  # the row completed: peak 6e6 at 5e-4
    clock[0] = 130.0
    watch.poll()
    line = watch.line()
    assert "peak so far 6e+06 Pa at 0.0005" in line and "10% below the peak (stops at 20%)" in line
    assert "ETA 10 s" in line  # 10 % of the peak lost in 10 s: the other 10 % in 10 s more


def test_progress_without_targets_bounds_the_eta_by_the_strain_limit(
    tmp_path: Path, monkeypatch
) -> None:
    series = tmp_path / "timeseries.csv"
    clock = [0.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    watch = ProgressWatcher(
        series, label="tension", interval=15.0, expected=math.nan, max_strain=0.05, drop=0.2
    )
    _series_file(series, [(100, 1e-4, 1e5, 0, 0)])
    clock[0] = 10.0
    watch.poll()
    _series_file(series, [(200, 2e-4, 2e5, 0, 0)])
    clock[0] = 20.0
    watch.poll()
    assert "(limit 0.05)" in watch.line() and "at most 83.0 min to the strain limit" in watch.line()


def test_progress_thread_logs_while_running_and_stops(tmp_path: Path, caplog) -> None:
    caplog.set_level(logging.INFO, logger="fjcal.progress")
    series = tmp_path / "timeseries.csv"
    _series_file(series, [(100, 1e-4, 1e5, 0, 0)])
    with ProgressWatcher(
        series, label="ucs", interval=0.05, expected=math.nan, max_strain=0.05, drop=0.2
    ) as watch:
        time.sleep(0.4)
    lines = watch.lines
    assert lines >= 2 and all(r.getMessage().startswith("ucs: step 100") for r in caplog.records)
    time.sleep(0.2)
    assert watch.lines == lines  # stopped with the run


def test_expected_peak_strain_from_the_targets() -> None:
    t = Targets()
    assert expected_peak_strain("ucs", t) == pytest.approx(32.4e6 / 9.7e9)
    assert expected_peak_strain("tension", t) == pytest.approx(3.0e6 / 9.7e9)
    s = math.sin(math.radians(54.7))
    k = (1 + s) / (1 - s)
    assert expected_peak_strain("triaxial", t, 2e6) == pytest.approx(
        (32.4e6 + 2e6 * (k - 1)) / 9.7e9
    )
    assert math.isnan(expected_peak_strain("ucs", None))


# ------------------------------------------------------------------------------- LAMMPS

TINY = {
    "name": "tiny",
    "seed": 11,
    "packing": {"width": 0.016, "height": 0.032, "resolution": 8, "bcn": None, "gap_ratio": 0.15},
    "micro": {"emod": 16.0e9, "kratio": 2.5, "ten": 6.0e6, "coh": 18.0e6, "fa": 43.0},
    "targets": {"E": 7.5e9, "nu": 0.22, "sigma_t": 2.0e6, "sigma_c": 14.0e6, "phi": 57.0},
    "loading": {"step_strain": 2.0e-7, "sample_every": 100, "triaxial_stages": 3},
}


def _fjcal(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run(
        [sys.executable, "-m", "fjcal.cli", *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory) -> dict:
    """A run folder as a calibration leaves it: RUN/specimen packed by the calibration's lab,
    the final UCS at the calibrated micro-properties run by that lab, RUN/micro.yaml and the
    resolved case RUN/case.yaml."""
    from fjcal.calibrate.lammps_lab import LammpsLab

    run = tmp_path_factory.mktemp("RUN")
    case = case_from_dict(TINY)
    lab = LammpsLab(case, run)
    lab.prepare()
    micro = case.micro.replace(kratio=2.2, coh=17.5e6)
    final = lab.run(micro, ("ucs",))["ucs"][0]  # one result per packing seed
    dump_micro(micro, run / "micro.yaml")
    if not (run / "case.yaml").is_file():  # the calibration writes it (branch ens)
        (run / "case.yaml").write_text(yaml.safe_dump(case.to_dict(), sort_keys=False))
    return {"run": run, "final": final, "micro": micro}


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_one_command_reproduces_the_calibrations_numbers(calibrated: dict, tmp_path: Path) -> None:
    """Finding 3: `fjcal test ucs RUN/specimen --micro RUN/micro.yaml` ran at the built-in rate
    and seed, not the calibration's; now it gives the calibration's numbers bit for bit."""
    run, final = calibrated["run"], calibrated["final"]
    assert final.success, final.reason
    proc = _fjcal(
        "test",
        "ucs",
        str(run / "specimen"),
        "--micro",
        str(run / "micro.yaml"),
        "--out",
        str(tmp_path / "check"),
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    check = json.loads((tmp_path / "check" / "result.json").read_text())
    for key in ("E", "nu", "sigma_c", "sigma_ci", "cracks_tensile", "cracks_shear", "steps"):
        assert check[key] == getattr(final, key), key
    assert check["seed"] == final.seed == 11 and check["loading"] == final.loading.to_dict()
    assert (
        "loading settings from" in proc.stderr and "case.yaml (found beside --micro" in proc.stderr
    )


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_reruns_write_the_same_result_json(calibrated: dict, tmp_path: Path) -> None:
    """Two runs of one test in two folders: result.json identical but for the wall time."""
    run = calibrated["run"]
    texts = []
    for name in ("a", "b/c"):
        proc = _fjcal(
            "test",
            "tension",
            str(run / "specimen"),
            "--micro",
            str(run / "micro.yaml"),
            "--out",
            str(tmp_path / name),
            cwd=tmp_path,
        )
        assert proc.returncode == 0, proc.stderr
        data = json.loads((tmp_path / name / "result.json").read_text())
        assert data["run_dir"] == "." and data["wall_time"] > 0
        data.pop("wall_time")
        texts.append(json.dumps(data, sort_keys=True))
    assert texts[0] == texts[1]


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_fjcal_test_prints_progress_while_it_runs(calibrated: dict, tmp_path: Path) -> None:
    run = calibrated["run"]
    slow = tmp_path / "slow.yaml"  # ten times slower than the case: a few seconds
    slow.write_text(yaml.safe_dump({**TINY, "loading": {**TINY["loading"], "step_strain": 2e-8}}))
    proc = _fjcal(
        "test",
        "ucs",
        str(run / "specimen"),
        "--micro",
        str(run / "micro.yaml"),
        "--case",
        str(slow),
        "--out",
        str(tmp_path / "ucs"),
        "--progress",
        "1",
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if " ucs: step " in ln]
    assert len(lines) >= 2, proc.stderr
    assert "expected peak near" in lines[0] and "cracks" in lines[-1]


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_repeated_evaluations_repeat_no_warning(calibrated: dict, caplog) -> None:
    """A calibration's evaluations log their results, never the same warning again."""
    from fjcal.calibrate.lammps_lab import LammpsLab

    caplog.set_level(logging.INFO)
    lab = LammpsLab(case_from_dict(TINY), calibrated["run"])
    lab.prepare()
    for kratio in (2.3, 2.4):
        lab.run(calibrated["micro"].replace(kratio=kratio), ("ucs", "tension"))
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == len(set(warnings)), warnings
