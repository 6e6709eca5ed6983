"""The MPI task schedule (pure) and the executors' contract, without launching MPI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fjcal.parallel import MPIExecutor, SerialExecutor, schedule

MPIEXEC = Path(sys.prefix) / "bin" / "mpiexec"
ROOT = Path(__file__).resolve().parents[1]
RANKS_SCRIPT = Path(__file__).resolve().with_name("mpi_ranks_per_test.py")


def _run(
    argv: list[str], *, ranks: int = 1, cwd: Path, timeout: float = 600
) -> subprocess.CompletedProcess:
    """``argv`` (a Python command line) on ``ranks`` MPI ranks (``mpiexec -n`` unless 1), with
    this checkout first on the path and the built plugin named; its exit code is the caller's."""
    from fjcal import plugin_path
    from fjcal.session import has_plugin

    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    if has_plugin():
        env["FJCAL_PLUGIN"] = str(plugin_path())
    cmd = [sys.executable, *argv]
    if ranks > 1:
        cmd = [str(MPIEXEC), "-n", str(ranks), *cmd]
    return subprocess.run(
        cmd, capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd, check=False
    )


def test_equal_costs_are_round_robin():
    assert schedule([1.0] * 7, 2) == [0, 1, 0, 1, 0, 1, 0]
    assert schedule([1.0] * 5, 3) == [0, 1, 2, 0, 1]


def test_longest_first_balances_a_triaxial_series():
    # finished UCS (read back), tension, five stages from 0 to 0.25 sigma_c
    costs = [0.01, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    owner = schedule(costs, 2)
    loads = [sum(c for c, r in zip(costs, owner, strict=False) if r == rank) for rank in (0, 1)]
    rr = [sum(c for k, c in enumerate(costs) if k % 2 == rank) for rank in (0, 1)]
    assert max(loads) < max(rr)
    assert max(loads) == pytest.approx(5.5)  # {3.0, 2.0, 0.5} + ... the 4/3-optimal bound
    assert max(loads) <= 4 / 3 * (sum(costs) / 2)
    assert owner[6] == 0 and owner[5] == 1  # the two longest stages start at once


def test_schedule_is_deterministic_and_checks_ranks():
    costs = [3.0, 1.0, 3.0, 2.0]
    assert schedule(costs, 2) == schedule(list(costs), 2) == [0, 1, 1, 0]
    assert schedule(costs, 1) == [0, 0, 0, 0]
    assert schedule([], 4) == []
    with pytest.raises(ValueError, match="n_ranks = 0"):
        schedule(costs, 0)


class _FakeComm:
    """A one-rank communicator that records what the executor asks of it."""

    def __init__(self, size: int = 1) -> None:
        self.size = size
        self.bcasts = 0

    def Get_rank(self) -> int:
        return 0

    def Get_size(self) -> int:
        return self.size

    def bcast(self, obj, root=0):
        self.bcasts += 1
        return obj

    def allgather(self, obj):
        return [obj] + [{}] * (self.size - 1)

    def Ibarrier(self):
        return _Done()


class _Done:
    def Test(self) -> bool:
        return True


def test_mpi_executor_follows_the_root_plan_and_keeps_order():
    comm = _FakeComm(size=1)
    ex = MPIExecutor(comm)
    out = ex.map(lambda x: 10 * x, [1, 2, 3], costs=[1.0, 5.0, 2.0])
    assert out == [10, 20, 30] and comm.bcasts == 1
    assert ex.map(lambda x: -x, [4, 5]) == [-4, -5] and comm.bcasts == 1
    with pytest.raises(ValueError, match="2 costs for 3 tasks"):
        ex.map(lambda x: x, [1, 2, 3], costs=[1.0, 2.0])
    assert SerialExecutor().map(lambda x: x + 1, [1, 2], costs=[2.0, 1.0]) == [2, 3]


_WAIT_SCRIPT = """
import json, sys, time
from fjcal.parallel import MPIExecutor, schedule
ex = MPIExecutor()
t0, w0 = time.process_time(), time.perf_counter()
# rank 0 gets the 1.5 s task, rank 1 the instant one and then waits for rank 0
out = ex.map(lambda x: (time.sleep(1.5) if x == 0 else None, x * x)[1], [0, 1, 2],
             costs=[5.0, 1.0, 1.0])
# one file per rank: the ranks' stdout lines may interleave
with open(f"{sys.argv[1]}/rank{ex.rank}.json", "w") as f:
    json.dump({"rank": ex.rank, "out": out, "cpu": time.process_time() - t0,
               "wall": time.perf_counter() - w0, "plan": schedule([5.0, 1.0, 1.0], 2)}, f)
"""


@pytest.mark.mpi
@pytest.mark.skipif(not MPIEXEC.exists(), reason="no mpiexec")
def test_mpi_ranks_wait_without_spinning(tmp_path):
    """Under mpiexec -n 2 both ranks get every result in task order, tasks follow the cost
    plan, and the rank that finishes first waits without burning its core (MPICH's blocking
    collectives poll at full speed)."""
    pytest.importorskip("mpi4py")
    script = tmp_path / "wait.py"
    script.write_text(_WAIT_SCRIPT)
    run = _run([str(script), str(tmp_path)], ranks=2, cwd=tmp_path, timeout=120)
    assert run.returncode == 0, run.stderr
    lines = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    for line in lines:
        assert line["out"] == [0, 1, 4]
        assert line["plan"] == [0, 1, 1]
        assert line["wall"] >= 1.4
    waiter = next(line for line in lines if line["rank"] == 1)
    assert waiter["cpu"] < 0.5, f"rank 1 used {waiter['cpu']:.2f} s of CPU while waiting"


# ------------------------------------------------------------------------------------------------
# several ranks per test


def _mpiexec(n: int, *args: str, cwd: Path) -> None:
    """The helper script :data:`RANKS_SCRIPT` on ``n`` ranks, which must exit 0."""
    run = _run([str(RANKS_SCRIPT), *args], ranks=n, cwd=cwd)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]


