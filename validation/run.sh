#!/usr/bin/env bash
# The spherojam validation suite: every check of issue "Show the physics is right", run with
# the project's own commands, reported in validation/report.md (table + plots).
#
#   validation/run.sh           full suite (hours on 2 cores, see report for the parameters)
#   validation/run.sh --quick   exact checks and short versions of the rest (minutes; CI)
#
# Sweeps resume: rerunning after an interruption continues where it stopped.
# Exit status: non-zero if any check fails.
set -euo pipefail
cd "$(dirname "$0")/.."
MODE=full
if [ "${1:-}" = "--quick" ]; then MODE=quick; fi
# The binary is built from this working tree (RUSTFLAGS is honoured, e.g. -C target-cpu=native)
# unless SPHEROJAM_BIN names one; every command's row in commands.tsv records the commit.
if [ -z "${SPHEROJAM_BIN:-}" ]; then cargo build --release -p spherojam; fi
BIN="${SPHEROJAM_BIN:-target/release/spherojam}"
COMMIT=$(git rev-parse --short HEAD 2>/dev/null || echo unknown)
if ! git diff --quiet HEAD -- core backends cli 2>/dev/null; then COMMIT="$COMMIT+dirty"; fi
OUT="validation/out/$MODE"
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

# spec NAME PROTOCOL GRID RUN: writes a sweep spec into $OUT.
spec() {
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
  # The protocol of the seed's section 2.3 at N = 1024: pre-shear at 2e-5 to strain 2, then
  # relax until p < 1e-9 (or t = 1e5: tau at 0.675 was 5.4e3 in one realisation and 8.9e3 in
  # the next, where t = 6e4 left only 1.9 decades in the window). Each point is 2e6 steps of
  # pre-shear, about 20 minutes of one core; the densities span phi >= 0.62 (below it the
  # decay is gas-like) up to 0.675, longest first (0.675 relaxes ~20 minutes more), so that
  # two jobs stay busy. Fit window 1e-7 < p < 1e-4 (the seed's default floor is 1e-8): at 0.62
  # rearrangements kick p back up to ~1.5e-8 once it reaches 1e-8, which made one realisation's
  # fit there R^2 0.74 (tau 244) against 0.9998 (tau 104) with the floor at 1e-7.
  spec relax relax "alpha = [1.2]
phi = [0.675, 0.62, 0.635, 0.65, 0.66]
n = [1024]
shear_rate = [2e-5]" "strain = 2.0
relax_time_max = 100000.0
fit_p_min = 1e-7"
  BACKEND_ARGS=(--n 1024 --phi 0.65 --alpha 1.3 --shear-rate 1e-3 --strain 1.0 --sample-every 20)
  ORDER=4
fi

run exact "$BIN" validate exact --json "$OUT/exact.json"
for s in sphere rheology scaling scaling-wide relax; do
  if [ -f "$OUT/$s.toml" ]; then
    run "$s" "$BIN" sweep "$OUT/$s.toml" --jobs "$JOBS" --quiet
    run "$s-collect" "$BIN" collect "$OUT/$s.sweep" -o "$OUT/$s.csv"
  fi
done
# The wide-density points join the scaling table (same columns).
if [ -f "$OUT/scaling-wide.csv" ]; then
  run scaling-merge sh -c "tail -n +2 $OUT/scaling-wide.csv >> $OUT/scaling.csv"
fi
for b in serial rayon; do
  run "backend-$b" "$BIN" shear "${BACKEND_ARGS[@]}" --backend "$b" --quiet --force --out "$OUT/backend-$b"
done
# Fits and plots (a failed fit is reported as a failed check, not a crash of the suite); no
# result of an earlier invocation may stand in for a fit that fails now.
rm -f "$OUT"/collapse-*.json "$OUT"/collapse-*.failed "$OUT"/relaxation.json "$OUT"/relaxation.failed
for a in 1.3 1.0; do
  if grep -qE ",(${a}|${a%.0})," "$OUT/scaling.csv"; then
    run "collapse-$a" "$BIN" collapse "$OUT/scaling.csv" --alpha "$a" --order "$ORDER" --json "$OUT/collapse-$a.json" --plot "$OUT/collapse-$a.png" || echo "collapse alpha $a failed" > "$OUT/collapse-$a.failed"
  fi
done
# The critical window: below phi = 0.62 the decay is gas-like (tau falls with phi; see report).
run relaxation "$BIN" relaxation "$OUT/relax.csv" --phi-min 0.62 --json "$OUT/relaxation.json" --plot "$OUT/relaxation.png" --plot-decays "$OUT/decays.png" || echo "relaxation fit failed" > "$OUT/relaxation.failed"
for k in rheology contacts orientation; do
  run "plot-$k" "$BIN" plot-table "$OUT/rheology.csv" --kind "$k" -o "$OUT/rheology-$k.png"
done
run plot-orientation "$BIN" plot-table "$OUT/scaling.csv" --kind orientation --alpha 1.3 -o "$OUT/scaling-orientation.png"
python3 validation/report.py "$MODE" "$OUT"
