"""Rendering on a Dask cluster against this machine's own renderer (issue 12).

    python benchmarks/distributed.py [--repeats 3] [--quick] [--out DIR]

LocalClusters of 1 and 2 single-threaded worker processes (pathtracer.render(..., scheduler=client))
against the local forked-process renderer (threads = all cores) on the Cornell box (its original camera) at 256x256 and
1920x1080 x 16 spp, interleaved (local, 1 worker, 2 workers, then again) so that the load of a
shared machine falls on all alike; medians of --repeats. Reports samples/s, the tasks (count, mean
seconds of work, worker time not spent in a task per task: the overhead) from Dask's task stream,
the bytes moved (12 per sample back to the client, the pickled scene once per worker), the
client's accumulation rate (Film.add_lanes) and from these the on-paper number of workers one
client can feed. Needs the distributed extra. Writes DIR/report.md and DIR/results.json if --out.
"""
from __future__ import annotations

import argparse
import json
import os
import pickle
import statistics
import sys
import time

# This script's folder comes first on sys.path, and its name would shadow Dask's `distributed`.
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != HERE]

import numpy as np  # noqa: E402

import pathtracer  # noqa: E402
from pathtracer.render import cluster as cluster_module  # noqa: E402
from pathtracer.render.film import Film  # noqa: E402

ROOT = os.path.dirname(HERE)
CORNELL = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")
# the original Cornell camera (the OBJ has none; the default view would see it from outside, mostly background)
CAMERA = dict(look_from=(-278.0, 273.0, 800.0), look_at=(-278.0, 273.0, 0.0), fov=39.3)
SHARED_1M = os.path.join(ROOT, "..", "shared", "scenes", "MetalRoughSpheresNoTextures", "MetalRoughSpheresNoTextures.glb")
GBIT = 1e9 / 8  # bytes per second of a 1 Gbit/s link


def _render(scene, size, spp, client):
    """(samples/s, task statistics or None) of one render; the clock is the render's own."""
    from distributed import get_task_stream
    width, height = size
    if client is None:
        result = pathtracer.render(scene, width, height, spp=spp, seed=1, **CAMERA)
        return width * height * result.spp / result.seconds, None
    with get_task_stream(client) as stream:
        result = pathtracer.render(scene, width, height, spp=spp, seed=1, scheduler=client, **CAMERA)
    return width * height * result.spp / result.seconds, _task_stats(stream.data, result.seconds,
                                                                     len(client.nthreads()))


def _task_stats(records, seconds: float, workers: int) -> dict:
    """Render tasks: count, mean compute seconds, and worker seconds of the render not spent
    computing a task, per task (scheduling, transfers, waiting for the client: the overhead)."""
    work = [sum(s["stop"] - s["start"] for s in r["startstops"] if s["action"] == "compute")
            for r in records if str(r["key"]).startswith("pathtracer-batches")]
    return {"tasks": len(work), "task_seconds": statistics.mean(work),
            "overhead_per_task": max(0.0, workers * seconds - sum(work)) / len(work)}


