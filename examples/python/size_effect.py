"""A small size-effect study and its plot, saved to a PNG.

    python3 -m venv .venv && .venv/bin/pip install ./python matplotlib
    .venv/bin/python examples/python/size_effect.py [OUT.png]

Geometrically similar bars of a heterogeneous material (a Weibull field of the fracture
energy) at three sizes, four realizations each, the module size held fixed: each
realization's strength, the mean per size, and Bažant's size-effect law through the means.
"""

from __future__ import annotations

import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import ldem  # noqa: E402


def main() -> None:
    out = sys.argv[1] if len(sys.argv) > 1 else "size_effect.png"
    case = ldem.Case.default()
    case.set("name", "python-size-effect")
    case.set("geometry.modules", [8, 2, 2])
    case.set("loading.strain_rate", 0.1)
    case.set("random.fracture_energy", {"cv": 0.3, "correlation_length": 0.05})
    case.set("random.seed", 1)
    d0 = ldem.check(case)["test"]["characteristic_size"]
    study = ldem.size_effect(case, [d0, 2 * d0, 3 * d0], n=4)

    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for z in study["sizes"]:
        s = z["group"]["values"]["sigma_r"]
        ax.plot(np.full(len(s), z["d"]), s / 1e6, "o", color="tab:gray", alpha=0.6)
        print(f"D = {z['d']:.4f} m, modules {z['modules']}: sigma_r mean {s.mean() / 1e6:.3f} MPa")
    ax.plot(study["d"], study["sigma_r_mean"] / 1e6, "s-", color="tab:blue", label="mean sigma_r")
    b = study["bazant"]
    # sigma_N = B ft / sqrt(1 + D / D0); D0 is None (infinite) when the strength does not
    # fall with size.
    if b is not None and b["d0"] is not None:
        print(f"Bazant's law: B = {b['b']:.4f}, D0 = {b['d0']:.4e} m, ft = {b['ft']:.4e} Pa")
        d = np.linspace(study["d"][0], study["d"][-1], 100)
        ax.plot(d, b["b"] * b["ft"] / np.sqrt(1 + d / b["d0"]) / 1e6, "--", color="tab:red",
                label="Bazant's law")
    ax.set_xlabel("characteristic size D [m]")
    ax.set_ylabel("strength sigma_r [MPa]")
    ax.set_title(f"size effect: {study['n']} realizations per size")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out)
    print(f"saved {out}")


if __name__ == "__main__":
    main()
