"""Independent check of ldem's VTK output with meshio (a reader ldem does not share code with).

Usage: python check_vtk.py RUN_DIR [FRAMES]
Reads RUN_DIR/final.vtu and every frame of RUN_DIR/lattice.pvd, and checks them against
RUN_DIR/summary.json, RUN_DIR/history.csv and RUN_DIR/case.toml:
- FRAMES, if given, is the output.frames the run was asked for: case.toml must say the same;
- with output.frames = 0 there is no lattice.pvd; otherwise lattice.pvd lists exactly the frames
  the run owes: one at every history row whose step is a multiple of the frame interval
  (the history's row interval times ceil(output.samples / output.frames), as the run thins its
  frames with its history), and one at the last row's step; frames/ holds those files only;
- the numbers of points and line cells equal the run's nodes and bars;
- the arrays are there with the right shapes; damage lies in [0, 1]; broken bars have damage 1;
- the broken-bar count of each frame equals history.csv's broken_bars at that frame's step, and
  that of final.vtu equals the last row's and summary.json's broken_bars;
- each frame's mean end-face displacement matches the prescribed motion (the history's strain);
- the files are zlib-compressed VTK XML (compressor="vtkZLibDataCompressor", header_type="UInt64",
  raw appended data);
- if pyvista is installed, VTK's own reader gives the same points, cells and arrays as meshio.
Exits 1 with a message on the first mismatch.
"""

import csv
import json
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import meshio
import numpy as np

VTK_CHECKED = False


def fail(msg):
    print(f"check_vtk: FAIL: {msg}")
    sys.exit(1)


