#!/usr/bin/python3
"""What gmsh (Debian gmsh, command line) reads from a mesh file, as one JSON object on stdout.

usage: /usr/bin/python3 gmsh_summary.py FILE

Runs `gmsh script.geo -0` on a script that merges FILE, prints gmsh's own node / tetrahedron / triangle counts, runs
Plugin(AnalyseMeshQuality) for the Jacobian determinant of the 3-D elements, and saves what gmsh holds as ASCII MSH
2.2 (gmsh saves the elements of the physical groups, or all elements when there is none). That re-export is parsed
here (not with meshio) and its tet volumes computed with numpy.
Printed keys:
  gmsh_nodes, gmsh_tets, gmsh_triangles    gmsh's counters after reading (Mesh.NbNodes ...)
  min_jacobian                             "minJ" minimum of AnalyseMeshQuality (6 x volume for a linear tet), or null
  nodes, tets, triangles, volume, min_volume        from gmsh's re-export
  physical, elementary   {tag: {"tets": n, "volume": v}}   per tag of the re-exported tets
  triangle_elementary    {tag: n}
  physical_names         {tag: name} (dimension 3)
Exits 1 with gmsh's output on stderr when gmsh fails.
"""
import json
import os
import re
import subprocess
import sys
import tempfile

import numpy as np


def parse_msh22(path):
    nodes, elements, names = {}, [], {}
    with open(path) as f:
        lines = iter(f.read().splitlines())
    for line in lines:
        if line == "$PhysicalNames":
            for _ in range(int(next(lines))):
                dim, tag, name = next(lines).split(maxsplit=2)
                if dim == "3":
                    names[tag] = name.strip('"')
        elif line == "$Nodes":
            for _ in range(int(next(lines))):
                i, x, y, z = next(lines).split()
                nodes[int(i)] = (float(x), float(y), float(z))
        elif line == "$Elements":
            for _ in range(int(next(lines))):
                v = [int(t) for t in next(lines).split()]
                ntags = v[2]
                elements.append((v[1], v[3:3 + ntags], v[3 + ntags:]))
    return nodes, elements, names


def main():
    src = os.path.abspath(sys.argv[1])
    work = tempfile.mkdtemp(prefix="psm_gmsh_")
    out_msh = os.path.join(work, "gmsh_out.msh")
    geo = os.path.join(work, "check.geo")
    with open(geo, "w") as f:
        f.write(f'Merge "{src}";\n'
                'Printf("psm_nodes %.0f", Mesh.NbNodes);\n'
                'Printf("psm_tets %.0f", Mesh.NbTetrahedra);\n'
                'Printf("psm_triangles %.0f", Mesh.NbTriangles);\n'
                "Plugin(AnalyseMeshQuality).JacobianDeterminant = 1;\n"
                "Plugin(AnalyseMeshQuality).DimensionOfElements = 3;\n"
                "Plugin(AnalyseMeshQuality).Run;\n"
                "Mesh.MshFileVersion = 2.2;\nMesh.Binary = 0;\n"
                f'Save "{out_msh}";\n')
    run = subprocess.run(["gmsh", geo, "-0", "-nopopup"], capture_output=True, text=True)
    log = run.stdout + run.stderr
    if run.returncode != 0 or "Error" in log or not os.path.exists(out_msh):
        sys.stderr.write(log)
        sys.exit(1)

    def counter(name):
        m = re.search(name + r" (\d+)", log)
        return int(m.group(1)) if m else None

    m = re.search(r"minJ\s+=\s+([-0-9.eE+]+),", log)
    nodes, elements, names = parse_msh22(out_msh)
    tets = [(tags, conn) for etype, tags, conn in elements if etype == 4]
    tris = [(tags, conn) for etype, tags, conn in elements if etype == 2]
    if tets:
        P = np.array([[nodes[i] for i in conn] for _, conn in tets])
        vol = np.einsum("ij,ij->i", np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]), P[:, 3] - P[:, 0]) / 6.0
    else:
        vol = np.zeros(0)

    def per_tag(k):
        res = {}
        for (tags, _), v in zip(tets, vol):
            t = str(tags[k]) if len(tags) > k else "none"
            e = res.setdefault(t, {"tets": 0, "volume": 0.0})
            e["tets"] += 1
            e["volume"] += float(v)
        return res

    tri_elem = {}
    for tags, _ in tris:
        t = str(tags[1]) if len(tags) > 1 else "none"
        tri_elem[t] = tri_elem.get(t, 0) + 1
    print(json.dumps({
        "gmsh_nodes": counter("psm_nodes"), "gmsh_tets": counter("psm_tets"),
        "gmsh_triangles": counter("psm_triangles"),
        "min_jacobian": float(m.group(1)) if m else None,
        "nodes": len(nodes), "tets": len(tets), "triangles": len(tris),
        "volume": float(vol.sum()), "min_volume": float(vol.min()) if len(vol) else 0.0,
        "physical": per_tag(0), "elementary": per_tag(1), "triangle_elementary": tri_elem,
        "physical_names": names,
    }))
    for name in (out_msh, geo, geo + "_unrolled"):
        if os.path.exists(name):
            os.remove(name)
    os.rmdir(work)


if __name__ == "__main__":
    main()
