#!/usr/bin/env bash
# ldem run on one process of 2 threads against 2 MPI ranks of 1 thread each, side by side, on
# the benchmark box of ldem bench (NX x NY x NZ modules, the long axis pulled), STEPS steps,
# ROUNDS alternating rounds: bar-steps per second of each (summary.json), and per rank the
# bytes of halo positions it sent per step and the seconds it spent in MPI calls (ranks.json).
#
# Usage: bench/mpi.sh NX,NY,NZ:STEPS:ROUNDS ...    e.g. bench/mpi.sh 40,40,80:300:3 75,75,152:60:3
#   LDEM=path/to/ldem (built with --features mpi; default: builds target/mpi/release/ldem)
# Prints CSV: size,bars,steps,round,layout,bar_steps_per_second,halo_bytes_per_step_per_rank,
# collective_bytes_per_step_per_rank,mpi_fraction_rank0,mpi_fraction_rank1
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/.." && pwd)
if [ $# -lt 1 ]; then
  echo "usage: bench/mpi.sh NX,NY,NZ:STEPS:ROUNDS ..." >&2
  exit 2
fi
# shellcheck source=bench/mpi_case.sh
. "$HERE/mpi_case.sh"
mpi_ldem
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo "size,bars,steps,round,layout,bar_steps_per_second,halo_bytes_per_step_per_rank,collective_bytes_per_step_per_rank,mpi_fraction_rank0,mpi_fraction_rank1"
for spec in "$@"; do
  IFS=: read -r size steps rounds <<< "$spec"
  IFS=, read -r nx ny nz <<< "$size"
  mpi_case "$nx" "$ny" "$nz" "$steps"
  bars=$BARS
  end=$END
  for r in $(seq "$rounds"); do
    rm -rf "$work/one" "$work/two"
    "$LDEM" run -q -o "$work/one" -j 2 "${SETS[@]}" --set "run.end_time=$end"
    python3 -c 'import json, sys; s = json.load(open(sys.argv[1])); print("%s,%s,%s,%s,1 process x 2 threads,%.0f,,,," % (sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5], s["bar_steps_per_second"]))' \
      "$work/one/summary.json" "${nx}x${ny}x${nz}" "$bars" "$steps" "$r"
    mpirun --allow-run-as-root --oversubscribe --bind-to none -n 2 "$LDEM" run -q -o "$work/two" -j 1 "${SETS[@]}" --set "run.end_time=$end"
    python3 - "$work/two" "${nx}x${ny}x${nz}" "$bars" "$steps" "$r" <<'EOF'
import json, sys
d, size, bars, steps, r = sys.argv[1:]
s = json.load(open(d + "/summary.json"))
k = json.load(open(d + "/ranks.json"))
n = s["steps"]
halo = sum(p["halo_bytes_sent"] for p in k["per_rank"]) / len(k["per_rank"]) / n
coll = sum(p["collective_bytes_sent"] for p in k["per_rank"]) / len(k["per_rank"]) / n
fr = [p["stepping_mpi_fraction_of_wall"] for p in k["per_rank"]]
print("%s,%s,%s,%s,2 ranks x 1 thread,%.0f,%.0f,%.0f,%.3f,%.3f" % (size, bars, steps, r, s["bar_steps_per_second"], halo, coll, fr[0], fr[1]))
EOF
  done
done
