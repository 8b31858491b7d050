"""Scenes for benchmarks and tests: built in code from triangles and material rows, or the
Cornell box files that the package ships."""
from __future__ import annotations

import os

import numpy as np

import pathtracer
from pathtracer.core.errors import SceneError
from pathtracer.scene.materials import Materials
from pathtracer.scene.scene import Scene, build_scene

BUNDLED = ("cornell-box.obj", "cornell-box.mtl", "cornell-box.gltf")  # what pyproject.toml ships


def quad(a, b, c, d) -> list:
    """Two triangles (a, b, c), (a, c, d): counter-clockwise seen from the front."""
    return [[a, b, c], [a, c, d]]


def make_scene(groups, cameras=(), source: str = "scene built in code") -> Scene:
    """groups: list of (triangles, material row dict); triangles a list of three corners each,
    material k named m{k}; cameras: camera.Camera objects."""
    corners, ids, rows = [], [], []
    for k, (tris, row) in enumerate(groups):
        corners += tris
        ids += [k] * len(tris)
        rows.append({"name": f"m{k}", **row})
    return build_scene(np.array(corners, dtype=np.float64), np.array(ids), Materials.from_rows(rows),
                       list(cameras), source=source)


def bundled_scene(name: str) -> str:
    """Path of a bundled scene file, scenes/cornell-box/NAME (one of BUNDLED): in an installed package
    pathtracer/scenes/cornell-box/ (pyproject.toml ships it from the top-level scenes/), else the
    source checkout's scenes/cornell-box/ (editable install, or run from the tree)."""
    package = os.path.dirname(os.path.abspath(pathtracer.__file__))
    candidates = [os.path.join(package, "scenes", "cornell-box"),
                  os.path.join(os.path.dirname(package), "scenes", "cornell-box")]
    for folder in candidates:
        if all(os.path.isfile(os.path.join(folder, f)) for f in BUNDLED):
            return os.path.join(folder, name)
    raise SceneError(f"the benchmark's bundled scenes ({', '.join(BUNDLED)}) are not in "
                     f"{' or '.join(candidates)}: this pathtracer installation is incomplete; "
                     "reinstall it from a complete source tree")


def icosphere(level: int):
    """(vertices (m, 3) float64 on the unit sphere, faces (n, 3) int): a subdivided icosahedron
    (20 x 4^level faces) with shared vertices (closed, watertight), counter-clockwise seen from outside."""
    t = (1 + 5 ** 0.5) / 2
    v = np.array([(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
                  (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)], dtype=np.float64)
    f = np.array([(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
                  (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
                  (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)])
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1).astype(np.int64)
        unique, inverse = np.unique(edges[:, 0] * len(v) + edges[:, 1], return_inverse=True)
        mid = v[unique // len(v)] + v[unique % len(v)]
        m = len(v) + inverse.reshape(3, -1)
        v = np.concatenate([v, mid / np.linalg.norm(mid, axis=1, keepdims=True)])
        a, b, c = f.T
        f = np.concatenate([np.stack(x, axis=1) for x in ((a, m[0], m[2]), (b, m[1], m[0]), (c, m[2], m[1]),
                                                            (m[0], m[1], m[2]))])
    return v, f
