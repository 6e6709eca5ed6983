"""The lab tests by name: the one list the CLI, the calibration lab and the deck API read.

:data:`TESTS` maps each test name (``"ucs"``, ``"tension"``, ``"triaxial"``) to a
:class:`LabTest`: its deck parameters, its result class, its run function and, for the triaxial
series, the run of one confined stage. :func:`deck_context` and :func:`render_deck` are the deck
API by test name.

>>> from fjcal.lab import TESTS                                         # doctest: +SKIP
>>> result = TESTS["ucs"].run(specimen, micro, loading, "runs/ucs")     # doctest: +SKIP
>>> result.macro()                                                      # doctest: +SKIP
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from fjcal.config import Loading, Micro
from fjcal.lab.deck import DeckParams, LabError, build_context, render_template
from fjcal.lab.results import TensionResult, TestResult, TriaxialResult, UCSResult
from fjcal.lab.tension import TensionParams, run_tension
from fjcal.lab.triaxial import TriaxialParams, run_triaxial, run_triaxial_stage
from fjcal.lab.ucs import UCSParams, run_ucs
from fjcal.specimen.files import Specimen

__all__ = ["TESTS", "LabTest", "deck_context", "lab_test", "render_deck"]


@dataclass(frozen=True)
class LabTest:
    """One lab test.

    Attributes
    ----------
    name
        The test's name, also its deck template ``<name>.lmp.j2``.
    params
        Its deck parameters (validated keywords of ``run``).
    result
        The class of what ``run`` returns.
    run
        ``run(specimen, micro, loading, out_dir, *, seed=None, comm=None, progress=None,
        **params)`` (``progress``: a :class:`fjcal.lab.progress.Progress` for progress lines
        while the deck runs).
    cost
        Relative run time of one run for the MPI schedule (a UCS test = 1): tension stops at a
        tenth of the UCS peak stress. ``None`` for the triaxial series, whose tasks are its
        stages (:func:`fjcal.lab.triaxial.stage_cost`).
    stage
        Tests run as independent stages (triaxial): one stage,
        ``stage(specimen, micro, loading, sigma3, out_dir, *, seed=None, comm=None,
        progress=None, **params)``.
    """

    name: str
    params: type[DeckParams]
    result: type[TestResult]
    run: Callable[..., TestResult]
    cost: float | None = 1.0
    stage: Callable[..., TestResult] | None = None


TESTS: Mapping[str, LabTest] = MappingProxyType(
    {
        test.name: test
        for test in (
            LabTest("ucs", UCSParams, UCSResult, run_ucs, cost=1.0),
            LabTest("tension", TensionParams, TensionResult, run_tension, cost=0.5),
            LabTest(
                "triaxial",
                TriaxialParams,
                TriaxialResult,
                run_triaxial,
                cost=None,
                stage=run_triaxial_stage,
            ),
        )
    }
)
"""The lab tests by name, in the paper's order (read-only)."""


def lab_test(name: str) -> LabTest:
    """The test called ``name``.

    Raises
    ------
    LabError
        No test has that name (the message lists them).
    """
    try:
        return TESTS[name]
    except (KeyError, TypeError):
        raise LabError(f"test = {name!r}: must be one of {', '.join(TESTS)}") from None


def deck_context(
    test: str,
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    out_dir: str | os.PathLike[str],
    **params: Any,
) -> dict[str, Any]:
    """Every variable a test template needs (pure: reads the specimen files, runs nothing).

    Parameters
    ----------
    test
        ``"ucs"``, ``"tension"`` or ``"triaxial"``.
    specimen
        The specimen (or its directory).
    micro, loading
        Micro-properties and loading settings.
    out_dir
        Run directory the deck writes to (``run_dir``).
    **params
        Test parameters (:class:`~fjcal.lab.deck.DeckParams` and the test's own class); common:
        ``seed``, ``plugin``, ``region_fraction`` (0.8), ``vlimit_factor`` (20), ``stress_floor``
        (Pa), ``ke_limit`` (J/m), ``settle_samples`` (3), ``settle_max_steps``,
        ``thermo_every`` (0), ``timing`` (0; 1 writes LAMMPS's timer breakdown of every run to
        the log), ``ramp_steps`` (default: 5 transit times of a compression wave over the
        height); UCS: ``seating_stress`` (1e5 Pa); tension: ``grip_fraction`` (0.1),
        ``relax_steps``; triaxial: ``sigma3`` (Pa, required), ``seating_stress`` (1e5 Pa),
        ``wall_limit_fraction`` (0.5).

    Raises
    ------
    LabError
        Unknown test or parameter, or a parameter out of range.
    """
    return build_context(lab_test(test).params.parse(params), specimen, micro, loading, out_dir)


def render_deck(
    test: str,
    specimen: Specimen | str | os.PathLike[str],
    micro: Micro,
    loading: Loading,
    out_dir: str | os.PathLike[str],
    **params: Any,
) -> str:
    """The LAMMPS deck of one lab test, as text (pure: no LAMMPS, nothing written).

    See :func:`deck_context` for the parameters. The deck writes its outputs to ``out_dir``
    (``run_dir``; override with ``lmp -var run_dir DIR``).
    """
    return render_template(test, deck_context(test, specimen, micro, loading, out_dir, **params))