def test_serial_executor_takes_one_rank_per_task_only():
    from fjcal.parallel import task_comm, with_ranks_per_task

    ex = SerialExecutor()
    assert with_ranks_per_task(ex, 1) is ex and task_comm(ex) is None
    with pytest.raises(ValueError, match=r"ranks per test = 2: .*divisor.*\(1\)"):
        with_ranks_per_task(ex, 2)
    with pytest.raises(ValueError, match="ranks per test = 2"):
        MPIExecutor(_FakeComm(size=1), ranks_per_task=2)


@pytest.mark.mpi
@pytest.mark.skipif(not MPIEXEC.exists(), reason="no mpiexec")
def test_groups_of_ranks_run_each_task_together(tmp_path):
    """Under mpiexec -n 4 with 2 ranks per task: two groups of consecutive ranks, each task run
    by one group on its own 2-rank communicator, the groups scheduled longest first, every rank
    holding every result in task order; 3 ranks per task (no divisor of 4) is refused."""
    pytest.importorskip("mpi4py")
    _mpiexec(4, "groups", str(tmp_path), cwd=tmp_path)
    lines = [json.loads((tmp_path / f"groups-rank{r}.json").read_text()) for r in range(4)]
    assert [line["group"] for line in lines] == [0, 0, 1, 1]
    assert lines[0]["plan"] == schedule([1.0, 3.0, 2.0, 2.5, 0.5], 2) == [0, 0, 1, 1, 0]
    for line in lines:
        assert line["groups"] == 2
        assert line["results"] == lines[0]["results"]
        assert "ranks per test = 3" in line["bad"] and "(4)" in line["bad"]
    for k, res in enumerate(lines[0]["results"]):
        group = lines[0]["plan"][k]
        assert res["task"] == k and res["size"] == 2
        assert res["ranks"] == [2 * group, 2 * group + 1]


@pytest.mark.mpi
@pytest.mark.lammps
@pytest.mark.requires_plugin
@pytest.mark.skipif(not MPIEXEC.exists(), reason="no mpiexec")
def test_ucs_on_two_ranks_matches_one_rank(tmp_path):
    """One UCS (R = 10, fast rate) through the executor with 1 and with 2 ranks per task.

    The 2-rank run sums its forces in another order. Cundall's local damping (a force ~
    sign(v)) amplifies that round-off from 0 at the first sample to ~1e-4 of the stress within
    ~1,000 steps, and the cracks take the rest, exactly as in two serial runs whose timesteps
    differ by 1e-13 (measured on this specimen: 2.4e-4 before the first crack, E 3e-4, nu 2e-3,
    sigma_c 3e-3; with 1e-12: E 1e-3, nu 1.8e-2, sigma_c 3.1e-2). 1 vs 2 ranks, measured:
    1.2e-4 before the first crack, E 4e-4, nu 4e-4, sigma_c 4.5e-3.
    """
    pytest.importorskip("mpi4py")
    from fjcal.config import Packing
    from fjcal.lab import read_timeseries
    from fjcal.specimen import pack

    spec = pack(Packing(width=0.02, height=0.04, resolution=10), tmp_path / "specimen", seed=3)
    _mpiexec(2, "ucs", str(tmp_path), str(spec.directory), cwd=tmp_path)
    got = [json.loads((tmp_path / f"ucs-rank{r}.json").read_text()) for r in (0, 1)]
    assert got[0] == got[1]  # every rank holds the same results
    one, two = got[0]["1"], got[0]["2"]
    assert one["success"] and two["success"]
    for name, tol in (("E", 0.01), ("nu", 0.05), ("sigma_c", 0.05)):
        a, b = one["macro"][name], two["macro"][name]
        assert abs(b - a) <= tol * abs(a), (name, a, b)
    a = read_timeseries(Path(one["run_dir"]) / "timeseries.csv")
    b = read_timeseries(Path(two["run_dir"]) / "timeseries.csv")
    cracks = a["cracks_tensile"] + a["cracks_shear"]
    first = int(np.argmax(cracks > 0))
    assert first > 5
    assert np.array_equal(a["step"][:first], b["step"][:first])
    scale = np.abs(a["axial_stress"][:first]).max()
    assert abs(a["axial_stress"][0] - b["axial_stress"][0]) <= 1e-10 * scale
    assert np.abs(a["axial_stress"][:first] - b["axial_stress"][:first]).max() <= 1e-3 * scale