def check_with_vtk(path, m):
    """The same grid through VTK's own reader (pyvista), if installed."""
    try:
        import pyvista
    except ImportError:
        return False
    g = pyvista.read(path)
    if not np.array_equal(g.points, m.points):
        fail(f"{path}: VTK and meshio read different points")
    conn = np.concatenate([c.data for c in m.cells]).ravel()
    if not np.array_equal(g.cell_connectivity, conn) or not np.all(g.celltypes == 3):
        fail(f"{path}: VTK and meshio read different cells")
    for k, v in m.cell_data.items():
        a = np.asarray(g.cell_data[k]).reshape(len(conn) // 2, -1)
        if not np.array_equal(a, np.concatenate(v).reshape(a.shape)):
            fail(f"{path}: VTK and meshio read different values of {k}")
    for k, v in m.point_data.items():
        if not np.array_equal(np.asarray(g.point_data[k]), v):
            fail(f"{path}: VTK and meshio read different values of {k}")
    return True


def check_grid(path, summary, row, length):
    head = Path(path).read_bytes()[:400].decode("latin-1")
    for attr in ('compressor="vtkZLibDataCompressor"', 'header_type="UInt64"'):
        if attr not in head:
            fail(f"{path}: not {attr}")
    if b'<AppendedData encoding="raw">' not in Path(path).read_bytes():
        fail(f"{path}: no raw appended data")
    m = meshio.read(path)
    global VTK_CHECKED
    VTK_CHECKED = check_with_vtk(path, m) or VTK_CHECKED
    if len(m.points) != summary["nodes"]:
        fail(f"{path}: {len(m.points)} points, expected {summary['nodes']}")
    lines = [c for c in m.cells if c.type == "line"]
    ncells = sum(len(c.data) for c in lines)
    if ncells != summary["bars"] or len(lines) != len(m.cells):
        fail(f"{path}: {ncells} line cells, expected {summary['bars']}")
    cd = {k: np.concatenate(v) for k, v in m.cell_data.items()}
    for k in ("damage", "strain", "force", "broken", "family"):
        if k not in cd or len(cd[k]) != summary["bars"]:
            fail(f"{path}: cell array {k} missing or of the wrong length")
    for k in ("displacement", "velocity"):
        if k not in m.point_data or m.point_data[k].shape != (summary["nodes"], 3):
            fail(f"{path}: point array {k} missing or of the wrong shape")
    d = cd["damage"]
    if d.min() < 0 or d.max() > 1:
        fail(f"{path}: damage outside [0, 1]")
    broken = int(cd["broken"].sum())
    if np.any(d[cd["broken"] == 1] < 1 - 1e-12):
        fail(f"{path}: a broken bar has damage below 1")
    if broken != int(row["broken_bars"]):
        fail(f"{path}: {broken} broken bars, history.csv says {row['broken_bars']} at step {row['step']}")
    # End faces: the nodes at x = 0 and x = length move apart by strain * length.
    x0 = m.points[:, 0] - m.point_data["displacement"][:, 0]
    near = np.abs(x0) < 1e-9 * length
    far = np.abs(x0 - length) < 1e-9 * length
    u = m.point_data["displacement"][:, 0]
    elongation = u[far].mean() - u[near].mean()
    expected = float(row["strain"]) * length
    if abs(elongation - expected) > 1e-9 * max(abs(expected), 1e-30) + 1e-18:
        fail(f"{path}: end faces apart by {elongation}, history says {expected}")
    return broken


def output_section(case):
    """The integer keys of case.toml's [output] table (ldem writes `key = value  # comment`)."""
    section, values = None, {}
    for line in case.splitlines():
        line = line.split("#")[0].strip()
        if line.startswith("["):
            section = line.strip("[]").strip()
        elif section == "output":
            m = re.fullmatch(r"(\w+)\s*=\s*(\d+)", line)
            if m:
                values[m.group(1)] = int(m.group(2))
    return values


def expected_frames(steps, samples, asked):
    """The steps of the frames a run asked for `asked` frames owes (see the module docstring)."""
    interval = steps[1] - steps[0] if len(steps) > 1 else 1
    every = interval * max(1, -(-samples // asked))
    want = [s for s in steps if s % every == 0]
    if not want or want[-1] != steps[-1]:
        want.append(steps[-1])
    return want


def main():
    if len(sys.argv) not in (2, 3):
        fail("usage: check_vtk.py RUN_DIR [FRAMES]")
    run = Path(sys.argv[1])
    summary = json.loads((run / "summary.json").read_text())
    rows = list(csv.DictReader((run / "history.csv").open()))
    by_step = {int(r["step"]): r for r in rows}
    case = (run / "case.toml").read_text()
    modules = case.split("modules = [")[1].split("]")[0].split(",")
    size = float(case.split("module_size = ")[1].split("\n")[0])
    length = int(modules[0]) * size
    b = check_grid(run / "final.vtu", summary, rows[-1], length)
    if b != summary["broken_bars"]:
        fail(f"final.vtu: {b} broken bars, summary.json says {summary['broken_bars']}")
    output = output_section(case)
    if "frames" not in output or "samples" not in output:
        fail("case.toml: output.frames or output.samples missing")
    asked = output["frames"]
    if len(sys.argv) == 3 and asked != int(sys.argv[2]):
        fail(f"case.toml: output.frames = {asked}, the run was asked for {sys.argv[2]}")
    pvd = run / "lattice.pvd"
    frames = 0
    if asked == 0:
        if pvd.exists() or (run / "frames").exists():
            fail("output.frames = 0, yet lattice.pvd or frames/ was written")
    else:
        if not pvd.exists():
            fail(f"output.frames = {asked}, but {pvd} is missing")
        steps = [int(r["step"]) for r in rows]
        want = expected_frames(steps, output["samples"], asked)
        listed = [run / ds.get("file") for ds in ET.parse(pvd).getroot().iter("DataSet")]
        got = [int(f.stem.split("_")[1]) for f in listed]
        if got != want:
            fail(f"lattice.pvd lists the frames of steps {got}, the run owes {want}")
        on_disk = sorted(p.name for p in (run / "frames").glob("*"))
        if on_disk != sorted(f.name for f in listed):
            fail(f"frames/ holds {on_disk}, lattice.pvd lists {[f.name for f in listed]}")
        last = -1
        for ds in ET.parse(pvd).getroot().iter("DataSet"):
            f = run / ds.get("file")
            step = int(f.stem.split("_")[1])
            if abs(float(ds.get("timestep")) - float(by_step[step]["time"])) > 1e-12 * max(
                1.0, float(by_step[step]["time"])
            ):
                fail(f"{f}: time {ds.get('timestep')} differs from history's {by_step[step]['time']}")
            nb = check_grid(f, summary, by_step[step], length)
            if nb < last:
                fail(f"{f}: fewer broken bars than the frame before")
            last = nb
            frames += 1
    also = ", and VTK's reader (pyvista) reads what meshio reads" if VTK_CHECKED else ""
    print(f"check_vtk: ok: final.vtu and {frames} frames (output.frames = {asked}) agree with history.csv and summary.json{also}")


if __name__ == "__main__":
    main()
