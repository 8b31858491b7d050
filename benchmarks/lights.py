"""Light sampling on the two scenes of issue 23 (scenes/lights/make_lights.py: many-lights,
large-light; hall-4 and hall-16, the hall with 4 and 16 lamps; large-light-8x8, its panel in 64
quads; the two Cornell boxes; any scene of ../shared/scenes by its folder name, from its own camera): relMSE against a high-spp reference, seconds, and efficiency 1 / (relMSE x seconds)
at each spp, the median over seeds.

    python benchmarks/lights.py [--size 160x120] [--spp 16,64,256] [--seeds 3] [--ref-spp 4096]
                                [--threads 1] [--cache DIR] [--json FILE] [--scenes many-lights,large-light,cornell-box,cornell-spheres]
                                [--variants table,tree,tree+angle]

Each variant of the light sampling (integrator/lights.py: the power table with points uniform in area,
as before issue 23, LIGHT_TREE_MIN = None; the light tree from LIGHT_TREE_MIN emitters on; the tree
with triangles sampled by solid angle, SOLID_ANGLE_SAMPLING; the tree from 2 emitters on,
tree-from-2, for choosing LIGHT_TREE_MIN) renders every seed, the variants
interleaved seed by seed, so that a shared machine's load falls on all; the last columns are the
efficiency against the first variant's in the same run.

Two errors: over the whole image, and over the pixels whose camera rays never see an emitter (a
max-depth-1 render of the reference's size, 64 spp, is zero there), because the noise of emitters'
edges inside a pixel (lamps of radiance 50 beside a dark ceiling) is the same whatever the light
sampling and dominates the whole-image figure where the lamps are in view.

relMSE is mean((I - R)^2 / (R^2 + 0.01)) over the image, less the reference's own expected relMSE
(from its variance estimate, printed; its error is independent of the renders', so it adds to their
expected relMSE). The reference (--ref-spp, seed 12345, cached in --cache by scene, size and spp)
is any unbiased render: it is valid for every version of the light sampling. Seconds are wall time
of whole renders on --threads workers: compare them only within one run.
"""
from __future__ import annotations

import argparse
import glob
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np
from light_scenes import make_lights

import pathtracer
from pathtracer.bench.metrics import relmse
from pathtracer.integrator import lights

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(ROOT, "..", "shared", "scenes")  # real glTF scenes, by folder name (their README)


CORNELL = {"look_from": (-278.0, 273.0, 800.0), "look_at": (-278.0, 273.0, 0.0), "fov": 39.3}
VARIANTS = {"table": {"LIGHT_TREE_MIN": None, "SOLID_ANGLE_SAMPLING": False},
            "tree": {"LIGHT_TREE_MIN": lights.LIGHT_TREE_MIN, "SOLID_ANGLE_SAMPLING": False},
            "tree+angle": {"LIGHT_TREE_MIN": lights.LIGHT_TREE_MIN, "SOLID_ANGLE_SAMPLING": True},
            "tree-from-2": {"LIGHT_TREE_MIN": 2, "SOLID_ANGLE_SAMPLING": False}}  # for choosing LIGHT_TREE_MIN


def _scenes(folder: str) -> tuple:
    module = make_lights()
    paths = dict(module.main(folder, halls=True), **{c: os.path.join(ROOT, "scenes", c, f"{c}.obj") for c in ("cornell-box", "cornell-spheres")})
    cameras = dict(module.CAMERAS, **{"cornell-box": CORNELL, "cornell-spheres": CORNELL})
    for name in sorted(os.listdir(SHARED)) if os.path.isdir(SHARED) else []:  # third-party glTF: their own cameras
        found = sorted(glob.glob(os.path.join(SHARED, name, "**", "*.gl[tb]*"), recursive=True))
        if found:
            paths[name], cameras[name] = found[0], {}
    return paths, cameras


