#!/usr/bin/env bash
# Runs every case of the gallery (and examples/tension-crack.toml) with the release build and
# prints a Markdown table of what each gave: the peak load, the nominal strength sigma_n, the
# kinetic energy over the external work at the peak load, the energy balance residual, the
# steps and the wall time. The outputs go to runs/gallery/NAME.
#
# Usage: examples/gallery/run-all.sh [THREADS]   (default: one per core)
set -euo pipefail
HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
ROOT=$(cd "$HERE/../.." && pwd)
THREADS=${1:-0}
cargo build --release --locked -p ldem-cli --manifest-path "$ROOT/Cargo.toml" >&2
LDEM=$ROOT/target/release/ldem
OUT=$ROOT/runs/gallery
mkdir -p "$OUT"
echo "| case | test | nodes | bars | peak load [N] | sigma_n [Pa] | K/W at peak | residual | steps | wall [s] |"
echo "|---|---|---|---|---|---|---|---|---|---|"
for c in notched-beam beam cube-frictionless cube-fixed disc dog-bone l-panel ../tension-crack; do
  name=$(basename "$c")
  "$LDEM" run "$HERE/$c.toml" --out "$OUT/$name" --force --quiet --threads "$THREADS"
  python3 - "$OUT/$name/summary.json" "$name" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
print(f"| {sys.argv[2]} | {s['test']} | {s['nodes']:,} | {s['bars']:,} | {s['peak_load']:.4g} | "
      f"{s['sigma_n']:.4g} | {s['kinetic_ratio_at_peak']:.1e} | {s['energy_residual_max']:.1e} | "
      f"{s['steps']:,} | {s['wall_seconds']:.1f} |")
PY
done
