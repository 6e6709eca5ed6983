"""Open a fjcal lab-test run in OVITO: the discs, their flat joints as bonds, and the cracks.

A run folder (``fjcal test ... --out RUN``, or a stage folder ``RUN/stage02`` of a triaxial
series) holds three dumps written at the end of the test:

* ``final.dump`` (``dump custom``): the discs. OVITO reads it as it is (id, type, position,
  radius, velocity, spin, per-atom stress).
* ``joints.dump`` (``dump local``, one row per flat joint: ``id1 id2 type dist fn fs
  bonded``): OVITO's dump local reader needs to be told that the rows are bonds and which
  column is what ("File column mapping ... is empty" otherwise). Here they become the bonds of
  the discs, with the properties ``Bond Type`` (1 bonded, 2 slit, 3 gapped), ``Distance`` (m),
  ``Normal Force`` and ``Shear Force`` (N per metre of thickness; normal force compression
  positive, as the bond style's), ``Bonded
  Elements`` (how many of the joint's N_r elements are still bonded) and, from
  ``cracks.dump``, ``Tensile Cracks`` and ``Shear Cracks`` (its elements that failed so) and a
  ``Color`` by state: intact grey, partly broken orange, fully broken red.
* ``cracks.dump`` (``dump local``, one row per element failure: ``step id1 id2 element mode x
  y``): a second set of points at the failure positions, ``Crack Mode`` 1 (tension, blue) or 2
  (shear, red), with ``Step`` and ``Element``.

Both sets are static data (no file readers, no Python modifiers), so the session file this
script writes opens in the free OVITO desktop application::

    pip install ovito                                 # OVITO's Python module (not needed by fjcal)
    python workflows/ovito_open.py RUN                # writes RUN/run.ovito: open it in OVITO
    python workflows/ovito_open.py RUN --png RUN/specimen-ovito.png   # and renders a picture

From Python, :func:`load_run` returns the two :class:`ovito.data.DataCollection` objects and
:func:`add_to_scene` puts them in OVITO's scene.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

JOINT_COLUMNS = ("id1", "id2", "type", "dist", "fn", "fs", "bonded")
"""Columns of ``joints.dump`` (``inputs/templates/common.lmp.j2``)."""

CRACK_COLUMNS = ("step", "id1", "id2", "element", "mode", "x", "y")
"""Columns of ``cracks.dump``."""

BOND_TYPES = {1: "bonded", 2: "slit", 3: "gapped"}

_INTACT, _PARTLY, _BROKEN = (0.55, 0.55, 0.55), (1.0, 0.6, 0.0), (0.85, 0.1, 0.1)
_MODE_COLORS = {1: (0.15, 0.35, 0.9), 2: (0.85, 0.1, 0.1)}


def read_dump_local(path: Path, columns: tuple[str, ...]) -> np.ndarray:
    """The rows of a LAMMPS ``dump local`` file as a float array (n, len(columns)).

    Raises
    ------
    ValueError
        The file's ENTRIES line names other columns (a dump of another fjcal version).
    """
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    try:
        start = next(k for k, line in enumerate(lines) if line.startswith("ITEM: ENTRIES"))
    except StopIteration:
        raise ValueError(f"{path}: no 'ITEM: ENTRIES' line (not a LAMMPS dump local)") from None
    names = tuple(lines[start].split()[2:])
    if names != columns:
        raise ValueError(f"{path}: columns {' '.join(names)}; expected {' '.join(columns)}")
    rows = [line.split() for line in lines[start + 1 :] if line.strip()]
    return np.array(rows, dtype=float).reshape(-1, len(columns))


def _crack_counts(joints: np.ndarray, cracks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tensile and shear element failures of each joint (matched by its disc pair)."""
    index = {(min(a, b), max(a, b)): k for k, (a, b) in enumerate(joints[:, :2].astype(int))}
    tensile = np.zeros(len(joints), dtype=np.int32)
    shear = np.zeros(len(joints), dtype=np.int32)
    for a, b, mode in cracks[:, [1, 2, 4]].astype(int):
        k = index.get((min(a, b), max(a, b)))
        if k is None:
            continue
        (tensile if mode == 1 else shear)[k] += 1
    return tensile, shear


