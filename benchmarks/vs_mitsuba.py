"""Side-by-side with Mitsuba 3 on the bundled Cornell box: images agree, then time to equal error.

    pip install -e '.[compare]'                    # mitsuba (and drjit) from PyPI
    apt-get install libllvm19                      # for the llvm_ad_rgb variant
    python benchmarks/vs_mitsuba.py --out DIR [--quick]

Both renderers get the same triangles and materials (scenes/cornell-box/cornell-box.obj, written
to PLY files for Mitsuba), the original Cornell camera, 256x256, max depth 8, box filter, all cores.
Each renderer runs with pseudo-random samples ("independent") and with a stratified sampler (this
project's default "sobol", Mitsuba's "multijitter"). First the images must agree: the mean of every 16x16 block within 5 sigma of the other renderer's
(sigma from this project's per-pixel variance, doubled for the two independent estimates). Then,
for several spp, the median render time of repeated runs (scene loading and BVH build excluded),
the relative MSE against one high-spp reference, and efficiency = 1 / (relMSE x seconds), whose
ratio is the speed-up at equal error. Also the whole-process time of a small render (start-up,
scene load and BVH build included). Writes DIR/report.md and DIR/results.json.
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

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")
FOV = 2 * math.degrees(math.atan(12.5 / 35))
EYE, TARGET = (-278.0, 273.0, 800.0), (-278.0, 273.0, 0.0)
LLVM_CANDIDATES = ["/usr/lib/x86_64-linux-gnu/libLLVM-19.so", "/usr/lib/llvm-19/lib/libLLVM-19.so",
                   "/usr/lib/aarch64-linux-gnu/libLLVM-19.so"]


def _write_ply(path: str, v: np.ndarray) -> None:
    """Binary PLY of unshared triangles (v: (3k, 3))."""
    n = len(v) // 3
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty float x\n"
              f"property float y\nproperty float z\nelement face {n}\nproperty list uchar int vertex_indices\n"
              "end_header\n").encode()
    faces = np.zeros(n, dtype=[("c", "u1"), ("i", "<i4", 3)])
    faces["c"] = 3
    faces["i"] = np.arange(len(v)).reshape(-1, 3)
    with open(path, "wb") as handle:
        handle.write(header + v.astype("<f4").tobytes() + faces.tobytes())


def mitsuba_scene_dict(mi, scene, size: int, tmp: str, sampler: str = "independent") -> dict:
    corners = scene.corners().astype(np.float64) + scene.center
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 8},
         "sensor": {"type": "perspective", "fov": FOV, "fov_axis": "y",
                    "to_world": mi.ScalarTransform4f().look_at(origin=list(EYE), target=list(TARGET), up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"},
                             "pixel_format": "rgb"},
                    "sampler": {"type": sampler, "sample_count": 4}}}
    for m in np.unique(scene.material):
        sel = np.flatnonzero(scene.material == m)
        path = os.path.join(tmp, f"m{m}.ply")
        _write_ply(path, corners[sel].reshape(-1, 3))
        shape = {"type": "ply", "filename": path, "face_normals": True,
                 "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": scene.materials.albedo[m].tolist()}}}
        if scene.materials.emission[m].max() > 0:
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": scene.materials.emission[m].tolist()}}
        d[f"shape{m}"] = shape
    return d


def relmse(image, reference):
    return float(np.mean((image.astype(np.float64) - reference) ** 2 / (reference ** 2 + 1e-2)))


def block_means(image, block=16):
    h, w = image.shape[:2]
    return image[:h - h % block, :w - w % block].reshape(h // block, block, w // block, block, 3).mean(axis=(1, 3))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--quick", action="store_true", help="small sizes: a smoke test, not a measurement")
    args = parser.parse_args()
    os.makedirs(args.out, exist_ok=True)
    if "DRJIT_LIBLLVM_PATH" not in os.environ:
        for candidate in LLVM_CANDIDATES:
            if os.path.exists(candidate):
                os.environ["DRJIT_LIBLLVM_PATH"] = candidate
                break
    try:
        import mitsuba as mi
    except ImportError:
        sys.exit("mitsuba is not installed: pip install -e '.[compare]'")
    import pathtracer
    from pathtracer.camera import look_at

    size = 64 if args.quick else 256
    spps = (4, 16) if args.quick else (4, 16, 64)
    repeats = 1 if args.quick else 3
    scene = pathtracer.load_scene(SCENE)
    camera = look_at(EYE, TARGET, (0, 1, 0), FOV)
    tmp = tempfile.mkdtemp()
    variants = ["scalar_rgb"]
    if os.environ.get("DRJIT_LIBLLVM_PATH") and os.path.exists(os.environ["DRJIT_LIBLLVM_PATH"]):
        variants.append("llvm_ad_rgb")
    else:
        print("llvm_ad_rgb skipped: install Debian's libllvm19 and set DRJIT_LIBLLVM_PATH to libLLVM-19.so",
              file=sys.stderr)

    def ours(spp, seed, sampler="sobol"):
        r = pathtracer.render(scene, size, size, spp=spp, seed=seed, max_depth=8, camera=camera, sampler=sampler)
        return r.image, r.seconds, r.variance

    # each renderer with pseudo-random samples and with its stratified sampler: this project's
    # default "sobol", Mitsuba's "multijitter" (the lowest error of its samplers here at 16-64 spp)
    renderers = {"pathtracer sobol": ours,
                 "pathtracer independent": lambda spp, seed: ours(spp, seed, "independent")}
    for warm in renderers.values():  # warm-up, as for Mitsuba below: first-call costs out of the timings
        warm(4, 0)
    for variant in variants:
        mi.set_variant(variant)
        for sampler in ("independent", "multijitter"):
            mscene = mi.load_dict(mitsuba_scene_dict(mi, scene, size, tmp, sampler))
            np.asarray(mi.render(mscene, spp=1))  # JIT warm-up and BVH

            def mitsuba(spp, seed, mscene=mscene, variant=variant):
                mi.set_variant(variant)
                start = time.perf_counter()
                image = np.asarray(mi.render(mscene, spp=spp, seed=seed))
                return image.astype(np.float32), time.perf_counter() - start, None
            renderers[f"mitsuba {variant} {sampler}"] = mitsuba

    ref_spp = 256 if args.quick else 1024
    cache = os.path.join(args.out, f"reference-{size}-{ref_spp}.npy")
    if os.path.exists(cache):
        reference = np.load(cache)
    else:  # the average of this project and the fastest Mitsuba variant, independent seeds
        other = renderers[f"mitsuba {variants[-1]} independent"]
        reference = 0.5 * (ours(ref_spp, 777)[0].astype(np.float64) + other(ref_spp, 778)[0].astype(np.float64))
        np.save(cache, reference)

    # agreement: 16x16 block means at 256 spp (64 when quick)
    check_spp = 64 if args.quick else 256
    image, _, variance = ours(check_spp, 5)
    ours_blocks, sigma = block_means(image), np.sqrt(block_means(variance) / 256.0 * 2.0)
    agreement = {}
    for name, fn in renderers.items():
        if name == "pathtracer sobol":
            continue
        z = np.abs(block_means(fn(check_spp, 6)[0]) - ours_blocks) / np.maximum(sigma, 1e-12)
        agreement[name] = float(z.max())
    ok = all(z < 5.0 for z in agreement.values())

    rows = []
    for name, fn in renderers.items():
        for spp in spps:
            runs = [fn(spp, 10 + k) for k in range(repeats)]
            seconds = statistics.median(r[1] for r in runs)
            err = statistics.median(relmse(r[0], reference) for r in runs)
            rows.append({"renderer": name, "spp": spp, "seconds": seconds, "relmse": err,
                         "samples_per_second": size * size * spp / seconds, "efficiency": 1.0 / (err * seconds)})

    # whole process: start-up, scene load, BVH build and a 64x64 x 4 spp render
    out_exr = os.path.join(tmp, "small.exr")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pathtracer.cli", "render", SCENE, "-o", out_exr, "--width", "64",
                    "--spp", "4", "-q", "--look-from", ",".join(map(str, EYE)), "--look-at", ",".join(map(str, TARGET)),
                    "--fov", str(FOV)], check=True)
    process = {"pathtracer": time.perf_counter() - start}  # default sampler (sobol)
    for variant in variants:
        code = (f"import mitsuba as mi, sys; mi.set_variant('{variant}'); sys.path.insert(0, {ROOT!r}); "
                f"sys.path.insert(0, {os.path.join(ROOT, 'benchmarks')!r}); import vs_mitsuba as v, pathtracer; "
                f"s = pathtracer.load_scene(v.SCENE); import numpy as np, tempfile; "
                f"np.asarray(mi.render(mi.load_dict(v.mitsuba_scene_dict(mi, s, 64, tempfile.mkdtemp())), spp=4))")
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=dict(os.environ))
        process[f"mitsuba {variant}"] = time.perf_counter() - start

    lines = ["# pathtracer vs Mitsuba 3 (Cornell box)", "",
             f"{size}x{size}, max depth 8, box filter, reference {ref_spp} spp; {os.cpu_count()} cores; "
             f"mitsuba {mi.__version__}; median of {repeats} run(s).", "",
             f"Agreement (max |block mean difference| / sigma over 16x16 blocks, {check_spp} spp): " +
             ", ".join(f"{k} {v:.2f}" for k, v in agreement.items()) + (" — agree" if ok else " — DISAGREE"), "",
             "| renderer | spp | seconds | samples/s | relMSE | efficiency 1/(relMSE s) |",
             "|---|---:|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['renderer']} | {r['spp']} | {r['seconds']:.3f} | {r['samples_per_second']:,.0f} | "
                     f"{r['relmse']:.4g} | {r['efficiency']:.4g} |")
    eff = {(r["renderer"], r["spp"]): r["efficiency"] for r in rows}

    def ratios(ours_name, other):
        return ", ".join(f"{spp} spp {eff[ours_name, spp] / eff[other, spp]:.2f}x" for spp in spps)
    lines += ["", "Efficiency ratio (this project / Mitsuba at equal spp; > 1: this project reaches equal error sooner):", ""]
    for variant in variants:
        lines.append(f"- best sampler each (pathtracer sobol / mitsuba {variant} multijitter): "
                     + ratios("pathtracer sobol", f"mitsuba {variant} multijitter"))
        lines.append(f"- pseudo-random both (pathtracer independent / mitsuba {variant} independent): "
                     + ratios("pathtracer independent", f"mitsuba {variant} independent"))
        lines.append(f"- defaults (pathtracer sobol / mitsuba {variant} independent): "
                     + ratios("pathtracer sobol", f"mitsuba {variant} independent"))
    lines += ["",
        "Whole process, 64x64 x 4 spp (start-up, load, BVH, render): " +
        ", ".join(f"{k} {v:.2f} s" for k, v in process.items())]
    text = "\n".join(lines) + "\n"
    with open(os.path.join(args.out, "report.md"), "w") as handle:
        handle.write(text)
    with open(os.path.join(args.out, "results.json"), "w") as handle:
        json.dump({"agreement": agreement, "agree": ok, "rows": rows, "process_seconds": process,
                   "size": size, "reference_spp": ref_spp}, handle, indent=1)
    print(text)
    if not ok:
        sys.exit("the images disagree: the timings above compare different images")


if __name__ == "__main__":
    main()
