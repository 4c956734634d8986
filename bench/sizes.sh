#!/usr/bin/env bash
# ldem against LAMMPS at several lattice sizes: bench/compare.sh for each SIZE (NX,NY,NZ with
# its STEPS and ROUNDS), the medians gathered into one table and a log-log plot of bar-steps
# per second against the number of bars, for each program and thread/process count.
#
# Usage: bench/sizes.sh OUT_DIR NX,NY,NZ:STEPS:ROUNDS ...
#   e.g. bench/sizes.sh bench/results 20,20,40:2000:5 40,40,80:500:3 75,75,152:100:3
#   (LDEM, TRIAD_MIB and LAMMPS_VENV as for bench/compare.sh)
# Writes OUT_DIR/sizes.csv (one row per size and count: the medians, the ratios, bytes per bar,
# the roofline fraction, the paired ratios), OUT_DIR/speed.csv (program, threads, bars,
# bar_steps_per_second: the plot's points), OUT_DIR/speed.png and .svg, and each size's full
# compare.sh output.
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/.." && pwd)
if [ $# -lt 2 ]; then
  echo "usage: bench/sizes.sh OUT_DIR NX,NY,NZ:STEPS:ROUNDS ..." >&2
  exit 2
fi
OUT=$1
shift
mkdir -p "$OUT"
if [ -z "${LDEM:-}" ]; then
  cargo build --release --locked -p ldem-cli --manifest-path "$ROOT/Cargo.toml" >&2
  LDEM=$ROOT/target/release/ldem
fi
export LDEM
echo "nx,ny,nz,bars,steps,rounds,count,bench,run,lammps,bench_over_lammps,run_over_lammps,bench_bytes_per_bar,lammps_bytes_per_bar,bench_roofline_fraction,bench_over_lammps_paired,run_over_lammps_paired" > "$OUT/sizes.csv"
echo "program,bars,bar_steps_per_second" > "$OUT/speed.csv"
for spec in "$@"; do
  IFS=: read -r size steps rounds <<< "$spec"
  IFS=, read -r nx ny nz <<< "$size"
  # ldem bench's box has z as its long axis; the run's case puts it along x.
  bars=$("$LDEM" check --set "geometry.modules=[$nz,$nx,$ny]" | awk '$1 == "bars:" {print $2}')
  log=$OUT/compare-${nx}x${ny}x${nz}.txt
  echo "[sizes.sh] $size ($bars bars), $steps steps, $rounds rounds" >&2
  ROUNDS=$rounds STEPS=$steps "$HERE/compare.sh" "$size" > "$log"
  awk -F, -v s="$nx,$ny,$nz,$bars,$steps,$rounds" '$1 ~ /^[12]$/ && NF == 11 {print s "," $0}' "$log" >> "$OUT/sizes.csv"
  awk -F, -v b="$bars" '$1 ~ /^[12]$/ && NF == 11 {
      n = ($1 == 1) ? "(1 thread)" : "(2 threads)"; p = ($1 == 1) ? "(1 process)" : "(2 processes)"
      print "ldem run " n "," b "," $3; print "ldem bench " n "," b "," $2; print "LAMMPS " p "," b "," $4 }' "$log" >> "$OUT/speed.csv"
done
"$LDEM" plot --csv "$OUT/speed.csv" --x bars --y bar_steps_per_second --by program \
  --log-x --log-y -o "$OUT/speed.png"
cat "$OUT/sizes.csv"
