"""The MPI task schedule (pure) and the executors' contract, without launching MPI."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from fjcal.parallel import MPIExecutor, SerialExecutor, schedule


def test_equal_costs_are_round_robin():
    assert schedule([1.0] * 7, 2) == [0, 1, 0, 1, 0, 1, 0]
    assert schedule([1.0] * 5, 3) == [0, 1, 2, 0, 1]


def test_longest_first_balances_a_triaxial_series():
    # finished UCS (read back), tension, five stages from 0 to 0.25 sigma_c
    costs = [0.01, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    owner = schedule(costs, 2)
    loads = [sum(c for c, r in zip(costs, owner) if r == rank) for rank in (0, 1)]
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
@pytest.mark.skipif(not (Path(sys.prefix) / "bin" / "mpiexec").exists(), reason="no mpiexec")
def test_mpi_ranks_wait_without_spinning(tmp_path):
    """Under mpiexec -n 2 both ranks get every result in task order, tasks follow the cost
    plan, and the rank that finishes first waits without burning its core (MPICH's blocking
    collectives poll at full speed)."""
    pytest.importorskip("mpi4py")
    script = tmp_path / "wait.py"
    script.write_text(_WAIT_SCRIPT)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    run = subprocess.run([str(Path(sys.prefix) / "bin" / "mpiexec"), "-n", "2", sys.executable,
                          str(script), str(tmp_path)], capture_output=True, text=True,
                         timeout=120, env=env)
    assert run.returncode == 0, run.stderr
    lines = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in (0, 1)]
    for line in lines:
        assert line["out"] == [0, 1, 4]
        assert line["plan"] == [0, 1, 1]
        assert line["wall"] >= 1.4
    waiter = next(line for line in lines if line["rank"] == 1)
    assert waiter["cpu"] < 0.5, f"rank 1 used {waiter['cpu']:.2f} s of CPU while waiting"
