"""The specimen on disk, without LAMMPS: ``specimen.json``, the two data files, the constants.

What the lab and the packing share: :class:`Specimen` (a packed specimen directory, read back by
:func:`load_specimen`), :class:`Walls`, :class:`JointSet`, LAMMPS data files for ``atom_style
bpm/sphere`` (:func:`write_data_file`, :func:`read_data_file`), the out-of-plane thickness
:data:`THICKNESS`, the bond types (:data:`BOND_BONDED`, :data:`BOND_SLIT`, :data:`BOND_GAPPED`,
defined with their ``bond_coeff`` lines in :mod:`fjcal.lammps_input`), the file names, the box
margins and the errors.

Units are SI; 2D discs have unit thickness (t = 1 m). Data files store each disc's mass in the
density column as ``3 rho / (4 r)`` so that LAMMPS's sphere mass ``(4/3) pi r^3 density``
equals the disc mass ``rho pi r^2 t``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from fjcal import __version__
from fjcal.config import CaseError, Packing
from fjcal.lammps_input import BOND_BONDED, BOND_GAPPED, BOND_SLIT, num

__all__ = [
    "BOND_BONDED",
    "BOND_GAPPED",
    "BOND_SLIT",
    "BOX_MARGIN_X",
    "BOX_MARGIN_Y",
    "BOX_Z",
    "FREE_FILE",
    "SPECIMEN_FILE",
    "THICKNESS",
    "VESSEL_FILE",
    "JointSet",
    "PackingError",
    "PackingInputError",
    "Specimen",
    "SpecimenError",
    "SpecimenFileError",
    "Walls",
    "load_specimen",
    "read_data_file",
    "specimen_from_info",
    "write_data_file",
]

THICKNESS = 1.0
"""Out-of-plane thickness t of the 2D discs, m."""

SPECIMEN_FILE = "specimen.json"
VESSEL_FILE = "vessel.data"
FREE_FILE = "free.data"

BOX_MARGIN_X = 0.5  # box margin on each side, fraction of W (lateral walls move, dilation)
BOX_MARGIN_Y = 0.25  # box margin top and bottom, fraction of H (platens move)
BOX_Z = (-0.5 * THICKNESS, 0.5 * THICKNESS)

_REQUIRED_KEYS = (
    "porosity",
    "bcn",
    "joint_coordination",
    "n_particles",
    "n_joints",
    "seed",
    "gap_ratio_used",
    "walls",
    "packing",
    "sigma_m",
    "iterations",
    "relaxed",
    "files",
)


class SpecimenError(ValueError):
    """Invalid packing input or specimen directory (names the field, value and allowed range)."""


class SpecimenFileError(SpecimenError, FileNotFoundError):
    """A specimen directory lacks ``specimen.json`` or a saved state."""


class PackingError(RuntimeError):
    """The packing or relaxation run failed (no convergence, lost atoms, instability)."""


class PackingInputError(SpecimenError, CaseError):
    """Packing inputs that cannot give a specimen: too many particles, a loose cloud, a target
    stress at the edge of jamming. ``key`` names the case-file entry; as a
    :class:`~fjcal.config.CaseError` the command line reports it as bad input (exit 2)."""


# --------------------------------------------------------------------------------------------
# Public types


@dataclass(frozen=True)
class Walls:
    """Vessel wall positions, m."""

    xlo: float
    xhi: float
    ylo: float
    yhi: float

    @property
    def width(self) -> float:
        """Distance between the lateral walls, m."""
        return self.xhi - self.xlo

    @property
    def height(self) -> float:
        """Distance between the bottom and top walls, m."""
        return self.yhi - self.ylo

    def to_dict(self) -> dict[str, float]:
        """``{"xlo": ..., "xhi": ..., "ylo": ..., "yhi": ...}``."""
        return {"xlo": self.xlo, "xhi": self.xhi, "ylo": self.ylo, "yhi": self.yhi}


@dataclass(frozen=True)
class Specimen:
    """A packed specimen on disk: its directory, saved states and ``specimen.json``.

    Attributes
    ----------
    directory
        The specimen directory.
    vessel_data, free_data
        LAMMPS data files of the state in the vessel and of the free (vessel removed) state.
    packing
        The packing inputs it was made from.
    seed
        The seed it was made with.
    n_particles, n_joints
        Number of discs and of flat joints (all bond types).
    porosity
        ``1 - sum(pi r^2) / (W H)`` of the packed state.
    bcn
        Bond coordination number, bonded flat-joint elements per grain,
        ``2 N_r n_bonded / n_particles`` (PFC's definition, see the module docstring).
    joint_coordination
        Flat joints per grain, ``2 n_joints / n_particles``.
    gap_ratio_used
        Installation gap ``g_i / D_avg`` (D_avg of Eq 1).
    walls
        Vessel wall positions.
    sigma_m
        Mean wall stress at the end of packing, Pa (compression positive).
    iterations
        Grain-scaling iterations.
    relaxed
        Whether both states were relaxed with the flat joints active.
    info
        The whole ``specimen.json`` (read-only mapping).
    """

    directory: Path
    vessel_data: Path
    free_data: Path
    packing: Packing
    seed: int
    n_particles: int
    n_joints: int
    porosity: float
    bcn: float
    joint_coordination: float
    gap_ratio_used: float
    walls: Walls
    sigma_m: float
    iterations: int
    relaxed: bool
    info: Mapping[str, Any]


@dataclass(frozen=True)
class JointSet:
    """Flat joints chosen for one packed state.

    Attributes
    ----------
    pairs
        Joined disc pairs (i, j), 0-based, ``i < j``, sorted; shape (n, 2).
    types
        Bond type of each joint (:data:`BOND_BONDED`, :data:`BOND_SLIT`, :data:`BOND_GAPPED`).
    gaps
        Gap ``d - R_i - R_j`` of each joint at installation, m.
    installation_gap
        ``g_i``, m.
    """

    pairs: NDArray[np.int64]
    types: NDArray[np.int64]
    gaps: NDArray[np.float64]
    installation_gap: float

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(len(self.pairs))

    def count(self, bond_type: int) -> int:
        """Number of joints of one bond type."""
        return int(np.count_nonzero(self.types == bond_type))


# --------------------------------------------------------------------------------------------
# Data files


def _box(walls: Walls) -> tuple[tuple[float, float], tuple[float, float], tuple[float, float]]:
    """The simulation box around the vessel ``walls`` (margins :data:`BOX_MARGIN_X`, ...)."""
    mx = BOX_MARGIN_X * walls.width
    my = BOX_MARGIN_Y * walls.height
    return (walls.xlo - mx, walls.xhi + mx), (walls.ylo - my, walls.yhi + my), BOX_Z


def write_data_file(
    path: Path,
    x: NDArray[np.float64],
    r: NDArray[np.float64],
    density: float,
    box: tuple[tuple[float, float], tuple[float, float], tuple[float, float]],
    joints: JointSet | None = None,
    *,
    title: str = "fjcal specimen",
) -> Path:
    """Write a LAMMPS data file for ``atom_style bpm/sphere`` (2D discs, unit thickness).

    Atom ``k`` (1-based) is disc ``k - 1``; the density column is ``3 rho / (4 r)`` so that
    LAMMPS's sphere mass equals the disc mass ``rho pi r^2 t``. Bonds list the joints with the
    lower atom ID first. Numbers are written with round-trip precision and no timestamp.
    """
    n = len(r)
    lines = [
        (
            f"{title} (fjcal {__version__}; 2D discs, t = {THICKNESS:g} m; "
            "density column = 3 rho / (4 r) gives disc masses rho pi r^2 t)"
        ),
        "",
        f"{n} atoms",
        "1 atom types",
        f"{0 if joints is None else joints.n_joints} bonds",
        "3 bond types",
        "",
        f"{num(box[0][0])} {num(box[0][1])} xlo xhi",
        f"{num(box[1][0])} {num(box[1][1])} ylo yhi",
        f"{num(box[2][0])} {num(box[2][1])} zlo zhi",
        "",
        "Atoms # bpm/sphere",
        "",
    ]
    diam = (2.0 * np.asarray(r, dtype=float)).tolist()
    dens = (0.75 * density * THICKNESS / np.asarray(r, dtype=float)).tolist()
    xs = np.asarray(x, dtype=float)[:, 0].tolist()
    ys = np.asarray(x, dtype=float)[:, 1].tolist()
    lines += [f"{k + 1} 0 1 {diam[k]!r} {dens[k]!r} {xs[k]!r} {ys[k]!r} 0.0" for k in range(n)]
    if joints is not None and joints.n_joints:
        lines += ["", "Bonds", ""]
        lines += [
            f"{b + 1} {joints.types[b]} {joints.pairs[b, 0] + 1} {joints.pairs[b, 1] + 1}"
            for b in range(joints.n_joints)
        ]
    path = Path(path)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def read_data_file(path: Path) -> dict[str, NDArray[Any]]:
    """Read back a data file written by :func:`write_data_file`.

    Returns
    -------
    dict
        ``x`` (n, 2) positions, ``r`` (n,) radii, ``mass`` (n,) disc masses, ``bonds`` (m, 3)
        rows of (type, i, j) with 0-based disc indices.

    Raises
    ------
    SpecimenError
        A line of the Atoms or Bonds section does not parse (the file and line are named).
    """
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise SpecimenError(f"{file}: not a LAMMPS data file (not text: {exc.reason})") from None
    section = None
    atoms: list[list[float]] = []
    bonds: list[list[int]] = []
    for number, line in enumerate(text[1:], start=2):
        body = line.split("#")[0].strip()
        if not body:
            continue
        if body in ("Atoms", "Bonds"):
            section = body
            continue
        try:
            if section == "Atoms":
                atoms.append([float(v) for v in body.split()])
                if len(atoms[-1]) != 8:
                    raise ValueError(f"{len(atoms[-1])} columns, expected 8 (bpm/sphere)")
            elif section == "Bonds":
                bonds.append([int(v) for v in body.split()])
                if len(bonds[-1]) != 4:
                    raise ValueError(f"{len(bonds[-1])} columns, expected 4")
        except ValueError as exc:
            raise SpecimenError(
                f"{file}, line {number}: bad {section} line {body[:60]!r}: {exc}"
            ) from None
    a = np.array(atoms, dtype=float).reshape(-1, 8)
    a = a[np.argsort(a[:, 0])]
    r = 0.5 * a[:, 3]
    mass = a[:, 4] * 4.0 / 3.0 * math.pi * r**3
    b = np.array(bonds, dtype=np.int64).reshape(-1, 4)
    return {
        "x": a[:, 5:7].copy(),
        "r": r,
        "mass": mass,
        "bonds": np.column_stack([b[:, 1], b[:, 2] - 1, b[:, 3] - 1]),
    }


# --------------------------------------------------------------------------------------------
# load


def specimen_from_info(directory: Path, info: Mapping[str, Any]) -> Specimen:
    """The :class:`Specimen` that ``info`` (the ``specimen.json`` mapping) describes.

    Raises
    ------
    SpecimenError
        ``info`` lacks a key or holds a value of the wrong type.
    """
    try:
        w = info["walls"]
        return Specimen(
            directory=directory,
            vessel_data=directory / info["files"]["vessel"],
            free_data=directory / info["files"]["free"],
            packing=Packing.from_dict(info["packing"]),
            seed=int(info["seed"]),
            n_particles=int(info["n_particles"]),
            n_joints=int(info["n_joints"]),
            porosity=float(info["porosity"]),
            bcn=float(info["bcn"]),
            joint_coordination=float(info["joint_coordination"]),
            gap_ratio_used=float(info["gap_ratio_used"]),
            walls=Walls(float(w["xlo"]), float(w["xhi"]), float(w["ylo"]), float(w["yhi"])),
            sigma_m=float(info["sigma_m"]),
            iterations=int(info["iterations"]),
            relaxed=bool(info["relaxed"]),
            info=MappingProxyType(dict(info)),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise SpecimenError(
            f"{directory / SPECIMEN_FILE}: malformed specimen description: {exc!r}"
        ) from exc


def load_specimen(directory: Path) -> Specimen:
    """Load a specimen directory written by :func:`fjcal.specimen.pack`.

    Raises
    ------
    SpecimenFileError
        The directory, ``specimen.json`` or a data file it names is missing.
    SpecimenError
        ``specimen.json`` is not valid JSON or lacks required keys.
    """
    folder = Path(directory)
    if not folder.is_dir():
        raise SpecimenFileError(f"{folder}: specimen directory not found")
    meta = folder / SPECIMEN_FILE
    if not meta.is_file():
        raise SpecimenFileError(
            f"{meta}: {SPECIMEN_FILE} not found (is {folder} a specimen "
            "directory written by fjcal pack?)"
        )
    try:
        info = json.loads(meta.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise SpecimenError(f"{meta}: not valid JSON: {exc}") from exc
    if not isinstance(info, dict):
        raise SpecimenError(f"{meta}: must hold a JSON object")
    missing = [key for key in _REQUIRED_KEYS if key not in info]
    if missing:
        raise SpecimenError(f"{meta}: missing keys {', '.join(missing)}")
    specimen = specimen_from_info(folder, info)
    for label, path in (("vessel", specimen.vessel_data), ("free", specimen.free_data)):
        if not path.is_file():
            raise SpecimenFileError(f"{path}: {label} state not found (named in {meta})")
    return specimen
