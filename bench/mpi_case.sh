# What bench/mpi.sh and bench/mpi_memory.sh share (sourced, with ROOT set): the ldem built
# with the feature mpi, and their case.

# LDEM, or target/mpi/release/ldem built now.
mpi_ldem() {
  if [ -z "${LDEM:-}" ]; then
    CARGO_TARGET_DIR=$ROOT/target/mpi cargo build --release --locked -p ldem-cli --features mpi \
      --manifest-path "$ROOT/Cargo.toml" >&2
    LDEM=$ROOT/target/mpi/release/ldem
  fi
}

# SETS: compare.sh's case on NX x NY x NZ modules (ldem bench's box and material, the long
# axis along x, no outputs but the history); then DT (its time step), BARS and END (the time
# of STEPS steps).
mpi_case() {
  local nx=$1 ny=$2 nz=$3 steps=$4
  SETS=(--set "geometry.modules=[$nz,$nx,$ny]" --set geometry.module_size=0.01
    --set material.young_modulus=30e9 --set material.density=2400 --set material.damping=2000
    --set material.fracture_energy=100 --set material.failure_factor=5
    --set "loading.strain_rate=$(awk -v z="$nz" 'BEGIN {printf "%.17g", 0.03 / (z * 0.01)}')"
    --set output.vtk=false --set output.plots=false --set run.checkpoint_every=0)
  DT=$("$LDEM" check "${SETS[@]}" | awk '$1 == "time" && $2 == "step:" {print $3}')
  BARS=$("$LDEM" check "${SETS[@]}" | awk '$1 == "bars:" {print $2}')
  END=$(awk -v d="$DT" -v s="$steps" 'BEGIN {printf "%.9e", d * s}')
}
