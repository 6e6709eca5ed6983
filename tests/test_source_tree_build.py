"""Route (b): FLATJOINT installed into a LAMMPS source tree by lammps-src-patch/install.sh.

Two kinds of test:

* fast, always on: install.sh and ``--uninstall`` on a tiny fake LAMMPS tree made in tmp (the files
  it copies, the edited package lists, idempotence, exact restoration, refusals);
* opt-in, slow: copy a real LAMMPS source tree (``FJCAL_LAMMPS_SRC=/path/to/lammps``), run
  install.sh, build ``lmp`` with ``-D PKG_FLATJOINT=on`` and run the example deck. This takes
  several minutes on two cores, so CI leaves it out. ``FJCAL_BUILD_JOBS`` sets the build's ``-j``.
"""

from __future__ import annotations

import itertools
import os
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATCH = ROOT / "lammps-src-patch"
INSTALL_SH = PATCH / "install.sh"
PLUGIN_ONLY = {"flatjoint_plugin.cpp", "lammpsplugin_abi.h"}

FAKE_CMAKELISTS = """\
cmake_minimum_required(VERSION 3.16)
# a cut-down copy of the package lists in LAMMPS' cmake/CMakeLists.txt
set(STANDARD_PACKAGES
  ASPHERE
  BPM
  GRANULAR
  MOLECULE
  YAFF)

set(SUFFIX_PACKAGES CORESHELL GPU KOKKOS OPT INTEL OPENMP)

foreach(PKG ${STANDARD_PACKAGES})
  message(STATUS "package ${PKG}")
endforeach()
"""

# hand-written: FLATJOINT in alphabetical place; flatjoint right after bpm in the make list
CMAKE_LIST_AFTER = ["ASPHERE", "BPM", "FLATJOINT", "GRANULAR", "MOLECULE", "YAFF"]
MAKE_LIST_AFTER = ["molecule", "kspace", "bpm", "flatjoint", "granular", "phonon"]

FAKE_MAKEFILE = """\
# a cut-down copy of the package lists in LAMMPS' src/Makefile
PACKAGE = \\
\tmolecule \\
\tkspace \\
\tbpm \\
\tgranular \\
\tphonon

# NOTE: the last package must remain at the end

PACKMOST = \\
\tbpm \\
\tgranular
"""


# --------------------------------------------------------------------------------------------
# helpers


