"""Next-event estimation through transmission (issue 14): a frosted pane lit from behind, before and
after, against a diffuse surface beside it.

    python benchmarks/transmission_nee.py [--size 64] [--spp 16,64] [--seeds 5] [--ref-spp 4096]
                                          [--roughness 0.4] [--cache DIR] [--json FILE]

The scene (built in code): a plane y = 0 seen from above at an angle, its left half a thin-walled
frosted pane (glTF transmission 1, roughness --roughness, white), its right half a diffuse surface
(albedo 0.7); a small square lamp (0.3 x 0.3, Le 20) 1 below the pane shines up through it, an
identical one 1 above the diffuse half shines down on it (it hides none of the surface from the
camera, and the lamp below is seen through the pane only). Max depth 4, Sobol sampler, 1 thread.

"before" is pathtracer.integrator.path.NEE_THROUGH_TRANSMISSION = False (lights on the wo side only, as
before issue 14: the pane is lit by BSDF samples that happen to hit the lamp), "after" the default.
For each, relMSE (mean of (x - ref)^2 / (ref^2 + 0.01)) against a reference (after, independent
sampler, --ref-spp spp, cached) over the pane's pixels, the diffuse half's (first hits of the position
AOV) and the whole image, at each --spp: the median over --seeds seeds, less the reference's own
expected relMSE (from its variance estimate: its error is independent of the renders', so it adds to
their expected relMSE; printed with the tables), with the median seconds per render (before and
after interleaved seed by seed, so that a shared machine's load falls on both).
Equal time: relMSE x seconds (relMSE falls as 1/spp), stated as after's relMSE at before's time
budget, and the ratio of efficiencies 1 / (relMSE x seconds). Seconds are same-run ratios only.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import statistics
import time

import numpy as np

import pathtracer
from pathtracer.bench.scenes import make_scene, quad
from pathtracer.materials.registry import KIND_GLTF_TRANSMISSION
from pathtracer.scene.camera import Camera

integrator_module = importlib.import_module("pathtracer.integrator.path")
REGIONS = ("pane", "diffuse", "image")


def scene_and_camera(roughness: float):
    """The pane (x < 0) and the diffuse half (x > 0) of the plane y = 0, 2 x 2 each, their lamps."""
    pane = quad((-2, 0, -1), (-2, 0, 1), (0, 0, 1), (0, 0, -1))  # faces +y
    diffuse = quad((0, 0, -1), (0, 0, 1), (2, 0, 1), (2, 0, -1))
    h, z = 0.15, -0.5  # off-centre in z: the camera sees the lamp below only through the pane
    below = quad((-1 - h, -1, z - h), (-1 - h, -1, z + h), (-1 + h, -1, z + h), (-1 + h, -1, z - h))  # faces +y
    above = quad((1 - h, 1, z - h), (1 + h, 1, z - h), (1 + h, 1, z + h), (1 - h, 1, z + h))  # faces -y
    frosted = {"kind": KIND_GLTF_TRANSMISSION, "albedo": (1.0, 1.0, 1.0), "metallic": 0.0, "roughness": roughness,
               "ior": 1.5, "transmission": 1.0, "thin": 1.0}
    lamp = {"albedo": (0.0, 0.0, 0.0), "emission": (20.0, 20.0, 20.0)}
    camera = Camera(position=np.array([0.0, 2.5, 3.5]), forward=np.array([0.0, -2.5, -3.5]),
                    up=np.array([0.0, 1.0, 0.0]), fov_y=40.0)
    scene = make_scene([(pane, frosted), (diffuse, {"albedo": (0.7, 0.7, 0.7)}), (below, lamp), (above, lamp)],
                       [camera], source="transmission_nee benchmark")
    return scene, camera


def render(scene, camera, size: int, spp: int, seed: int, through: bool, sampler: str = "sobol", aovs=()):
    """One render with NEE through transmission on or off (the module flag; threads, so it applies)."""
    saved = integrator_module.NEE_THROUGH_TRANSMISSION
    integrator_module.NEE_THROUGH_TRANSMISSION = through
    try:
        start = time.perf_counter()
        result = pathtracer.render(scene, size, size * 3 // 4, spp=spp, seed=seed, camera=camera, max_depth=4,
                                   sampler=sampler, threads=1, parallel="threads", aovs=aovs)
        return result, time.perf_counter() - start
    finally:
        integrator_module.NEE_THROUGH_TRANSMISSION = saved


def reference(scene, camera, args):
    """(reference image (H, W, 3) float64, region masks {name: (H, W) bool}, its own expected relMSE
    per region from its variance estimate), cached."""
    cache = os.path.join(args.cache, f"transmission-nee-{args.size}-{args.ref_spp}-r{args.roughness}.npz")
    if os.path.exists(cache):
        data = np.load(cache)
        return data["reference"], {name: data[name] for name in REGIONS}, data["variance"]
    result, _ = render(scene, camera, args.size, args.ref_spp, 12345, True, "independent", ("position",))
    position = result.aovs["position"]
    on_plane = np.abs(position[..., 1]) < 1e-3
    masks = {"pane": on_plane & (position[..., 0] < 0), "diffuse": on_plane & (position[..., 0] > 0),
             "image": np.ones(on_plane.shape, bool)}
    ref, variance = result.image.astype(np.float64), result.variance.astype(np.float64)
    os.makedirs(args.cache, exist_ok=True)
    np.savez(cache, reference=ref, variance=variance, **masks)
    return ref, masks, variance


def relmse(image, ref, mask) -> float:
    return float(np.mean(((image.astype(np.float64) - ref) ** 2 / (ref ** 2 + 1e-2))[mask]))


def measure(scene, camera, ref, masks, noise, args) -> dict:
    """{(spp, label): {"seconds": median, region: median relMSE - noise[region]}} over the seeds,
    interleaved."""
    rows = {}
    for spp in args.spp:
        runs = {label: {"seconds": [], **{r: [] for r in REGIONS}} for label in ("before", "after")}
        for seed in range(args.seeds):
            for label, through in (("before", False), ("after", True)):
                result, seconds = render(scene, camera, args.size, spp, seed, through)
                runs[label]["seconds"].append(seconds)
                for region in REGIONS:
                    runs[label][region].append(relmse(result.image, ref, masks[region]) - noise[region])
        for label, values in runs.items():
            rows[(spp, label)] = {key: statistics.median(v) for key, v in values.items()}
    return rows


def report(rows: dict, noise: dict, args) -> None:
    """Markdown tables: equal spp, then equal time; noise: the reference's own expected relMSE."""
    print(f"\nFrosted pane (roughness {args.roughness}) over a small lamp, beside a diffuse surface under an "
          f"identical one; {args.size}x{args.size * 3 // 4}, relMSE medians of {args.seeds} seeds, reference "
          f"{args.ref_spp} spp (its own expected relMSE, subtracted: pane {noise['pane']:.2g}, diffuse {noise['diffuse']:.2g}, "
          f"image {noise['image']:.2g}).\n")
    print("| spp | NEE | pane relMSE | diffuse relMSE | image relMSE | s / render |\n|---|---|---|---|---|---|")
    for (spp, label), r in rows.items():
        print(f"| {spp} | {label} | {r['pane']:.3g} | {r['diffuse']:.3g} | {r['image']:.3g} | {r['seconds']:.3f} |")
    print("\n| spp | after's time / before's | pane relMSE at before's time: before, after (efficiency gain) | "
          "diffuse: before, after |\n|---|---|---|---|")
    for spp in args.spp:
        b, a = rows[(spp, "before")], rows[(spp, "after")]
        ratio = a["seconds"] / b["seconds"]
        gains = {region: b[region] / (a[region] * ratio) for region in REGIONS}
        print(f"| {spp} | {ratio:.2f} | {b['pane']:.3g}, {a['pane'] * ratio:.3g} ({gains['pane']:.1f}x) | "
              f"{b['diffuse']:.3g}, {a['diffuse'] * ratio:.3g} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=64)
    parser.add_argument("--spp", type=lambda s: [int(x) for x in s.split(",")], default=[16, 64])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--ref-spp", type=int, default=4096)
    parser.add_argument("--roughness", type=float, default=0.4)
    parser.add_argument("--cache", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "out"))
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    scene, camera = scene_and_camera(args.roughness)
    ref, masks, variance = reference(scene, camera, args)
    noise = {region: float(np.mean((variance / (ref ** 2 + 1e-2))[masks[region]])) for region in REGIONS}
    rows = measure(scene, camera, ref, masks, noise, args)
    report(rows, noise, args)
    if args.json:
        with open(args.json, "w") as f:
            json.dump([{"spp": spp, "nee": label, **r} for (spp, label), r in rows.items()], f, indent=1)


if __name__ == "__main__":
    main()
