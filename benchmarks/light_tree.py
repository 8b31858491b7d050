"""The light tree's traversal cost: nanoseconds per lane of LightTree.sample and .probability on one
scene's emitters, for points uniform in the scene's bounds with uniform random normals, one thread.

    python benchmarks/light_tree.py [--scene many-lights] [--lanes 32768] [--runs 7]

--scene is a scene of scenes/lights/make_lights.py (many-lights, hall-16, ...) or an OBJ/glTF path.
Prints the tree's size and depth (mean over lights, and weighted by power), the build time, and the
median and spread of the per-lane time over --runs calls (the machine's load moves these: compare
only figures of one run).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

import numpy as np
from light_scenes import make_lights

import pathtracer
from pathtracer.integrator import lights


def _scene_path(name: str, folder: str) -> str:
    if os.path.exists(name):
        return name
    module = make_lights()
    paths = module.main(folder, halls=True)
    if name not in paths:
        sys.exit(f"unknown scene {name!r}: a path, or one of {', '.join(paths)}")
    return paths[name]


def _timed(f, runs: int, lanes: int) -> list:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        f()
        times.append((time.perf_counter() - start) / lanes * 1e9)
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scene", default="many-lights")
    parser.add_argument("--lanes", type=int, default=32768, help="lanes per call (default: the render batch)")
    parser.add_argument("--runs", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        scene = pathtracer.load_scene(_scene_path(args.scene, folder))
    lights.LIGHT_TREE_MIN = 2
    start = time.perf_counter()
    table = lights.EmitterTable(scene)
    tree = table.tree  # built on first use
    build = time.perf_counter() - start
    if tree is None:
        sys.exit(f"{args.scene}: fewer than 2 emissive triangles of nonzero power: no tree")
    rng = np.random.default_rng(1)
    m = args.lanes
    corners = scene.corners().reshape(-1, 3)
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    p = np.ascontiguousarray((lo + (hi - lo) * rng.random((m, 3))).T, dtype=np.float32)
    n = rng.normal(size=(3, m)).astype(np.float32)
    n /= np.linalg.norm(n, axis=0)
    u = rng.random(m, dtype=np.float32)
    light, _, _ = tree.sample(u, p, n)
    some = np.maximum(light, 0)
    sample = _timed(lambda: tree.sample(u, p, n), args.runs, m)
    probability = _timed(lambda: tree.probability(some, p, n), args.runs, m)
    power = table.choice[table.tree_rows]
    print(f"{args.scene}: {tree.count} lights in the tree ({table.count} emissive triangles), "
          f"{int(np.sum(~np.isnan(tree.twin_p0)))} twin pairs; depth mean {tree.depth.mean():.2f}, "
          f"max {tree.depth.max()}, weighted by power {np.sum(power * tree.depth) / power.sum():.2f}; "
          f"built in {build:.3f} s (with the power table)")
    for name, times in (("sample", sample), ("probability", probability)):
        print(f"LightTree.{name}: {statistics.median(times):.1f} ns per lane (median of {args.runs}, "
              f"{min(times):.1f}-{max(times):.1f}), {m} lanes, numpy {np.__version__}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
