"""The calibration's lab: real LAMMPS tests on the packings of a calibration, packed once.

:class:`LammpsLab` implements :class:`fjcal.calibrate.evaluations.Lab`. :meth:`LammpsLab.prepare`
packs the specimens of the given seeds (default: the case seed) or reuses the ones there, after
checking that they were packed from the same inputs: the case seed's in ``RUN/specimen``, every
other seed's (the replicates of ``calibration.replicates``, the held-out packings of the
verification) in ``RUN/specimens/<seed>``; missing packings are made side by side over the MPI
ranks, one serial packing per rank. Call it, on every rank, before the tests that use them (the
calibration does): :meth:`LammpsLab.run` refuses seeds it has not prepared. For every evaluation
it runs the requested tests on every seed's packing in ``RUN/evals/<key>/<test>``, one directory
per micro-properties, test and seed, so that a test finished before a calibration was killed is
reused on resume. All tests of one evaluation (the UCS and tension tests and every triaxial
stage, on every packing) are independent tasks handed to the executor at once, so under
``mpiexec -n N`` they run side by side on N ranks, each a serial LAMMPS, or on N / K groups of K
ranks with ``parallel.ranks_per_test = K`` (each test one LAMMPS decomposed over its group:
:mod:`fjcal.parallel`). The tests come from :data:`fjcal.lab.TESTS`.

The triaxial confining stresses are fixed by the targets: ``n`` stages evenly spaced from 0 to
``sigma3_max_ratio * sigma_c`` (target), so they do not depend on the UCS of the same
evaluation and every stage can start at once.
"""

from __future__ import annotations

import functools
import json
import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fjcal.calibrate.record import evaluation_key
from fjcal.config import Case, Loading, Micro
from fjcal.parallel import Executor, SerialExecutor, task_comm

__all__ = ["LabNotPreparedError", "LammpsLab", "PackingFailedError", "SpecimenMismatchError"]

log = logging.getLogger(__name__)


class SpecimenMismatchError(ValueError):
    """RUN/specimen was packed from other inputs than the case now given."""


class LabNotPreparedError(RuntimeError):
    """:meth:`LammpsLab.run` was called before :meth:`LammpsLab.prepare` (for its seeds)."""


class PackingFailedError(RuntimeError):
    """A packing of the calibration could not be made (the message names its seed)."""


@dataclass(frozen=True)
class _Task:
    """One lab test as a picklable, pure callable: inputs in, typed result out.

    ``kind`` names a test of :data:`fjcal.lab.TESTS`; a task with ``sigma3`` is one stage of
    that test (the triaxial series runs as independent stages). Called with the communicator
    its LAMMPS runs on (:func:`fjcal.parallel.task_comm` of the executor; ``None``:
    MPI_COMM_WORLD).
    """

    kind: str
    specimen_dir: Path
    micro: Micro
    loading: Loading
    out_dir: Path
    seed: int
    sigma3: float | None = None

    def __call__(self, comm: Any = None) -> Any:
        from fjcal.lab import TESTS
        from fjcal.specimen import load_specimen

        done = self._finished()
        if done is not None:
            log.info("reusing the finished %s test in %s", self.kind, self.out_dir)
            return done

        spec = load_specimen(self.specimen_dir)
        test = TESTS[self.kind]
        if self.sigma3 is None:
            return test.run(spec, self.micro, self.loading, self.out_dir, seed=self.seed, comm=comm)
        assert test.stage is not None, f"{self.kind} has no stages"
        return test.stage(
            spec, self.micro, self.loading, self.sigma3, self.out_dir, seed=self.seed, comm=comm
        )

    def _finished(self) -> Any:
        """The result already in ``out_dir`` from the same inputs (a resumed run), or None."""
        from fjcal.lab.results import read_result

        path = self.out_dir / "result.json"
        if not path.is_file():
            return None
        try:
            result = read_result(path)
        except (ValueError, KeyError, TypeError, OSError):
            return None
        same = (
            result.micro == self.micro
            and result.loading == self.loading
            and result.seed == self.seed
            and result.test == self.kind
            and (self.sigma3 is None or getattr(result, "sigma3", None) == self.sigma3)
        )
        return result if same and result.success else None


def _run(task: _Task, comm: Any = None) -> Any:
    return task(comm)


@dataclass(frozen=True)
class _PackTask:
    """One packing as a picklable callable (runs serially on its rank)."""

    case: Case
    seed: int
    out_dir: Path
    max_particles: int | None = None

    def __call__(self, _: object = None) -> str:
        from fjcal.specimen import MAX_PARTICLES, pack

        log.info("packing seed %d into %s (once per calibration)", self.seed, self.out_dir)
        limit = MAX_PARTICLES if self.max_particles is None else self.max_particles
        try:
            pack(
                self.case.packing,
                self.out_dir,
                seed=self.seed,
                micro=self.case.micro,
                max_particles=limit,
            )
        except Exception as exc:  # name the packing that failed on every rank
            raise PackingFailedError(
                f"packing seed {self.seed} into {self.out_dir} failed: {exc}"
            ) from exc
        return str(self.out_dir)


