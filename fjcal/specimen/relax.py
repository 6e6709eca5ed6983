"""Relaxation of an installed specimen with its flat joints active (paper Sect. 3.1).

After the joints are installed on the packed state, :func:`_relax` runs the packing deck with
``bond_style flatjoint`` (the same ``bond_style`` and ``bond_coeff`` lines as the lab decks,
from :mod:`fjcal.lammps_input`) and linear frictional contacts between unjoined discs: first in
the vessel until the mean unbalanced force is small (the vessel state, for compression tests),
then with the walls removed (the free state, for tension tests). FISHTank does the same in
``_mpFinalizationPhase``.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjcal.config import Micro, Packing
from fjcal.lammps_input import bond_coeff_lines, bond_style_line, num
from fjcal.session import open_lammps
from fjcal.specimen.driver import (
    _DAMPING,
    _SKIN_FRACTION,
    _TIMESTEP_FACTOR,
    _mechanics,
    _render,
    _Run,
    _serial_comm,
    _wall_specs,
)
from fjcal.specimen.files import THICKNESS, JointSet, PackingError, Walls, _box, write_data_file
from fjcal.timestep import (
    BodyStiffness,
    flatjoint_stiffness,
    linear_stiffness,
    timestep_limits,
    wall_stiffness,
)

log = logging.getLogger(__name__)

# relaxation with the flat joints (doc/formulation.md Sect. 1.8, FISHTank _mpFinalizationPhase)
_RELAX_CHUNK = 200
_RELAX_MIN_STEPS = 1_000
_RELAX_STEP_LIMIT = 100_000
_RELAX_RATIO_LIMIT = 8e-3  # mean unbalanced force / (sigma0 D_avg t)


def _relax_timestep(
    x: NDArray[np.float64],
    r: NDArray[np.float64],
    mass: NDArray[np.float64],
    joints: JointSet,
    micro: Micro,
    packing: Packing,
    pairs: NDArray[np.int64],
) -> float:
    """0.2 x t_crit of the joints, the unjoined contacts (linear, E* t) and a wall per disc."""
    kn_lin = micro.emod * THICKNESS
    k: BodyStiffness = flatjoint_stiffness(
        r, joints.pairs, micro.emod, micro.kratio, packing.rmul, positions=x
    )
    k = k + linear_stiffness(r, pairs, kn_lin, kn_lin / micro.kratio, positions=x)
    k = k + wall_stiffness(len(r), 2.0 * micro.emod * THICKNESS)
    return _TIMESTEP_FACTOR * timestep_limits(r, mass, k).critical


def _relax(
    x: NDArray[np.float64],
    r: NDArray[np.float64],
    joints: JointSet,
    packing: Packing,
    micro: Micro,
    work: Path,
    *,
    seed: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], dict[str, Any]]:
    """Relax with the joints active: in the vessel, then with the walls removed.

    ``seed`` is the specimen's: with it the joint strengths are drawn as the lab decks draw
    them on this specimen (:func:`fjcal.lammps_input.bond_style_line`).
    """
    walls = Walls(0.0, packing.width, 0.0, packing.height)
    mass = packing.density * math.pi * r**2 * THICKNESS
    installed = write_data_file(
        work / "installed.data",
        x,
        r,
        packing.density,
        _box(walls),
        joints,
        title="fjcal installed specimen",
    )
    kn_lin = micro.emod * THICKNESS
    wall_kn = 2.0 * micro.emod * THICKNESS
    contacts = _mechanics(x, r, kn_lin, wall_kn, walls).pairs
    joined = {(int(i), int(j)) for i, j in joints.pairs}
    unjoined = np.array(
        [p for p in contacts.tolist() if tuple(p) not in joined], dtype=np.int64
    ).reshape(-1, 2)
    dt = _relax_timestep(x, r, mass, joints, micro, packing, unjoined)
    deck = _render(
        joints=True,
        bond_style=bond_style_line(packing.nr, seed),
        data_file=str(installed),
        bond_coeffs=bond_coeff_lines(micro, packing),
        skin=num(_SKIN_FRACTION * packing.d_avg),
        kn=num(kn_lin),
        ks=num(kn_lin / micro.kratio),
        fric=num(micro.fric),
        wall_kn=num(wall_kn),
        walls=_wall_specs(walls),
        damping=num(_DAMPING),
        dt=num(dt),
    )
    f_ref = packing.sigma0 * packing.d_avg * THICKNESS
    info: dict[str, Any] = {"dt": dt, "wall_kn": wall_kn, "kn_unjoined": kn_lin}
    with open_lammps(comm=_serial_comm(), plugin=True) as lmp:
        lmp.commands_string(deck)
        run = _Run(lmp, packing.density)

        def settle(label: str) -> tuple[NDArray[np.float64], float, int]:
            start = run.steps
            while True:
                run.run(_RELAX_CHUNK)
                f = run.unbalanced_forces()
                ratio = float(np.hypot(f[:, 0], f[:, 1]).mean()) / f_ref
                done = run.steps - start
                if not math.isfinite(ratio):
                    raise PackingError(f"relaxation ({label}) became unstable after {done} steps")
                if done >= _RELAX_MIN_STEPS and ratio <= _RELAX_RATIO_LIMIT:
                    break
                if done >= _RELAX_STEP_LIMIT:
                    log.warning(
                        "relaxation (%s): force ratio %.3g > %g after %d steps",
                        label,
                        ratio,
                        _RELAX_RATIO_LIMIT,
                        done,
                    )
                    break
            _, xs, _ = run.state()
            log.info("relaxation (%s): force ratio %.3g after %d steps", label, ratio, done)
            return xs, ratio, done

        x_vessel, ratio_v, steps_v = settle("vessel")
        for spec in _wall_specs(walls):
            run.unfix(spec["name"])
        x_free, ratio_f, steps_f = settle("free")
    info.update(
        {
            "vessel": {"force_ratio": ratio_v, "steps": steps_v},
            "free": {"force_ratio": ratio_f, "steps": steps_f},
        }
    )
    return x_vessel, x_free, info
