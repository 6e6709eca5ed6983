"""Spreading independent lab tests over MPI ranks, one rank or a group of ranks per test.

fjcal runs SPMD: under ``mpiexec -n N`` (or Slurm's ``srun``) every rank executes the same
calibration driver. When the driver needs a batch of independent tests (the UCS and tension
tests of an iteration, or the stages of a triaxial series) it calls :meth:`Executor.map`.

* One rank per test (``ranks_per_task = 1``, the default): every task runs on one rank with its
  own serial LAMMPS (``comm=MPI.COMM_SELF``): task ``k`` on rank ``k % N``, or, when the caller
  gives estimated costs, the rank that :func:`schedule` (longest task first onto the
  least-loaded rank) picks on the root rank and broadcasts.
* ``K`` ranks per test (``ranks_per_task = K``, ``K`` dividing ``N``): MPI_COMM_WORLD is split
  into ``N / K`` groups of ``K`` consecutive ranks, each with its own communicator
  (:attr:`MPIExecutor.task_comm`); the tasks are scheduled onto the groups the same way, and
  every rank of a group runs the group's tasks together, one LAMMPS domain-decomposed over the
  group. Specimens too big for one core (R = 40-80) then run across cores and nodes inside one
  ``mpiexec`` / Slurm job.

The results are all-gathered, so every rank holds the same results in the same order and
takes the same next decision. Each test is deterministic given its inputs and its number of
ranks, so the outcome with one rank per test is identical to a serial run; only the wall time
changes. On K ranks a test follows another summation order of its forces: its results agree
with the serial ones to round-off until the first cracks, then diverge as a chaotic system
does (doc: ``tests/test_parallel.py`` and the issue-12 figures). Only the root rank writes
files; within a group, the group's first rank writes the test's files.

Without MPI (or with one rank) :class:`SerialExecutor` runs the tasks in order.

Code that runs on a communicator rather than an executor (a lab deck on ``comm``, which every
rank of ``comm`` runs together) asks :func:`is_root` whether it writes files and waits for the
others with :func:`barrier`; ``comm = None`` means MPI_COMM_WORLD when mpi4py is in use, and a
single process otherwise. A task learns the communicator to run its LAMMPS on from
:func:`task_comm` of the executor that runs it.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from typing import Any, Protocol, TypeVar

__all__ = [
    "Executor",
    "MPIExecutor",
    "SerialExecutor",
    "TaskError",
    "barrier",
    "get_executor",
    "is_root",
    "schedule",
    "task_comm",
    "with_ranks_per_task",
]

log = logging.getLogger(__name__)

T = TypeVar("T")
R = TypeVar("R")

_MPI_ENV_VARS = ("PMI_RANK", "PMI_SIZE", "OMPI_COMM_WORLD_SIZE", "SLURM_NTASKS", "PMIX_RANK")


class TaskError(RuntimeError):
    """A task raised on some rank; the message names the task and the rank."""


def _rank(comm: Any = None) -> int:
    """This process's rank on ``comm`` (``None``: MPI_COMM_WORLD if mpi4py is loaded, else 0)."""
    if comm is not None:
        return int(comm.Get_rank())
    if "mpi4py" in sys.modules:
        from mpi4py import MPI

        return int(MPI.COMM_WORLD.Get_rank())
    return 0


def is_root(comm: Any = None) -> bool:
    """Whether this process writes the files of a run on ``comm`` (its rank 0)."""
    return _rank(comm) == 0


def barrier(comm: Any = None) -> None:
    """Wait for every rank of ``comm`` (``None``: MPI_COMM_WORLD if MPI is running; else
    nothing to wait for)."""
    if comm is not None:
        comm.Barrier()
    elif "mpi4py" in sys.modules:
        from mpi4py import MPI

        if MPI.Is_initialized() and not MPI.Is_finalized():
            MPI.COMM_WORLD.Barrier()


