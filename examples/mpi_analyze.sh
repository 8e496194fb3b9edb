#!/usr/bin/env bash
# Distributed solve (README, "Distributed runs"): a cantilever box on the sparse layout (held at
# x−, loaded at the x+ end), analysed by one process and by `mpirun -np N` for N = 1, 2, 4 (one
# rayon thread per rank), on loopback and shared memory only.
# - strong: one grid of NX × NY × NZ cells (default 128 × 128 × 32 = 524,288) on 1, 2, 4 ranks;
# - weak: E0 = NX/2 × NY/2 × NZ cells per rank: NX/2 × NY/2 × NZ on 1 rank, NX × NY/2 × NZ on 2,
#   and the strong grid on 4 (that run is not repeated).
# Prints per run each rank's peak RSS and CPU time (/usr/bin/time), and rank 0's -v lines: the
# CG iterations, messages / bytes / reductions / CPU per CG iteration and rank, the partition's
# imbalance (one process: its CPU per CG iteration), and the compliance of analysis.json.
# Usage: examples/mpi_analyze.sh [OUT_DIR] [NX NY NZ] (default /tmp/mpi_analyze 128 128 32).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-/tmp/mpi_analyze}
nx=${2:-128}
ny=${3:-128}
nz=${4:-32}
mkdir -p "$out"
cargo build --release -q --features mpi
bin=$PWD/target/release/feasible
export OMPI_MCA_btl=self,vader OMPI_MCA_pml=ob1 OMPI_MCA_btl_vader_single_copy_mechanism=none
export OMPI_MCA_oob_tcp_if_include=lo OMPI_MCA_btl_tcp_if_include=lo
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 RAYON_NUM_THREADS=1
# problem NAME X Y Z: a box of X × Y × Z unit cells.
problem() {
  cat > "$out/$1.toml" <<EOF
material = "Al6061"
[domain]
box = { min = [0, 0, 0], max = [$2, $3, $4] }
voxel = 1.0
[[support]]
name = "wall"
region = { box = { min = [-0.5, -1, -1], max = [0.5, $(($3 + 1)), $(($4 + 1))] } }
[[load]]
name = "tip"
region = { box = { min = [$(($2 - 1)).5, -1, -1], max = [$(($2 + 1)), $(($3 + 1)), $(($4 + 1))] } }
force = [0, -1000, 0]
[solver]
layout = "sparse"
method = "multigrid"
tolerance = 1e-8
EOF
  echo "$out/$1.toml"
}
compliance() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["compliance"])' "$1/analysis.json"; }
# run NAME N PROBLEM: mpirun -np N (N = 0: one process without mpirun).
run() {
  local name=$1 n=$2 p=$3
  if [ "$n" = 0 ]; then
    /usr/bin/time -f "rank 0 %e s wall, %U s user, %M KiB" "$bin" -v analyze "$p" --out "$out/$name" \
      2> "$out/$name.log" > /dev/null
  else
    mpirun --oversubscribe --bind-to none -np "$n" \
      sh -c 'exec /usr/bin/time -f "rank $OMPI_COMM_WORLD_RANK %e s wall, %U s user, %M KiB" "$@"' sh \
      "$bin" -v analyze "$p" --out "$out/$name" 2> "$out/$name.log" > /dev/null
  fi
  echo "== $name: compliance $(compliance "$out/$name")"
  grep -E "^rank [0-9]+ .* KiB$" "$out/$name.log" | sort -n -k2 | sed 's/^/   /'
  grep -oE "(distributed solve on .*|sparse solve: .*)" "$out/$name.log" | sed 's/^/   /'
}
strong=$(problem strong "$nx" "$ny" "$nz")
run strong_one 0 "$strong"
for n in 1 2 4; do run "strong_np$n" "$n" "$strong"; done
# Weak: N × (NX/2 × NY/2 × NZ) cells on N ranks (NX/2 · k × NY/2 · m with k · m = N).
hx=$((nx / 2)); hy=$((ny / 2))
run weak_np1 1 "$(problem weak1 "$hx" "$hy" "$nz")"
run weak_np2 2 "$(problem weak2 "$nx" "$hy" "$nz")"
echo "== weak_np4: the strong grid on 4 ranks (above)"
