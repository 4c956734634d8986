#!/usr/bin/env bash
# Peak resident memory of each MPI rank of an `ldem run` on the benchmark box of ldem bench
# (NX x NY x NZ modules, the long axis pulled, STEPS steps, no outputs but the history), on
# RANKS ranks of one thread: per rank its peak in MB and in bytes per bar of the whole lattice.
#
# Usage: bench/mpi_memory.sh NX,NY,NZ STEPS RANKS     e.g. bench/mpi_memory.sh 75,75,152 20 3
#   LDEM=path/to/ldem (built with --features mpi; default: builds target/mpi/release/ldem)
# Prints CSV: size,bars,ranks,rank,peak_mb,peak_bytes_per_bar
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/.." && pwd)
if [ $# -ne 3 ]; then
  echo "usage: bench/mpi_memory.sh NX,NY,NZ STEPS RANKS" >&2
  exit 2
fi
# shellcheck source=bench/mpi_case.sh
. "$HERE/mpi_case.sh"
mpi_ldem
IFS=, read -r nx ny nz <<< "$1"
steps=$2
ranks=$3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mpi_case "$nx" "$ny" "$nz" "$steps"
bars=$BARS
end=$END
echo "size,bars,ranks,rank,peak_mb,peak_bytes_per_bar"
# Each rank's ldem is the child of a small Python process that reports the child's peak
# resident size (getrusage of its children) when it ends; ldem inherits the rank's MPI
# environment.
mkdir -p "$work/peaks"
PEAKS=$work/peaks mpirun --allow-run-as-root -x PEAKS --oversubscribe --bind-to none -n "$ranks" python3 -c '
import os, resource, subprocess, sys
code = subprocess.call(sys.argv[1:])
kb = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
with open(os.path.join(os.environ["PEAKS"], os.environ["OMPI_COMM_WORLD_RANK"]), "w") as f:
    f.write("%d\n" % kb)
sys.exit(code)
' "$LDEM" run -q -o "$work/run" -j 1 "${SETS[@]}" --set "run.end_time=$end"
for r in $(seq 0 $((ranks - 1))); do
  kb=$(cat "$work/peaks/$r" 2>/dev/null || echo nan)
  awk -v s="${nx}x${ny}x${nz}" -v b="$bars" -v p="$ranks" -v r="$r" -v kb="$kb" \
    'BEGIN {printf "%s,%s,%s,%s,%.1f,%.1f\n", s, b, p, r, kb / 1024, kb * 1024 / b}'
done