class Executor(Protocol):
    """Runs independent tasks; the same interface serially and over MPI."""

    rank: int
    size: int

    @property
    def is_root(self) -> bool: ...

    @property
    def task_comm(self) -> Any: ...

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        costs: Sequence[float] | None = None,
    ) -> list[R]: ...

    def barrier(self) -> None: ...


def schedule(costs: Sequence[float], n_ranks: int) -> list[int]:
    """The rank of every task: longest processing time first onto the least-loaded rank.

    Ties go to the lower task index and the lower rank, so the plan is deterministic. With equal
    costs this is round-robin. Greedy LPT is within 4/3 of the optimal makespan (Graham 1969).
    """
    if n_ranks < 1:
        raise ValueError(f"n_ranks = {n_ranks}: must be >= 1")
    order = sorted(range(len(costs)), key=lambda k: (-float(costs[k]), k))
    load = [0.0] * n_ranks
    owner = [0] * len(costs)
    for k in order:
        rank = min(range(n_ranks), key=lambda r: (load[r], r))
        owner[k] = rank
        load[rank] += max(float(costs[k]), 0.0)
    return owner


class SerialExecutor:
    """Runs every task in this process, in order."""

    rank = 0
    size = 1
    ranks_per_task = 1

    @property
    def is_root(self) -> bool:
        return True

    @property
    def task_comm(self) -> Any:
        """``None``: a task's LAMMPS runs on MPI_COMM_WORLD (one process)."""
        return None

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        costs: Sequence[float] | None = None,
    ) -> list[R]:
        return [fn(item) for item in items]

    def barrier(self) -> None:
        return None


class MPIExecutor:
    """Tasks spread over the ranks of a communicator, or over groups of ``ranks_per_task``
    consecutive ranks, results all-gathered in task order.

    Parameters
    ----------
    comm
        The communicator of all ranks (default MPI_COMM_WORLD).
    ranks_per_task
        Ranks that run one task together (a LAMMPS decomposed over them); must divide the
        number of ranks.

    Raises
    ------
    ValueError
        ``ranks_per_task`` is not a positive divisor of the number of ranks.
    """

    def __init__(self, comm: Any = None, ranks_per_task: int = 1) -> None:
        from mpi4py import MPI

        self.comm = comm if comm is not None else MPI.COMM_WORLD
        self.rank = self.comm.Get_rank()
        self.size = self.comm.Get_size()
        k = ranks_per_task
        if isinstance(k, bool) or not isinstance(k, int) or k < 1 or self.size % k:
            raise ValueError(
                f"ranks per test = {k!r}: must be a positive divisor of the number of MPI "
                f"ranks ({self.size})"
            )
        self.ranks_per_task = k
        self.groups = self.size // k
        self.group = self.rank // k
        if k == 1:
            self._task_comm = MPI.COMM_SELF
        else:  # one communicator per group of k consecutive ranks (collective on comm)
            self._task_comm = self.comm.Split(self.group, self.rank)

    @property
    def is_root(self) -> bool:
        return self.rank == 0

    @property
    def task_comm(self) -> Any:
        """The communicator of this rank's group: ``MPI.COMM_SELF`` with one rank per task."""
        return self._task_comm

    def map(
        self,
        fn: Callable[[T], R],
        items: Sequence[T],
        costs: Sequence[float] | None = None,
    ) -> list[R]:
        items = list(items)
        if costs is None:
            owner = [k % self.groups for k in range(len(items))]
        else:
            if len(costs) != len(items):
                raise ValueError(f"{len(costs)} costs for {len(items)} tasks")
            # costs may come from file checks: the root's plan is the one every rank follows
            plan = schedule(costs, self.groups) if self.is_root else None
            owner = self.comm.bcast(plan, root=0)
        mine: dict[int, tuple[bool, Any]] = {}
        for k in (k for k in range(len(items)) if owner[k] == self.group):
            try:
                mine[k] = (True, fn(items[k]))
            except Exception as exc:  # reported on every rank below, never swallowed
                log.exception("task %d failed on rank %d", k, self.rank)
                mine[k] = (False, f"{type(exc).__name__}: {exc}")
        if self.rank % self.ranks_per_task:  # the group's first rank sends its results
            mine = {k: v for k, v in mine.items() if not v[0]}
        self._wait_for_all()
        gathered: list[dict[int, tuple[bool, Any]]] = self.comm.allgather(mine)
        results: list[Any] = [None] * len(items)
        for rank, part in enumerate(gathered):
            for k, (ok, value) in part.items():
                if not ok:
                    raise TaskError(f"task {k} of {len(items)} failed on rank {rank}: {value}")
                results[k] = value
        return results

    def barrier(self) -> None:
        self._wait_for_all()

    def _wait_for_all(self, poll: float = 0.05) -> None:
        """Wait for every rank without spinning: MPICH's blocking collectives poll at full
        speed, so a rank with no task left would burn a core that another rank, or another
        job on a shared machine, could use. A non-blocking barrier tested every ``poll``
        seconds costs nothing while waiting and at most ``poll`` seconds of latency."""
        request = self.comm.Ibarrier()
        while not request.Test():
            time.sleep(poll)