def _reference(name, scene, camera, size, spp, threads, cache):
    """(image float64, its expected relMSE against the truth, over the whole image and over the
    pixels that see no emitter, and that mask (h, w) bool) from the cache or rendered."""
    path = os.path.join(cache, f"reference-{name}-{size[0]}x{size[1]}-{spp}-masked.npz")
    if os.path.exists(path):
        data = np.load(path)
        return data["image"], float(data["noise"]), float(data["noise_masked"]), data["mask"]
    r = pathtracer.render(scene, *size, spp=spp, seed=12345, threads=threads, sampler="independent", **camera)
    image = r.image.astype(np.float64)
    direct = pathtracer.render(scene, *size, spp=64, seed=1, threads=threads, max_depth=1, sampler="independent", **camera)
    mask = direct.image.max(axis=-1) == 0
    per_pixel = r.variance / (image ** 2 + 1e-2)
    noise, noise_masked = float(np.mean(per_pixel)), float(np.mean(per_pixel[mask]))
    os.makedirs(cache, exist_ok=True)
    np.savez(path, image=image, noise=noise, noise_masked=noise_masked, mask=mask)
    return image, noise, noise_masked, mask


def run(args) -> dict:
    size = tuple(int(x) for x in args.size.split("x"))
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        paths, cameras = _scenes(tmp)
        for name in args.scenes.split(","):
            scene = pathtracer.load_scene(paths[name])
            reference, noise, noise_masked, mask = _reference(name, scene, cameras[name], size, args.ref_spp,
                                                              args.threads, args.cache)
            print(f"\n## {name} ({size[0]}x{size[1]}; reference {args.ref_spp} spp, its expected relMSE {noise:.2e}; "
                  f"{mask.mean():.1%} of the pixels see no emitter, {noise_masked:.2e} there)\n")
            print("| spp | light sampling | relMSE | seconds | efficiency | against first | relMSE, no emitter seen "
                  "| efficiency there | against first |\n|---:|---|---:|---:|---:|---:|---:|---:|---:|")
            rows = []
            variants = args.variants.split(",")
            for spp in args.spp:
                errors, masked, seconds = ({v: [] for v in variants} for _ in range(3))
                for seed in range(args.seeds):
                    for variant in variants:
                        for key, value in VARIANTS[variant].items():
                            setattr(lights, key, value)
                        start = time.perf_counter()
                        image = pathtracer.render(scene, *size, spp=spp, seed=seed, threads=args.threads, **cameras[name]).image
                        seconds[variant].append(time.perf_counter() - start)
                        errors[variant].append(relmse(image, reference) - noise)
                        masked[variant].append(relmse(image[mask], reference[mask]) - noise_masked)
                for key, value in VARIANTS["tree"].items():
                    setattr(lights, key, value)
                base = None
                for variant in variants:
                    e, em = statistics.median(errors[variant]), statistics.median(masked[variant])
                    s = statistics.median(seconds[variant])
                    base = base or (1 / (e * s), 1 / (em * s))
                    rows.append({"spp": spp, "variant": variant, "relmse": e, "relmse_no_emitter_seen": em, "seconds": s,
                                 "efficiency": 1 / (e * s), "efficiency_no_emitter_seen": 1 / (em * s)})
                    print(f"| {spp} | {variant} | {e:.4g} | {s:.3f} | {1 / (e * s):.4g} | {1 / (e * s) / base[0]:.2f}x "
                          f"| {em:.4g} | {1 / (em * s):.4g} | {1 / (em * s) / base[1]:.2f}x |", flush=True)
            results[name] = {"reference_noise": noise, "rows": rows}
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="160x120")
    parser.add_argument("--spp", type=lambda s: [int(x) for x in s.split(",")], default=[16, 64, 256])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--ref-spp", type=int, default=4096)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--cache", default=os.path.join(ROOT, "benchmarks", "out", "lights"))
    parser.add_argument("--json")
    parser.add_argument("--scenes", default="many-lights,large-light,cornell-box,cornell-spheres")
    parser.add_argument("--variants", default="table,tree,tree+angle", help=f"from {', '.join(VARIANTS)}; the first is the base")
    args = parser.parse_args()
    print(f"# Light sampling: pathtracer {pathtracer.__version__}, python {sys.version.split()[0]}, "
          f"{args.threads} thread(s), median of {args.seeds} seeds")
    results = run(args)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(results, handle, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