def load_run(run_dir: str | Path):
    """The discs with their joints as bonds, and the cracks, of one run folder.

    Returns
    -------
    (ovito.data.DataCollection, ovito.data.DataCollection)
        The discs (particles of ``final.dump``) with the joints as bonds; the cracks as
        particles at their failure positions.

    Raises
    ------
    FileNotFoundError
        The folder has no ``final.dump`` (the message lists stage folders of a triaxial
        series).
    """
    from ovito.data import DataCollection
    from ovito.io import import_file
    from ovito.modifiers import LoadTrajectoryModifier

    run = Path(run_dir)
    final = run / "final.dump"
    if not final.is_file():
        stages = sorted(p.name for p in run.glob("stage*") if (p / "final.dump").is_file())
        hint = f" (a triaxial series: open one of {', '.join(stages)})" if stages else ""
        raise FileNotFoundError(f"{final}: not found{hint}")
    pipeline = import_file(str(final))
    bonds = LoadTrajectoryModifier()
    bonds.source.load(
        str(run / "joints.dump"),
        columns=[
            "Particle Identifiers.1",
            "Particle Identifiers.2",
            "Bond Type",
            "Distance",
            "Normal Force",
            "Shear Force",
            "Bonded Elements",
        ],
    )
    pipeline.modifiers.append(bonds)
    discs = pipeline.compute().clone()

    joints = read_dump_local(run / "joints.dump", JOINT_COLUMNS)
    cracks = read_dump_local(run / "cracks.dump", CRACK_COLUMNS)
    b = discs.particles_.bonds_
    if b.count != len(joints):
        raise ValueError(
            f"{run}: OVITO read {b.count} bonds from joints.dump, it lists {len(joints)}"
        )
    tensile, shear = _crack_counts(joints, cracks)
    b.create_property("Tensile Cracks", data=tensile)
    b.create_property("Shear Cracks", data=shear)
    bonded = np.asarray(b["Bonded Elements"], dtype=int)
    nr = max(int(bonded.max(initial=0)), 1)
    color = np.where((bonded == nr)[:, None], _INTACT, _PARTLY)
    color[(bonded == 0) & (tensile + shear > 0)] = _BROKEN
    b.create_property("Color", data=color)
    types = b.bond_types_
    for t in types.types_:
        t.name = BOND_TYPES.get(t.id, t.name)

    crack_set = DataCollection()
    crack_set.create_cell(np.array(discs.cell[...]), pbc=tuple(discs.cell.pbc))
    crack_set.cell_.is2D = True
    points = crack_set.create_particles(count=len(cracks))
    points.create_property(
        "Position", data=np.column_stack([cracks[:, 5], cracks[:, 6], np.zeros(len(cracks))])
    )
    points.create_property("Crack Mode", data=cracks[:, 4].astype(np.int32))
    points.create_property("Step", data=cracks[:, 0].astype(np.int64))
    points.create_property("Element", data=cracks[:, 3].astype(np.int32))
    d_min = float(np.min(discs.particles["Radius"])) if discs.particles.count else 1.0
    points.create_property("Radius", data=np.full(len(cracks), 0.35 * d_min))
    points.create_property(
        "Color",
        data=np.array([_MODE_COLORS.get(int(m), (0.0, 0.0, 0.0)) for m in cracks[:, 4]]).reshape(
            -1, 3
        ),
    )
    return discs, crack_set


def add_to_scene(run_dir: str | Path):
    """Put the run's discs (with joints) and cracks into OVITO's scene; the two pipelines."""
    from ovito.pipeline import Pipeline, StaticSource

    discs, cracks = load_run(run_dir)
    out = []
    for data in (discs, cracks):
        pipeline = Pipeline(source=StaticSource(data=data))
        pipeline.add_to_scene()
        out.append(pipeline)
    vis = out[0].compute().particles.bonds.vis
    vis.width = 0.25 * float(np.mean(discs.particles["Radius"]))
    vis.use_particle_colors = False
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path, help="run folder of a lab test (with final.dump)")
    parser.add_argument("--save", type=Path, help="session file (default: RUN/run.ovito)")
    parser.add_argument("--png", type=Path, help="also render a picture (Tachyon, software)")
    args = parser.parse_args(argv)
    try:
        import ovito
        from ovito.vis import TachyonRenderer, Viewport
    except ImportError:
        print("ovito_open: the ovito Python module is missing (pip install ovito)", file=sys.stderr)
        return 2
    try:
        pipelines = add_to_scene(args.run)
    except (FileNotFoundError, ValueError) as exc:
        print(f"ovito_open: {exc}", file=sys.stderr)
        return 2
    session = args.save or args.run / "run.ovito"
    ovito.scene.save(str(session))
    print(
        f"wrote {session}: {pipelines[0].compute().particles.count} discs, "
        f"{pipelines[0].compute().particles.bonds.count} joints, "
        f"{pipelines[1].compute().particles.count} cracks"
    )
    if args.png is not None:
        viewport = Viewport(type=Viewport.Type.Top)
        viewport.zoom_all()
        try:
            viewport.render_image(
                filename=str(args.png), size=(600, 1000), renderer=TachyonRenderer()
            )
        except RuntimeError as exc:  # e.g. no Vulkan loader on a headless machine
            print(
                f"ovito_open: rendering failed: {' '.join(str(exc).split())[:300]}", file=sys.stderr
            )
            return 1
        print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
