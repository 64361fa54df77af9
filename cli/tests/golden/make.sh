#!/usr/bin/env bash
# Writes the outputs that cli/tests/golden.rs holds byte-identical across refactors:
#   make.sh BIN DIR   (BIN: a spherojam binary; DIR: an empty directory)
# A short shear (with GSD and per-particle output), a short relax, a two-point sweep, their
# collected table, and the three fits on fit-input.csv (beside this script). Paths are relative
# to DIR so that tables do not depend on where it lies. Every run is serial on one thread.
set -euo pipefail
bin=$1
here=$(cd "$(dirname "$0")" && pwd)
cd "$2"
common=(--n 64 --backend serial --threads 1 --seed 3 --quiet)
"$bin" shear "${common[@]}" --phi 0.62 --shear-rate 1e-2 --strain 0.3 --sample-every 10 \
  --snapshot-every 200 --gsd --per-particle --out shear
"$bin" relax "${common[@]}" --phi 0.66 --shear-rate 1e-2 --strain 0.2 --relax-time-max 100 \
  --sample-every 20 --out relax
cat > sweep.toml <<'SPEC'
protocol = "shear"
dir = "sweep"
[grid]
phi = [0.60, 0.64]
[run]
n = 64
shear_rate = 1e-2
strain = 0.2
sample_every = 20
backend = "serial"
threads = 1
SPEC
"$bin" sweep sweep.toml --jobs 1 --quiet
"$bin" collect shear relax sweep -o table.csv
cp "$here/fit-input.csv" fit-input.csv
"$bin" collapse fit-input.csv --alpha 1.3 --refits 20 --json collapse.json > collapse.txt
"$bin" mapping fit-input.csv --alpha 1.3 --refits 20 --json mapping.json > mapping.txt
