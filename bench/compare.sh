#!/usr/bin/env bash
# ldem against its peer (LAMMPS on the same lattice), measured side by side: the two programs
# alternate, ROUNDS times for each thread/process count, on the 20 x 20 x 40 box of
# bench/peer/lammps-ldem-bpm.in (34,081 nodes, 226,080 bars, 2,000 steps).
#
# Usage: bench/compare.sh            (ROUNDS=5 by default; LAMMPS_VENV as for peer/lammps.sh)
# Prints every run, then per count: median bar-steps/s of each, their ratio, and peak bytes
# per bar (ldem: the process's peak RSS; LAMMPS: summed over its MPI ranks).
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/.." && pwd)
ROUNDS=${ROUNDS:-5}
cargo build --release --locked -p ldem-cli --manifest-path "$ROOT/Cargo.toml" >&2
LDEM=$ROOT/target/release/ldem
out=$(mktemp)
for n in 1 2; do
  for r in $(seq "$ROUNDS"); do
    "$LDEM" bench --threads "$n" --repeat 1 | awk -F, -v r="$r" '$3 == "1" {print "ldem," $2 "," r "," $5 "," $7}' >> "$out"
    RUNS=1 "$HERE/peer/lammps.sh" "$n" 2>/dev/null | awk -F, -v r="$r" '$1 == "lammps" && NF == 7 {print "lammps," $2 "," r "," $5 "," $7}' >> "$out"
  done
done
echo "program,count,round,bar_steps_per_second,bytes_per_bar"
cat "$out"
python3 - "$out" <<'PY'
import sys, statistics as st
rows = [l.strip().split(',') for l in open(sys.argv[1]) if l.strip()]
print("count,ldem_median,lammps_median,ratio,ldem_bytes_per_bar,lammps_bytes_per_bar")
for n in ("1", "2"):
    l = [float(r[3]) for r in rows if r[0] == "ldem" and r[1] == n]
    p = [float(r[3]) for r in rows if r[0] == "lammps" and r[1] == n]
    lb = [float(r[4]) for r in rows if r[0] == "ldem" and r[1] == n]
    pb = [float(r[4]) for r in rows if r[0] == "lammps" and r[1] == n]
    if l and p:
        print(f"{n},{st.median(l):.4g},{st.median(p):.4g},{st.median(l)/st.median(p):.2f},{st.median(lb):.0f},{st.median(pb):.0f}")
PY
rm -f "$out"