def _make_fake_tree(root: Path) -> Path:
    """Creates the smallest directory tree install.sh accepts as a LAMMPS source tree."""
    for sub in ("src/BPM", "cmake", "doc/src", "examples/bpm"):
        (root / sub).mkdir(parents=True)
    (root / "src" / "lammps.h").write_text("// fake\n", encoding="utf-8")
    (root / "src" / "BPM" / "bond_bpm.cpp").write_text("// fake\n", encoding="utf-8")
    (root / "src" / "Makefile").write_text(FAKE_MAKEFILE, encoding="utf-8")
    (root / "cmake" / "CMakeLists.txt").write_text(FAKE_CMAKELISTS, encoding="utf-8")
    (root / "doc" / "src" / "bond_bpm_rotational.rst").write_text("fake\n", encoding="utf-8")
    (root / "examples" / "bpm" / "in.bpm").write_text("# fake\n", encoding="utf-8")
    return root


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every file (with its bytes) and every directory (None) under root."""
    return {
        str(p.relative_to(root)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


def _run_install(tree: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        ["sh", str(INSTALL_SH), str(tree), *args], capture_output=True, text=True, check=False
    )


def _install_ok(tree: Path, *args: str) -> str:
    proc = _run_install(tree, *args)
    assert proc.returncode == 0, f"install.sh {args} failed:\n{proc.stdout}\n{proc.stderr}"
    return proc.stdout


def _cmake_package_list(text: str) -> list[str]:
    match = re.search(r"^\s*set\(STANDARD_PACKAGES(.*?)\)", text, flags=re.DOTALL | re.MULTILINE)
    assert match is not None, "no STANDARD_PACKAGES list"
    return match.group(1).split()


def _make_package_list(text: str) -> list[str]:
    lines = text.splitlines()
    start = lines.index("PACKAGE = \\")
    names = []
    for line in lines[start + 1 :]:
        names.append(line.strip().rstrip("\\").strip())
        if not line.rstrip().endswith("\\"):
            break
    return names


def _expected_sources() -> set[str]:
    return {p.name for p in (PATCH / "FLATJOINT").iterdir() if p.is_file()} - PLUGIN_ONLY


def _example_dir() -> Path:
    nested = PATCH / "examples" / "flatjoint"
    return nested if nested.is_dir() else PATCH / "examples"


# --------------------------------------------------------------------------------------------
# fast tests on a fake tree


@pytest.fixture
def fake_tree(tmp_path: Path) -> Path:
    return _make_fake_tree(tmp_path / "lammps")


def test_install_copies_package_docs_and_example(fake_tree: Path) -> None:
    out = _install_ok(fake_tree)

    installed = {p.name for p in (fake_tree / "src" / "FLATJOINT").iterdir()} - {".fjcal-installed"}
    assert installed == _expected_sources()
    assert {"bond_flatjoint.cpp", "bond_flatjoint.h"} <= installed
    assert not installed & PLUGIN_ONLY
    for name in installed:
        copied = (fake_tree / "src" / "FLATJOINT" / name).read_bytes()
        assert copied == (PATCH / "FLATJOINT" / name).read_bytes(), name

    for page in ("bond_flatjoint.rst", "compute_flatjoint_cracks.rst"):
        copied = fake_tree / "doc" / "src" / page
        assert copied.read_bytes() == (ROOT / "doc" / page).read_bytes(), page
    examples = {p.name for p in (fake_tree / "examples" / "flatjoint").iterdir()}
    assert examples == {p.name for p in _example_dir().iterdir() if p.is_file()}
    assert any(name.startswith("in.") for name in examples), examples

    # what was there before is untouched
    assert (fake_tree / "src" / "BPM" / "bond_bpm.cpp").read_text(encoding="utf-8") == "// fake\n"
    assert "added      src/FLATJOINT/bond_flatjoint.cpp" in out


def test_install_registers_package_with_cmake_and_make(fake_tree: Path) -> None:
    out = _install_ok(fake_tree)
    cmake_text = (fake_tree / "cmake" / "CMakeLists.txt").read_text(encoding="utf-8")
    # alphabetical place, once
    assert _cmake_package_list(cmake_text) == CMAKE_LIST_AFTER
    make_text = (fake_tree / "src" / "Makefile").read_text(encoding="utf-8")
    # after bpm (flat-joint decks use BPM styles), other lists untouched
    assert _make_package_list(make_text) == MAKE_LIST_AFTER
    assert make_text.count("flatjoint") == 1
    assert "added FLATJOINT to STANDARD_PACKAGES" in out


@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_edited_cmakelists_is_valid_cmake(fake_tree: Path) -> None:
    _install_ok(fake_tree)
    proc = subprocess.run(
        ["cmake", "-P", str(fake_tree / "cmake" / "CMakeLists.txt")],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    seen = re.findall(r"^-- package (\S+)$", proc.stdout, flags=re.MULTILINE)
    assert seen == CMAKE_LIST_AFTER


def test_install_twice_changes_nothing(fake_tree: Path) -> None:
    _install_ok(fake_tree)
    first = _snapshot(fake_tree)
    out = _install_ok(fake_tree)
    assert _snapshot(fake_tree) == first
    assert "added" not in out and "updated" not in out
    assert "unchanged  cmake/CMakeLists.txt" in out


def test_uninstall_restores_the_tree_exactly(fake_tree: Path) -> None:
    before = _snapshot(fake_tree)
    _install_ok(fake_tree)
    _install_ok(fake_tree)
    out = _install_ok(fake_tree, "--uninstall")
    assert _snapshot(fake_tree) == before
    assert "removed FLATJOINT from STANDARD_PACKAGES" in out
    # uninstalling again is harmless
    _install_ok(fake_tree, "--uninstall")
    assert _snapshot(fake_tree) == before


def test_uninstall_keeps_files_it_did_not_install(fake_tree: Path) -> None:
    _install_ok(fake_tree)
    log = fake_tree / "examples" / "flatjoint" / "log.lammps"
    log.parent.mkdir(exist_ok=True)
    log.write_text("a user's run\n", encoding="utf-8")
    out = _install_ok(fake_tree, "--uninstall")
    assert log.read_text(encoding="utf-8") == "a user's run\n"
    assert not (fake_tree / "src" / "FLATJOINT").exists()
    assert "kept       examples/flatjoint/" in out


def test_reinstall_removes_files_the_package_no_longer_has(fake_tree: Path) -> None:
    _install_ok(fake_tree)
    stale = fake_tree / "src" / "FLATJOINT" / "fix_flatjoint_old.cpp"
    stale.write_text("// from an older fjcal\n", encoding="utf-8")
    manifest = fake_tree / "src" / "FLATJOINT" / ".fjcal-installed"
    listed = manifest.read_text(encoding="utf-8")
    manifest.write_text(listed + "src/FLATJOINT/fix_flatjoint_old.cpp\n", encoding="utf-8")
    _install_ok(fake_tree)
    assert not stale.exists()
    assert "fix_flatjoint_old.cpp" not in manifest.read_text(encoding="utf-8")


def test_rejects_a_directory_that_is_not_a_lammps_tree(tmp_path: Path) -> None:
    (tmp_path / "src").mkdir()
    proc = _run_install(tmp_path)
    assert proc.returncode == 1
    assert "does not look like a LAMMPS source tree" in proc.stderr
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["src"]


def test_points_at_the_top_when_given_the_src_folder(fake_tree: Path) -> None:
    proc = _run_install(fake_tree / "src")
    assert proc.returncode == 1
    assert "pass the folder above it" in proc.stderr


def test_refuses_a_flatjoint_folder_it_did_not_make(fake_tree: Path) -> None:
    foreign = fake_tree / "src" / "FLATJOINT"
    foreign.mkdir()
    (foreign / "mine.cpp").write_text("// someone else's\n", encoding="utf-8")
    before = _snapshot(fake_tree)
    for args in ((), ("--uninstall",)):
        proc = _run_install(fake_tree, *args)
        assert proc.returncode == 1
        assert "was not installed by this script" in proc.stderr
    assert _snapshot(fake_tree) == before


def test_refuses_while_the_make_build_has_the_package_in_src(fake_tree: Path) -> None:
    copied_by_make = fake_tree / "src" / "bond_flatjoint.cpp"
    copied_by_make.write_text("// make yes-flatjoint\n", encoding="utf-8")
    proc = _run_install(fake_tree)
    assert proc.returncode == 1
    assert "no-flatjoint" in proc.stderr


def test_bad_arguments_print_usage(fake_tree: Path) -> None:
    for args in ([], [str(fake_tree), "--bogus"], [str(fake_tree), str(fake_tree)]):
        cmd = ["sh", str(INSTALL_SH), *args]
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        assert proc.returncode == 2, args
        assert "usage:" in proc.stderr


# --------------------------------------------------------------------------------------------
# slow, opt-in: a real LAMMPS build


def _thermo_rows(log: str) -> list[dict[str, float]]:
    """The thermo table(s) of a LAMMPS log as one list of rows (column name -> value)."""
    rows: list[dict[str, float]] = []
    header: list[str] | None = None
    for line in log.splitlines():
        words = line.split()
        if words[:1] == ["Step"]:
            header = words
            continue
        if header is None:
            continue
        if line.startswith("Loop time") or len(words) != len(header):
            header = None
            continue
        try:
            rows.append(dict(zip(header, map(float, words), strict=True)))
        except ValueError:
            header = None
    return rows


def _styles(help_text: str, kind: str) -> list[str]:
    """The style names listed under '* <kind> styles' in the output of ``lmp -h``."""
    section = re.split(rf"^\* {kind} styles:?\s*$", help_text, maxsplit=1, flags=re.MULTILINE)[1]
    return re.split(r"^\* ", section, maxsplit=1, flags=re.MULTILINE)[0].split()


def _copy_ignore(top: Path) -> Callable[[str, list[str]], set[str]]:
    """shutil.copytree filter: no .git, and at the top no build* folders or tarballs."""

    def ignore(directory: str, names: list[str]) -> set[str]:
        if Path(directory) != top:
            return {".git"} & set(names)
        return {n for n in names if n.startswith("build") or n == ".git" or n.endswith(".tar.gz")}

    return ignore


LAMMPS_SRC = os.environ.get("FJCAL_LAMMPS_SRC")


@pytest.mark.slow
@pytest.mark.skipif(not LAMMPS_SRC, reason="set FJCAL_LAMMPS_SRC to a LAMMPS source tree to run")
@pytest.mark.skipif(shutil.which("cmake") is None, reason="cmake not installed")
def test_lammps_builds_with_the_package_and_runs_the_example(tmp_path: Path) -> None:
    src = Path(str(LAMMPS_SRC)).resolve()
    tree = tmp_path / "lammps"
    shutil.copytree(src, tree, symlinks=True, ignore=_copy_ignore(src))
    _install_ok(tree)

    build = tree / "build"
    jobs = os.environ.get("FJCAL_BUILD_JOBS", str(os.cpu_count() or 2))
    configure = [
        "cmake", "-S", str(tree / "cmake"), "-B", str(build),
        "-D", "CMAKE_BUILD_TYPE=Release", "-D", "CMAKE_CXX_FLAGS_RELEASE=-O2 -DNDEBUG",
        "-D", "PKG_GRANULAR=on", "-D", "PKG_BPM=on", "-D", "PKG_FLATJOINT=on",
        "-D", "BUILD_MPI=off", "-D", "BUILD_OMP=off",
        "-D", "WITH_JPEG=off", "-D", "WITH_PNG=off", "-D", "WITH_FFMPEG=off",
        "-D", "DOWNLOAD_POTENTIALS=off",
    ]  # fmt: skip
    if shutil.which("ninja"):
        configure += ["-G", "Ninja"]
    for cmd in (configure, ["cmake", "--build", str(build), f"-j{jobs}"]):
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        out = f"{proc.stdout[-6000:]}\n{proc.stderr[-6000:]}"
        assert proc.returncode == 0, f"{cmd[:3]} failed:\n{out}"
    lmp = build / "lmp"

    # the styles are compiled in
    info = subprocess.run([str(lmp), "-h"], capture_output=True, text=True, check=False).stdout
    packages = info.split("Installed packages:")[1].split("List of individual style options")[0]
    assert packages.split() == ["BPM", "FLATJOINT", "GRANULAR"]
    assert {"flatjoint", "flatjoint/omp"} <= set(_styles(info, "Bond"))
    assert "flatjoint/cracks" in _styles(info, "Compute")

    # the example runs to the end and reports cracks
    run_dir = tmp_path / "run"
    shutil.copytree(tree / "examples" / "flatjoint", run_dir)
    deck = run_dir / "in.flatjoint.pull"
    assert deck.is_file(), sorted(p.name for p in run_dir.iterdir())
    proc = subprocess.run(
        [str(lmp), "-in", deck.name, "-var", "load_plugin", "no", "-log", "log.test"],
        cwd=run_dir, capture_output=True, text=True, check=False, timeout=900,
    )  # fmt: skip
    out = f"{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}"
    assert proc.returncode == 0, f"{deck.name} failed:\n{out}"
    log = (run_dir / "log.test").read_text(encoding="utf-8")
    assert "ERROR" not in log
    assert "Total wall time" in log
    _check_crack_counts(_thermo_rows(log))


def _check_crack_counts(rows: list[dict[str, float]]) -> None:
    """Hand-worked checks on the thermo output of in.flatjoint.pull.

    The deck bonds a 2 x 12 square packing of touching discs with nr = 3 elements per joint:
    2 * 11 horizontal + 12 vertical = 34 joints, 3 * 34 = 102 elements, all bonded at step 0.
    An element is bonded (c_cracks[1]), cracked in tension ([2]) or in shear ([3]), so the three
    always add up to 102; cracks never heal; the beam is bent to failure, so it ends cracked.
    """
    names = ["c_cracks[1]", "c_cracks[2]", "c_cracks[3]", "c_cracks[5]", "c_cracks[6]"]
    assert rows, "no thermo output"
    assert set(names) <= set(rows[0]), f"crack counts missing from thermo output: {list(rows[0])}"
    bonded, tensile, shear, intact, broken = ([row[n] for row in rows] for n in names)
    assert (bonded[0], tensile[0], shear[0], intact[0], broken[0]) == (102, 0, 0, 34, 0)
    for b, t, s in zip(bonded, tensile, shear, strict=True):
        assert b + t + s == 102, (b, t, s)
    for series, sign in ((bonded, -1), (intact, -1), (tensile, 1), (shear, 1), (broken, 1)):
        steps = [sign * (y - x) for x, y in itertools.pairwise(series)]
        assert all(d >= 0 for d in steps), series
    assert tensile[-1] + shear[-1] > 0, "the beam did not crack"
    assert 0 < broken[-1] <= 34 - intact[-1]
