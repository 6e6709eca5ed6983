"""Automated micro-property calibration (Tsang et al. 2023, Sect. 4), independent of LAMMPS.

:func:`calibrate` runs the paper's sequence against any :class:`Lab`. The modules, from the top:

``sequence``
    :func:`calibrate` and the loop: outer phi_b passes, the inner pairs, the final c_b
    adjustment, the verification; the time estimate.
``pairs``
    The paper's Table 2 and Fig. 8 order as data (:data:`PAIRS`, :data:`INNER_ORDER`,
    :class:`PairSpec`, the sequence's :class:`State`) and the diagnosis of a pair that did not
    converge.
``evaluations``
    The lab boundary (:class:`Lab`, :class:`Measured`) and one evaluation: record replay,
    per-test cache, lab call.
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

from fjcal.calibrate.evaluations import CalibrationError, Lab, Measured
from fjcal.calibrate.pairs import INNER_ORDER, PAIRS, PairSpec, State
from fjcal.calibrate.record import CalibrationRecord, RecordError, evaluation_key, read_record
from fjcal.calibrate.results import CalibrationResult, PairResult, Progress, Step
from fjcal.calibrate.sequence import calibrate
from fjcal.calibrate.solvers import METHODS, RootResult, RootSolver, SolverError, make_solver

__all__ = [
    "INNER_ORDER",
    "METHODS",
    "PAIRS",
    "CalibrationError",
    "CalibrationRecord",
    "CalibrationResult",
    "Lab",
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
    "read_record",
]
