"""Throughput of the bundled Cornell box: samples/s, rays/s, share of time inside Embree.

    python benchmarks/throughput.py [--spp 16] [--runs 5] [--threads N] [--embree-only]

Renders scenes/cornell-box/cornell-box.obj (Lambertian, the measured Cornell box) from its original
camera at 256x256, max depth 8, projected convention, default sampler, `--runs` times for 1 worker
and for N workers (forked processes, the default for renders this size; also as threads, for
comparison), and prints medians. The Embree share is the time spent inside embreex calls summed
over workers, divided by (wall time x workers).

A second table compares the two Embree scene modes of accel.Accelerator (robust=True:
RTC_SCENE_FLAG_ROBUST, robust=False: RTC_SCENE_FLAG_NONE): intersect and occluded Mrays per CPU
second of one thread (batches of 32,768 rays) on (a) the Cornell box's first-bounce rays of a 256x256 render from the camera above (hit
points offset by accel.RayOffsets, cosine directions) and shadow rays from them to points of the
light, (b) random rays from inside an icosphere of 1,310,720 triangles; and the 1-worker render
time of the first table per mode (accel.EMBREE_ROBUST switched). The modes alternate within each
run; medians of `--runs` runs. `--embree-only` prints only that table.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import statistics

import time

import numpy as np

import pathtracer
from pathtracer.integrator import accel
from pathtracer.integrator.accel import Accelerator, RayOffsets
from pathtracer.bench.scenes import icosphere
from pathtracer.scene.camera import RayGenerator, look_at
from pathtracer.core.vector import orthonormal_basis
from pathtracer.core.warps import square_to_cosine_hemisphere

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")
# the original Cornell camera (278, 273, -800) looking +z, in the bundled scene's rotated frame
CAMERA = look_at((-278.0, 273.0, 800.0), (-278.0, 273.0, 0.0), (0.0, 1.0, 0.0), 2 * math.degrees(math.atan(12.5 / 35)))


def measure(scene, threads: int, spp: int, runs: int, parallel: str = "auto"):
    rows = []
    for run in range(runs):
        r = pathtracer.render(scene, 256, 256, spp=spp, max_depth=8, seed=run, threads=threads, camera=CAMERA,
                              parallel=parallel)
        rows.append((r.seconds, r.rays, r.embree_seconds))
    seconds = statistics.median(s for s, _, _ in rows)
    rays = statistics.median(n / s for s, n, _ in rows)
    share = statistics.median(e / (s * threads) for s, _, e in rows)
    return 256 * 256 * spp / seconds, rays, share, seconds


F32 = np.float32
MODES = (True, False)  # Accelerator(robust=...)
SPHERE_LEVEL = 8  # icosphere subdivisions: 20 x 4^8 = 1,310,720 triangles


def cornell_rays(scene, rng, spp: int = 4):
    """The Cornell box's first bounce, as the integrator casts it: (origins, directions) (3, n)
    float32 of the reflected rays, and (origins, directions, lengths) of shadow rays to light points."""
    gen = RayGenerator(CAMERA, 256, 256, scene.center)
    pixel = np.repeat(np.arange(256 * 256), spp)
    o, d = gen.generate(pixel, rng.random(len(pixel), dtype=F32), rng.random(len(pixel), dtype=F32))
    _, prim, bu, bv = Accelerator(scene.corners()).intersect(o, d)
    hit = prim >= 0
    prim, bu, bv, d = prim[hit], bu[hit], bv[hit], d[:, hit]
    p = scene.v0[prim].T + bu * scene.e1[prim].T + bv * scene.e2[prim].T
    n = scene.normal[prim].T
    n = n * np.copysign(F32(1), -np.sum(d * n, axis=0))  # the normal on the incoming side
    offsets = RayOffsets(scene)
    origin = p + offsets.at(p, offsets.err[prim]) * n
    x, y, z = square_to_cosine_hemisphere(rng.random(len(prim), dtype=F32), rng.random(len(prim), dtype=F32))
    t, b = orthonormal_basis(n)
    bounce = (origin, (x * t + y * b + z * n).astype(F32))
    light = scene.emissive_triangles()
    k = rng.choice(light, len(prim))
    s = np.sqrt(rng.random(len(prim), dtype=F32))
    u2 = rng.random(len(prim), dtype=F32)
    q = scene.v0[k].T + (s * (1 - u2)) * scene.e1[k].T + (s * u2) * scene.e2[k].T
    to = q - origin
    length = np.sqrt(np.sum(to * to, axis=0))
    return bounce, (origin, (to / length).astype(F32), (length * F32(1 - 1e-4)).astype(F32))


def sphere_rays(rng, n: int = 1 << 18):
    """Random rays from inside the unit sphere: uniform origins within radius 0.95, uniform directions."""
    o = rng.normal(size=(3, n))
    o *= 0.95 * rng.random(n) ** (1 / 3) / np.linalg.norm(o, axis=0)
    d = rng.normal(size=(3, n))
    d /= np.linalg.norm(d, axis=0)
    return (o.astype(F32), d.astype(F32)), (o.astype(F32), d.astype(F32), np.full(n, 4.0, F32))


def mrays(acc, bounce, shadow, batch: int = 1 << 15, repeat: int = 2):
    """(intersect, occluded) million rays per second of the calling thread's CPU time (Embree
    casts in the calling thread; CPU time leaves out the time another process holds the core), in
    batches of the renderer's size."""
    out = []
    for rays in (bounce, shadow):
        n = rays[0].shape[1]
        chunks = [tuple(np.ascontiguousarray(a[..., i:i + batch]) for a in rays) for i in range(0, n, batch)]
        start = time.thread_time()
        for _ in range(repeat):
            for c in chunks:
                if len(c) == 2:
                    acc.intersect(*c)
                else:
                    acc.occluded(*c)
        out.append(repeat * n / (time.thread_time() - start) / 1e6)
    return out


