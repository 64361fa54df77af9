#!/usr/bin/env bash
# The spherojam validation suite: every check of issue "Show the physics is right", run with
# the project's own commands, reported in validation/report.md (table + plots).
#
#   validation/run.sh           full suite (hours on 2 cores, see report for the parameters)
#   validation/run.sh --quick   exact checks and short versions of the rest (minutes; CI)
#   validation/run.sh [--quick] --stage NAME
#                               reruns one sweep (sphere, rheology or relax; the scaling
#                               tables are merged, so they rerun with the suite) and the
#                               fits, plots and report; the other stages' tables, timings and
#                               derived values are those committed in validation/tables-MODE/
#                               (copied into a fresh out directory)
#
# Sweeps resume: rerunning after an interruption continues where it stopped.
# Exit status: non-zero if any check fails.
set -euo pipefail
cd "$(dirname "$0")/.."
MODE=full
STAGE=
while [ $# -gt 0 ]; do
  case "$1" in
    --quick) MODE=quick ;;
    --stage) STAGE="${2:?--stage needs a name}"; shift ;;
    *) echo "run.sh: unknown argument $1 (use --quick, --stage NAME)" >&2; exit 2 ;;
  esac
  shift
done
case "$STAGE" in
  ""|sphere|rheology|relax) ;;
  # The committed scaling table is the merge of both parts.
  scaling|scaling-wide) echo "run.sh: --stage $STAGE: the scaling tables are merged; rerun the suite" >&2; exit 2 ;;
  *) echo "run.sh: unknown stage $STAGE (sphere, rheology, relax)" >&2; exit 2 ;;
