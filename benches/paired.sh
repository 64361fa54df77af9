#!/bin/bash
# A/B of two builds of the `steptime` example on the 2-core development VM, whose speed changes
# by up to 1.4x within minutes: both run at once, each pinned to one core, the cores swapped
# every round, so both see the same state of the machine. Prints the ratio B/A of each round
# and their median. One-thread configurations only (the two runs take both cores).
#   benches/paired.sh ROUNDS "N BACKEND 1" STEPTIME_A STEPTIME_B
set -euo pipefail
rounds=$1 cfg=$2 a=$3 b=$4
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
ratios=()
for r in $(seq "$rounds"); do
  ca=$((r % 2)) cb=$(((r + 1) % 2))
  # shellcheck disable=SC2086
  taskset -c "$ca" "$a" $cfg 5 >"$out/a" & taskset -c "$cb" "$b" $cfg 5 >"$out/b"
  wait
  ratios+=("$(awk 'NR == FNR { a = $5; next } { printf "%.3f", $5 / a }' "$out/a" "$out/b")")
done
echo "B/A by round: ${ratios[*]}"
printf '%s\n' "${ratios[@]}" | sort -g | awk '{ v[NR] = $1 } END { print "median", v[int((NR + 1) / 2)] }'