def _client_add_rate(repeats: int = 5) -> float:
    """Lanes per second Film.add_lanes accumulates on this machine: 1920x1080 passes of one sample
    per pixel, batches of the default 2^15 lanes (the client's whole work per sample)."""
    film = Film(1920, 1080)
    value = np.random.default_rng(0).random((3, 1 << 15), dtype=np.float32)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for lo in range(0, 1920 * 1080 - (1 << 15), 1 << 15):
            film.add_lanes(lo, lo + (1 << 15), 1, value)
        rates.append((1920 * 1080 // (1 << 15)) * (1 << 15) / (time.perf_counter() - start))
    return statistics.median(rates[1:])  # the first pays the film's page faults


def _scene_bytes(path: str) -> tuple:
    """(triangles, pickled bytes) of a scene as the client ships it (the JobRecipe's bulk)."""
    scene = pathtracer.load_scene(path)
    return scene.n_triangles, len(pickle.dumps(scene, protocol=5))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="640x360 x 4 spp instead of 1920x1080 x 16")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    import logging
    from distributed import Client, LocalCluster
    logging.getLogger("distributed").setLevel(logging.ERROR)  # the clusters' start and stop, not results
    sizes = [((256, 256), 16), ((640, 360), 4) if args.quick else ((1920, 1080), 16)]
    scene = pathtracer.load_scene(CORNELL)
    clusters = {n: LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                silence_logs=50) for n in (1, 2)}
    clients = {n: Client(c) for n, c in clusters.items()}
    runs = {}  # (size, config) -> [(samples/s, stats)]
    try:
        for client in clients.values():  # workers import pathtracer and build the BVH once, untimed
            pathtracer.render(scene, 16, 16, spp=1, scheduler=client)
        for _ in range(args.repeats):
            for size, spp in sizes:
                for config, client in (("local", None), ("1 worker", clients[1]), ("2 workers", clients[2])):
                    runs.setdefault((size, spp, config), []).append(_render(scene, size, spp, client))
                    print(size, spp, config, f"{runs[size, spp, config][-1][0]:,.0f} samples/s", file=sys.stderr)
    finally:
        for n in clients:
            clients[n].close()
            clusters[n].close()
    report, results = _report(runs, sizes, _client_add_rate())
    print(report)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "report.md"), "w") as f:
            f.write(report)
        with open(os.path.join(args.out, "results.json"), "w") as f:
            json.dump(results, f, indent=1)


def _report(runs: dict, sizes: list, add_rate: float) -> tuple:
    """The markdown tables and the extrapolation, and the figures as a dict."""
    lines = ["| image | spp | renderer | samples/s (median) | vs local | tasks | s of work a task | "
             "overhead a task (s) | MB back to the client |", "|---|---:|---|---:|---:|---:|---:|---:|---:|"]
    results = {"runs": [], "client_add_lanes_per_s": add_rate}
    for size, spp in sizes:
        local = statistics.median(r[0] for r in runs[size, spp, "local"])
        for config in ("local", "1 worker", "2 workers"):
            rates = [r[0] for r in runs[size, spp, config]]
            stats = [r[1] for r in runs[size, spp, config] if r[1] is not None]
            med = statistics.median(rates)
            row = {"size": size, "spp": spp, "config": config, "samples_per_s": rates}
            cells = ["", "", "", f"{size[0] * size[1] * spp * cluster_module.LANE_BYTES / 1e6:.0f}"] if stats else ["–"] * 4
            if stats:
                row.update({k: statistics.median(s[k] for s in stats) for k in stats[0]})
                cells[:3] = [f"{row['tasks']:.0f}", f"{row['task_seconds']:.2f}", f"{row['overhead_per_task']:.3f}"]
            results["runs"].append(row)
            lines.append(f"| {size[0]}x{size[1]} | {spp} | {config} | {med:,.0f} | {med / local:.0%} | " + " | ".join(cells) + " |")
    per_thread = statistics.median(r[0] for r in runs[sizes[-1][0], sizes[-1][1], "1 worker"])
    lines += ["", f"Client accumulation (Film.add_lanes, 1920x1080 passes): {add_rate / 1e6:.0f}M lanes/s; "
              f"one single-threaded worker: {per_thread / 1e6:.2f}M samples/s, "
              f"{per_thread * cluster_module.LANE_BYTES / 1e6:.1f} MB/s of results.",
              f"Workers (of this speed) one client can feed: {add_rate / per_thread:.0f} by its accumulation; "
              f"{GBIT / (cluster_module.LANE_BYTES * per_thread):.0f} on a 1 Gbit/s link, "
              f"{10 * GBIT / (cluster_module.LANE_BYTES * per_thread):.0f} on 10 Gbit/s."]
    for path in (CORNELL, SHARED_1M):
        if os.path.exists(path):
            triangles, size = _scene_bytes(path)
            lines.append(f"Scene shipped once per worker: {os.path.basename(path)}, {triangles:,} triangles, "
                         f"{size / 1e6:.1f} MB pickled.")
            results.setdefault("scene_bytes", {})[os.path.basename(path)] = [triangles, size]
    return "\n".join(lines) + "\n", results


if __name__ == "__main__":
    main()
