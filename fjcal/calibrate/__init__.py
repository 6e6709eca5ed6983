"""Automated micro-property calibration (Tsang et al. 2023, Sect. 4), independent of LAMMPS.

:func:`calibrate` runs the paper's sequence against any :class:`Lab`. The modules, from the top:

``calibration``
    :func:`calibrate`: the levels of ``calibration.levels`` in order, the held-out
    verification, the run directory's summary (``calibration.json``, ``micro.yaml``), resume.
``sequence``
    One level's loop (:func:`~fjcal.calibrate.sequence.calibrate_level`): outer phi_b passes,
    the inner pairs, the final c_b adjustment, the closing evaluation of all targets, the
    verdict.
``pairs``
    The paper's Table 2 and Fig. 8 order as data (:data:`PAIRS`, :data:`INNER_ORDER`,
    :class:`PairSpec`, the sequence's :class:`State`) and the diagnosis of a pair that did not
    converge.
``evaluations``
    The lab boundary (:class:`Lab`, :class:`Measured`) and one evaluation on the
    calibration's packings: record replay, per-(test, packing) cache, lab call.
``ensemble``
    The mean and standard error of N packings' macro-properties; the held-out statistics.
``verification``
    The held-out verification: every test at the final micro-properties on packings the
    calibration never used.
``results``
    Typed outcomes: :class:`Step`, :class:`Progress`, :class:`PairResult`,
    :class:`CalibrationResult` (``calibration.json``).
``record``
    ``record.jsonl``/``record.csv``/``calibration.json``, evaluation keys, resume.
``solvers``, ``bracket``, ``rules``
    Ask/tell root finders (:func:`make_solver`): the shell, the shared bracket and its
    diagnostics, the step rule of each method.
``lammps_lab``
    The LAMMPS implementation of :class:`Lab` (the only module here that reaches the lab and
    the specimen; nothing above imports it).
"""

from __future__ import annotations

from fjcal.calibrate.calibration import LabFactory, calibrate, read_finished
from fjcal.calibrate.evaluations import CalibrationError, Lab, Measured
from fjcal.calibrate.pairs import INNER_ORDER, PAIRS, PairSpec, State
from fjcal.calibrate.record import CalibrationRecord, RecordError, evaluation_key, read_record
from fjcal.calibrate.results import CalibrationResult, PairResult, Progress, Step
from fjcal.calibrate.solvers import METHODS, RootResult, RootSolver, SolverError, make_solver

__all__ = [
    "INNER_ORDER",
    "METHODS",
    "PAIRS",
    "CalibrationError",
    "CalibrationRecord",
    "CalibrationResult",
    "Lab",
    "LabFactory",
    "Measured",
    "PairResult",
    "PairSpec",
    "Progress",
    "RecordError",
    "RootResult",
    "RootSolver",
    "SolverError",
    "State",
    "Step",
    "calibrate",
    "evaluation_key",
    "make_solver",
    "read_finished",
    "read_record",
]
