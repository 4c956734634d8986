"""A tension test to failure and its stress-strain curve, saved to a PNG.

    python3 -m venv .venv && .venv/bin/pip install ./python matplotlib
    .venv/bin/python examples/python/run_and_plot.py [OUT.png]

The default case on a 20 x 4 x 4 bar at a strain rate of 0.05 /s: the nominal stress against the nominal strain, the
peak (sigma_r, eps_r) marked, and the broken bars on a second axis.
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import ldem  # noqa: E402


def main() -> None:
    out = sys.argv[1] if len(sys.argv) > 1 else "stress_strain.png"
    case = ldem.Case.default()
    case.set("name", "python-example")
    case.set("geometry.modules", [20, 4, 4])
    # Slower than the default 1 /s, so that the test is close to quasi-static.
    case.set("loading.strain_rate", 0.05)
    figures = ldem.check(case)
    print(f"{figures['nodes']} nodes, {figures['bars']} bars, dt = {figures['dt']:.3e} s")

    run = ldem.run(case, progress=True)
    h, s = run.history, run.summary
    print(f"{run.stop_reason}: sigma_r = {s['sigma_r']:.4e} Pa at strain {s['eps_r']:.4e}, "
          f"{s['broken_bars']} of {s['bars']} bars broken")

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    ax.plot(h["strain"], h["stress"] / 1e6, color="tab:blue", label="nominal stress")
    ax.plot([s["eps_r"]], [s["sigma_r"] / 1e6], "o", color="tab:red",
            label=f"peak {s['sigma_r'] / 1e6:.2f} MPa")
    ax.set_xlabel("nominal strain")
    ax.set_ylabel("nominal stress [MPa]")
    ax.set_title(f"{s['name']}: {s['test']}, {s['nodes']} nodes, {s['bars']} bars")
    ax2 = ax.twinx()
    ax2.plot(h["strain"], h["broken_bars"], color="tab:gray", ls="--", label="broken bars")
    ax2.set_ylabel("broken bars")
    lines = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    ax.legend(lines, [ln.get_label() for ln in lines], loc="upper left")
    fig.tight_layout()
    fig.savefig(out)
    print(f"saved {out}")


if __name__ == "__main__":
    main()
