"""What the path guide learned (issue 24): at a few points of the indirect-lit room
(scenes/indirect/make_indirect.py), the guide's directional density (the grid its samples are
drawn from, integrator/guiding.py) beside the incident radiance found by brute force (--rays
paths traced from the point through every cell of the same map), both over the area-preserving
square of the sphere: across, phi (the angle about the world z axis, 0 to 360 degrees), down,
cos theta = z from -1 to 1. Directions below the surface are grey in the reference (the guide
learns nothing there: records come from above). Each panel scaled to its own maximum, sqrt tone.

    python benchmarks/guide_picture.py [--size 160x120] [--spp 256] [--rays 64] [--out docs/guide.png]
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile

import numpy as np
from light_scenes import make_indirect
from PIL import Image, ImageDraw

import pathtracer
from pathtracer.integrator.guiding import GRID, square_to_direction
from pathtracer.render.settings import RenderSettings
from pathtracer.render.setup import _set_up
from pathtracer.render.workers import JobRecipe

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# (label, point in world coordinates, its surface normal)
POINTS = [("floor, mid-room", (-1.5, 0.001, 1.5), (0, 1, 0)),
          ("wall opposite the lit wall", (-2.999, 1.5, 0.0), (1, 0, 0)),
          ("back wall", (0.0, 1.5, -2.999), (0, 0, 1)),
          ("ceiling", (-1.0, 2.999, 1.0), (0, -1, 0))]
SCALE = 3  # screen pixels per grid cell


def _incident(integrator, p, rays: int) -> np.ndarray:
    """(GRID, GRID) the mean radiance arriving at p (scene coordinates) through each cell, rays per cell."""
    rng = np.random.default_rng(0)
    cell = np.repeat(np.arange(GRID * GRID), rays)
    a = (cell // GRID + rng.random(cell.size)) / GRID
    b = (cell % GRID + rng.random(cell.size)) / GRID
    d = square_to_direction(a, b)
    origin = np.repeat(np.asarray(p, np.float32)[:, None], cell.size, axis=1)
    radiance = integrator.trace(origin, d, np.random.default_rng(1)).mean(axis=0)
    return (np.bincount(cell, weights=radiance, minlength=GRID * GRID) / rays).reshape(GRID, GRID)


def _panel(values: np.ndarray, below: np.ndarray | None) -> np.ndarray:
    v = np.sqrt(values / max(float(values.max()), 1e-12))
    rgb = np.repeat((v * 255)[..., None], 3, axis=2)
    if below is not None:
        rgb[below] = (70, 70, 80)
    return np.kron(rgb, np.ones((SCALE, SCALE, 1))).astype(np.uint8)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="160x120")
    parser.add_argument("--spp", type=int, default=256)
    parser.add_argument("--rays", type=int, default=64)
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "guide.png"))
    args = parser.parse_args()
    width, height = (int(x) for x in args.size.split("x"))
    module = make_indirect()
    with tempfile.TemporaryDirectory() as tmp:
        scene = pathtracer.load_scene(module.main(tmp)["indirect"])
    camera = module.CAMERAS["indirect"]
    result = pathtracer.render(scene, width, height, spp=args.spp, seed=0, guiding="on", **camera)
    guide = result.guide
    print(f"guide after {guide.iteration} iterations: {guide.leaves} spatial leaves")
    setup = _set_up(scene, RenderSettings(width=width, height=height, spp=1, guiding="off", **camera))
    integrator = JobRecipe.of(scene, setup).build().integrator
    centre = np.arange(GRID) + 0.5
    a, b = np.meshgrid(centre / GRID, centre / GRID, indexing="ij")
    rows = []
    for label, world, normal in POINTS:
        p = np.asarray(world, np.float64) - scene.center
        n = np.asarray(normal, np.float64)
        leaf = int(guide.leaf_of(p.astype(np.float32)[:, None])[0])
        learned = guide.grid[leaf].reshape(GRID, GRID)
        reference = _incident(integrator, p + 1e-3 * n, args.rays)
        below = (square_to_direction(a.ravel(), b.ravel()).T @ n).reshape(GRID, GRID) <= 0
        rows.append((label, _panel(learned, None), _panel(reference, below)))
        print(f"{label}: leaf {leaf}, correlation over the upper hemisphere "
              f"{np.corrcoef(learned[~below], reference[~below])[0, 1]:.2f}")
    side, gap, title = GRID * SCALE, 8, 16
    canvas = Image.new("RGB", (2 * side + 3 * gap, len(rows) * (side + gap + title) + gap + title), "white")
    draw = ImageDraw.Draw(canvas)
    draw.text((gap, 2), "learned guide", fill="black")
    draw.text((2 * gap + side, 2), "incident radiance (brute force)", fill="black")
    for i, (label, left, right) in enumerate(rows):
        y = title + gap + i * (side + gap + title)
        draw.text((gap, y - 2), label, fill="black")
        canvas.paste(Image.fromarray(left), (gap, y + title - 4))
        canvas.paste(Image.fromarray(right), (2 * gap + side, y + title - 4))
    canvas.save(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
