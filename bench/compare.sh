#!/usr/bin/env bash
# ldem against its peer (LAMMPS on the same lattice), measured side by side: `ldem bench` (the
# stepping loop alone), a whole `ldem run` of the same box, material and loading (history at
# its default, no VTK, no pictures) and LAMMPS (bench/peer/lammps-ldem-bpm.in) alternate,
# ROUNDS times for each thread/process count, on a box of NX x NY x NZ modules (NZ the pulled
# axis, as in the peer's deck; 20,20,40 by default: 34,081 nodes, 226,080 bars), STEPS steps.
#
# Usage: bench/compare.sh [NX,NY,NZ]   (ROUNDS=5, STEPS=2000 by default; LAMMPS_VENV as for
#                                       peer/lammps.sh; LDEM=path/to/ldem to use that binary
#                                       instead of building target/release/ldem; TRIAD_MIB
#                                       for ldem bench --triad-mib)
# Prints every run, then per count: the median bar-steps/s of each, ldem's over LAMMPS's, peak
# bytes per bar (ldem bench: the process's peak RSS; LAMMPS: summed over its MPI ranks), the
# fraction of the memory roofline `ldem bench` reaches (docs/performance.md), and the paired
# ratios: the median over the rounds of each round's ldem bench (run) over the LAMMPS run of
# the same round, minutes apart, which a machine whose load changes from round to round moves
# less than the ratio of the medians.
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/.." && pwd)
ROUNDS=${ROUNDS:-5}
STEPS=${STEPS:-2000}
SIZE=${1:-20,20,40}
IFS=, read -r NX NY NZ <<< "$SIZE"
for v in "$NX" "$NY" "$NZ"; do
  if ! [[ "$v" =~ ^[1-9][0-9]*$ ]]; then
    echo "usage: bench/compare.sh [NX,NY,NZ] (three positive module counts, e.g. 20,20,40)" >&2
    exit 2
  fi
done
if [ -z "${LDEM:-}" ]; then
  cargo build --release --locked -p ldem-cli --manifest-path "$ROOT/Cargo.toml" >&2
  LDEM=$ROOT/target/release/ldem
fi
TRIAD=()
if [ -n "${TRIAD_MIB:-}" ]; then TRIAD=(--triad-mib "$TRIAD_MIB"); fi
# The run: ldem bench's case (ldem_run::bench::bench_case), the long axis along x.
SETS=(--set "geometry.modules=[$NZ,$NX,$NY]" --set geometry.module_size=0.01
  --set material.young_modulus=30e9 --set material.density=2400 --set material.damping=2000
  --set material.fracture_energy=100 --set material.failure_factor=5
  --set "loading.strain_rate=$(awk -v z="$NZ" 'BEGIN {printf "%.17g", 0.03 / (z * 0.01)}')"
  --set output.vtk=false --set output.plots=false)
DT=$("$LDEM" check "${SETS[@]}" | awk '$1 == "time" && $2 == "step:" {print $3}')
END=$(awk -v d="$DT" -v s="$STEPS" 'BEGIN {printf "%.9e", d * s}')
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
out=$work/rows
for n in 1 2; do
  for r in $(seq "$ROUNDS"); do
    "$LDEM" bench --threads "$n" --repeat 1 --steps "$STEPS" --modules "$NX,$NY,$NZ" "${TRIAD[@]}" > "$work/bench"
    awk -F, -v r="$r" '$1 == "ldem" && NF == 7 && $3 == "1" {print "bench," $2 "," r "," $5 "," $7}' "$work/bench" >> "$out"
    awk -F, -v r="$r" '$1 == "roofline" && $2 ~ /^[0-9]+$/ {print "roofline," $2 "," r "," $7 ","}' "$work/bench" >> "$out"
    rm -rf "$work/run"
    "$LDEM" run -q -o "$work/run" -j "$n" "${SETS[@]}" --set "run.end_time=$END"
    python3 -c 'import json, sys; s = json.load(open(sys.argv[1])); print("run,%s,%s,%.0f," % (sys.argv[2], sys.argv[3], s["bar_steps_per_second"]))' \
      "$work/run/summary.json" "$n" "$r" >> "$out"
    NX=$NX NY=$NY NZ=$NZ STEPS=$STEPS RUNS=1 "$HERE/peer/lammps.sh" "$n" 2>/dev/null \
      | awk -F, -v r="$r" '$1 == "lammps" && NF == 7 {print "lammps," $2 "," r "," $5 "," $7}' >> "$out"
  done
done
echo "# $NX x $NY x $NZ modules, $STEPS steps (ldem run: end time $END s)"
echo "program,count,round,bar_steps_per_second,bytes_per_bar"
grep -v '^roofline' "$out"
python3 - "$out" <<'PY'
import sys, statistics as st
rows = [l.strip().split(',') for l in open(sys.argv[1]) if l.strip()]
def med(prog, n, col=3):
    v = [float(r[col]) for r in rows if r[0] == prog and r[1] == n and r[col]]
    return st.median(v) if v else float('nan')
def paired(prog, n):
    # Each round's ldem figure over the LAMMPS figure of the same round.
    by = lambda q: {r[2]: float(r[3]) for r in rows if r[0] == q and r[1] == n and r[3]}
    a, p = by(prog), by("lammps")
    v = [a[r] / p[r] for r in a if r in p and p[r] > 0]
    return st.median(v) if v else float('nan')
print("count,bench_median,run_median,lammps_median,bench_over_lammps,run_over_lammps,"
      "bench_bytes_per_bar,lammps_bytes_per_bar,bench_roofline_fraction,"
      "bench_over_lammps_paired,run_over_lammps_paired")
for n in ("1", "2"):
    b, u, p = med("bench", n), med("run", n), med("lammps", n)
    print(f"{n},{b:.4g},{u:.4g},{p:.4g},{b / p:.2f},{u / p:.2f},"
          f"{med('bench', n, 4):.0f},{med('lammps', n, 4):.0f},{med('roofline', n):.3f},"
          f"{paired('bench', n):.2f},{paired('run', n):.2f}")
PY
