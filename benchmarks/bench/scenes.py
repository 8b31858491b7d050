"""Scenes for benchmarks and tests: built in code from triangles and material rows, or the
Cornell box files that the package ships."""
from __future__ import annotations

import os

import numpy as np

import pathtracer
from pathtracer.errors import SceneError
from pathtracer.scene import Materials, Scene, build_scene

BUNDLED = ("cornell-box.obj", "cornell-box.mtl", "cornell-box.gltf")  # what pyproject.toml ships


def quad(a, b, c, d) -> list:
    """Two triangles (a, b, c), (a, c, d): counter-clockwise seen from the front."""
    return [[a, b, c], [a, c, d]]


def make_scene(groups, cameras=(), source: str = "scene built in code") -> Scene:
    """groups: list of (triangles, material row dict); triangles a list of three corners each,
    material k named m{k}; cameras: scene.Camera objects."""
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
