"""Rendering on a Dask cluster against this machine's own renderer (issues 12 and 25).

    python benchmarks/distributed.py [--repeats 3] [--quick] [--high-spp 256] [--uhd-spp 4] [--out DIR]

Clusters of 1 and 2 single-threaded worker processes (`dask scheduler` and `dask worker` started
here as processes of their own, so that what this process reads from its sockets is what reaches
the client) against the local forked-process renderer (threads = all cores) on the Cornell box
(its original camera) at 256x256 x 16 spp and 1920x1080 x 16 and x --high-spp spp (0: skipped),
interleaved (local, 1 worker, 2 workers, then again) so that the load of a shared machine falls on
all alike; medians of --repeats. Reports samples/s, the tasks (count, mean seconds of work, worker
time not spent in a task per task: the overhead) from Dask's task stream, the bytes that reached
the client (the frames its Dask TCP comms read during the render), per pass and per sample and
the final image's share, the client's CPU seconds per task, and from these the number of workers
one client can feed on 1 and 10 Gbit/s. Then 3840x2160 x --uhd-spp spp on the 2 workers against
the local render: the bytes per pass and whether the images are the same bit for bit. Needs the
distributed extra. Writes DIR/report.md and DIR/results.json if --out.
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
from pathtracer.render.film import Film  # noqa: E402

ROOT = os.path.dirname(HERE)
CORNELL = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")
# the original Cornell camera (the OBJ has none; the default view would see it from outside, mostly background)
CAMERA = dict(look_from=(-278.0, 273.0, 800.0), look_at=(-278.0, 273.0, 0.0), fov=39.3)
SHARED_1M = os.path.join(ROOT, "..", "shared", "scenes", "MetalRoughSpheresNoTextures", "MetalRoughSpheresNoTextures.glb")
GBIT = 1e9 / 8  # bytes per second of a 1 Gbit/s link


_READ = [0]  # bytes of the frames this process's Dask TCP comms have read


def _count_client_bytes() -> None:
    """Counts every frame this process's Dask TCP comms read (distributed.comm.tcp reads each
    frame with read_bytes_rw): with the scheduler and workers in processes of their own, what
    reaches the client."""
    import distributed.comm.tcp as tcp
    if getattr(tcp.read_bytes_rw, "counted", False):
        return
    read = tcp.read_bytes_rw

    async def counted(stream, n):
        _READ[0] += n
        return await read(stream, n)
    counted.counted = True
    tcp.read_bytes_rw = counted


def _read_bytes() -> int:
    return _READ[0]


def _render(scene, size, spp, client) -> tuple:
    """(samples/s, statistics or None, image) of one render; the clock is the render's own."""
    from distributed import get_task_stream
    width, height = size
    if client is None:
        result = pathtracer.render(scene, width, height, spp=spp, seed=1, **CAMERA)
        return width * height * result.spp / result.seconds, None, result.image
    marks = []  # bytes read when each pass was in: the most a pass brought, the final tiles aside
    with get_task_stream(client) as stream:
        read, cpu = _read_bytes(), time.process_time()
        marks.append(read)
        result = pathtracer.render(scene, width, height, spp=spp, seed=1, scheduler=client,
                                   progress=lambda done, total: marks.append(_read_bytes()), **CAMERA)
        read, cpu = _read_bytes() - read, time.process_time() - cpu  # before the stream's records come back
    stats = _task_stats(stream.data, result.seconds, len(client.nthreads()))
    passes = result.spp  # images above 2^15 pixels: one sample per pixel a pass
    final = width * height * 48  # the film's float64 sums and sums of squares, gathered once
    per_pass = max(read - final, 0) / passes
    stats.update({"bytes": read, "bytes_per_pass": per_pass, "bytes_per_sample": per_pass / (width * height),
                  "max_bytes_a_pass": max(b - a for a, b in zip(marks, marks[1:])),
                  "client_cpu_per_task": cpu / max(stats["tasks"], 1), "client_cpu_per_sample": cpu / (width * height * spp)})
    return width * height * result.spp / result.seconds, stats, result.image


