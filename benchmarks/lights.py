"""Light sampling on the two scenes of issue 23 (scenes/lights/make_lights.py: many-lights,
large-light): relMSE against a high-spp reference, seconds, and efficiency 1 / (relMSE x seconds)
at each spp, the median over seeds.

    python benchmarks/lights.py [--size 160x120] [--spp 16,64,256] [--seeds 3] [--ref-spp 4096]
                                [--threads 1] [--cache DIR] [--json FILE] [--scenes many-lights,large-light,cornell-box]

Each variant of the triangle-light sampling (integrator/lights.py SOLID_ANGLE_SAMPLING: area, then
solid angle) renders every seed, the two interleaved seed by seed, so that a shared machine's load
falls on both; the last column is the efficiency against area sampling's in the same run.

relMSE is mean((I - R)^2 / (R^2 + 0.01)) over the image, less the reference's own expected relMSE
(from its variance estimate, printed; its error is independent of the renders', so it adds to their
expected relMSE). The reference (--ref-spp, seed 12345, cached in --cache by scene, size and spp)
is any unbiased render: it is valid for every version of the light sampling. Seconds are wall time
of whole renders on --threads workers: compare them only within one run.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np

import pathtracer
from pathtracer.bench.conventions import relmse
from pathtracer.integrator import lights

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


CORNELL = {"look_from": (-278.0, 273.0, 800.0), "look_at": (-278.0, 273.0, 0.0), "fov": 39.3}
VARIANTS = (("area", False), ("solid angle", True))


def _scenes(folder: str) -> tuple:
    spec = importlib.util.spec_from_file_location("make_lights", os.path.join(ROOT, "scenes", "lights", "make_lights.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    paths = dict(module.main(folder), **{"cornell-box": os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")})
    return paths, dict(module.CAMERAS, **{"cornell-box": CORNELL})


def _reference(name, scene, camera, size, spp, threads, cache):
    """(image float64, its expected relMSE against the truth) from the cache or rendered."""
    path = os.path.join(cache, f"reference-{name}-{size[0]}x{size[1]}-{spp}.npz")
    if os.path.exists(path):
        data = np.load(path)
        return data["image"], float(data["noise"])
    r = pathtracer.render(scene, *size, spp=spp, seed=12345, threads=threads, sampler="independent", **camera)
    image = r.image.astype(np.float64)
    noise = float(np.mean(r.variance / (image ** 2 + 1e-2)))
    os.makedirs(cache, exist_ok=True)
    np.savez(path, image=image, noise=noise)
    return image, noise


def run(args) -> dict:
    size = tuple(int(x) for x in args.size.split("x"))
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        paths, cameras = _scenes(tmp)
        for name in args.scenes.split(","):
            scene = pathtracer.load_scene(paths[name])
            reference, noise = _reference(name, scene, cameras[name], size, args.ref_spp, args.threads, args.cache)
            print(f"\n## {name} ({size[0]}x{size[1]}; reference {args.ref_spp} spp, its expected relMSE {noise:.2e})\n")
            print("| spp | triangle lights | relMSE | seconds | efficiency 1/(relMSE s) | against area |\n"
                  "|---:|---|---:|---:|---:|---:|")
            rows = []
            for spp in args.spp:
                errors, seconds = {v: [] for v, _ in VARIANTS}, {v: [] for v, _ in VARIANTS}
                for seed in range(args.seeds):
                    for variant, on in VARIANTS:
                        lights.SOLID_ANGLE_SAMPLING = on
                        start = time.perf_counter()
                        image = pathtracer.render(scene, *size, spp=spp, seed=seed, threads=args.threads, **cameras[name]).image
                        seconds[variant].append(time.perf_counter() - start)
                        errors[variant].append(relmse(image, reference) - noise)
                lights.SOLID_ANGLE_SAMPLING = False
                base = None
                for variant, _ in VARIANTS:
                    e, s = statistics.median(errors[variant]), statistics.median(seconds[variant])
                    base = base or 1 / (e * s)
                    rows.append({"spp": spp, "variant": variant, "relmse": e, "seconds": s, "efficiency": 1 / (e * s)})
                    print(f"| {spp} | {variant} | {e:.4g} | {s:.3f} | {1 / (e * s):.4g} | {1 / (e * s) / base:.2f}x |",
                          flush=True)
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
    parser.add_argument("--scenes", default="many-lights,large-light,cornell-box")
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
