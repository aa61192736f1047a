#!/usr/bin/python3
"""What meshio (Debian python3-meshio) reads from a volume mesh file, as one JSON object on stdout.

usage: /usr/bin/python3 meshio_summary.py FILE [FORMAT]

FORMAT is a meshio format name ("abaqus", "medit", "gmsh", "vtk", "vtu", "tetgen"); without it meshio picks one
from the extension. Volumes are computed here with numpy from the points and corner order meshio returns (signed:
a negative tet means meshio sees the other orientation). Printed keys:
  points, tets, volume, min_volume, max_volume        -- over all "tetra" blocks
  tet_labels   {cell_data key: {value: {"tets": n, "volume": v}}}   integer per-tet data (gmsh:physical, region,
                                                                     medit:ref, tetgen:ref, ...)
  cell_sets    {name: {"tets": n, "volume": v}}        Abaqus ELSETs, gmsh physical names
  point_sets   {name: n}                               Abaqus NSETs
  triangles    number of "triangle" cells
  triangle_labels {cell_data key: {value: {"count": n, "enclosed_volume": v}}}  divergence-theorem volume of the
               triangles carrying that value (= the enclosed volume when they form a closed outward surface)
"""
import json
import sys

import meshio
import numpy as np


def tet_volumes(points, tets):
    tets = np.asarray(tets, dtype=np.int64).reshape(-1, 4)
    a, b, c, d = (points[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def is_integer_array(values):
    values = np.asarray(values)
    if values.dtype.kind in "iu":
        return True
    return values.dtype.kind == "f" and values.size > 0 and np.all(np.isfinite(values)) and np.all(values == np.round(values))


def main():
    path = sys.argv[1]
    fmt = sys.argv[2] if len(sys.argv) > 2 else None
    mesh = meshio.read(path, file_format=fmt)
    points = np.asarray(mesh.points, dtype=float)
    tet_blocks = [i for i, c in enumerate(mesh.cells) if c.type == "tetra"]
    tri_blocks = [i for i, c in enumerate(mesh.cells) if c.type == "triangle"]
    vols = {i: tet_volumes(points, np.asarray(mesh.cells[i].data)) for i in tet_blocks}
    all_vols = np.concatenate([vols[i] for i in tet_blocks]) if tet_blocks else np.zeros(0)
    out = {
        "points": int(len(points)),
        "tets": int(len(all_vols)),
        "volume": float(all_vols.sum()),
        "min_volume": float(all_vols.min()) if len(all_vols) else 0.0,
        "max_volume": float(all_vols.max()) if len(all_vols) else 0.0,
        "tet_labels": {},
        "cell_sets": {},
        "point_sets": {name: int(len(ids)) for name, ids in mesh.point_sets.items()},
        "triangles": int(sum(len(mesh.cells[i].data) for i in tri_blocks)),
        "triangle_labels": {},
    }
    for key, arrays in mesh.cell_data.items():
        if tet_blocks and all(is_integer_array(arrays[i]) for i in tet_blocks):
            labels = np.concatenate([np.asarray(arrays[i]).ravel() for i in tet_blocks]).astype(np.int64)
            out["tet_labels"][key] = {
                str(v): {"tets": int((labels == v).sum()), "volume": float(all_vols[labels == v].sum())}
                for v in np.unique(labels)
            }
        if tri_blocks and all(is_integer_array(arrays[i]) for i in tri_blocks):
            tris = np.concatenate([np.asarray(mesh.cells[i].data, dtype=np.int64).reshape(-1, 3) for i in tri_blocks])
            labels = np.concatenate([np.asarray(arrays[i]).ravel() for i in tri_blocks]).astype(np.int64)
            a, b, c = (points[tris[:, i]] for i in range(3))
            enclosed = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
            out["triangle_labels"][key] = {
                str(v): {"count": int((labels == v).sum()), "enclosed_volume": float(enclosed[labels == v].sum())}
                for v in np.unique(labels)
            }
    for name, per_block in mesh.cell_sets.items():
        if name.startswith("gmsh:"):
            continue
        n, v = 0, 0.0
        for i in tet_blocks:
            if i < len(per_block) and per_block[i] is not None and len(per_block[i]):
                ids = np.asarray(per_block[i], dtype=np.int64)
                n += len(ids)
                v += float(vols[i][ids].sum())
        out["cell_sets"][name] = {"tets": n, "volume": v}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
