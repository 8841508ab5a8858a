#!/usr/bin/python3
"""Writes PLY models as other tools write them, for the model-check and custom-object tests
(tests/io/model_check_test.cc, tests/apps/custom_objects_test.cc). Plain Python (struct), so
nothing of posevote's PLY writer is involved.

    make_model_plys.py OUT_DIR

  box_m.ply          ASCII, metres: a 150 x 100 x 80 mm box, centred, no normals
                     (diameter 0.1971 m: a model in metres, as the Stanford bunny)
  scan_mm_off.ply    binary little endian, millimetres: an 80 x 40 x 30 mm box whose centre is
                     at (100, -50, -600) mm, normals x 2.5 (vertex 0: zero), one face with a
                     repeated vertex and one collinear face through an extra vertex (no other
                     face uses it)
  inward_mm.ply      ASCII, millimetres: a 50 mm cube with every face wound inwards
  speck.ply          ASCII: a box 1e-7 units across (no common unit makes it an object)
"""
import os
import struct
import sys


def box(size, center=(0.0, 0.0, 0.0)):
    """8 corners (index bits: x, y, z) and 12 outward counter-clockwise triangles."""
    verts = []
    for i in range(8):
        verts.append(tuple(center[a] + (size[a] / 2 if (i >> a) & 1 else -size[a] / 2) for a in range(3)))
    quads = [(0, 2, 6, 4), (1, 5, 7, 3), (0, 4, 5, 1), (2, 3, 7, 6), (0, 1, 3, 2), (4, 6, 7, 5)]
    faces = []
    for q in quads:
        for tri in ((q[0], q[1], q[2]), (q[0], q[2], q[3])):
            a, b, c = (verts[k] for k in tri)
            e1 = [b[k] - a[k] for k in range(3)]
            e2 = [c[k] - a[k] for k in range(3)]
            n = (e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0])
            out = [sum(v[k] for v in (a, b, c)) / 3 - center[k] for k in range(3)]
            if sum(n[k] * out[k] for k in range(3)) < 0:
                tri = (tri[0], tri[2], tri[1])
            faces.append(tri)
    return verts, faces


def corner_normals(verts, center):
    normals = []
    for v in verts:
        d = [v[k] - center[k] for k in range(3)]
        length = sum(x * x for x in d) ** 0.5
        normals.append(tuple(x / length for x in d))
    return normals


def write_ascii(path, verts, faces, normals=None):
    with open(path, "w") as f:
        f.write("ply\nformat ascii 1.0\ncomment written by make_model_plys.py\n")
        f.write("element vertex %d\nproperty float x\nproperty float y\nproperty float z\n" % len(verts))
        if normals:
            f.write("property float nx\nproperty float ny\nproperty float nz\n")
        f.write("element face %d\nproperty list uchar int vertex_indices\nend_header\n" % len(faces))
        for i, v in enumerate(verts):
            f.write(" ".join(repr(x) for x in v + (normals[i] if normals else ())) + "\n")
        for t in faces:
            f.write("3 %d %d %d\n" % t)


def write_binary(path, verts, faces, normals):
    with open(path, "wb") as f:
        header = ("ply\nformat binary_little_endian 1.0\ncomment written by make_model_plys.py\n"
                  "element vertex %d\nproperty float x\nproperty float y\nproperty float z\n"
                  "property float nx\nproperty float ny\nproperty float nz\n"
                  "element face %d\nproperty list uchar int vertex_indices\nend_header\n") % (len(verts), len(faces))
        f.write(header.encode("ascii"))
        for v, n in zip(verts, normals):
            f.write(struct.pack("<6f", *(v + n)))
        for t in faces:
            f.write(struct.pack("<B3i", 3, *t))


def main():
    out = sys.argv[1]
    os.makedirs(out, exist_ok=True)
    verts, faces = box((0.15, 0.10, 0.08))
    write_ascii(os.path.join(out, "box_m.ply"), verts, faces)

    center = (100.0, -50.0, -600.0)
    verts, faces = box((80.0, 40.0, 30.0), center)
    normals = [tuple(2.5 * x for x in n) for n in corner_normals(verts, center)]
    normals[0] = (0.0, 0.0, 0.0)
    verts.append(tuple((verts[0][k] + verts[1][k]) / 2 for k in range(3)))  # on the edge 0-1
    normals.append((0.0, 0.0, 2.5))
    faces += [(0, 0, 1), (0, 1, 8)]
    write_binary(os.path.join(out, "scan_mm_off.ply"), verts, faces, normals)

    verts, faces = box((50.0, 50.0, 50.0))
    write_ascii(os.path.join(out, "inward_mm.ply"), verts, [(a, c, b) for a, b, c in faces])

    verts, faces = box((1e-7, 1e-7, 1e-7))
    write_ascii(os.path.join(out, "speck.ply"), verts, faces)


if __name__ == "__main__":
    main()
