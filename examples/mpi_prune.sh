#!/usr/bin/env bash
# Distributed pruning (README, "Distributed runs"): the latch swing problem (containment under
# the 21° swing and the clamp, centre mode) at VOXEL (default 0.2 mm: 300 × 200 × 25 = 1.5 M
# cells) pruned by one process and by `mpirun -np N` for N = 1, 2, 4 (one rayon thread per rank,
# so N ranks use N threads), on loopback and shared memory only. Prints per N the wall time of
# the run, each rank's CPU time and peak RSS (/usr/bin/time), the imbalance of the split
# constraint (the slowest rank's classification time over the mean, from rank 0's debug log),
# and checks that every maximal.grid equals the single process's.
# With TEST = sampled the swing is tested at 64 poses per cell (the naive test: classification
# then dominates the run) instead of the exact arc test.
# Usage: examples/mpi_prune.sh [VOXEL] [OUT_DIR] [TEST] (default 0.2, /tmp/mpi_prune, exact).
set -euo pipefail
cd "$(dirname "$0")/.."
voxel=${1:-0.2}
out=${2:-/tmp/mpi_prune}
test=${3:-exact}
mkdir -p "$out"
cargo build --release -q --features mpi
bin=$PWD/target/release/feasible
export OMPI_MCA_btl=self,vader OMPI_MCA_pml=ob1 OMPI_MCA_btl_vader_single_copy_mechanism=none
export OMPI_MCA_oob_tcp_if_include=lo OMPI_MCA_btl_tcp_if_include=lo
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
problem="$out/latch_swing.toml"
sed -e "s/^voxel = .*/voxel = $voxel/" -e 's/^mode = "inner"/mode = "center"/' \
  -e "s#\"latch.obj\"#\"$PWD/data/latch.obj\"#" data/latch.toml > "$problem"
if [ "$test" = sampled ]; then
  sed -i 's/^motion = { kind = "rotation".*/&\ntest = "sampled"\nposes = 64/' "$problem"
fi
# The constraints' classification time on rank 0 (report.json), the part that is distributed.
classify() { python3 -c 'import json,sys; r=json.load(open(sys.argv[1])); print("%.2f" % sum(c["seconds"] for c in r["constraints"]))' "$1/report.json"; }
RAYON_NUM_THREADS=1 /usr/bin/time -f "%e %U %M" -o "$out/serial.time" \
  "$bin" prune "$problem" --out "$out/serial" -q --allow-failed-checks
read -r wall user rss < "$out/serial.time"
echo "one process, 1 thread: wall ${wall} s (classification $(classify "$out/serial") s), CPU ${user} s, peak RSS $((rss / 1024)) MiB"
for n in 1 2 4; do
  start=$(date +%s.%N)
  RAYON_NUM_THREADS=1 mpirun --oversubscribe --bind-to none -np "$n" \
    sh -c 'exec /usr/bin/time -f "rank $OMPI_COMM_WORLD_RANK %e %U %M" "$@"' sh \
    "$bin" -v prune "$problem" --out "$out/np$n" --allow-failed-checks 2> "$out/np$n.log" > /dev/null
  end=$(date +%s.%N)
  cmp -s "$out/serial/maximal.grid" "$out/np$n/maximal.grid" || { echo "np $n: maximal.grid differs"; exit 1; }
  ranks=$(grep '^rank ' "$out/np$n.log" | sort -n -k2 | awk '{printf "rank %s %s s CPU / %d MiB; ", $2, $4, $5 / 1024}')
  imb=$(grep -o 'swing clearance` classified by .*' "$out/np$n.log" | grep -o 'imbalance [0-9.]*' || echo "imbalance -")
  printf 'np %d: wall %.2f s (classification %s s); %s%s; maximal.grid identical\n' \
    "$n" "$(echo "$end - $start" | bc)" "$(classify "$out/np$n")" "$ranks" "$imb"
done
