"""Run by ``tests/test_parallel.py`` under ``mpiexec -n N``: the executor with several ranks per
task, on plain tasks and on a UCS test.

    mpiexec -n 4 python tests/mpi_ranks_per_test.py groups OUT_DIR
    mpiexec -n 2 python tests/mpi_ranks_per_test.py ucs OUT_DIR SPECIMEN_DIR

*groups*: an executor with 2 ranks per task maps five tasks with costs; every task reports the
world ranks of the group that ran it (gathered over the task's communicator) and the size of
that communicator. Every rank writes ``OUT_DIR/groups-rank<r>.json`` with what it got back and
the plan :func:`fjcal.parallel.schedule` makes over the groups; an executor with 3 ranks per
task (not a divisor of 4) must raise ``ValueError``.

*ucs*: the same UCS test (R = 10 specimen, fast rate) twice through the executor: with one
rank per task (a serial LAMMPS on rank 0, as a calibration runs it under ``mpiexec`` today)
and with 2 ranks per task (one LAMMPS decomposed over both ranks). Rank 0 writes
``OUT_DIR/ucs.json``: both results' macro-properties and the directories of both runs (their
time series are compared by the test); every rank writes the results it got back, which must
be the same on both ranks.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from fjcal.session import preload_mpi


def _group_task(k: int, comm) -> dict:
    from mpi4py import MPI

    ranks = comm.allgather(MPI.COMM_WORLD.Get_rank())
    return {"task": k, "ranks": ranks, "size": comm.Get_size()}


def groups(out: Path) -> None:
    from fjcal.parallel import MPIExecutor, schedule, task_comm

    ex = MPIExecutor(ranks_per_task=2)
    comm = task_comm(ex)
    costs = [1.0, 3.0, 2.0, 2.5, 0.5]
    got = ex.map(lambda k: _group_task(k, comm), list(range(5)), costs)
    bad = ""
    try:
        MPIExecutor(ranks_per_task=3)
    except ValueError as exc:
        bad = str(exc)
    (out / f"groups-rank{ex.rank}.json").write_text(
        json.dumps(
            {
                "rank": ex.rank,
                "group": ex.group,
                "groups": ex.groups,
                "results": got,
                "plan": schedule(costs, ex.groups),
                "bad": bad,
            }
        )
    )


def ucs(out: Path, specimen: Path) -> None:
    from fjcal.config import Loading, Micro
    from fjcal.lab import run_ucs
    from fjcal.parallel import MPIExecutor, task_comm
    from fjcal.specimen import load_specimen

    spec = load_specimen(specimen)
    loading = Loading(step_strain=1.0e-6, sample_every=50)
    micro = Micro()
    results = {}
    for k in (1, 2):
        ex = MPIExecutor(ranks_per_task=k)
        comm = task_comm(ex)
        run_dir = out / f"ucs-k{k}"
        # the defaults bind this pass's run_dir and comm (ex.map runs the task before the loop
        # moves on, so the late-binding closure was right too, but only by that accident)
        [result] = ex.map(
            lambda _, d=run_dir, c=comm: run_ucs(spec, micro, loading, d, comm=c), [0]
        )
        results[k] = {
            "macro": result.macro(),
            "success": result.success,
            "steps": result.steps,
            "run_dir": str(run_dir),
        }
    rank = MPIExecutor().rank
    (out / f"ucs-rank{rank}.json").write_text(json.dumps(results))


def main(argv: list[str]) -> int:
    preload_mpi()
    what, out = argv[0], Path(argv[1])
    if what == "groups":
        groups(out)
    else:
        ucs(out, Path(argv[2]))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
