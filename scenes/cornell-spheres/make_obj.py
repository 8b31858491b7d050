"""Write cornell-spheres.obj: the measured Cornell box walls and light with a mirror sphere and a
glass sphere instead of the blocks (materials in cornell-spheres.mtl).
Run: python scenes/cornell-spheres/make_obj.py"""
import os

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
BOX = os.path.join(HERE, "..", "cornell-box", "cornell-box.obj")


def sphere(center, radius, n_theta=48, n_phi=96):
    """UV sphere, counter-clockwise seen from outside: (vertices, quads/triangles as index lists)."""
    verts = [(0.0, radius, 0.0)]
    for i in range(1, n_theta):
        t = np.pi * i / n_theta
        for j in range(n_phi):
            p = 2 * np.pi * j / n_phi
            verts.append((radius * np.sin(t) * np.cos(p), radius * np.cos(t), radius * np.sin(t) * np.sin(p)))
    verts.append((0.0, -radius, 0.0))
    verts = np.array(verts) + center
    faces = []
    ring = lambda i, j: 1 + (i - 1) * n_phi + (j % n_phi)
    for j in range(n_phi):
        faces.append((0, ring(1, j + 1), ring(1, j)))
    for i in range(1, n_theta - 1):
        for j in range(n_phi):
            faces.append((ring(i, j), ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j)))
    last = len(verts) - 1
    for j in range(n_phi):
        faces.append((last, ring(n_theta - 1, j), ring(n_theta - 1, j + 1)))
    return verts, faces


lines = ["# Cornell box walls and light (measured geometry, see ../cornell-box) with a mirror and a glass sphere",
         "mtllib cornell-spheres.mtl"]
box_v, box_f = [], []
current = None
with open(BOX) as handle:
    for line in handle:
        tokens = line.split()
        if not tokens:
            continue
        if tokens[0] == "v":
            box_v.append(line.strip())
        elif tokens[0] == "usemtl":
            current = tokens[1]
        elif tokens[0] == "f":
            box_f.append((current, line.strip()))
# keep the walls, floor, ceiling and light: the first 5 white quads and the coloured ones
walls = [f for k, f in enumerate(box_f) if f[0] != "white" or k < 3]
lines += box_v
for mat, face in walls:
    lines += [f"usemtl {mat}", face]
offset = len(box_v)
for mat, center in (("mirror", (-185.0, 100.0, -351.0)), ("glass", (-370.0, 100.0, -169.0))):
    verts, faces = sphere(np.array(center), 100.0)
    lines += [f"v {x:.6g} {y:.6g} {z:.6g}" for x, y, z in verts]
    lines.append(f"usemtl {mat}")
    lines += ["f " + " ".join(str(offset + i + 1) for i in face) for face in faces]
    offset += len(verts)
with open(os.path.join(HERE, "cornell-spheres.obj"), "w") as handle:
    handle.write("\n".join(lines) + "\n")
