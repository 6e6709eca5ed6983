#!/bin/bash
# A calibration as a Slurm cluster job: one node, 6 tasks, so the 5 triaxial stages (and the UCS
# and tension tests of each iteration) run at once, each rank a serial LAMMPS. Results are
# identical to a serial run; only the wall time changes.
#
#   sbatch workflows/slurm_calibrate.sbatch inputs/rewan.yaml runs/rewan-cluster
#
# Resubmitting the same job after a time-out or a node failure continues where it stopped
# (--resume reuses every finished test of the record: RUN/record.jsonl, or RUN/level-i/record.jsonl
# with calibration.levels; RUN/case.yaml marks a calibration begun there).
#SBATCH --job-name=fjcal-calibrate
#SBATCH --nodes=1
#SBATCH --ntasks=6
#SBATCH --cpus-per-task=1
#SBATCH --time=04:00:00
#SBATCH --output=%x-%j.out
set -euo pipefail
case_file=${1:-inputs/rewan.yaml}
run=${2:-runs/$(basename "$case_file" .yaml)-slurm}
cd "${SLURM_SUBMIT_DIR:-.}"
# one environment for the job, made once on the login node with: python3 -m venv .venv && .venv/bin/pip install .
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
resume=()
[ -f "$run/case.yaml" ] && resume=(--resume)
# MPICH from PyPI is PMI-compatible with srun --mpi=pmi2; use .venv/bin/mpiexec if your site's
# srun does not support PMI2
srun --mpi=pmi2 .venv/bin/fjcal calibrate "$case_file" --out "$run" --parallel mpi "${resume[@]}"