def _run_pack(task: _PackTask, comm: Any = None) -> str:
    """Run ``task`` once per rank group: with several ranks per test (``comm`` of more than one
    rank) the group's first rank packs (a packing is serial) and tells the others how it went."""
    if comm is None or comm.Get_size() == 1:
        return task()
    error: Exception | None = None
    if comm.Get_rank() == 0:
        try:
            task()
        except Exception as exc:  # noqa: BLE001 - re-raised below on every rank, none waits
            error = exc
    error = comm.bcast(error, root=0)
    if error is not None:
        raise error
    return str(task.out_dir)


def _cost(task: _Task, sigma3_max: float) -> float:
    """Relative run time of ``task`` for the MPI schedule (a UCS test = 1): a finished test is
    only read back; a test as :attr:`fjcal.lab.LabTest.cost`, a stage as
    :func:`fjcal.lab.triaxial.stage_cost`."""
    from fjcal.lab import TESTS
    from fjcal.lab.triaxial import stage_cost

    if (task.out_dir / "result.json").is_file():
        return 0.01
    if task.sigma3 is not None:
        return stage_cost(task.sigma3, sigma3_max)
    cost = TESTS[task.kind].cost
    assert cost is not None, f"{task.kind} runs as stages"
    return cost


class LammpsLab:
    """Runs the lab tests of a calibration through LAMMPS.

    Parameters
    ----------
    case
        The validated case (packing, loading, targets, seed).
    out_dir
        The calibration run directory.
    executor
        Where the tests run (serial, or over MPI ranks); see :mod:`fjcal.parallel`.
    resume
        Reuse ``RUN/specimen`` if it exists (it is always reused when its inputs match).
    max_particles
        Refuse to pack a specimen expected to hold more discs (default
        :data:`fjcal.specimen.MAX_PARTICLES`).

    Call :meth:`prepare` (on every rank) before :meth:`run`.
    """

    def __init__(
        self,
        case: Case,
        out_dir: str | Path,
        *,
        executor: Executor | None = None,
        resume: bool = False,
        max_particles: int | None = None,
    ) -> None:
        self.case = case
        self.out_dir = Path(out_dir)
        self.executor = executor if executor is not None else SerialExecutor()
        self.resume = resume
        self.max_particles = max_particles
        self._specimen_dirs: dict[int, Path] = {}

    # ------------------------------------------------------------------ specimen

    def specimen_path(self, seed: int) -> Path:
        """Where the packing of ``seed`` lives: ``RUN/specimen`` for the case seed,
        ``RUN/specimens/<seed>`` for any other."""
        if seed == self.case.seed:
            return self.out_dir / "specimen"
        return self.out_dir / "specimens" / str(seed)

    def prepare(self, seeds: tuple[int, ...] | None = None) -> Path:
        """Pack the specimens of ``seeds`` (default: the case seed), or check and reuse them.

        Every rank calls it: the root rank checks the packings already there, the missing ones
        are packed side by side over the ranks (minutes each at R = 20), one serial packing per
        rank. Calling it again for prepared seeds does nothing.

        Returns
        -------
        Path
            The first seed's specimen directory (``RUN/specimen`` for the case seed).

        Raises
        ------
        SpecimenMismatchError
            A packing there was made from other inputs than the case.
        PackingFailedError
            A packing could not be made (wrapped in :class:`fjcal.parallel.TaskError` under
            MPI).
        """
        wanted = tuple(int(sd) for sd in (seeds or (self.case.seed,)))
        todo = [sd for sd in wanted if sd not in self._specimen_dirs]
        if todo:
            plan: tuple[list[_PackTask], str] = ([], "")
            if self.executor.is_root:
                plan = self._plan_packings(todo)
            missing, mismatch = self._bcast(plan)
            if mismatch:  # raised on every rank, so that none waits for the others
                raise SpecimenMismatchError(mismatch)
            if missing:
                pack_one = functools.partial(_run_pack, comm=task_comm(self.executor))
                self.executor.map(pack_one, missing, [1.0] * len(missing))
            self.executor.barrier()
            for sd in todo:
                self._specimen_dirs[sd] = self.specimen_path(sd)
        return self._specimen_dirs[wanted[0]]

    def _plan_packings(self, seeds: list[int]) -> tuple[list[_PackTask], str]:
        """The packings still to make, and the first mismatch of a packing already there."""
        missing: list[_PackTask] = []
        for sd in seeds:
            info_file = self.specimen_path(sd) / "specimen.json"
            if not info_file.is_file():
                missing.append(_PackTask(self.case, sd, self.specimen_path(sd), self.max_particles))
                continue
            try:
                self._check_specimen(json.loads(info_file.read_text()), sd)
            except SpecimenMismatchError as exc:
                return [], str(exc)
            log.info("reusing the specimen in %s", info_file.parent)
        return missing, ""

    def _bcast(self, value: Any) -> Any:
        """The root rank's ``value`` on every rank (the root alone reads the files)."""
        comm = getattr(self.executor, "comm", None)
        return value if comm is None else comm.bcast(value, root=0)

    @property
    def specimen_dir(self) -> Path:
        """``RUN/specimen`` (the case seed's packing) once :meth:`prepare` has made or checked it.

        Raises
        ------
        LabNotPreparedError
            Before :meth:`prepare`.
        """
        return self._prepared(self.case.seed)

    def _prepared(self, seed: int) -> Path:
        if seed not in self._specimen_dirs:
            raise LabNotPreparedError(
                f"{self.specimen_path(seed)}: LammpsLab.prepare() has not been called for seed "
                f"{seed} (it packs or checks the specimens; call it on every rank before run())"
            )
        return self._specimen_dirs[seed]

    def _check_specimen(self, info: Mapping[str, Any], seed: int) -> None:
        wanted = self.case.packing.to_dict()
        found = info.get("packing", {})
        diff = {k: (found.get(k), v) for k, v in wanted.items() if found.get(k) != v}
        if info.get("seed") != seed:
            diff["seed"] = (info.get("seed"), seed)
        if diff:
            text = ", ".join(f"{k}: {a!r} there, {b!r} now" for k, (a, b) in sorted(diff.items()))
            raise SpecimenMismatchError(
                f"{self.specimen_path(seed)} was packed from other inputs ({text}); "
                "use a new --out directory or the original case file"
            )

    # ------------------------------------------------------------------ tests

    def sigma3_stages(self) -> tuple[float, ...]:
        """The triaxial confining stresses (Pa), fixed by the target sigma_c."""
        from fjcal.lab import triaxial_sigma3

        return triaxial_sigma3(self.case.targets.effective()["sigma_c"], self.case.loading)

    def run(
        self, micro: Micro, tests: tuple[str, ...], seeds: tuple[int, ...] | None = None
    ) -> dict[str, list[Any]]:
        """Run ``tests`` (names of :data:`fjcal.lab.TESTS`) at ``micro`` on the packing of every
        seed of ``seeds`` (default: the case seed); results by test, one per seed in order.

        Raises
        ------
        LabNotPreparedError
            A seed :meth:`prepare` has not made or checked.
        fjcal.lab.LabError
            An unknown test name.
        """
        from fjcal.lab import TESTS, lab_test
        from fjcal.lab.triaxial import assemble_triaxial

        for name in tests:
            lab_test(name)
        seeds = tuple(int(sd) for sd in (seeds or (self.case.seed,)))
        spec_dirs = {sd: self._prepared(sd).resolve() for sd in seeds}
        values = micro.to_dict()
        evals = (self.out_dir / "evals").resolve()
        stages = self.sigma3_stages() if "triaxial" in tests else ()
        singles = [t for t, spec in TESTS.items() if spec.stage is None and t in tests]
        # one directory per (micro-properties, test, seed): a test finished before a kill is
        # reused; the tasks of every packing go to the executor at once
        tasks: list[tuple[tuple[str, int], _Task]] = []
        tri_dirs: dict[int, Path] = {}
        for sd in seeds:
            common = {
                "specimen_dir": spec_dirs[sd],
                "micro": micro,
                "loading": self.case.loading,
                "seed": sd,
            }
            for test in singles:
                out_dir = evals / evaluation_key(values, (test,), sd) / test
                tasks.append(((test, sd), _Task(kind=test, out_dir=out_dir, **common)))
            tri_dirs[sd] = evals / evaluation_key(values, ("triaxial",), sd) / "triaxial"
            for k, s3 in enumerate(stages):
                tasks.append(
                    (
                        (f"stage{k}", sd),
                        _Task(
                            kind="triaxial",
                            sigma3=s3,
                            out_dir=tri_dirs[sd] / f"stage{k:02d}",
                            **common,
                        ),
                    )
                )
        log.debug(
            "evaluation %s: %d tasks on %d rank(s), %d per test",
            evaluation_key(values, tests, seeds[0] if len(seeds) == 1 else list(seeds)),
            len(tasks),
            self.executor.size,
            getattr(self.executor, "ranks_per_task", 1),
        )
        costs = [_cost(task, stages[-1] if stages else 0.0) for _, task in tasks]
        run = functools.partial(_run, comm=task_comm(self.executor))
        done = self.executor.map(run, [task for _, task in tasks], costs)
        by_name = dict(zip((name for name, _ in tasks), done, strict=True))
        out: dict[str, list[Any]] = {t: [by_name[(t, sd)] for sd in seeds] for t in singles}
        if stages:
            sigma_c = self.case.targets.effective()["sigma_c"]
            out["triaxial"] = [
                assemble_triaxial(
                    [by_name[(f"stage{k}", sd)] for k in range(len(stages))],
                    sigma_c=sigma_c,
                    sigma3_max=stages[-1],
                    seed=sd,
                    micro=micro,
                    loading=self.case.loading,
                    run_dir=tri_dirs[sd],
                    write=self.executor.is_root,
                )
                for sd in seeds
            ]
        return {t: out[t] for t in TESTS if t in out}
