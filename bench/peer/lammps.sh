#!/usr/bin/env bash
# Peer benchmark: the ldem cubic lattice as LAMMPS BPM bonds (lammps-ldem-bpm.in, next to
# this script), pulled in tension for STEPS explicit steps.
#
# Usage:  bench/peer/lammps.sh [P ...]        # process counts, default "1 2"
# Env:    LAMMPS_VENV (default $HOME/lammps-venv; created + pip-installed if lmp is missing)
#         RUNS (default 3) runs per process count
#         NX NY NZ (default 20 20 40 modules), STEPS (2000), DT (5e-7), VTOP (0.03)
#         KEEP_LOGS=dir  keep each run's LAMMPS output and per-rank RSS files in dir
#
# stdout: CSV, one line per run
#   peer,procs,run,loop_seconds,bar_steps_per_second,peak_rss_bytes_total,bytes_per_bar
# then one line per process count
#   peer,procs,median_bar_steps_per_second,median_peak_rss_bytes_total
# stderr: progress, LAMMPS's own memory estimate and bond-count check.
#
# What is measured:
#   loop_seconds          LAMMPS's "Loop time of T on P procs for S steps" (the run only;
#                         excludes start-up, lattice and bond creation).
#   bar_steps_per_second  bars * S / T, bars from the closed formula below.
#   peak_rss_bytes_total  SUM over MPI ranks of each rank's peak RSS (GNU time %M of each
#                         rank separately; every rank is wrapped in its own /usr/bin/time).
#                         /usr/bin/time around mpiexec would report only the largest single
#                         descendant (getrusage RUSAGE_CHILDREN gives a max, not a sum).
#                         Each rank's figure is the max over its process tree, i.e. the real
#                         lmp binary (the venv's bin/lmp is a small Python wrapper that
#                         runs it as a child; the wrapper's ~10 MB and mpiexec/hydra
#                         proxies are not counted). Shared pages (liblammps.so, libmpi)
#                         count once per rank, as RSS does.
set -euo pipefail

HERE=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
DECK=$HERE/lammps-ldem-bpm.in
V=${LAMMPS_VENV:-$HOME/lammps-venv}
RUNS=${RUNS:-3}
NX=${NX:-20} NY=${NY:-20} NZ=${NZ:-40}
STEPS=${STEPS:-2000} DT=${DT:-5e-7} VTOP=${VTOP:-0.03}
if [ $# -gt 0 ]; then PROCS=("$@"); else PROCS=(1 2); fi

log() { echo "[lammps.sh] $*" >&2; }

# --- LAMMPS (PyPI wheel; the [mpi] extra brings MPICH, plain "lammps" lacks libmpi; MPICH
# pinned too, so that the peer is the same build on every machine) -------------------------
if [ ! -x "$V/bin/lmp" ] || [ ! -x "$V/bin/mpiexec" ]; then
    log "installing LAMMPS into $V"
    python3 -m venv "$V"
    "$V/bin/pip" install --quiet "lammps[mpi]==2025.7.22.4.0" "mpich==5.0.2"
fi
LMP=$V/bin/lmp
MPIEXEC=$V/bin/mpiexec

# --- GNU time -----------------------------------------------------------------------
if [ ! -x /usr/bin/time ]; then
    log "installing GNU time"
    apt-get update -qq && apt-get install -y -qq time >&2
fi

# Open MPI refuses to run as root unless told; the wheel ships MPICH (hydra), which does not
# care, but keep this in case an Open MPI mpiexec is used.
if "$MPIEXEC" --version 2>&1 | grep -qi 'open mpi'; then
    export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
fi
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-1}

# --- bar count: corner-lattice normals + centre-lattice normals + diagonals ------------
BARS=$(( NX*(NY+1)*(NZ+1) + (NX+1)*NY*(NZ+1) + (NX+1)*(NY+1)*NZ
       + (NX-1)*NY*NZ + NX*(NY-1)*NZ + NX*NY*(NZ-1)
       + 8*NX*NY*NZ ))
NODES=$(( (NX+1)*(NY+1)*(NZ+1) + NX*NY*NZ ))
log "lattice ${NX}x${NY}x${NZ}: $NODES nodes, $BARS bars; $STEPS steps, $RUNS runs per P in: ${PROCS[*]}"

