"""Path guiding and adaptive sampling (issue 24) on the indirect-lit scene (scenes/indirect/make_indirect.py), cornell-spheres
and the Cornell box: relMSE against a high-spp reference, seconds, and efficiency 1 / (relMSE x
seconds) at each spp, the median over seeds, each variant against `off` (the renderer without a
guide, as before issue 24) in the same run.

    python benchmarks/guiding.py [--size 160x120] [--spp 64,256] [--seeds 3] [--ref-spp 4096]
                                 [--threads 2] [--cache DIR] [--json FILE]
                                 [--scenes indirect,cornell-spheres,cornell-box] [--variants off,on,roulette,auto]
                                 [--curve SCENE]   (error versus time at each --spp instead)

Variants: off; on (the guide trained in iterations of doubling length, BSDF samples of smooth lobes
mixed half and half with it, and its Russian roulette: render/guiding.py, integrator/guided.py);
roulette (the guide trained and used for Russian roulette only, integrator/guided.py SAMPLE_GUIDE =
False); auto (the default: on only while the guided iterations measure more efficient); adaptive
(adaptive sampling, render/adaptive.py, without a guide). Training and the pilot are included in
the seconds. The variants render each seed interleaved, so a shared machine's load
falls on all.

relMSE is mean((I - R)^2 / (R^2 + 0.01)) less the reference's own expected relMSE (from its
variance estimate, printed). The reference (--ref-spp, seed 12345, guiding off, cached in --cache
by scene, size and spp) is any unbiased render. Seconds are wall time of whole renders on
--threads workers: compare them only within one run.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

import numpy as np
from light_scenes import make_indirect

import pathtracer
from pathtracer.bench.conventions import relmse
from pathtracer.integrator import guided

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORNELL = {"look_from": (-278.0, 273.0, 800.0), "look_at": (-278.0, 273.0, 0.0), "fov": 39.3}
# variant: (render options, whether the guide samples directions: integrator/guided.py SAMPLE_GUIDE)
VARIANTS = {"off": ({"guiding": "off"}, True), "on": ({"guiding": "on"}, True), "roulette": ({"guiding": "on"}, False),
            "auto": ({"guiding": "auto"}, True), "adaptive": ({"guiding": "off", "adaptive": True}, True)}


def _cpu() -> str:
    try:
        with open("/proc/cpuinfo") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        return f"{names[0]} x {len(names)}" if names else "unknown CPU"
    except OSError:
        return "unknown CPU"


def _scenes(folder: str) -> tuple:
    module = make_indirect()
    paths = dict(module.main(folder), **{c: os.path.join(ROOT, "scenes", c, f"{c}.obj") for c in ("cornell-box", "cornell-spheres")})
    return paths, dict(module.CAMERAS, **{"cornell-box": CORNELL, "cornell-spheres": CORNELL})


def _reference(name, scene, camera, size, spp, threads, cache):
    """(image float64, its expected relMSE against the truth) from the cache or rendered."""
    path = os.path.join(cache, f"reference-{name}-{size[0]}x{size[1]}-{spp}.npz")
    if os.path.exists(path):
        data = np.load(path)
        return data["image"], float(data["noise"])
    r = pathtracer.render(scene, *size, spp=spp, seed=12345, threads=threads, sampler="independent", guiding="off",
                          **camera)
    image = r.image.astype(np.float64)
    noise = float(np.mean(r.variance / (image ** 2 + 1e-2)))
    os.makedirs(cache, exist_ok=True)
    np.savez(path, image=image, noise=noise)
    return image, noise


def _measure(scene, size, spp, camera, args, variants) -> tuple:
    errors, seconds = ({v: [] for v in variants} for _ in range(2))
    for seed in range(args.seeds):
        for variant in variants:
            options, guided.SAMPLE_GUIDE = VARIANTS[variant]
            start = time.perf_counter()
            image = pathtracer.render(scene, *size, spp=spp, seed=seed, threads=args.threads, **options, **camera).image
            seconds[variant].append(time.perf_counter() - start)
            errors[variant].append(image)
    guided.SAMPLE_GUIDE = True
    return errors, seconds


def curve(args) -> dict:
    """--curve SCENE: relMSE against seconds at doubling spp for each variant, one seed: error
    versus time, a table to plot (log-log)."""
    size = tuple(int(x) for x in args.size.split("x"))
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        paths, cameras = _scenes(tmp)
        scene = pathtracer.load_scene(paths[args.curve])
        reference, noise = _reference(args.curve, scene, cameras[args.curve], size, args.ref_spp, args.threads, args.cache)
        print(f"\n## error versus time: {args.curve} ({size[0]}x{size[1]}, seed 0)\n")
        print("| spp | guiding | seconds | relMSE |\n|---:|---|---:|---:|")
        for spp in args.spp:
            for variant in args.variants.split(","):
                options, guided.SAMPLE_GUIDE = VARIANTS[variant]
                start = time.perf_counter()
                image = pathtracer.render(scene, *size, spp=spp, seed=0, threads=args.threads, **options,
                                          **cameras[args.curve]).image
                seconds = time.perf_counter() - start
                error = relmse(image, reference) - noise
                out.setdefault(variant, []).append({"spp": spp, "seconds": seconds, "relmse": error})
                print(f"| {spp} | {variant} | {seconds:.3f} | {error:.4g} |", flush=True)
        guided.SAMPLE_GUIDE = True
    return out


def run(args) -> dict:
    size = tuple(int(x) for x in args.size.split("x"))
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        paths, cameras = _scenes(tmp)
        for name in args.scenes.split(","):
            scene = pathtracer.load_scene(paths[name])
            reference, noise = _reference(name, scene, cameras[name], size, args.ref_spp, args.threads, args.cache)
            print(f"\n## {name} ({size[0]}x{size[1]}; reference {args.ref_spp} spp, its expected relMSE {noise:.2e})\n")
            print("| spp | guiding | relMSE | seconds | efficiency | against off |\n|---:|---|---:|---:|---:|---:|")
            rows, variants = [], args.variants.split(",")
            for spp in args.spp:
                images, seconds = _measure(scene, size, spp, cameras[name], args, variants)
                base = None
                for variant in variants:
                    e = statistics.median(relmse(image, reference) - noise for image in images[variant])
                    s = statistics.median(seconds[variant])
                    base = base or 1 / (e * s)
                    rows.append({"spp": spp, "variant": variant, "relmse": e, "seconds": s, "efficiency": 1 / (e * s)})
                    print(f"| {spp} | {variant} | {e:.4g} | {s:.3f} | {1 / (e * s):.4g} | {1 / (e * s) / base:.2f}x |",
                          flush=True)
            results[name] = {"reference_noise": noise, "rows": rows}
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", default="160x120")
    parser.add_argument("--spp", type=lambda s: [int(x) for x in s.split(",")], default=[64, 256])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--ref-spp", type=int, default=4096)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--cache", default=os.path.join(ROOT, "benchmarks", "out", "guiding"))
    parser.add_argument("--json")
    parser.add_argument("--scenes", default="indirect,cornell-spheres,cornell-box")
    parser.add_argument("--variants", default="off,on,roulette,auto", help=f"from {', '.join(VARIANTS)}; the first is the base")
    parser.add_argument("--curve", metavar="SCENE", help="instead: error versus time on SCENE at each --spp, one seed")
    args = parser.parse_args()
    print(f"# Path guiding and adaptive sampling: pathtracer {pathtracer.__version__}, python {sys.version.split()[0]}, {_cpu()}, "
          f"{args.threads} thread(s), median of {args.seeds} seeds")
    results = curve(args) if args.curve else run(args)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(results, handle, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
