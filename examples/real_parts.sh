#!/usr/bin/env bash
# Fronts on real parts used as mesh domains (README, "Real parts"): the rocker arm at 1 and
# 0.5 mm, fandisk, spot and cow, each explored to vf 0.4 with default settings. Prints, per
# part: wall time, peak memory, solves and the CG iterations per solve (largest, median), from
# the solver's debug log. Usage: examples/real_parts.sh [OUT_DIR] (default /tmp/real_parts).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-/tmp/real_parts}
mkdir -p "$out"
cargo build --release -q
bin=target/release/feasible
run() { # name problem [voxel]
  local name=$1 problem=$2 voxel=${3:-}
  local file=$problem
  if [ -n "$voxel" ]; then
    file="$(dirname "$problem")/.real_parts_$name.toml"
    sed "s/^voxel = .*/voxel = $voxel/" "$problem" > "$file"
  fi
  /usr/bin/time -f "%e %M" -o "$out/$name.time" \
    "$bin" explore "$file" --out "$out/$name" -v -q 2> "$out/$name.log" || echo "$name: explore failed (see $out/$name.log)"
  [ -n "$voxel" ] && rm -f "$file"
  local its
  its=$(grep -o 'pcg: [0-9]* iterations' "$out/$name.log" | awk '{print $2}' | sort -n)
  local n max med
  n=$(echo "$its" | grep -c . || true)
  max=$(echo "$its" | tail -1)
  med=$(echo "$its" | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}')
  read -r wall rss < "$out/$name.time"
  local pts
  pts=$(($(wc -l < "$out/$name/pareto.csv") - 1))
  printf '%-12s points %3d  wall %7.1f s  peak %6.0f MiB  solves %4d  CG per solve: max %4s median %4s\n' \
    "$name" "$pts" "$wall" "$((rss / 1024))" "$n" "$max" "$med"
}
run rocker-1mm data/rocker/rocker.toml 1.0
run fandisk data/meshdomains/fandisk.toml
run spot data/meshdomains/spot.toml
run cow data/meshdomains/cow.toml
run rocker-0.5mm data/rocker/rocker.toml 0.5
