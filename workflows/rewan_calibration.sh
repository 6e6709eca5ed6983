#!/usr/bin/env bash
# The Rewan Sandstone acceptance case (Tsang, Clark & Karlovsek 2023, Tables 3-5) end to end, at
# the paper's scale: R = 20, the quasi-static step strain 1.1e-8, 3 % tolerance, 5 triaxial stages.
# inputs/rewan.yaml calibrates coarse to fine by itself (calibration.levels: R = 10 at 1e-7 and 5 %
# on one packing, then the case on 7 packings) and ends with the held-out check on 3 more packings.
#
#   bash workflows/rewan_calibration.sh [RUN_DIR] [extra fjcal calibrate options]
#
# Serial by default; with NP=2 (or more) the UCS and tension tests of an iteration and the
# triaxial stages run side by side on separate MPI ranks (same results as serial):
#   NP=2 bash workflows/rewan_calibration.sh runs/rewan --method brent
# WARM=1 first runs the quick preset (inputs/rewan-quick.yaml: R = 10, a faster rate, a few
# minutes) into RUN_DIR-quick and starts the calibration's first level from its micro-properties
# (--start); with the levels of rewan.yaml that first level then costs little.
#   WARM=1 NP=2 bash workflows/rewan_calibration.sh runs/rewan --method secant
# Kill it at any point and run the same command with --resume to continue.
set -euo pipefail
cd "$(dirname "$0")/.."
run=${1:-runs/rewan}
shift || true
[ -x .venv/bin/fjcal ] || { python3 -m venv .venv && .venv/bin/pip install -q .; }
np=${NP:-1}
launch=()
[ "$np" -gt 1 ] && launch=(.venv/bin/mpiexec -n "$np")
extra=("$@")
if [ "${WARM:-0}" = 1 ]; then
  quick="$run-quick"
  if [ ! -f "$quick/micro.yaml" ]; then
    resume=()
    [ -f "$quick/record.jsonl" ] && resume=(--resume)
    "${launch[@]}" .venv/bin/fjcal calibrate inputs/rewan-quick.yaml --out "$quick" "${resume[@]}"
  fi
  case " ${extra[*]} " in
    *" --resume "*) ;;  # the start is kept in RUN/start.yaml
    *) extra+=(--start "$quick/micro.yaml") ;;
  esac
fi
exec "${launch[@]}" .venv/bin/fjcal calibrate inputs/rewan.yaml --out "$run" "${extra[@]}"
