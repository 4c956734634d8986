#!/usr/bin/env python3
"""Weak- and strong-scaling projection of `ldem run` on MPI ranks, from bench/mpi.sh's
measurements (the compute rate of a rank, the halo bytes a rank sends per step, the bytes it
contributes to the step's all-gather) and the latency and bandwidth of an interconnect.

Usage: bench/mpi_projection.py MPI_CSV [--latency-us 2.0] [--bandwidth-gbs 12.5]

Model of one step on P ranks, each of one core (docs/parallel.md):
  compute   t_c = bars per rank / R, R the measured bar-steps per second of one rank
            without its time in MPI calls (median of the 2 ranks x 1 thread rows, divided by
            2 and by 1 - f, f below);
  halo      t_h = max(0, 2 (a + h / b) - t_i) for a rank with two neighbours, h the measured
            halo bytes to one neighbour per step (it depends on the slab's cross-section
            only): the boundary nodes are stepped first and their positions travel while the
            interior is stepped, t_i = t_c (1 - 2 n_h / n_own), n_h the halo's nodes on one
            side (h / 24) and n_own the rank's own nodes (0 when the slab is thinner than its
            two halos: then nothing hides the transfer);
  gather    t_g = a log2 P + S / b, S the bytes every rank receives per step: the two end
            faces' constrained-node forces (from the measured contributions of 2 ranks, less
            their node-block sums) and 8 bytes per block of 1,024 nodes of the lattice;
  agree     t_a = 2 a log2 P (two one-byte all-gathers).
  waiting   t_w = w t_c, w the time the slower of the 2 measured ranks' partner waited
            for it, relative to its compute (the measured largest share of the wall time in MPI
            calls, f, less the modelled transfers: w = f / (1 - f)); kept at every P.
Efficiency = t_c / (t_c + t_w + t_h + t_g + t_a). Weak scaling: every rank a slab of the 1.8 M-bar
box's cross-section (40 x 40 modules) and its bars; strong scaling: the 12 M-bar box
(75 x 75 x 152 modules) cut into P slabs, the halo then from as many ranks as the two planes
of nodes either side span (a slab thinner than its halo: more neighbours, one message each).
"""
import csv
import math
import statistics
import sys