def test_cli_refuses_ranks_per_test_that_do_not_divide_the_ranks(tmp_path, caplog):
    """--ranks-per-test K (or parallel.ranks_per_test) on a run whose ranks K does not divide:
    exit 2 naming the flag or key and the value, before anything is written."""
    import yaml

    from fjcal.cli import main

    case = tmp_path / "case.yaml"
    case.write_text(yaml.safe_dump({"name": "t"}))
    out = tmp_path / "run"
    assert (
        main(
            [
                "calibrate",
                str(case),
                "--out",
                str(out),
                "--parallel",
                "serial",
                "--ranks-per-test",
                "2",
            ]
        )
        == 2
    )
    assert "--ranks-per-test = 2: must divide the number of MPI ranks (1" in caplog.text
    case.write_text(yaml.safe_dump({"name": "t", "parallel": {"ranks_per_test": 2}}))
    assert main(["calibrate", str(case), "--out", str(out), "--parallel", "serial"]) == 2
    assert "parallel.ranks_per_test = 2: must divide" in caplog.text
    assert not out.exists()


@pytest.mark.lammps
@pytest.mark.mpi
@pytest.mark.requires_plugin
@pytest.mark.skipif(not MPIEXEC.exists(), reason="no mpiexec")
def test_fjcal_test_on_two_ranks_runs_one_lammps_over_both(tmp_path):
    """`mpiexec -n 2 fjcal test ucs SPEC ...`: one LAMMPS decomposed over both ranks, the root
    holding --out (the second rank was refused by the root's own lock and the run hung); the
    same macro-properties as the serial command within the 1-vs-2-rank closeness above."""
    pytest.importorskip("mpi4py")
    from fjcal.config import Packing
    from fjcal.specimen import pack

    quick = ROOT / "inputs" / "rewan-quick.yaml"
    spec = pack(Packing(width=0.02, height=0.04, resolution=10), tmp_path / "specimen", seed=3)
    results = {}
    for n in (1, 2):
        out = tmp_path / f"ucs-{n}"
        argv = ["-m", "fjcal.cli", "test", "ucs", str(spec.directory), "--micro", str(quick)]
        argv += ["--case", str(quick), "--out", str(out)]
        run = _run(argv, ranks=n, cwd=tmp_path)
        assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
        assert "in use by another fjcal run" not in run.stderr
        results[n] = json.loads((out / "result.json").read_text())
    one, two = results[1], results[2]
    assert one["success"] and two["success"]
    for name, tol in (("E", 0.01), ("nu", 0.05), ("sigma_c", 0.05)):
        assert abs(two[name] - one[name]) <= tol * abs(one[name]), (name, one[name], two[name])


@pytest.mark.mpi
@pytest.mark.skipif(not MPIEXEC.exists(), reason="no mpiexec")
def test_fjcal_pack_on_two_ranks_is_refused(tmp_path):
    """A packing is serial: `mpiexec -n 2 fjcal pack` would have two ranks pack one folder (the
    second was refused by the first's lock, mid-run); now every rank stops at once, exit 2,
    nothing written."""
    out = tmp_path / "spec"
    argv = ["-m", "fjcal.cli", "pack", str(ROOT / "inputs" / "rewan-quick.yaml"), "--out", str(out)]
    run = _run(argv, ranks=2, cwd=tmp_path, timeout=300)
    assert run.returncode == 2, run.stderr[-2000:]
    assert "fjcal pack on 2 MPI ranks" in run.stderr and "Traceback" not in run.stderr
    assert not out.exists()
