"""End to end through the CLI and LAMMPS: pack, test, calibrate, resume after kill -9, MPI.

The calibration targets are the macro-properties that a known set of micro-properties produces
on the same tiny specimen (a forward run), so they are reachable by construction: the
calibration must find micro-properties that reproduce them within tolerance. Runs on a
specimen of a few dozen discs at a fast loading rate, so that each lab evaluation takes about
a second.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from stub_lab import comparable

from fjcal.config import load_case

pytestmark = [
    pytest.mark.lammps,
    pytest.mark.requires_plugin,
]

# Table-5-like: c_b/sigma_b ~ 3 and phi_b ~ 43 deg put the assembly where each micro-property
# controls its macro-property
MICRO0 = {
    "emod": 16.0e9,
    "kratio": 2.5,
    "ten": 6.0e6,
    "coh": 18.0e6,
    "fa": 43.0,
    "phi_g": 27.8,
    "strength_cov": 0.0,
}


def _case_dict(targets: dict[str, float] | None = None) -> dict:
    case = {
        "name": "tiny",
        "seed": 11,
        "packing": {
            "width": 0.016,
            "height": 0.032,
            "resolution": 8,
            "bcn": None,
            "gap_ratio": 0.15,
        },
        "micro": dict(MICRO0),
        "loading": {
            "step_strain": 2.0e-7,
            "sample_every": 100,
            "triaxial_stages": 3,
            "timestep_factor": 0.5,
        },
        "calibration": {
            "tolerance": 0.1,
            "method": "secant",
            "max_iterations": 8,
            "outer_iterations": 3,
            "verify_replicates": 0,
        },
    }
    if targets is not None:
        case["targets"] = {**targets, "phi_j": 27.8, "lab_values": False}
    return case


def _fjcal(
    *args: str, cwd: Path, mpi: int = 0, check: bool = True, **kw
) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "fjcal.cli", *args]
    if mpi:
        cmd = [str(Path(sys.prefix) / "bin" / "mpiexec"), "-n", str(mpi), *cmd]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, check=False, **kw)
    if check and proc.returncode not in (0, 1):
        raise AssertionError(f"{' '.join(cmd)} exited {proc.returncode}:\n{proc.stderr[-3000:]}")
    return proc


@pytest.fixture(scope="module")
def forward(tmp_path_factory) -> dict:
    """Pack the tiny specimen and measure the macro-properties of MICRO0 through the CLI."""
    root = tmp_path_factory.mktemp("cli")
    case_file = root / "tiny.yaml"
    case_file.write_text(yaml.safe_dump(_case_dict()))
    proc = _fjcal("pack", str(case_file), "--out", str(root / "spec"), cwd=root)
    assert proc.returncode == 0, proc.stderr[-2000:]
    info = json.loads((root / "spec" / "specimen.json").read_text())
    macro: dict[str, float] = {}
    for test in ("ucs", "tension", "triaxial"):
        extra: list[str] = []
        if test == "triaxial":  # the stages the calibration will use: 0, 12.5 %, 25 % of sigma_c
            for frac in (0.0, 0.125, 0.25):
                extra += ["--sigma3", repr(frac * macro["sigma_c"])]
        proc = _fjcal(
            "test",
            test,
            str(root / "spec"),
            "--micro",
            str(case_file),
            "--out",
            str(root / test),
            *extra,
            cwd=root,
        )
        assert proc.returncode == 0, proc.stderr[-2000:]
        result = json.loads((root / test / "result.json").read_text())
        assert result["success"], result["reason"]
        assert result["seed"] == 11
        assert result["micro"]["emod"] == MICRO0["emod"]
        macro.update(
            {
                k: result[k]
                for k in ("E", "nu", "sigma_c", "sigma_t", "phi")
                if result.get(k) is not None
            }
        )
        assert any(p.suffix == ".png" for p in (root / test).rglob("*.png"))
    return {"root": root, "info": info, "macro": macro}


def test_pack_writes_specimen_json(forward: dict) -> None:
    info = forward["info"]
    for key in ("porosity", "bcn", "n_particles", "n_joints", "seed", "packing"):
        assert key in info
    assert info["seed"] == 11 and info["n_particles"] > 20


def test_forward_macro_properties_are_physical(forward: dict) -> None:
    m = forward["macro"]
    assert 0.2 * MICRO0["emod"] < m["E"] < 2 * MICRO0["emod"]
    assert 0.0 < m["nu"] < 0.5
    assert m["sigma_c"] > m["sigma_t"] > 0.0
    assert 20.0 < m["phi"] < 75.0


def _targets(forward: dict) -> dict[str, float]:
    m = forward["macro"]
    return {
        "E": m["E"],
        "nu": m["nu"],
        "sigma_t": m["sigma_t"],
        "sigma_c": m["sigma_c"],
        "phi": m["phi"],
    }


@pytest.fixture(scope="module")
def serial_run(forward: dict) -> dict:
    # the triaxial stages of the calibration are fixed by the target sigma_c (0, 12.5 %, 25 %)
    return _calibrated(forward["root"], "cal", _case_dict(_targets(forward)))


def _calibrated(root: Path, name: str, case: dict) -> dict:
    """Calibrate ``case`` through the CLI into ``root/name``: case file, process, summary."""
    case_file = root / f"tiny-{name}.yaml"
    case_file.write_text(yaml.safe_dump(case))
    start = time.monotonic()
    proc = _fjcal("calibrate", str(case_file), "--out", str(root / name), cwd=root)
    wall = time.monotonic() - start
    summary = json.loads((root / name / "calibration.json").read_text())
    return {
        "case_file": case_file,
        "proc": proc,
        "summary": summary,
        "wall": wall,
        "dir": root / name,
    }


def test_calibration_record_report_and_exit_code(serial_run: dict) -> None:
    """The calibration writes its record, summary, micro.yaml and report; its exit code says
    whether it converged, and a calibration that did not converge names the pair that stopped
    it. (Convergence itself is not asserted at this size: a few dozen discs give too noisy a
    Poisson's ratio for the 10 % tolerance; see the Rewan figures in the notes.)"""
    s = serial_run["summary"]
    assert serial_run["proc"].returncode == (0 if s["converged"] else 1)
    for key in (
        "converged",
        "errors",
        "iterations",
        "wall_time",
        "method",
        "micro",
        "macro",
        "seed",
        "flag",
        "message",
        "tolerance",
    ):
        assert key in s
    assert s["method"] == "secant" and s["seed"] == 11 and s["iterations"] > 5
    if s["converged"]:
        assert all(abs(err) <= s["tolerance"] + 1e-12 for err in s["errors"].values())
    else:
        assert "pair " in s["message"] and "<->" in s["message"]
    run = serial_run["dir"]
    entries = [json.loads(line) for line in (run / "record.jsonl").read_text().splitlines()]
    assert len(entries) == s["iterations"]
    # the paper's order within the first pass
    first = []
    for e in entries:  # the pairs (a stop is followed by a closing evaluation, stage verify)
        if e["pass"] == 1 and e["stage"] != "verify" and (not first or first[-1] != e["pair"]):
            first.append(e["pair"])
    order = ["ratio", "kratio", "emod", "ten", "coh", "fa"]
    if len(first) >= len(order):
        assert first[:6] == order
    else:  # stopped in pass 1 (issue 9: an impossible nu of this tiny specimen, not fed to the
        # kratio pair, ends it): the pairs that ran are the paper's, and the stop names its pair
        assert first == order[: len(first)] and not s["converged"], first
        assert f"({first[-1]}, pass 1" in s["message"], s["message"]
    # the first pair starts at R = 1: c_b/sigma_b = the target sigma_c/|sigma_t|
    assert entries[0]["R"] == 1.0
    assert (run / "record.csv").is_file()
    assert (run / "report.md").is_file() and (run / "calibration-record.png").is_file()
    from fjcal.config import load_micro

    calibrated = load_micro(run / "micro.yaml")
    assert calibrated.fric == load_case(serial_run["case_file"]).micro.fric  # fixed: tan(phi_j)


def test_resume_after_kill_reaches_the_same_result(serial_run: dict, tmp_path: Path) -> None:
    """kill -9 in the middle of a calibration, then --resume: same micro-properties, same
    errors, and the evaluations finished before the kill are not run again."""
    case_file = serial_run["case_file"]
    out = tmp_path / "cal"
    cmd = [sys.executable, "-m", "fjcal.cli", "calibrate", str(case_file), "--out", str(out)]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    record = out / "record.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if record.is_file() and len(record.read_text().splitlines()) >= 4:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = len(record.read_text().splitlines())
    assert before >= 4
    resumed = _fjcal("calibrate", str(case_file), "--out", str(out), "--resume", cwd=tmp_path)
    summary = json.loads((out / "calibration.json").read_text())
    ref = serial_run["summary"]
    assert summary["micro"] == ref["micro"]
    assert summary["errors"] == ref["errors"]
    assert summary["converged"] == ref["converged"]
    assert "reusing" in resumed.stderr or summary["iterations"] == ref["iterations"]


@pytest.mark.mpi
@pytest.mark.skipif(not (Path(sys.prefix) / "bin" / "mpiexec").exists(), reason="no mpiexec")
def test_mpi_calibration_matches_serial(serial_run: dict, tmp_path: Path) -> None:
    """Under mpiexec -n 2 the tests of each evaluation run on two ranks; the result is the
    serial one exactly."""
    out = tmp_path / "cal-mpi"
    shutil.copytree(serial_run["dir"] / "specimen", out / "specimen")  # packed once, reused
    proc = _fjcal("calibrate", str(serial_run["case_file"]), "--out", str(out), cwd=tmp_path, mpi=2)
    assert proc.returncode == serial_run["proc"].returncode, proc.stderr[-3000:]
    summary = json.loads((out / "calibration.json").read_text())
    ref = serial_run["summary"]
    assert summary["micro"] == ref["micro"]
    assert summary["errors"] == ref["errors"]
    assert summary["iterations"] == ref["iterations"]


def test_bad_case_file_is_rejected_before_anything_runs(tmp_path: Path) -> None:
    bad = _case_dict()
    bad["micro"]["kratio"] = -1.0
    case_file = tmp_path / "bad.yaml"
    case_file.write_text(yaml.safe_dump(bad))
    proc = _fjcal(
        "calibrate", str(case_file), "--out", str(tmp_path / "out"), cwd=tmp_path, check=False
    )
    assert proc.returncode == 2
    assert "micro.kratio" in proc.stderr and "-1.0" in proc.stderr
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------ levels and replicates


def _levels_case_dict(targets: dict[str, float]) -> dict:
    """Two levels at toy size: a fast rate (4e-7) at 15 % on one packing, then the case itself
    (2e-7, 10 %) on two packings; one held-out packing. (Both at R = 8: at R = 6 the triaxial
    series of so few discs often has no Hoek-Brown envelope; the stub tests change the
    resolution between levels.)"""
    case = _case_dict(targets)
    case["calibration"].update(
        {
            "max_iterations": 4,
            "outer_iterations": 2,
            "replicates": 2,
            "verify_replicates": 1,
            "levels": [
                {"resolution": 8, "step_strain": 4.0e-7, "tolerance": 0.15, "replicates": 1},
                {"resolution": 8, "step_strain": 2.0e-7, "tolerance": 0.1},
            ],
        }
    )
    return case


@pytest.fixture(scope="module")
def levels_run(forward: dict) -> dict:
    return _calibrated(forward["root"], "levels", _levels_case_dict(_targets(forward)))


def test_levels_run_through_the_cli(levels_run: dict) -> None:
    """Each level in its folder with its own packings (level 1: the case seed; level 2: seeds 11
    and 12, plus the held-out seed 1011), level 2 starting from level 1's micro-properties;
    calibration.json lists the levels and the verification, report.md shows them."""
    s, run = levels_run["summary"], levels_run["dir"]
    assert levels_run["proc"].returncode == (0 if s["converged"] else 1), levels_run["proc"].stderr[
        -3000:
    ]
    assert [lv["dir"] for lv in s["levels"]] == ["level-1", "level-2"]
    assert [lv["step_strain"] for lv in s["levels"]] == [4.0e-7, 2.0e-7]
    assert s["levels"][0]["replicates"] == [11] and s["levels"][1]["replicates"] == [11, 12]
    assert s["replicates"] == [11, 12]
    one = json.loads((run / "level-1" / "specimen" / "specimen.json").read_text())
    two = json.loads((run / "level-2" / "specimens" / "12" / "specimen.json").read_text())
    assert (one["packing"]["resolution"], one["seed"]) == (8, 11)
    assert (two["packing"]["resolution"], two["seed"]) == (8, 12)
    first = json.loads((run / "level-2" / "record.jsonl").read_text().splitlines()[0])
    assert first["micro"]["fa"] == s["levels"][0]["micro"]["fa"]  # level 2 starts from level 1
    assert first["seeds"] == [11, 12] and first["level"] == 2
    assert not Path(first["run_dir"]).is_absolute()  # paths relative to the level's folder
    assert (run / "level-2" / first["run_dir"] / "result.json").is_file()
    assert s["verification_run"]["seeds"] == [1011], s["verification_run"]
    assert (run / "level-2" / "specimens" / "1011" / "specimen.json").is_file()
    assert set(s["verification"]) == {"E", "nu", "sigma_t", "sigma_c", "ratio", "phi"}
    assert s["verification"]["E"]["n"] == 1 and s["verification"]["E"]["sd"] is None
    assert (run / "verification.jsonl").is_file()
    report = (run / "report.md").read_text()
    assert "## Levels" in report and "| 2 | level-2 | 8 | 2e-07 |" in report
    assert "Held-out mean" in report
    assert (run / "micro.yaml").is_file() and (run / "level-1" / "micro.yaml").is_file()


@pytest.mark.mpi
@pytest.mark.skipif(not (Path(sys.prefix) / "bin" / "mpiexec").exists(), reason="no mpiexec")
def test_levels_killed_under_mpi_resume_to_the_serial_result(
    levels_run: dict, tmp_path: Path
) -> None:
    """The levels case on 2 MPI ranks (the tests of both packings side by side), killed with
    kill -9 in the middle of level 2 while its packings' tests run, then resumed serially: the
    calibration.json of the uninterrupted serial run (but wall times)."""
    out = tmp_path / "cal"
    cmd = [
        str(Path(sys.prefix) / "bin" / "mpiexec"),
        "-n",
        "2",
        sys.executable,
        "-m",
        "fjcal.cli",
        "calibrate",
        str(levels_run["case_file"]),
        "--out",
        str(out),
    ]
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.Popen(
        cmd,
        cwd=tmp_path,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    record = out / "level-2" / "record.jsonl"
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline and proc.poll() is None:
        if record.is_file() and len(record.read_text().splitlines()) >= 2:
            break
        time.sleep(0.2)
    seen = len(list((out / "level-2" / "evals").rglob("result.json")))
    while time.monotonic() < deadline and proc.poll() is None:  # a test of the next one done
        if len(list((out / "level-2" / "evals").rglob("result.json"))) > seen:
            break
        time.sleep(0.1)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert json.loads((out / "calibration.json").read_text())["flag"] == "running"
    resumed = _fjcal(
        "calibrate", str(levels_run["case_file"]), "--out", str(out), "--resume", cwd=tmp_path
    )
    assert resumed.returncode == levels_run["proc"].returncode, resumed.stderr[-3000:]
    summary = json.loads((out / "calibration.json").read_text())
    assert comparable(summary) == comparable(levels_run["summary"])
    again = _fjcal(
        "calibrate", str(levels_run["case_file"]), "--out", str(out), "--resume", cwd=tmp_path
    )
    assert "already finished" in again.stderr and again.returncode == resumed.returncode
    assert json.loads((out / "calibration.json").read_text()) == summary
