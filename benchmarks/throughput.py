"""Throughput of the bundled Cornell box: samples/s, rays/s, share of time inside Embree.

    python benchmarks/throughput.py [--spp 16] [--runs 5] [--threads N]

Renders scenes/cornell-box/cornell-box.obj (Lambertian, the measured Cornell box) from its original
camera at 256x256, max depth 8, projected convention, default sampler, `--runs` times for 1 worker
and for N workers (forked processes, the default for renders this size; also as threads, for
comparison), and prints medians. The Embree share is the time spent inside embreex calls summed
over workers, divided by (wall time x workers).
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import statistics

import pathtracer
from pathtracer.camera import look_at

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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spp", type=int, default=16)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--threads", type=int, default=os.cpu_count())
    args = parser.parse_args()
    scene = pathtracer.load_scene(SCENE)
    pathtracer.render(scene, 32, 32, spp=1, camera=CAMERA)  # warm-up: imports, BVH, caches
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


if __name__ == "__main__":
    main()
