"""Independent check of ldem's events.vtu (the AE events as a point cloud) with meshio and,
if installed, VTK's own reader (pyvista).

Usage: python check_events_vtu.py RUN_DIR
RUN_DIR is a run with output.events = true (ldem run writes events.vtu, ae_events.csv and
ae_summary.json at its end). Checks: one vertex per AE event (ae_summary.json's events);
points at the centroids and the time, energy and bars arrays equal to ae_events.csv's
columns, exactly (both are written in Rust's shortest round-trip form); VTK reads the same.
Exits 1 with a message on the first mismatch.
"""

import csv
import json
import sys
from pathlib import Path

import meshio
import numpy as np


def fail(msg):
    print(f"check_events_vtu: FAIL: {msg}")
    sys.exit(1)


def main():
    run = Path(sys.argv[1])
    summary = json.loads((run / "ae_summary.json").read_text())
    with open(run / "ae_events.csv") as f:
        rows = list(csv.DictReader(f))
    n = summary["events"]
    if n == 0:
        fail("the run has no AE events: the check would prove nothing")
    if len(rows) != n:
        fail(f"ae_events.csv has {len(rows)} events, ae_summary.json {n}")
    m = meshio.read(run / "events.vtu")
    if len(m.points) != n:
        fail(f"events.vtu has {len(m.points)} points, expected {n}")
    if sum(len(c.data) for c in m.cells if c.type == "vertex") != n:
        fail("events.vtu: not one vertex cell per event")
    col = lambda k: np.array([float(r[k]) for r in rows])
    xyz = np.stack([col("x"), col("y"), col("z")], axis=1)
    if not np.array_equal(m.points, xyz):
        fail("events.vtu: points differ from ae_events.csv's centroids")
    for k in ("time", "energy", "bars"):
        if not np.array_equal(np.asarray(m.point_data[k], dtype=float), col(k)):
            fail(f"events.vtu: {k} differs from ae_events.csv")
    if abs(col("energy").sum() - summary["energy_total"]) > 1e-12 * summary["energy_total"]:
        fail("the events' energies do not sum to ae_summary.json's energy_total")
    try:
        import pyvista
    except ImportError:
        print(f"check_events_vtu: ok ({n} events; meshio only)")
        return
    g = pyvista.read(run / "events.vtu")
    if g.n_points != n or not np.array_equal(np.asarray(g.points), m.points):
        fail("VTK and meshio read different points")
    for k in ("time", "energy", "magnitude", "bars"):
        a, b = np.asarray(g.point_data[k], dtype=float), np.asarray(m.point_data[k], dtype=float)
        if not np.array_equal(a, b, equal_nan=True):
            fail(f"VTK and meshio read different values of {k}")
    print(f"check_events_vtu: ok ({n} events; meshio and VTK agree)")


main()
