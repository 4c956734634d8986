"""Independent check of ldem's parallel VTK output with VTK's own reader (pyvista).

Usage: python check_pvtu.py PIECES_RUN_DIR ONE_RUN_DIR
PIECES_RUN_DIR is a run with output.vtk_pieces = true (on MPI ranks: a piece per rank),
ONE_RUN_DIR the same case run in one process without it. VTK reads PIECES_RUN_DIR/final.pvtu
and every frame its lattice.pvd lists (vtkXMLPUnstructuredGridReader: all the pieces as one
grid, the nodes two pieces share appearing in both) and ONE_RUN_DIR/final.vtu and its frames.
Each parallel file must give, through its pieces' `node` and `bar` arrays:
- every node once or more and every bar exactly once;
- each bar's two ends as the same nodes as the one-process file;
- every point and cell array, at every node and bar, equal to the one-process file's
  (bit for bit), a node's values the same in every piece that holds it.
Exits 1 with a message on the first mismatch.
"""

import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pyvista


def fail(msg):
    print(f"check_pvtu: FAIL: {msg}")
    sys.exit(1)


def compare(parallel, one):
    p, w = pyvista.read(parallel), pyvista.read(one)
    node = np.asarray(p.point_data["node"])
    bar = np.asarray(p.cell_data["bar"])
    if sorted(set(node.tolist())) != list(range(w.n_points)):
        fail(f"{parallel}: its pieces hold {len(set(node.tolist()))} distinct nodes, not {w.n_points}")
    if sorted(bar.tolist()) != list(range(w.n_cells)):
        fail(f"{parallel}: its pieces hold {p.n_cells} bars, not each of {w.n_cells} once")
    # Points: every copy of a node has the one-process values.
    if not np.array_equal(p.points, w.points[node]):
        fail(f"{parallel}: positions differ from {one}")
    for k in w.point_data.keys():
        if not np.array_equal(np.asarray(p.point_data[k]), np.asarray(w.point_data[k])[node]):
            fail(f"{parallel}: point array {k} differs from {one}")
    # Cells: each bar's ends and values.
    ends = node[p.cell_connectivity.reshape(-1, 2)]
    want = w.cell_connectivity.reshape(-1, 2)[bar]
    if not np.array_equal(ends, want) or not np.all(p.celltypes == 3):
        fail(f"{parallel}: the bars' ends differ from {one}")
    for k in w.cell_data.keys():
        if not np.array_equal(np.asarray(p.cell_data[k]), np.asarray(w.cell_data[k])[bar]):
            fail(f"{parallel}: cell array {k} differs from {one}")
    return int(np.asarray(p.cell_data["broken"]).sum())


def frames(run):
    pvd = run / "lattice.pvd"
    if not pvd.exists():
        return []
    return [ds.get("file") for ds in ET.parse(pvd).getroot().iter("DataSet")]


def main():
    if len(sys.argv) != 3:
        fail("usage: check_pvtu.py PIECES_RUN_DIR ONE_RUN_DIR")
    pieces, one = Path(sys.argv[1]), Path(sys.argv[2])
    pvtu = (pieces / "final.pvtu").read_text()
    n = pvtu.count("<Piece ")
    broken = compare(pieces / "final.pvtu", one / "final.vtu")
    got, want = frames(pieces), frames(one)
    if [f.replace(".pvtu", ".vtu") for f in got] != want:
        fail(f"lattice.pvd lists {got}, the one-process run {want}")
    for f, g in zip(got, want):
        compare(pieces / f, one / g)
    print(f"check_pvtu: ok: final.pvtu ({n} pieces, {broken} broken bars) and {len(got)} frames are the one-process files, read by VTK")


if __name__ == "__main__":
    main()