def main():
    args = sys.argv[1:]
    if not args:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    path = args[0]
    a = 2.0e-6
    b = 12.5e9
    if "--latency-us" in args:
        a = float(args[args.index("--latency-us") + 1]) * 1e-6
    if "--bandwidth-gbs" in args:
        b = float(args[args.index("--bandwidth-gbs") + 1]) * 1e9
    rows = list(csv.DictReader(open(path)))
    by = {}
    for r in rows:
        by.setdefault((r["size"], r["layout"]), []).append(r)
    sizes = sorted({r["size"] for r in rows}, key=lambda s: int(next(x["bars"] for x in rows if x["size"] == s)))
    meas = {}
    for s in sizes:
        two = by[(s, "2 ranks x 1 thread")]
        one = by[(s, "1 process x 2 threads")]
        meas[s] = dict(
            bars=int(two[0]["bars"]),
            two=statistics.median(float(r["bar_steps_per_second"]) for r in two),
            one=statistics.median(float(r["bar_steps_per_second"]) for r in one),
            halo=statistics.median(float(r["halo_bytes_per_step_per_rank"]) for r in two),
            coll=statistics.median(float(r["collective_bytes_per_step_per_rank"]) for r in two),
            frac=statistics.median(
                max(float(r["mpi_fraction_rank0"]), float(r["mpi_fraction_rank1"])) for r in two
            ),
        )
    print("Measured here (bench/mpi.sh, medians):")
    print()
    print("| lattice | bars | 1 process x 2 threads | 2 ranks x 1 thread | ratio | halo bytes per step per rank | all-gather bytes per step per rank | largest share of the wall time in MPI |")
    print("|---|---|---|---|---|---|---|---|")
    for s in sizes:
        m = meas[s]
        print(
            f"| {s.replace('x', ' x ')} | {m['bars']:,} | {m['one'] / 1e6:.1f} M | {m['two'] / 1e6:.1f} M | {m['two'] / m['one']:.2f} | {m['halo']:,.0f} | {m['coll']:,.0f} | {m['frac']:.3f} |"
        )
    small, big = sizes[0], sizes[-1]
    # The compute rate of a rank: the measured rate of 2 ranks, per rank, without the share of
    # its wall time spent in MPI calls.
    rate = meas[small]["two"] / 2 / (1 - meas[small]["frac"])
    print()
    print(
        f"Assumed interconnect: latency {a * 1e6:.1f} us, bandwidth {b / 1e9:.1f} GB/s per rank (a 100 Gb/s InfiniBand-class network); compute {rate / 1e6:.1f} M bar-steps/s per rank of one core (measured, {small}, its time in MPI calls taken out)."
    )
    print()

    f = meas[small]["frac"]
    w = f / (1 - f)

    def step(bars_per_rank, halo_one_side, neighbours_per_side, gathered, p):
        tc = bars_per_rank / rate
        # The interior, stepped while the boundary positions travel.
        own_nodes = bars_per_rank * NODES_PER_BAR
        interior = tc * max(0.0, 1 - 2 * (halo_one_side / 24) / own_nodes)
        th = max(0.0, 2 * neighbours_per_side * a + 2 * halo_one_side / b - interior)
        tg = a * math.log2(p) + gathered / b
        ta = 2 * a * math.log2(p)
        return tc, th + w * tc, tg, ta

    def faces(m):
        nodes = m["bars"] * NODES_PER_BAR
        # Each of the 2 ranks sends its half's block sums and its face's forces.
        return max(0.0, 2 * (m["coll"] - 8 * nodes / 2 / 1024))

    print(f"Waiting for the slower rank: {w:.3f} of the compute (measured at 2 ranks here), in the halo column.")
    print()
    print("| scaling | ranks | bars per rank | compute per step | halo and waiting | all-gather | agreements | efficiency | lattice bar-steps/s |")
    print("|---|---|---|---|---|---|---|---|---|")
    m = meas[small]
    for p in [2, 64, 1024]:
        nodes = p * m["bars"] * NODES_PER_BAR
        tc, th, tg, ta = step(m["bars"], m["halo"], 1, faces(m) + 8 * nodes / 1024, p)
        t = tc + th + tg + ta
        print(
            f"| weak ({m['bars'] / 1e6:.1f} M bars per rank) | {p} | {m['bars']:,} | {tc * 1e3:.2f} ms | {th * 1e6:.0f} us | {tg * 1e6:.0f} us | {ta * 1e6:.0f} us | {tc / t:.3f} | {p * m['bars'] / t / 1e9:.2f} G |"
        )
    m = meas[big]
    nodes = m["bars"] * NODES_PER_BAR
    halo_nodes = m["halo"] / 24  # the nodes of a rank's halo on one side, from the bytes
    for p in [2, 64, 1024]:
        per = m["bars"] / p
        own = nodes / p
        # The halo either side is as many nodes whatever the slab; thinner slabs than the
        # halo send it from as many ranks as it spans, one message each.
        k = max(1, math.ceil(halo_nodes / own))
        tc, th, tg, ta = step(per, m["halo"], k, faces(m) + 8 * nodes / 1024, p)
        t = tc + th + tg + ta
        print(
            f"| strong ({m['bars'] / 1e6:.0f} M bars) | {p} | {per:,.0f} | {tc * 1e3:.3f} ms | {th * 1e6:.0f} us | {tg * 1e6:.0f} us | {ta * 1e6:.0f} us | {tc / t:.3f} | {m['bars'] / t / 1e9:.2f} G |"
        )


# Nodes per bar of the box lattices (bench/compare.sh's: 0.145 to 0.151).
NODES_PER_BAR = 0.148

if __name__ == "__main__":
    main()