WORK=$(mktemp -d)
trap 'rm -rf "$WORK"' EXIT
cp "$DECK" "$WORK/"
cd "$WORK"
ARGS=(-var nx "$NX" -var ny "$NY" -var nz "$NZ" -var steps "$STEPS"
      -var dt "$DT" -var vtop "$VTOP" -in lammps-ldem-bpm.in -log none)

# Each rank runs under its own GNU time, writing rss.<rank> (kB). PMI_RANK: MPICH/hydra;
# OMPI_COMM_WORLD_RANK: Open MPI.
RANKWRAP='r=${PMI_RANK:-${OMPI_COMM_WORLD_RANK:-$$}}; exec /usr/bin/time -f %M -o "rss.$r" "$@"'

echo "peer,procs,run,loop_seconds,bar_steps_per_second,peak_rss_bytes_total,bytes_per_bar"
RESULTS=$WORK/results.csv
: > "$RESULTS"
for P in "${PROCS[@]}"; do
    for ((run = 1; run <= RUNS; run++)); do
        rm -f rss.*
        t0=$(date +%s.%N)
        if [ "$P" -eq 1 ]; then
            launch=()
        else
            launch=("$MPIEXEC" -n "$P")
        fi
        "${launch[@]}" bash -c "$RANKWRAP" _ "$LMP" "${ARGS[@]}" > out.txt 2>&1 || {
            log "LAMMPS failed (P=$P run=$run); output:"; cat out.txt >&2; exit 1; }
        t1=$(date +%s.%N)
        if [ -n "${KEEP_LOGS:-}" ]; then
            mkdir -p "$KEEP_LOGS"
            cp out.txt "$KEEP_LOGS/lammps-p$P-run$run.out"
            for f in rss.*; do cp "$f" "$KEEP_LOGS/lammps-p$P-run$run.$f"; done
        fi
        loopline=$(grep -E '^Loop time of .* on [0-9]+ procs for [0-9]+ steps' out.txt) || {
            log "no Loop time line (P=$P run=$run); output:"; cat out.txt >&2; exit 1; }
        read -r T NP S < <(sed -E 's/^Loop time of ([^ ]+) on ([0-9]+) procs for ([0-9]+) steps.*/\1 \2 \3/' <<< "$loopline")
        [ "$NP" -eq "$P" ] || { log "asked for $P procs, LAMMPS ran on $NP"; exit 1; }
        nrss=$(ls rss.* | wc -l)
        [ "$nrss" -eq "$P" ] || { log "got $nrss per-rank RSS files for $P ranks"; exit 1; }
        rss_kb=$(cat rss.* | awk '{s += $NF} END {print s}')
        bonds=$(grep -oE 'new total = [0-9]+' out.txt | tail -1 | grep -oE '[0-9]+$')
        [ "$bonds" -eq "$BARS" ] || log "WARNING: LAMMPS created $bonds bonds, formula says $BARS"
        mem=$(grep -E '^Per MPI rank memory allocation' out.txt | sed 's/^Per MPI rank memory allocation //')
        log "P=$P run=$run: bonds=$bonds, LAMMPS memory estimate per rank $mem," \
            "per-rank maxRSS kB: $(cat rss.* | tr '\n' ' ')wall $(awk -v a="$t0" -v b="$t1" 'BEGIN{printf "%.1f", b-a}') s"
        awk -v P="$P" -v run="$run" -v T="$T" -v S="$S" -v bars="$BARS" -v kb="$rss_kb" 'BEGIN {
            rss = kb * 1024
            printf "lammps,%d,%d,%s,%.0f,%.0f,%.1f\n", P, run, T, bars * S / T, rss, rss / bars
        }' | tee -a "$RESULTS"
    done
done

echo "peer,procs,median_bar_steps_per_second,median_peak_rss_bytes_total"
median() { sort -g | awk '{v[NR] = $1} END {if (NR % 2) print v[(NR + 1) / 2]; else printf "%.0f\n", (v[NR / 2] + v[NR / 2 + 1]) / 2}'; }
for P in "${PROCS[@]}"; do
    m=$(awk -F, -v P="$P" '$2 == P {print $5}' "$RESULTS" | median)
    r=$(awk -F, -v P="$P" '$2 == P {print $6}' "$RESULTS" | median)
    echo "lammps,$P,$m,$r"
done