esac
# The binary is built from this working tree (RUSTFLAGS is honoured, e.g. -C target-cpu=native)
# unless SPHEROJAM_BIN names one; every command's row in commands.tsv records the commit.
if [ -z "${SPHEROJAM_BIN:-}" ]; then cargo build --release -p spherojam; fi
BIN="${SPHEROJAM_BIN:-target/release/spherojam}"
COMMIT=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
if ! git diff --quiet HEAD -- core backends cli 2>/dev/null; then COMMIT="$COMMIT+dirty"; fi
OUT="validation/out/$MODE"
if [ -n "$STAGE" ] && [ ! -f "$OUT/commands.tsv" ]; then
  # A fresh out directory for one stage: every other stage as committed (its timings too;
  # the stage's own rows and those of the steps rerun below are dropped).
  mkdir -p "$OUT"
  for f in validation/tables-$MODE/*; do
    case "$(basename "$f")" in
      "$STAGE.csv"|commands.tsv) ;;
      *) cp "$f" "$OUT/" ;;
    esac
  done
  cp validation/plots-$MODE/*.png "$OUT/"
  awk -F'\t' -v s="$STAGE" '$1 != s && $1 != s"-collect" && $1 !~ /^(collapse-|relaxation|plot-)/' \
    "validation/tables-$MODE/commands.tsv" > "$OUT/commands.tsv"
fi
mkdir -p "$OUT"
JOBS="${SPHEROJAM_JOBS:-2}"
# Commands and wall times accumulate over invocations (a rerun resumes); rm -rf $OUT to restart.
LOG="$OUT/commands.tsv"
touch "$LOG"

# run NAME COMMAND...: runs a command, records it and its wall time.
run() {
  local name=$1; shift
  local t0; t0=$(date +%s.%N)
  echo "== $name: $*" >&2
  "$@"
  local t1; t1=$(date +%s.%N)
  printf '%s\t%s\t%s\t%s\n' "$name" "$(python3 -c "print(round($t1 - $t0, 1))")" "$*" "$COMMIT" >> "$LOG"
}

# spec NAME PROTOCOL GRID RUN: writes a sweep spec into $OUT (with --stage, only the stage's).
spec() {
  if [ -n "$STAGE" ] && [ "$1" != "$STAGE" ]; then return; fi
  cat > "$OUT/$1.toml" <<TOML
protocol = "$2"
dir = "$1.sweep"
[grid]
$3
[run]
dissipation = "cd"
kd = 0.5
sample_every = 20
backend = "simd"
checkpoint_every = "5m"
$4
TOML
}

if [ "$MODE" = quick ]; then
  spec sphere shear "alpha = [1.0, 1.001]
phi = [0.60]
n = [64]
seed = [1, 2, 3, 4]
shear_rate = [1e-3]" "strain = 3.0"
  spec rheology shear "alpha = [1.3]
phi = [0.50, 0.56, 0.62]
n = [64]
shear_rate = [1e-3, 4e-3]" "strain = 2.0"
  spec scaling shear "alpha = [1.3]
phi = [0.58, 0.60, 0.62, 0.64, 0.66, 0.68, 0.70, 0.72]
n = [64]
shear_rate = [1e-3, 3e-3, 1e-2]" "strain = 3.0"
  spec relax relax "alpha = [1.2]
phi = [0.62, 0.635, 0.65, 0.66]
n = [256]
shear_rate = [1e-2]" "strain = 0.5
relax_time_max = 3000.0
fit_p_min = 1e-8
fit_p_max = 1e-3"
  BACKEND_ARGS=(--n 1024 --phi 0.65 --alpha 1.3 --shear-rate 1e-2 --strain 0.3 --sample-every 10)
  ORDER=2
else
  spec sphere shear "alpha = [1.0, 1.001]
phi = [0.52, 0.60, 0.64]
n = [64]
seed = [1, 2, 3, 4]
shear_rate = [1e-4]" "strain = 20.0"
  spec rheology shear "alpha = [1.3]
phi = [0.50, 0.52, 0.54, 0.56, 0.58, 0.60, 0.62]
n = [64]
shear_rate = [5e-5, 1e-4]" "strain = 5.0"
  spec scaling shear "alpha = [1.0, 1.1, 1.3]
phi = [0.56, 0.60, 0.62, 0.64, 0.66, 0.68, 0.70, 0.72, 0.74]
n = [64]
shear_rate = [1e-4, 3e-4, 1e-3]" "strain = 5.0"
  # Prolate packings jam higher than spheres: their collapses need densities past 0.74.
  spec scaling-wide shear "alpha = [1.1, 1.3]
phi = [0.76, 0.78]
n = [64]
shear_rate = [1e-4, 3e-4, 1e-3]" "strain = 5.0"
  # The protocol of the seed's section 2.3 (seed-figures 5), fixed before running: pre-shear
  # at 2e-5, then gamma_dot = 0; tau from ln p over the seed's window 1e-8 < p < 1e-4 (the
  # defaults); three realisations (seeds) per density, pooled (their scatter is tau's error;
  # it was 1.6x between two seeds at 0.675); the fit of tau(phi) keeps the densities with
  # tau > 1e3 (the seed's rule). Where the seed is silent or out of reach: N = 1024 (the
  # seed's 16384 costs 16x), pre-shear strain 1, the densities 0.66-0.675 where one earlier
  # realisation had tau 1.3e3-6.9e3, relaxation until p < 5e-9 (below the window) or
  # t = 1.5e5. About 3e10 particle-steps: 80 minutes with two jobs, longest points first.
  spec relax relax "alpha = [1.2]
phi = [0.675, 0.67, 0.665, 0.66]
seed = [1, 2, 3]" "n = 1024
shear_rate = 2e-5
strain = 1.0
relax_time_max = 150000.0
relax_p_stop = 5e-9"
  BACKEND_ARGS=(--n 1024 --phi 0.65 --alpha 1.3 --shear-rate 1e-3 --strain 1.0 --sample-every 20)
  ORDER=4
fi

if [ -n "$STAGE" ]; then
  # A row naming the stage rerun alone, and the commit that reran it.
  printf 'stage-%s\t0\t%s\t%s\n' "$STAGE" "validation/run.sh$([ "$MODE" = quick ] && echo ' --quick') --stage $STAGE" "$COMMIT" >> "$LOG"
else
  run exact "$BIN" validate exact --json "$OUT/exact.json"
fi
for s in sphere rheology scaling scaling-wide relax; do
  if [ -f "$OUT/$s.toml" ] && { [ -z "$STAGE" ] || [ "$s" = "$STAGE" ]; }; then
    run "$s" "$BIN" sweep "$OUT/$s.toml" --jobs "$JOBS" --quiet
    run "$s-collect" "$BIN" collect "$OUT/$s.sweep" -o "$OUT/$s.csv"
  fi
done
# The wide-density points join the scaling table (same columns).
if [ -z "$STAGE" ] && [ -f "$OUT/scaling-wide.csv" ]; then
  run scaling-merge sh -c "tail -n +2 $OUT/scaling-wide.csv >> $OUT/scaling.csv"
fi
if [ -z "$STAGE" ]; then
  for b in serial rayon; do
    run "backend-$b" "$BIN" shear "${BACKEND_ARGS[@]}" --backend "$b" --quiet --force --out "$OUT/backend-$b"
  done
fi
# Fits and plots (a failed fit is reported as a failed check, not a crash of the suite); no
# result of an earlier invocation may stand in for a fit that fails now.
rm -f "$OUT"/collapse-*.json "$OUT"/collapse-*.failed "$OUT"/relaxation*.json "$OUT"/relaxation*.failed
for a in 1.3 1.0; do
  if grep -qE ",(${a}|${a%.0})," "$OUT/scaling.csv"; then
    run "collapse-$a" "$BIN" collapse "$OUT/scaling.csv" --alpha "$a" --order "$ORDER" --json "$OUT/collapse-$a.json" --plot "$OUT/collapse-$a.png" || echo "collapse alpha $a failed" > "$OUT/collapse-$a.failed"
  fi
done
# The critical window: quick, phi >= 0.62 (below it the decay is gas-like: tau falls with
# phi); full, the seed's tau > 1e3, with phi_J free and, as the seed fitted beta, held at its
# graphical 0.705.
if [ "$MODE" = quick ]; then RELAX_WINDOW=(--phi-min 0.62); else RELAX_WINDOW=(--tau-min 1e3); fi
run relaxation "$BIN" relaxation "$OUT/relax.csv" "${RELAX_WINDOW[@]}" --json "$OUT/relaxation.json" --plot "$OUT/relaxation.png" --plot-decays "$OUT/decays.png" || echo "relaxation fit failed" > "$OUT/relaxation.failed"
if [ "$MODE" = full ]; then
  run relaxation-held "$BIN" relaxation "$OUT/relax.csv" "${RELAX_WINDOW[@]}" --phi-j 0.705 --json "$OUT/relaxation-held.json" || echo "relaxation fit failed" > "$OUT/relaxation-held.failed"
fi
for k in rheology contacts orientation; do
  run "plot-$k" "$BIN" plot-table "$OUT/rheology.csv" --kind "$k" -o "$OUT/rheology-$k.png"
done
run plot-orientation "$BIN" plot-table "$OUT/scaling.csv" --kind orientation --alpha 1.3 -o "$OUT/scaling-orientation.png"
python3 validation/report.py "$MODE" "$OUT"