def embree_modes(scene, runs: int, spp: int) -> None:
    """The table of the two Embree scene modes (see the module docstring)."""
    rng = np.random.default_rng(1)
    v, f = icosphere(SPHERE_LEVEL)
    cases = [("Cornell box, first bounce / shadow rays", scene.corners(), *cornell_rays(scene, rng)),
             ("icosphere, random rays from inside", v[f].astype(F32), *sphere_rays(rng))]
    accs = {(name, robust): Accelerator(corners, robust=robust) for name, corners, _, _ in cases for robust in MODES}
    timings = {key: [] for key in accs}
    renders = {robust: [] for robust in MODES}
    default = accel.EMBREE_ROBUST
    for run in range(runs):
        order = MODES if run % 2 == 0 else MODES[::-1]
        for name, _, bounce, shadow in cases:
            for robust in order:
                timings[(name, robust)].append(mrays(accs[(name, robust)], bounce, shadow))
        for robust in order:
            accel.EMBREE_ROBUST = robust
            try:
                r = pathtracer.render(scene, 256, 256, spp=spp, max_depth=8, seed=run, threads=1, camera=CAMERA)
            finally:
                accel.EMBREE_ROBUST = default
            renders[robust].append(r.seconds)
    print(f"\n# Embree scene modes, median of {runs} interleaved runs: Mrays per CPU second of one thread; "
          f"render: wall seconds, 256x256, {spp} spp, 1 worker")
    print("| rays | triangles | rays per run | mode | intersect Mrays/s | occluded Mrays/s | render seconds |")
    print("|---|---:|---:|---|---:|---:|---:|")
    for name, corners, bounce, shadow in cases:
        med = {}
        for robust in MODES:
            med[robust] = [statistics.median(t[i] for t in timings[(name, robust)]) for i in (0, 1)]
        for robust in MODES:
            seconds = f"{statistics.median(renders[robust]):.2f}" if name.startswith("Cornell") else ""
            label = "ROBUST (robust=True)" if robust else "NONE (robust=False)"
            print(f"| {name} | {len(corners):,} | {bounce[0].shape[1]:,} / {shadow[0].shape[1]:,} | {label} | "
                  f"{med[robust][0]:.2f} | {med[robust][1]:.2f} | {seconds} |")
        ratios = [paired([t[i] for t in timings[(name, False)]], [t[i] for t in timings[(name, True)]]) for i in (0, 1)]
        seconds = paired(renders[True], renders[False]) if name.startswith("Cornell") else ""
        print(f"| {name} | | | NONE / ROBUST, median (range) of the runs' ratios | {ratios[0]} | {ratios[1]} | "
              f"{seconds} |")


def paired(a, b) -> str:
    """The median and range of the per-run ratios a / b."""
    r = sorted(x / y for x, y in zip(a, b))
    return f"{statistics.median(r):.2f}x ({r[0]:.2f}-{r[-1]:.2f})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    parser.add_argument("--embree-only", action="store_true",
                        help="only the table of the Embree scene modes (robust / none)")
    args = parser.parse_args()
    scene = pathtracer.load_scene(SCENE)
    pathtracer.render(scene, 32, 32, spp=1, camera=CAMERA)  # warm-up: imports, BVH, caches
    if args.embree_only:
        embree_modes(scene, args.runs, args.spp)
        return
    print(f"# Cornell box 256x256, max depth 8, {args.spp} spp, median of {args.runs} runs")
    print(f"# {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}, pathtracer {pathtracer.__version__}")
    print("| workers | samples/s | rays/s | time in Embree | seconds |")
    print("|---|---:|---:|---:|---:|")
    configs = [(1, "threads", "1")]
    if args.threads > 1:
        configs += [(args.threads, "processes", f"{args.threads} processes"),
                    (args.threads, "threads", f"{args.threads} threads")]
    for threads, parallel, label in configs:
        sps, rays, share, seconds = measure(scene, threads, args.spp, args.runs, parallel)
        print(f"| {label} | {sps:,.0f} | {rays:,.0f} | {100 * share:.0f}% | {seconds:.2f} |")
    embree_modes(scene, args.runs, args.spp)


if __name__ == "__main__":
    main()