class _Cluster:
    """A scheduler and n single-threaded workers as processes of their own (not in this one, where
    their traffic would be counted as the client's), and a client of them."""

    def __init__(self, workers: int, folder: str) -> None:
        import subprocess

        from distributed import Client
        self.file = os.path.join(folder, f"scheduler-{workers}.json")
        quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.processes = [subprocess.Popen(["dask", "scheduler", "--scheduler-file", self.file, "--port", "0",
                                            "--dashboard-address", ":0"], **quiet)]
        deadline = time.monotonic() + 60
        while not os.path.exists(self.file):
            if time.monotonic() > deadline:
                raise RuntimeError("the scheduler did not start")
            time.sleep(0.1)
        self.processes.append(subprocess.Popen(["dask", "worker", "--scheduler-file", self.file, "--nthreads", "1",
                                                "--nworkers", str(workers), "--no-dashboard"], **quiet))
        self.client = Client(scheduler_file=self.file, set_as_default=False, direct_to_workers=True)
        self.client.wait_for_workers(workers, timeout=60)

    def close(self) -> None:
        self.client.close()
        for process in reversed(self.processes):
            process.terminate()
            process.wait(30)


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
    parser.add_argument("--high-spp", type=int, default=256, help="also 1920x1080 at this spp (0: not)")
    parser.add_argument("--uhd-spp", type=int, default=4, help="3840x2160 on 2 workers at this spp (0: not)")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    import logging
    import tempfile
    logging.getLogger("distributed").setLevel(logging.ERROR)  # the clusters' start and stop, not results
    _count_client_bytes()
    sizes = [((256, 256), 16), ((640, 360), 4) if args.quick else ((1920, 1080), 16)]
    sizes += [((1920, 1080), args.high_spp)] if args.high_spp and not args.quick else []
    scene = pathtracer.load_scene(CORNELL)
    runs, uhd = {}, None  # (size, spp, config) -> [(samples/s, stats)]
    with tempfile.TemporaryDirectory() as folder:
        clusters = {n: _Cluster(n, folder) for n in (1, 2)}
        try:
            for c in clusters.values():  # workers import pathtracer and build the BVH once, untimed
                pathtracer.render(scene, 16, 16, spp=1, scheduler=c.client)
            for _ in range(args.repeats):
                for size, spp in sizes:
                    for config, c in (("local", None), ("1 worker", clusters[1]), ("2 workers", clusters[2])):
                        rate, stats, _ = _render(scene, size, spp, None if c is None else c.client)
                        runs.setdefault((size, spp, config), []).append((rate, stats))
                        print(size, spp, config, f"{rate:,.0f} samples/s", file=sys.stderr)
            if args.uhd_spp:
                uhd = _uhd(scene, args.uhd_spp, clusters[2].client)
        finally:
            for c in clusters.values():
                c.close()
    report, results = _report(runs, sizes, _client_add_rate(), uhd)
    print(report)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "report.md"), "w") as f:
            f.write(report)
        with open(os.path.join(args.out, "results.json"), "w") as f:
            json.dump(results, f, indent=1)


def _uhd(scene, spp: int, client) -> dict:
    """3840x2160 on the cluster and locally: the cluster's traffic, and whether the images agree bit for bit."""
    _, stats, there = _render(scene, (3840, 2160), spp, client)
    _, _, here = _render(scene, (3840, 2160), spp, None)
    stats["same_image"] = bool(there.tobytes() == here.tobytes())
    stats["spp"] = spp
    print("3840x2160", spp, stats, file=sys.stderr)
    return stats


