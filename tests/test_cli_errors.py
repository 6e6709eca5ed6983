"""The CLI's error contract over a table of bad inputs (issue 9).

Every row is one command line of ``pack``, ``test``, ``calibrate``, ``report`` or
``import-fishtank`` with one thing wrong. Each must end with the exit code of its kind (2: the
input was refused and nothing was run; 1: the run failed), exactly one error line that names
the problem (the key, the file or the flag; asserted by a substring), and no traceback. The
rows run ``fjcal.cli.main`` in-process (fast) and a sample of them also as a subprocess
(``python -m fjcal.cli``), which is what a user sees.

None of these rows needs LAMMPS: every refusal happens before a deck runs. The rows that need
it (a LAMMPS error in a run) are at the end, marked ``lammps``.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml

from fjcal.cli import main
from fjcal.outdir import lock_output
from fjcal.specimen.files import SPECIMEN_FILE, VESSEL_FILE

ERROR_LINE = re.compile(r"^(\d\d:\d\d:\d\d error: |fjcal[a-z -]*: error: )")

GOOD_CASE = {
    "name": "tiny",
    "seed": 11,
    "packing": {"width": 0.016, "height": 0.032, "resolution": 8, "bcn": None},
    "micro": {"emod": 16.0e9, "kratio": 2.5, "ten": 6.0e6, "coh": 18.0e6, "fa": 43.0},
    "targets": {"E": 7.5e9, "nu": 0.22, "sigma_t": 2.0e6, "sigma_c": 14.0e6, "phi": 57.0},
    "loading": {"step_strain": 2.0e-7, "sample_every": 100, "triaxial_stages": 3},
}
GOOD_MICRO = {"micro": dict(GOOD_CASE["micro"])}


def _case(**changes) -> dict:
    """GOOD_CASE with ``section.key`` (or top-level) entries replaced (None removes them)."""
    case = json.loads(json.dumps(GOOD_CASE))
    for path, value in changes.items():
        section, _, key = path.partition("__")
        target = case if not key else case.setdefault(section, {})
        name = key or section
        if value is None:
            target.pop(name, None)
        else:
            target[name] = value
    return case


@pytest.fixture(scope="module")
def files(tmp_path_factory, fake_specimen) -> Path:
    """Every input file the rows name, in one folder."""
    d = tmp_path_factory.mktemp("bad-inputs")

    def write(name: str, data) -> None:
        text = data if isinstance(data, str) else yaml.safe_dump(data, sort_keys=False)
        (d / name).write_text(text)

    write("good.yaml", GOOD_CASE)
    write("micro.yaml", GOOD_MICRO)
    write("syntax.yaml", "name: t\nmicro:\n  emod: [1, 2\n")
    write("tabs.yaml", "name: t\nmicro:\n\temod: 1.0\n")
    write("duplicate.yaml", "name: t\nmicro:\n  emod: 1.0e9\n  emod: 2.0e9\n")
    bomb = "a: &a [x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"{c}: &{c} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    )
    write("bomb.yaml", bomb)
    write("anchor.yaml", "name: &n tiny\n")
    write("merge.yaml", "name: t\nbase: &b {emod: 1.0e10}\nmicro:\n  <<: *b\n")
    write("empty.yaml", "# nothing\n")
    write("list.yaml", "- name: t\n")
    write("scalar.yaml", "just a string\n")
    write("deep.yaml", "name: t\nx: " + "[" * 5000 + "]" * 5000 + "\n")
    (d / "binary.yaml").write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    (d / "huge.yaml").write_text("name: t\n" + "#" * (1 << 20) + "\n")
    write("unknown-top.yaml", _case(loadng={"step_strain": 1e-7}))
    write("unknown-key.yaml", _case(loading__step_strian=1e-7))
    write("kratio.yaml", _case(micro__kratio=-1.0))
    write("name.yaml", _case(name="has space"))
    write("noname.yaml", _case(name=None))
    write("string-number.yaml", _case(micro__emod="ten GPa"))
    write("nan.yaml", "name: t\nmicro:\n  emod: .nan\n")
    write("gap0.yaml", _case(packing__gap0_sd=1e-5))
    write("cloud.yaml", _case(packing__cloud_porosity=0.6))
    write("fractions.yaml", _case(packing__slit_fraction=0.6, packing__gapped_fraction=0.5))
    write("sigma-c-t.yaml", _case(targets__sigma_t=20.0e6))
    write("density.yaml", _case(packing__density=2.65))
    write("sigma0.yaml", _case(packing__sigma0=0.1))
    write("aspect.yaml", _case(packing__height=32.0))
    write("emod-gpa.yaml", _case(micro__emod=16.0))
    write("ten-big.yaml", _case(micro__ten=4.0e9))
    write("E-gpa.yaml", _case(targets__E=7.5))
    write("sigma-c-mpa.yaml", _case(targets__sigma_c=14.0, targets__sigma_t=2.0))
    write("sigma-t-mpa.yaml", _case(targets__sigma_t=2.0))
    write("unchecked-bad.yaml", _case(unchecked=["packing.densty"]))
    write("unchecked-str.yaml", _case(unchecked="packing.density"))
    write("micro-null.yaml", "micro:\n")
    write("micro-nokeys.yaml", {"porosity": 0.2, "colour": "red"})
    write("micro-gpa.yaml", {"micro": {**GOOD_MICRO["micro"], "emod": 16.0}})
    write("micro-unknown.yaml", {"emod": 1e10, "kratoi": 2.0})
    write(
        "result.json",
        json.dumps(
            {
                "test": "ucs",
                "success": True,
                "reason": "",
                "seed": 1,
                "micro": GOOD_MICRO["micro"],
                "loading": {},
            }
        ),
    )
    write(
        "calibration.json",
        json.dumps({"converged": True, "errors": {}, "micro": GOOD_MICRO["micro"], "macro": {}}),
    )
    fake_specimen(d / "spec")
    (d / "nospec").mkdir()
    fake_specimen(d / "spec-badjson")
    (d / "spec-badjson" / SPECIMEN_FILE).write_text("{not json")
    fake_specimen(d / "spec-keys")
    (d / "spec-keys" / SPECIMEN_FILE).write_text(json.dumps({"porosity": 0.2}))
    fake_specimen(d / "spec-nodata")
    (d / "spec-nodata" / VESSEL_FILE).unlink()
    fake_specimen(d / "spec-packing")
    info = json.loads((d / "spec-packing" / SPECIMEN_FILE).read_text())
    info["packing"]["kratio"] = 2.0
    (d / "spec-packing" / SPECIMEN_FILE).write_text(json.dumps(info))
    (d / "notadir").write_text("a file where a folder should be\n")
    (d / "full").mkdir()
    (d / "full" / "result.json").write_text("{}\n")
    (d / "run-nosummary").mkdir()
    (d / "run-badsummary").mkdir()
    (d / "run-badsummary" / "calibration.json").write_text("{truncated")
    (d / "run-listsummary").mkdir()
    (d / "run-listsummary" / "calibration.json").write_text("[1, 2]")
    (d / "run-badrecord").mkdir()
    (d / "run-badrecord" / "calibration.json").write_text(
        json.dumps({"converged": False, "errors": {}, "micro": GOOD_MICRO["micro"], "macro": {}})
    )
    (d / "run-badrecord" / "record.jsonl").write_text("{not a record\n")
    write("fish.p2dat", "fish define oops\n  this is not = = fish\n")
    (d / "fish.bin").write_bytes(b"\x00\x01\x02\xff\xfe")
    (d / "held").mkdir()
    (d / "exists.yaml").write_text("name: x\n")
    (d / "outdir").mkdir()
    (d / "levels.yaml").write_text(REWAN.read_text())  # the shipped case, with its levels
    return d


REWAN = Path(__file__).resolve().parents[1] / "inputs" / "rewan.yaml"


def test_pack_and_test_leave_out_the_levels_of_a_resolution_override() -> None:
    """`fjcal pack inputs/rewan.yaml --resolution 6` packs at R = 6: the levels (a calibration's
    business, whose last level must be the case's own resolution) are left out, not an error."""
    from fjcal.cli import _load_case

    case = _load_case(REWAN, 6, None, levels=False)
    assert case.packing.resolution == 6 and case.calibration.levels == ()
    assert len(_load_case(REWAN, None, None).calibration.levels) == 2


@dataclass(frozen=True)
class Row:
    """One bad command line: ``args`` (with ``{d}`` for the inputs folder and ``{o}`` for a
    fresh output path), the exit code and a substring of the error line."""

    id: str
    args: str
    code: int
    says: str


ROWS: list[Row] = [
    # ---------------------------------------------------------------- no command / arguments
    Row("no-command", "", 2, "required: command"),
    Row("unknown-command", "calibrat {d}/good.yaml --out {o}", 2, "invalid choice"),
    # -------------------------------------------------------------------------------- pack
    Row("pack-missing-case", "pack {d}/nope.yaml --out {o}", 2, "nope.yaml: file not found"),
    Row("pack-case-is-dir", "pack {d}/outdir --out {o}", 2, "is a directory"),
    Row("pack-syntax", "pack {d}/syntax.yaml --out {o}", 2, "syntax.yaml: YAML syntax error"),
    Row("pack-tabs", "pack {d}/tabs.yaml --out {o}", 2, "line 3"),
    Row("pack-duplicate-key", "pack {d}/duplicate.yaml --out {o}", 2, "duplicate key 'emod'"),
    Row("pack-alias-bomb", "pack {d}/bomb.yaml --out {o}", 2, "anchor &a is not allowed"),
    Row("pack-anchor", "pack {d}/anchor.yaml --out {o}", 2, "anchor &n is not allowed"),
    Row("pack-merge-key", "pack {d}/merge.yaml --out {o}", 2, "anchor &b is not allowed"),
    Row("pack-empty", "pack {d}/empty.yaml --out {o}", 2, "empty"),
    Row("pack-list", "pack {d}/list.yaml --out {o}", 2, "must be a mapping"),
    Row("pack-scalar", "pack {d}/scalar.yaml --out {o}", 2, "must be a mapping"),
    Row("pack-deep", "pack {d}/deep.yaml --out {o}", 2, "deep.yaml"),
    Row("pack-binary", "pack {d}/binary.yaml --out {o}", 2, "not a text file"),
    Row("pack-huge", "pack {d}/huge.yaml --out {o}", 2, "too large"),
    Row("pack-unknown-top-key", "pack {d}/unknown-top.yaml --out {o}", 2, "loadng"),
    Row("pack-unknown-key", "pack {d}/unknown-key.yaml --out {o}", 2, "loading.step_strian"),
    Row("pack-negative-kratio", "pack {d}/kratio.yaml --out {o}", 2, "micro.kratio = -1.0"),
    Row("pack-bad-name", "pack {d}/name.yaml --out {o}", 2, "name = 'has space'"),
    Row("pack-no-name", "pack {d}/noname.yaml --out {o}", 2, "name: required"),
    Row("pack-string-number", "pack {d}/string-number.yaml --out {o}", 2, "micro.emod"),
    Row("pack-nan", "pack {d}/nan.yaml --out {o}", 2, "micro.emod = nan"),
    Row("pack-gap0-sd", "pack {d}/gap0.yaml --out {o}", 2, "packing.gap0_sd"),
    Row("pack-cloud-porosity", "pack {d}/cloud.yaml --out {o}", 2, "packing.cloud_porosity"),
    Row("pack-fractions", "pack {d}/fractions.yaml --out {o}", 2, "gapped_fraction"),
    Row(
        "calibrate-resolution-vs-levels",
        "calibrate {d}/levels.yaml --resolution 40 --out {o}",
        2,
        "--resolution = 40: ",
    ),
    Row("pack-sigma-t-above-c", "pack {d}/sigma-c-t.yaml --out {o}", 2, "targets.sigma_c"),
    Row("pack-density-g-cm3", "pack {d}/density.yaml --out {o}", 2, "packing.density = 2.65"),
    Row("pack-sigma0-mpa", "pack {d}/sigma0.yaml --out {o}", 2, "packing.sigma0"),
    Row("pack-height-mm", "pack {d}/aspect.yaml --out {o}", 2, "packing.height / packing.width"),
    Row("pack-emod-gpa", "pack {d}/emod-gpa.yaml --out {o}", 2, "micro.emod = 16.0 Pa"),
    Row("pack-ten-above-emod", "pack {d}/ten-big.yaml --out {o}", 2, "micro.emod / micro.ten"),
    Row("pack-E-gpa", "pack {d}/E-gpa.yaml --out {o}", 2, "targets.E = 7.5 Pa"),
    Row(
        "pack-sigma-c-mpa", "pack {d}/sigma-c-mpa.yaml --out {o}", 2, "targets.E / targets.sigma_c"
    ),
    Row(
        "pack-sigma-t-mpa",
        "pack {d}/sigma-t-mpa.yaml --out {o}",
        2,
        "targets.sigma_c / targets.sigma_t",
    ),
    Row("pack-unchecked-unknown", "pack {d}/unchecked-bad.yaml --out {o}", 2, "packing.densty"),
    Row("pack-unchecked-string", "pack {d}/unchecked-str.yaml --out {o}", 2, "unchecked ="),
    Row("pack-resolution-0", "pack {d}/good.yaml --out {o} --resolution 0", 2, "--resolution"),
    Row(
        "pack-resolution-text", "pack {d}/good.yaml --out {o} --resolution many", 2, "--resolution"
    ),
    Row("pack-seed-negative", "pack {d}/good.yaml --out {o} --seed -1", 2, "--seed"),
    Row("pack-no-out", "pack {d}/good.yaml", 2, "--out"),
    Row("pack-out-is-file", "pack {d}/good.yaml --out {d}/notadir", 2, "not a directory"),
    Row(
        "pack-out-under-file",
        "pack {d}/good.yaml --out {d}/notadir/spec",
        2,
        "cannot create the folder",
    ),
    Row("pack-out-not-empty", "pack {d}/good.yaml --out {d}/full", 2, "not empty"),
    # -------------------------------------------------------------------------------- test
    Row(
        "test-unknown-test",
        "test shear {d}/spec --micro {d}/micro.yaml --out {o}",
        2,
        "invalid choice",
    ),
    Row("test-no-micro", "test ucs {d}/spec --out {o}", 2, "--micro"),
    Row(
        "test-missing-micro",
        "test ucs {d}/spec --micro {d}/nope.yaml --out {o}",
        2,
        "nope.yaml: file not found",
    ),
    Row(
        "test-micro-specimen-json",
        "test ucs {d}/spec --micro {d}/spec/specimen.json --out {o}",
        2,
        "specimen description",
    ),
    Row(
        "test-micro-result-json",
        "test ucs {d}/spec --micro {d}/result.json --out {o}",
        2,
        "lab-test result",
    ),
    Row(
        "test-micro-calibration-json",
        "test ucs {d}/spec --micro {d}/calibration.json --out {o}",
        2,
        "calibration summary",
    ),
    Row(
        "test-micro-case-typo",
        "test ucs {d}/spec --micro {d}/unknown-key.yaml --out {o}",
        2,
        "loading.step_strian",
    ),
    Row(
        "test-micro-null",
        "test ucs {d}/spec --micro {d}/micro-null.yaml --out {o}",
        2,
        "micro: is empty",
    ),
    Row(
        "test-micro-no-keys",
        "test ucs {d}/spec --micro {d}/micro-nokeys.yaml --out {o}",
        2,
        "holds no micro-properties",
    ),
    Row(
        "test-micro-unknown-key",
        "test ucs {d}/spec --micro {d}/micro-unknown.yaml --out {o}",
        2,
        "micro.kratoi",
    ),
    Row(
        "test-micro-gpa",
        "test ucs {d}/spec --micro {d}/micro-gpa.yaml --out {o}",
        2,
        "micro.emod = 16.0 Pa",
    ),
    Row("test-micro-list", "test ucs {d}/spec --micro {d}/list.yaml --out {o}", 2, "not a mapping"),
    Row(
        "test-micro-bomb", "test ucs {d}/spec --micro {d}/bomb.yaml --out {o}", 2, "is not allowed"
    ),
    Row(
        "test-bad-case",
        "test ucs {d}/spec --micro {d}/micro.yaml --case {d}/kratio.yaml --out {o}",
        2,
        "micro.kratio",
    ),
    Row(
        "test-case-missing",
        "test ucs {d}/spec --micro {d}/micro.yaml --case {d}/nope.yaml --out {o}",
        2,
        "nope.yaml",
    ),
    Row(
        "test-missing-specimen",
        "test ucs {d}/nowhere --micro {d}/micro.yaml --out {o}",
        2,
        "specimen directory not found",
    ),
    Row(
        "test-no-specimen-json",
        "test ucs {d}/nospec --micro {d}/micro.yaml --out {o}",
        2,
        "specimen.json not found",
    ),
    Row(
        "test-specimen-bad-json",
        "test ucs {d}/spec-badjson --micro {d}/micro.yaml --out {o}",
        2,
        "not valid JSON",
    ),
    Row(
        "test-specimen-missing-keys",
        "test ucs {d}/spec-keys --micro {d}/micro.yaml --out {o}",
        2,
        "missing keys",
    ),
    Row(
        "test-specimen-no-data",
        "test ucs {d}/spec-nodata --micro {d}/micro.yaml --out {o}",
        2,
        "vessel state not found",
    ),
    Row(
        "test-specimen-bad-packing",
        "test ucs {d}/spec-packing --micro {d}/micro.yaml --out {o}",
        2,
        "packing.kratio",
    ),
    Row(
        "test-sigma3-negative",
        "test triaxial {d}/spec --micro {d}/micro.yaml --out {o} --sigma3=-2e6 --sigma3 0",
        2,
        "-2e6 must be a finite stress >= 0 (Pa)",
    ),
    Row(
        "test-sigma3-negative-spaced",
        "test triaxial {d}/spec --micro {d}/micro.yaml --out {o} --sigma3 -2e6 --sigma3 0",
        2,
        "argument --sigma3: expected one argument",
    ),
    Row(
        "test-sigma3-nan",
        "test triaxial {d}/spec --micro {d}/micro.yaml --out {o} --sigma3 nan --sigma3 0",
        2,
        "--sigma3",
    ),
    Row(
        "test-sigma3-text",
        "test triaxial {d}/spec --micro {d}/micro.yaml --out {o} --sigma3 2MPa",
        2,
        "--sigma3",
    ),
    Row(
        "test-sigma3-single",
        "test triaxial {d}/spec --micro {d}/micro.yaml --out {o} --sigma3 2e6",
        2,
        ">= 2 confining stresses",
    ),
    Row(
        "test-sigma3-on-ucs",
        "test ucs {d}/spec --micro {d}/micro.yaml --out {o} --sigma3 2e6",
        2,
        "only the triaxial test",
    ),
    Row(
        "test-sigma-c-zero",
        "test triaxial {d}/spec --micro {d}/micro.yaml --out {o} --sigma-c 0",
        2,
        "--sigma-c",
    ),
    Row(
        "test-sigma-c-on-tension",
        "test tension {d}/spec --micro {d}/micro.yaml --out {o} --sigma-c 1e7",
        2,
        "only the triaxial test",
    ),
    Row(
        "test-step-strain-range",
        "test ucs {d}/spec --micro {d}/micro.yaml --out {o} --step-strain 0.1",
        2,
        "loading.step_strain = 0.1",
    ),
    Row(
        "test-step-strain-negative",
        "test ucs {d}/spec --micro {d}/micro.yaml --out {o} --step-strain=-1e-7",
        2,
        "loading.step_strain = -1e-07",
    ),
    Row(
        "test-seed-text", "test ucs {d}/spec --micro {d}/micro.yaml --out {o} --seed x", 2, "--seed"
    ),
    Row(
        "test-progress-negative",
        "test ucs {d}/spec --micro {d}/micro.yaml --out {o} --progress -5",
        2,
        "--progress",
    ),
    Row(
        "test-out-not-empty",
        "test ucs {d}/spec --micro {d}/micro.yaml --out {d}/full",
        2,
        "not empty",
    ),
    Row(
        "test-out-is-file",
        "test ucs {d}/spec --micro {d}/micro.yaml --out {d}/notadir",
        2,
        "not a directory",
    ),
    Row(
        "test-out-held",
        "test ucs {d}/spec --micro {d}/micro.yaml --out {d}/held --force",
        2,
        "in use by another fjcal run (pid",
    ),
    # --------------------------------------------------------------------------- calibrate
    Row("calibrate-missing-case", "calibrate {d}/nope.yaml --out {o}", 2, "nope.yaml"),
    Row("calibrate-negative-kratio", "calibrate {d}/kratio.yaml --out {o}", 2, "micro.kratio"),
    Row("calibrate-alias-bomb", "calibrate {d}/bomb.yaml --out {o}", 2, "is not allowed"),
    Row("calibrate-E-gpa", "calibrate {d}/E-gpa.yaml --out {o}", 2, "targets.E = 7.5 Pa"),
    Row("calibrate-sigma-c-mpa", "calibrate {d}/sigma-c-mpa.yaml --out {o}", 2, "targets.sigma_c"),
    Row(
        "calibrate-tolerance",
        "calibrate {d}/good.yaml --out {o} --tolerance 0.7",
        2,
        "calibration.tolerance",
    ),
    Row("calibrate-method", "calibrate {d}/good.yaml --out {o} --method newton", 2, "--method"),
    Row("calibrate-parallel", "calibrate {d}/good.yaml --out {o} --parallel gpu", 2, "--parallel"),
    Row(
        "calibrate-resolution",
        "calibrate {d}/good.yaml --out {o} --resolution -3",
        2,
        "--resolution",
    ),
    Row(
        "calibrate-start-missing",
        "calibrate {d}/good.yaml --out {o} --start {d}/nope.yaml",
        2,
        "nope.yaml",
    ),
    Row(
        "calibrate-start-specimen",
        "calibrate {d}/good.yaml --out {o} --start {d}/spec/specimen.json",
        2,
        "specimen description",
    ),
    Row("calibrate-out-is-file", "calibrate {d}/good.yaml --out {d}/notadir", 2, "not a directory"),
    Row(
        "calibrate-out-held",
        "calibrate {d}/good.yaml --out {d}/held",
        2,
        "in use by another fjcal run (pid",
    ),
    # ------------------------------------------------------------------------------ report
    Row("report-missing-run", "report {d}/nowhere", 2, "not found"),
    Row("report-no-summary", "report {d}/run-nosummary", 2, "calibration.json"),
    Row("report-bad-summary", "report {d}/run-badsummary", 2, "not JSON"),
    Row("report-list-summary", "report {d}/run-listsummary", 2, "not a calibration summary"),
    Row("report-held", "report {d}/held", 2, "in use by another fjcal run (pid"),
    # --------------------------------------------------------------------- import-fishtank
    Row("import-missing-file", "import-fishtank {d}/nope.p2dat --out {o}.yaml", 2, "nope.p2dat"),
    Row("import-not-fish", "import-fishtank {d}/fish.p2dat --out {o}.yaml", 2, "fish.p2dat"),
    Row("import-binary", "import-fishtank {d}/fish.bin --out {o}.yaml", 2, "fish.bin"),
    Row("import-out-exists", "import-fishtank {d}/fish.p2dat --out {d}/exists.yaml", 2, "exists"),
    Row("import-no-files", "import-fishtank --out {o}.yaml", 2, "FILE"),
]


@pytest.fixture(autouse=True)
def _held_folder(files: Path):
    """``{d}/held`` is held by another writer, as a running command would hold it."""
    lock = lock_output(files / "held", command="fjcal test ucs (the test's holder)")
    yield
    lock.release()


def _run_main(argv: list[str], capsys) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = int(exc.code) if exc.code is not None else 0
    return code, capsys.readouterr().err


def _argv(row: Row, files: Path, out: Path) -> list[str]:
    text = row.args.replace("{d}", str(files)).replace("{o}", str(out))
    return text.split()


def _check(row: Row, code: int, err: str) -> str:
    errors = [line for line in err.splitlines() if ERROR_LINE.match(line)]
    assert "Traceback" not in err, err
    assert code == row.code, f"{row.id}: exit {code}, expected {row.code}:\n{err}"
    assert len(errors) == 1, f"{row.id}: {len(errors)} error lines:\n{err}"
    assert row.says in errors[0], f"{row.id}: {row.says!r} not in {errors[0]!r}"
    return errors[0]


@pytest.mark.parametrize("row", ROWS, ids=[r.id for r in ROWS])
def test_bad_input_ends_in_one_error_line(row: Row, files: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    code, err = _run_main(_argv(row, files, out), capsys)
    _check(row, code, err)
    if code == 2 and row.id not in ("pack-out-not-empty", "test-out-not-empty"):
        assert not out.exists() or not any(out.iterdir()), f"{row.id} wrote into --out"


def test_the_table_is_big_and_covers_every_command() -> None:
    assert len(ROWS) >= 60 and len({r.id for r in ROWS}) == len(ROWS)
    commands = {r.args.split()[0] for r in ROWS if r.args}
    assert {"pack", "test", "calibrate", "report", "import-fishtank"} <= commands


SUBPROCESS_ROWS = (
    "pack-alias-bomb",
    "pack-density-g-cm3",
    "test-micro-specimen-json",
    "test-sigma3-negative",
    "test-out-held",
    "calibrate-E-gpa",
    "report-bad-summary",
    "import-not-fish",
    "no-command",
)


@pytest.mark.parametrize("row_id", SUBPROCESS_ROWS)
def test_bad_input_as_a_user_runs_it(row_id: str, files: Path, tmp_path: Path) -> None:
    """The same contract from the process a user starts (exit code, stderr)."""
    row = next(r for r in ROWS if r.id == row_id)
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1"}
    proc = subprocess.run(
        [sys.executable, "-m", "fjcal.cli", *_argv(row, files, tmp_path / "o")],
        capture_output=True,
        text=True,
        env=env,
        check=False,
        timeout=120,
    )
    line = _check(row, proc.returncode, proc.stderr)
    if row_id == "test-out-held":
        assert str(os.getpid()) in line  # the holder is named by its pid


def test_verbose_shows_the_traceback(files: Path, capsys) -> None:
    code, err = _run_main(["report", str(files / "run-badsummary")], capsys)
    assert code == 2 and "Traceback" not in err
    code, err = _run_main(["--verbose", "report", str(files / "run-badsummary")], capsys)
    assert code == 2 and "Traceback" in err


def test_corrupt_record_line_is_a_warning(files: Path, capsys) -> None:
    """A record.jsonl line that does not parse (a run killed mid-write) is skipped with one
    warning naming the file and the line, by design (resume relies on it); no traceback."""
    code, err = _run_main(["report", str(files / "run-badrecord")], capsys)
    warnings = [line for line in err.splitlines() if " warning: " in line]
    assert code == 0 and "Traceback" not in err
    assert len(warnings) == 1 and "record.jsonl: truncated last line 1 ignored" in warnings[0]


# ------------------------------------------------------------------------ run failures (1)


def _allocate_too_much():
    return np.empty(1 << 50)  # 8 PiB: numpy refuses at once


@pytest.mark.parametrize(
    ("raise_", "code", "says"),
    [
        (_allocate_too_much, 1, "out of memory: Unable to allocate"),
        (
            lambda: __import__("fjcal.specimen.files", fromlist=["PackingError"]).PackingError(
                "grain scaling did not converge in 60 iterations"
            ),
            1,
            "did not converge",
        ),
        (
            lambda: __import__("fjcal.session", fromlist=["LammpsError"]).LammpsError(
                "ERROR: Lost atoms: original 142 current 140"
            ),
            1,
            "Lost atoms",
        ),
        (
            lambda: PermissionError(13, "Permission denied", "/x/vessel.data"),
            1,
            "/x/vessel.data: Permission denied",
        ),
        (
            lambda: OSError(28, "No space left on device", "/x/vessel.data"),
            1,
            "No space left on device",
        ),
        (lambda: KeyError("xlo"), 1, "internal error"),
    ],
    ids=[
        "numpy-allocation",
        "packing-error",
        "lammps-error",
        "permission",
        "disk-full",
        "internal",
    ],
)
def test_a_failed_run_ends_in_one_line(
    raise_, code, says, files: Path, tmp_path: Path, capsys, monkeypatch
) -> None:
    """Errors raised while running (here: by the packing) exit 1 with one line."""
    from fjcal.specimen import packing

    def pack(*args, **kwargs):
        exc = raise_()
        raise exc

    monkeypatch.setattr(packing, "pack", pack)
    code_, err = _run_main(["pack", str(files / "good.yaml"), "--out", str(tmp_path / "s")], capsys)
    _check(Row("run", "", code, says), code_, err)


# ------------------------------------------------------------ run failures with LAMMPS (1)


@pytest.mark.lammps
@pytest.mark.requires_plugin
def test_a_lammps_error_ends_in_one_line(files: Path, tmp_path: Path, fake_specimen) -> None:
    """A data file that parses in Python but not in LAMMPS (its header counts 5 atoms, it
    lists 4): the test fails with exit 1 and one error line with LAMMPS's own message; the
    run folder keeps the deck and result.json saying why."""
    spec = fake_specimen(tmp_path / "spec")
    vessel = spec / VESSEL_FILE
    vessel.write_text(vessel.read_text().replace("4 atoms", "5 atoms"))
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "fjcal.cli",
            "test",
            "ucs",
            str(spec),
            "--micro",
            str(files / "micro.yaml"),
            "--case",
            str(files / "good.yaml"),
            "--out",
            str(tmp_path / "ucs"),
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
        env={**os.environ, "OPENBLAS_NUM_THREADS": "1"},
    )
    line = _check(
        Row(
            "lammps",
            "",
            1,
            "ucs test failed: LAMMPS error: ERROR: Did not assign all atoms correctly",
        ),
        proc.returncode,
        proc.stderr,
    )
    assert "unstable" not in line  # "For more information" is no sign of a blown-up run
    result = json.loads((tmp_path / "ucs" / "result.json").read_text())
    assert not result["success"] and result["status"] == "error"
    assert (tmp_path / "ucs" / "ucs.lmp").is_file()
