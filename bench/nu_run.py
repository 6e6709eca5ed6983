"""Diagnostic UCS / tension runs for the nu and sigma_ci study (issue 11 item 2, issue 10).

Runs the package's own lab tests (``fjcal.lab.run_ucs`` / ``run_tension``) with the deck text
patched for diagnostics, so that the measured macro-properties are the package's and the extra
outputs can be post-processed (``bench/nu_estimators.py``):

* ``--dump-every N``: ``traj.dump`` (id x y of every disc every N steps from the zeroing of the
  strains on) and ``ref_all.dump`` (every disc at the zeroing), for other strain estimators;
* ``--joint-every N``: ``jtraj.dump`` (per joint: ids, bonded elements, fn, fs, moment, gap,
  relative rotation theta_b, shear displacement every N steps) and ``joints0.dump`` at zeroing;
* variants (model experiments, not package options):
  ``freeze_rotation`` (from the zeroing on the discs do not rotate: ``fix nve`` instead of
  ``nve/sphere``, spins zeroed), ``no_pair`` (no linear contacts between unjoined discs:
  ``neigh_modify exclude type 1 1``), ``resmode1`` (``bond_style flatjoint ... resmode 1``);
* ``--rmul``: the specimen's lambda replaced (the joints are installed afresh, stress-free, when
  the deck reads the data file, so the packing is unchanged);
* ``--stop-fraction F --peak-strain E``: stop at ``F * E`` axial strain (E and nu only; the
  run then ends with status ``no_peak`` and the time series is kept).

Usage::

    python bench/nu_run.py ucs SPECIMEN OUT [--case inputs/rewan.yaml] [--variant freeze_rotation]
        [--rmul 1.0] [--dump-every 1000] [--joint-every 10000] [--step-strain 1.1e-8]

Writes OUT/result.json (the package's result) and OUT/diag.json (the options used).
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from fjcal import lab
from fjcal.config import load_case, load_micro
from fjcal.lab import deck as deck_mod
from fjcal.specimen import load_specimen

log = logging.getLogger("bench.nu_run")

VARIANTS = ("freeze_rotation", "no_pair", "resmode1")
_ZERO_MARK = {
    "ucs": "variable        sa equal 0.5*(v_top_sig+v_bottom_sig)",
    "tension": "variable        ea equal (v_sep-v_L0)/v_L0",
}


def patch_deck(
    text: str, test: str, *, dump_every: int, joint_every: int, variants: tuple[str, ...]
) -> str:
    """The deck text with the diagnostic outputs and model variants (see the module doc)."""
    mark = _ZERO_MARK[test]
    if mark not in text:
        raise SystemExit(f"deck of {test}: marker line {mark!r} not found; template changed?")
    extra = [mark, "# ---- nu_run diagnostics ----"]
    extra.append(
        "write_dump      all custom ${run_dir}/ref_all.dump id x y radius "
        "modify sort id format float %.17g"
    )
    extra.append(
        "write_dump      all local ${run_dir}/joints0.dump c_joint_atoms[1] "
        "c_joint_atoms[2] c_joint_atoms[3] c_jdiag[1] c_jdiag[2] c_jdiag[3] c_jdiag[4] "
        "c_jdiag[5] c_jdiag[6] c_jdiag[7]"
    )
    if dump_every:
        extra.append(f"dump            traj all custom {dump_every} ${{run_dir}}/traj.dump id x y")
        extra.append("dump_modify     traj sort id format float %.12g")
    if joint_every:
        extra.append(
            f"dump            jtraj all local {joint_every} ${{run_dir}}/jtraj.dump "
            "c_joint_atoms[1] c_joint_atoms[2] c_jdiag[1] c_jdiag[2] c_jdiag[3] "
            "c_jdiag[4] c_jdiag[5] c_jdiag[6] c_jdiag[7]"
        )
    if "freeze_rotation" in variants:
        group = "all" if test == "ucs" else "mobile"
        extra += [
            "unfix           integrate",
            f"fix             integrate {group} nve",
            "set             group all omega 0.0 0.0 0.0",
        ]
    text = text.replace(mark, "\n".join(extra), 1)
    cmark = "compute         joint_force all bond/local"
    if cmark not in text:
        raise SystemExit("deck: compute joint_force line not found")
    text = text.replace(
        cmark, "compute         jdiag all bond/local b1 b2 b3 b4 b5 b6 b7\n" + cmark, 1
    )
    if "no_pair" in variants:
        line = "neigh_modify    delay 0"
        if line not in text:
            raise SystemExit("deck: neigh_modify line not found")
        text = text.replace(line, "neigh_modify    exclude type 1 1\n" + line, 1)
    if "resmode1" in variants:
        import re

        text, n = re.subn(r"(bond_style      flatjoint nr \d+ seed \d+)", r"\1 resmode 1", text)
        if n != 1:
            raise SystemExit("deck: bond_style line not found")
    return text


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("test", choices=("ucs", "tension"))
    p.add_argument("specimen", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--case", type=Path, default=ROOT / "inputs" / "rewan.yaml")
    p.add_argument("--micro", type=Path, help="micro-properties (default: the case's)")
    p.add_argument("--variant", action="append", default=[], choices=VARIANTS)
    p.add_argument("--rmul", type=float, help="replace the specimen's lambda")
    p.add_argument("--step-strain", type=float)
    p.add_argument("--sample-every", type=int)
    p.add_argument("--seating", type=float, help="UCS seating stress, Pa")
    p.add_argument("--dump-every", type=int, default=0)
    p.add_argument("--joint-every", type=int, default=0)
    p.add_argument("--stop-fraction", type=float, help="stop at this fraction of --peak-strain")
    p.add_argument("--peak-strain", type=float)
    p.add_argument("--kratio", type=float, help="replace micro kratio")
    args = p.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")

    case = load_case(args.case)
    micro = load_micro(args.micro) if args.micro else case.micro
    if args.kratio:
        micro = replace(micro, kratio=args.kratio)
    loading = case.loading
    if args.step_strain:
        loading = replace(loading, step_strain=args.step_strain)
    if args.sample_every:
        loading = replace(loading, sample_every=args.sample_every)
    if args.stop_fraction:
        if not args.peak_strain:
            raise SystemExit("--stop-fraction needs --peak-strain")
        loading = replace(loading, max_strain=args.stop_fraction * args.peak_strain)
    spec = load_specimen(args.specimen)
    if args.rmul:
        spec = replace(spec, packing=replace(spec.packing, rmul=args.rmul))
    variants = tuple(args.variant)
    for name in ("dump_every", "joint_every"):
        n = getattr(args, name)
        if n and n % loading.sample_every:
            raise SystemExit(
                f"--{name.replace('_', '-')} {n}: must be a multiple of "
                f"sample_every {loading.sample_every}"
            )

    original = deck_mod.render_template
    calls = []

    def patched(test: str, context):  # type: ignore[no-untyped-def]
        calls.append(test)
        return patch_deck(
            original(test, context),
            test,
            dump_every=args.dump_every,
            joint_every=args.joint_every,
            variants=variants,
        )

    # every module that holds its own reference to the renderer (fjcal.lab.run renders the decks)
    import fjcal.lab.registry as registry_mod
    import fjcal.lab.run as run_mod

    for mod in (deck_mod, run_mod, registry_mod):
        mod.render_template = patched
    params = {}
    if args.seating and args.test == "ucs":
        params["seating_stress"] = args.seating
    run = lab.run_ucs if args.test == "ucs" else lab.run_tension
    args.out.mkdir(parents=True, exist_ok=True)
    result = run(spec, micro, loading, args.out, **params)
    if not calls:
        raise SystemExit(
            "the deck patch was never applied (the renderer moved?): the variants "
            "and dumps asked for are not in this run"
        )
    info = {
        "specimen": str(args.specimen.resolve()),
        "case": str(args.case.resolve()),
        "variants": list(variants),
        "rmul": spec.packing.rmul,
        "micro": micro.to_dict(),
        "loading": loading.to_dict(),
        "seating": args.seating,
        "dump_every": args.dump_every,
        "joint_every": args.joint_every,
        "success": result.success,
        "reason": result.reason,
        "status": result.status,
        "wall_time": result.wall_time,
        "specimen_seed": spec.seed,
    }
    (args.out / "diag.json").write_text(json.dumps(info, indent=1), encoding="utf-8")
    log.info(
        "%s %s: success %s (%s), %.0f s",
        args.test,
        args.out,
        result.success,
        result.reason,
        result.wall_time,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