def _feeding(last: dict) -> list:
    """How many workers of the measured speed one client feeds, by its CPU and by its link."""
    per_thread = statistics.median(last["samples_per_s"])
    link = last["bytes_per_sample"] * per_thread  # bytes/s one worker thread sends the client
    cpu = last["client_cpu_per_sample"] * per_thread  # client CPU seconds per second per worker thread
    return ["", f"One single-threaded worker: {per_thread / 1e6:.2f}M samples/s; the client receives "
            f"{last['bytes_per_sample']:.4f} bytes a sample in the passes (besides the final tiles) and spends "
            f"{last['client_cpu_per_sample'] * 1e9:.0f} ns of CPU a sample "
            f"({last['size'][0]}x{last['size'][1]} x {last['spp']} spp), {link / 1e3:.1f} kB/s a worker thread.",
            f"Workers (of this speed) one client can feed: {1 / cpu:,.0f} by its CPU; "
            f"{GBIT / link:,.0f} on a 1 Gbit/s link, {10 * GBIT / link:,.0f} on 10 Gbit/s "
            f"(the tiles at the end aside: {48 * last['size'][0] * last['size'][1] / 1e6:.0f} MB once)."]


def _report(runs: dict, sizes: list, add_rate: float, uhd: dict | None) -> tuple:
    """The markdown tables and the extrapolation, and the figures as a dict."""
    lines = ["| image | spp | renderer | samples/s (median) | vs local | tasks | s of work a task | overhead a task (s) "
             "| MB to the client | bytes a pass | most in a pass | bytes a sample (passes) | client CPU ms a task |",
             "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    results = {"runs": [], "client_add_lanes_per_s": add_rate, "uhd": uhd}
    for size, spp in sizes if runs else []:  # --repeats 0: none
        local = statistics.median(r[0] for r in runs[size, spp, "local"])
        for config in ("local", "1 worker", "2 workers"):
            rates = [r[0] for r in runs[size, spp, config]]
            stats = [r[1] for r in runs[size, spp, config] if r[1] is not None]
            med = statistics.median(rates)
            row = {"size": size, "spp": spp, "config": config, "samples_per_s": rates}
            cells = ["–"] * 8
            if stats:
                row.update({k: statistics.median(s[k] for s in stats) for k in stats[0]})
                cells = [f"{row['tasks']:.0f}", f"{row['task_seconds']:.2f}", f"{row['overhead_per_task']:.3f}",
                         f"{row['bytes'] / 1e6:.1f}", f"{row['bytes_per_pass']:,.0f}", f"{row['max_bytes_a_pass']:,.0f}",
                         f"{row['bytes_per_sample']:.3f}",
                         f"{row['client_cpu_per_task'] * 1e3:.1f}"]
            results["runs"].append(row)
            lines.append(f"| {size[0]}x{size[1]} | {spp} | {config} | {med:,.0f} | {med / local:.0%} | " + " | ".join(cells) + " |")
    workers = [r for r in results["runs"] if r["config"] == "1 worker"]
    lines += [] if workers else ["(no interleaved runs: --repeats 0)"]
    lines += _feeding(workers[-1]) if workers else []
    if uhd:
        film_bytes = 3840 * 2160 * 48
        bound = 2 * 3840 * 2160 * 24
        lines += [f"3840x2160 x {uhd['spp']} spp on 2 workers: {uhd['bytes'] / 1e6:.1f} MB reached the client, "
                  f"{uhd['bytes_per_pass']:,.0f} bytes a pass on average besides the final tiles ({film_bytes / 1e6:.0f} MB), "
                  f"{uhd['max_bytes_a_pass']:,} in the pass that brought the most; the target, at most "
                  f"2 x pixels x 3 x 8 = {bound:,} bytes a pass, {'met' if uhd['max_bytes_a_pass'] <= bound else 'MISSED'}; the image "
                  f"{'is' if uhd['same_image'] else 'is NOT'} the local render's bit for bit."]
    lines.append(f"Client accumulation before issue 25 (Film.add_lanes, 1920x1080 passes): {add_rate / 1e6:.0f}M lanes/s.")
    for path in (CORNELL, SHARED_1M):
        if os.path.exists(path):
            triangles, size = _scene_bytes(path)
            lines.append(f"Scene shipped once per worker: {os.path.basename(path)}, {triangles:,} triangles, "
                         f"{size / 1e6:.1f} MB pickled.")
            results.setdefault("scene_bytes", {})[os.path.basename(path)] = [triangles, size]
    return "\n".join(lines) + "\n", results


if __name__ == "__main__":
    main()