def launched_under_mpi(environ: Iterable[str] | None = None) -> bool:
    """Whether this process was started by an MPI launcher (mpiexec, srun)."""
    keys = set(environ if environ is not None else os.environ)
    return any(var in keys for var in _MPI_ENV_VARS)


def task_comm(executor: Any) -> Any:
    """The communicator a task's LAMMPS runs on under ``executor``: the executor's
    :attr:`~MPIExecutor.task_comm`; for an executor without one (anything with ``map``),
    ``MPI.COMM_SELF`` when it has more than one rank, else ``None`` (MPI_COMM_WORLD)."""
    if hasattr(executor, "task_comm"):
        return executor.task_comm
    if int(getattr(executor, "size", 1)) > 1:
        from mpi4py import MPI

        return MPI.COMM_SELF
    return None


def with_ranks_per_task(executor: Executor, ranks_per_task: int) -> Executor:
    """``executor`` with ``ranks_per_task`` ranks per task (itself if it has them already).

    Raises
    ------
    ValueError
        ``ranks_per_task`` does not divide the executor's number of ranks (a serial executor
        has one).
    """
    if ranks_per_task == getattr(executor, "ranks_per_task", 1):
        return executor
    comm = getattr(executor, "comm", None)
    if comm is None:
        size = int(getattr(executor, "size", 1))
        raise ValueError(
            f"ranks per test = {ranks_per_task!r}: must be a positive divisor of the number "
            f"of MPI ranks ({size}); start fjcal under mpiexec -n N with N a multiple of it"
        )
    return MPIExecutor(comm, ranks_per_task=ranks_per_task)


def get_executor(mode: str = "auto", ranks_per_task: int = 1) -> Executor:
    """The executor for this process.

    Parameters
    ----------
    mode
        ``"serial"``, ``"mpi"``, or ``"auto"`` (MPI when started by an MPI launcher with more
        than one rank, serial otherwise).
    ranks_per_task
        MPI ranks per task (see :class:`MPIExecutor`); more than one needs MPI.

    Raises
    ------
    ValueError
        A bad ``mode``, or ``ranks_per_task`` does not divide the number of ranks.
    """
    if mode not in ("auto", "serial", "mpi"):
        raise ValueError(f"executor mode = {mode!r}: must be one of 'auto', 'serial', 'mpi'")
    if mode == "serial" or (mode == "auto" and not launched_under_mpi()):
        return with_ranks_per_task(SerialExecutor(), ranks_per_task)
    from fjcal.session import preload_mpi

    preload_mpi()
    executor = MPIExecutor(ranks_per_task=ranks_per_task)
    if mode == "auto" and executor.size == 1:
        return SerialExecutor()
    log.info("running over %d MPI ranks, %d per test", executor.size, ranks_per_task)
    return executor
