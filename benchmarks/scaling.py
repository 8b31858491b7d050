"""How cost grows: render time against pixels x spp and against triangle count, and load + BVH time.

    python benchmarks/scaling.py --out DIR [--quick]

1. The Cornell box OBJ at 64^2 .. 512^2 pixels and 1 .. 16 spp: seconds against pixels x spp
   (should be linear), with the fitted slope in log-log.
2. A diffuse sphere of 10^2 .. 10^6 triangles on a floor under a quad light, 128x128 x 4 spp:
   render seconds against triangles (should be sub-linear), and scene build + BVH build seconds;
   the 1.04M-triangle MetalRoughSpheresNoTextures.glb from ../shared/scenes is one more point
   (file load included).
3. Peak memory of whole 1920x1080 renders from the command line (the Cornell box at 1 and 8 spp,
   the 1M-triangle glTF at 1 spp) with their forked workers, polled from /proc every 50 ms (Linux;
   skipped elsewhere): the largest total PSS (shared pages split between the processes) and the
   largest sum of peak resident sizes (VmHWM, shared pages counted in every process: an upper
   bound).
Writes DIR/report.md, DIR/results.json and DIR/scaling.png (matplotlib, the `bench` extra).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
import warnings

import numpy as np

import pathtracer
from pathtracer.integrator.accel import Accelerator
from pathtracer.scene.camera import look_at
from pathtracer.scene.materials import Materials
from pathtracer.scene.scene import build_scene

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORNELL = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")
SHARED_1M = os.path.join(ROOT, "..", "shared", "scenes", "MetalRoughSpheresNoTextures", "MetalRoughSpheresNoTextures.glb")
CORNELL_CAMERA = look_at((-278.0, 273.0, 800.0), (-278.0, 273.0, 0.0), (0.0, 1.0, 0.0), 2 * math.degrees(math.atan(12.5 / 35)))


def sphere_scene_corners(n_triangles: int):
    """A unit UV sphere with about n_triangles triangles, a floor and a light: (corners, ids, rows)."""
    n_theta = max(2, int(round(math.sqrt(n_triangles / 4))))
    n_phi = max(3, int(round(n_triangles / (2 * n_theta))))
    t = np.linspace(0, np.pi, n_theta + 1)
    p = np.linspace(0, 2 * np.pi, n_phi + 1)
    tt, pp = np.meshgrid(t, p, indexing="ij")
    grid = np.stack([np.sin(tt) * np.cos(pp), np.cos(tt), np.sin(tt) * np.sin(pp)], axis=-1)
    a, b, c, d = grid[:-1, :-1], grid[:-1, 1:], grid[1:, 1:], grid[1:, :-1]
    tris = np.concatenate([np.stack([a, c, b], axis=2).reshape(-1, 3, 3), np.stack([a, d, c], axis=2).reshape(-1, 3, 3)])
    floor = np.array([[[-5, -1, -5], [-5, -1, 5], [5, -1, 5]], [[-5, -1, -5], [5, -1, 5], [5, -1, -5]]], float)
    light = np.array([[[-1, 3, -1], [1, 3, -1], [1, 3, 1]], [[-1, 3, -1], [1, 3, 1], [-1, 3, 1]]], float)
    corners = np.concatenate([tris, floor, light])
    ids = np.concatenate([np.zeros(len(tris)), np.ones(2), np.full(2, 2)]).astype(int)
    rows = [{"name": "sphere", "albedo": (0.7, 0.7, 0.7)}, {"name": "floor", "albedo": (0.5, 0.5, 0.5)},
            {"name": "light", "albedo": (0, 0, 0), "emission": (10, 10, 10)}]
    return corners, ids, rows


def render_seconds(fn, repeats):
    """Median RenderResult.seconds: the passes only (the BVH build is measured separately)."""
    return statistics.median(fn().seconds for _ in range(repeats))


def timed(fn, repeats):
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        value = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), value


def _tree_memory_mb(root: int):
    """(sum of PSS, sum of peak RSS) in MB of process `root` and its descendants: PSS splits
    shared pages among the processes mapping them; VmHWM counts them in each."""
    children = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as handle:
                    parent = int(handle.read().rsplit(")", 1)[1].split()[1])
                children.setdefault(parent, []).append(int(entry))
            except (OSError, ValueError, IndexError):
                pass
    pss = hwm = 0.0
    todo = [root]
    while todo:
        pid = todo.pop()
        todo += children.get(pid, [])
        for name, key in ((f"/proc/{pid}/smaps_rollup", "Pss:"), (f"/proc/{pid}/status", "VmHWM:")):
            try:
                with open(name) as handle:
                    value = next(int(line.split()[1]) for line in handle if line.startswith(key)) / 1024
            except (OSError, StopIteration):
                continue
            if key == "Pss:":
                pss += value
            else:
                hwm += value
    return pss, hwm


def peak_memory_mb(args: list):
    """Run `python -m pathtracer.cli render ARGS`: (largest total PSS seen, largest sum of peak RSS)."""
    process = subprocess.Popen([sys.executable, "-m", "pathtracer.cli", "render", *args, "-q"])
    peak_pss = peak_hwm = 0.0
    while process.poll() is None:
        pss, hwm = _tree_memory_mb(process.pid)
        peak_pss, peak_hwm = max(peak_pss, pss), max(peak_hwm, hwm)
        time.sleep(0.05)
    if process.returncode:
        raise RuntimeError(f"render {args} failed")
    return peak_pss, peak_hwm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    repeats = 1 if args.quick else 3
    results = {"pixels_spp": [], "triangles": []}

    cornell = pathtracer.load_scene(CORNELL)
    pathtracer.render(cornell, 32, 32, spp=1, camera=CORNELL_CAMERA)
    sizes = (64, 128) if args.quick else (64, 128, 256, 512)
    spps = (1, 4) if args.quick else (1, 4, 16)
    for size in sizes:
        for spp in spps:
            seconds = render_seconds(lambda: pathtracer.render(cornell, size, size, spp=spp, camera=CORNELL_CAMERA), repeats)
            results["pixels_spp"].append({"pixels": size * size, "spp": spp, "samples": size * size * spp, "seconds": seconds})

    counts = (100, 10_000) if args.quick else (100, 1_000, 10_000, 100_000, 1_000_000)
    camera = look_at((0.0, 0.5, 4.0), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), 40)
    for n in counts:
        corners, ids, rows = sphere_scene_corners(n)
        build_s, scene = timed(lambda: build_scene(corners, ids, Materials.from_rows(rows), [], source="sphere"), repeats)
        bvh_s, _ = timed(lambda: Accelerator(scene.corners()), repeats)
        render_s = render_seconds(lambda: pathtracer.render(scene, 128, 128, spp=4, camera=camera), repeats)
        results["triangles"].append({"scene": "sphere", "triangles": scene.n_triangles, "build_seconds": build_s,
                                     "bvh_seconds": bvh_s, "render_seconds": render_s})
    if os.path.exists(SHARED_1M) and not args.quick:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            load_s, scene = timed(lambda: pathtracer.load_scene(SHARED_1M), 1)
            bvh_s, _ = timed(lambda: Accelerator(scene.corners()), 1)
            render_s = render_seconds(lambda: pathtracer.render(scene, 128, 128, spp=4, background=(0.8, 0.8, 0.8)), repeats)
        results["triangles"].append({"scene": "MetalRoughSpheresNoTextures.glb", "triangles": scene.n_triangles,
                                     "build_seconds": load_s, "bvh_seconds": bvh_s, "render_seconds": render_s})

    if os.path.exists("/proc/self/status"):
        results["memory"] = []
        out = os.path.join(tempfile.mkdtemp(), "m.exr")
        view = ["--look-from", "-278,273,800", "--look-at", "-278,273,0", "--fov", f"{2 * math.degrees(math.atan(12.5 / 35))}"]
        jobs = [("cornell-box.obj", CORNELL, 1, view), ("cornell-box.obj", CORNELL, 8, view),
                ("cornell-box.obj", CORNELL, 32, view)]
        if os.path.exists(SHARED_1M):
            jobs.append(("MetalRoughSpheresNoTextures.glb", SHARED_1M, 1, ["--background", "0.8,0.8,0.8"]))
        for name, path, spp, extra in (jobs[:1] if args.quick else jobs):
            pss, hwm = peak_memory_mb([path, "-o", out, "--width", "1920", "--height", "1080", "--spp", str(spp), *extra])
            results["memory"].append({"scene": name, "spp": spp, "peak_pss_mb": pss, "peak_rss_sum_mb": hwm})

    ps = results["pixels_spp"]
    slope = float(np.polyfit(np.log([r["samples"] for r in ps]), np.log([r["seconds"] for r in ps]), 1)[0])
    tri = [r for r in results["triangles"] if r["scene"] == "sphere"]
    tri_slope = float(np.polyfit(np.log([r["triangles"] for r in tri]), np.log([r["render_seconds"] for r in tri]), 1)[0])
    results["fits"] = {"seconds_vs_samples_loglog_slope": slope, "render_vs_triangles_loglog_slope": tri_slope}

    lines = ["# Scaling", "", f"Median of {repeats} run(s). Log-log slopes: render time against pixels x spp "
             f"{slope:.3f} (1 = linear); render time against triangles {tri_slope:.3f} (< 1 = sub-linear).", "",
             "| pixels | spp | samples | seconds | samples/s |", "|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['pixels']:,} | {r['spp']} | {r['samples']:,} | {r['seconds']:.3f} | {r['samples'] / r['seconds']:,.0f} |" for r in ps]
    lines += ["", "| scene | triangles | load / build s | BVH s | render s (128² x 4 spp) |", "|---|---:|---:|---:|---:|"]
    lines += [f"| {r['scene']} | {r['triangles']:,} | {r['build_seconds']:.3f} | {r['bvh_seconds']:.3f} | {r['render_seconds']:.3f} |"
              for r in results["triangles"]]
    if results.get("memory"):
        lines += ["", "| 1920x1080 render | spp | peak total PSS (process + workers) | sum of peak RSS (upper bound) |",
                  "|---|---:|---:|---:|"]
        lines += [f"| {r['scene']} | {r['spp']} | {r['peak_pss_mb']:,.0f} MB | {r['peak_rss_sum_mb']:,.0f} MB |"
                  for r in results["memory"]]
    text = "\n".join(lines) + "\n"
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.6))
        a.loglog([r["samples"] for r in ps], [r["seconds"] for r in ps], "o")
        a.set_xlabel("pixels x spp")
        a.set_ylabel("render seconds")
        a.set_title(f"Cornell box (slope {slope:.2f})")
        t_all = results["triangles"]
        b.loglog([r["triangles"] for r in t_all], [r["render_seconds"] for r in t_all], "o-", label="render 128² x 4 spp")
        b.loglog([r["triangles"] for r in t_all], [r["build_seconds"] + r["bvh_seconds"] for r in t_all], "s--",
                 label="load/build + BVH")
        b.set_xlabel("triangles")
        b.set_title(f"triangle count (render slope {tri_slope:.2f})")
        b.legend()
        for ax in (a, b):
            ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(os.path.join(args.out, "scaling.png"), dpi=110)
        text += "\n![scaling](scaling.png)\n"
    except ImportError:
        pass
    with open(os.path.join(args.out, "report.md"), "w") as handle:
        handle.write(text)
    with open(os.path.join(args.out, "results.json"), "w") as handle:
        json.dump(results, handle, indent=1)
    print(text)


if __name__ == "__main__":
    main()
