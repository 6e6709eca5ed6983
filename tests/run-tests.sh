#!/usr/bin/env bash
# The test command: creates .venv, installs fjcal (compiling the FLATJOINT plugin against the
# PyPI lammps wheel) with its test extras (ruff among them), runs the style gate (ruff check,
# ruff format --check, clang-format with LAMMPS's .clang-format), then every test. Extra
# arguments go to pytest: `bash tests/run-tests.sh -m "not lammps and not mpi"` is the fast lane.
set -euo pipefail
cd "$(dirname "$0")/.."
if ! command -v clang-format >/dev/null; then
  echo "run-tests.sh: clang-format not found: the style gate checks the C++ files with it" \
    "(Debian/Ubuntu: apt-get install clang-format; .ci/run installs it)" >&2
  exit 1
fi
PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q ".[test]"
# the style gate; clang-format reads lammps-src-patch/.clang-format (LAMMPS's own; tests/cpp
# links to it)
echo "style gate: ruff check, ruff format --check, clang-format --dry-run -Werror"
.venv/bin/ruff check .
.venv/bin/ruff format --check .
clang-format --dry-run -Werror lammps-src-patch/FLATJOINT/*.cpp lammps-src-patch/FLATJOINT/*.h \
  tests/cpp/*.cpp
# run from outside the source tree so that the installed package (with its plugin) is used
cd tests
exec ../.venv/bin/python -m pytest -c ../pyproject.toml --rootdir .. "$@" .
