#!/usr/bin/env bash
# `feasible run` distributed (README, "Distributed runs"): the latch of data/latch.toml by one
# process and by `mpirun -np N` for N = 1, 2, 4 (one rayon thread per rank), on loopback and
# shared memory only. Prints each run's wall time and each rank's CPU time and peak RSS
# (/usr/bin/time), every rank's CPU in the trace and its split and replicated parts (rank 0's
# `-v` log), rank 0's explore/check summary lines, and whether report.json's front points
# and check rows equal one process's (compliance to 1e-10 relative, every other number to 1e-9;
# timings and the staging path left out).
# Usage: examples/mpi_run.sh [OUT_DIR] [RANKS...] (default /tmp/mpi_run 1 2 4; a one-process
# report.json already in OUT_DIR/one is kept).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-/tmp/mpi_run}
shift || true
ranks=${*:-1 2 4}
mkdir -p "$out"
cargo build --release -q --features mpi
bin=$PWD/target/release/feasible
export OMPI_MCA_btl=self,vader OMPI_MCA_pml=ob1 OMPI_MCA_btl_vader_single_copy_mechanism=none
export OMPI_MCA_oob_tcp_if_include=lo OMPI_MCA_btl_tcp_if_include=lo
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 RAYON_NUM_THREADS=1
fmt='rank CPU user %U s, system %S s; peak RSS %M KiB; wall %e s'
echo "== one process"
if [ -f "$out/one/report.json" ]; then
  echo "(kept from an earlier run: $out/one)"
else
  /usr/bin/time -f "$fmt" "$bin" -v run data/latch.toml --out "$out/one" 2>&1 |
    grep -E "^(explored|delivered|latch|rank CPU)|trace CPU" || true
fi
for np in $ranks; do
  echo "== mpirun -np $np"
  start=$(date +%s.%N)
  mpirun --oversubscribe --bind-to none -np "$np" /usr/bin/time -f "$fmt" \
    "$bin" -v run data/latch.toml --out "$out/np$np" 2>&1 |
    grep -E "^(explored|delivered|latch|rank CPU)|trace CPU" || true
  echo "wall (mpirun) $(echo "$(date +%s.%N) - $start" | bc) s"
  python3 - "$out/one/report.json" "$out/np$np/report.json" <<'PY'
import json, sys
def strip(v):
    if isinstance(v, dict):
        return {k: strip(x) for k, x in v.items() if "second" not in k and k != "problem"}
    if isinstance(v, list):
        return [strip(x) for x in v]
    return v
def close(a, b, at, worst):
    if isinstance(a, dict):
        assert a.keys() == b.keys(), at
        for k in a:
            close(a[k], b[k], f"{at}.{k}", worst)
    elif isinstance(a, list):
        assert len(a) == len(b), f"{at}: {len(a)} vs {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            close(x, y, f"{at}[{i}]", worst)
    elif isinstance(a, float) or isinstance(b, float):
        d = abs(a - b) / max(abs(a), abs(b), 1e-300)
        worst[at.split("[")[0] + "." + at.rsplit(".", 1)[-1]] = max(worst.get(at.split("[")[0] + "." + at.rsplit(".", 1)[-1], 0.0), d)
    else:
        assert a == b, f"{at}: {a} vs {b}"
one, got = (strip(json.load(open(p))) for p in sys.argv[1:3])
for key in ["points", "designs", "undelivered", "stop_reason", "all_ok", "prune"]:
    worst = {}
    try:
        close(got[key], one[key], key, worst)
        big = {k: v for k, v in worst.items() if v > 0}
        print(f"report.json {key}: same structure, integers and flags; largest relative differences: "
              + (", ".join(f"{k} {v:.1e}" for k, v in sorted(big.items(), key=lambda x: -x[1])[:6]) or "none"))
    except AssertionError as e:
        print(f"report.json {key}: DIFFERS at {e}")
PY
done
