"""Side-by-side with Mitsuba 3 on Cornell and light-sampling scenes: images agree, then time to equal error.

    pip install -e '.[compare]'                    # mitsuba (and drjit) from PyPI
    apt-get install libllvm19                      # for the llvm_ad_rgb variant
    python benchmarks/vs_mitsuba.py --out DIR [--quick] [--all-samplers] [--scenes NAME,...]

Scenes (--scenes, default the two Cornell ones): the Lambertian Cornell box
(scenes/cornell-box/cornell-box.obj) and the same measured walls and light with a mirror sphere and
a glass sphere (scenes/cornell-spheres/cornell-spheres.obj), both with the original Cornell camera
(the OBJ files have none); and the two light-sampling scenes of issue 23, many-lights (64 small
lamps over two decades of radiance in an occluded hall) and large-light (a room lit by a panel a
quarter of its back wall), written by scenes/lights/make_lights.py into a temporary folder and seen
with its CAMERAS; and issue 24's indirect (a room lit only through a lamp shade that opens towards
one wall), likewise from scenes/indirect/make_indirect.py. This renderer runs with its defaults
(path guiding `auto`: at 256 spp it trains and keeps the guide only where it measures better). Both renderers get the same triangles (written to PLY files for Mitsuba, flat-shaded like the OBJ)
and the same materials, mapped as this renderer reads the MTL: diffuse Kd -> `diffuse`; mirror
(illum 3, Ns >= 1000: perfect reflection tinted by Ks) -> `conductor` with material "none" and
specular_reflectance Ks; glass (smooth dielectric, exact Fresnel, index Ni, tint Tf, refracted
radiance scaled by 1/eta^2) -> `dielectric` with int_ior Ni, ext_ior 1 and the tint as
specular_reflectance and specular_transmittance (Mitsuba scales by 1/eta^2 in radiance mode too);
diffuse and mirror wrapped in `twosided`, as this renderer's surfaces reflect on both sides;
emission Ke -> an `area` emitter of radiance Ke, one-sided as here (it emits from the
counter-clockwise front face: the PLY keeps the winding and Mitsuba's face normals follow it). The
same perspective camera for both (look-at, up +y, this project's fov vertical: Mitsuba's fov_axis
"y"), 256x256, max depth 8, box filter, all cores.

Samplers: this project's "sobol" (default) and "independent"; Mitsuba's "independent",
"stratified" and "multijitter" in both variants (the lowest-error one chosen in llvm_ad_rgb, error
being a property of the sampler, not of the variant).
Mitsuba's other two are information only, with --all-samplers (llvm_ad_rgb, not in the choice of
the best, their agreement reported but not required): "ldsampler" is biased here (the Cornell
box's mean 0.2-0.3% dark at 16-256 spp in both variants, averaged over 4-16 seeds; some 16x16
blocks 6-7 sigma off at 256 spp), "orthogonal" rounds 16, 64, 256 spp up to 25, 121, 289 and
was less efficient than multijitter at those counts (0.1-0.8x, one shared-machine run).
First the images must agree: the mean of every 16x16 block within 5 sigma of this project's
default (sigma^2 the sum of the two images' block variances: this project's from its per-pixel
variance over the reference's samples of it, the other's the larger of that and its own from the
per-pixel variance of its repeated runs, of two with --quick; Mitsuba's uniform choice among 64 lamps has several times
this project's variance on many-lights). Then, for each spp, the median
render time of repeated runs (scene loading and BVH build excluded; the renderers interleaved, one
run of each in turn, so that a shared machine's drift falls on all alike), the relative MSE against
one high-spp reference per scene, and efficiency =
1 / (relMSE x seconds), whose ratio is the speed-up at equal error: first each renderer with its
most efficient sampler at that spp (Mitsuba's per variant), then with its lowest-error one, then like
for like (independent / independent); and the ceiling within embreex, the same ratio with this
project's time cut to its Embree calls. Also the whole-process time of a small render (start-up,
scene load and BVH build included). --report-only rewrites the report from results.json.
Writes DIR/report.md and DIR/results.json.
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
from light_scenes import make_indirect, make_lights

from pathtracer.bench.metrics import block_means, relmse

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENES = {"cornell-box": os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj"),
          "cornell-spheres": os.path.join(ROOT, "scenes", "cornell-spheres", "cornell-spheres.obj")}
SCENE = SCENES["cornell-box"]
FOV = 2 * math.degrees(math.atan(12.5 / 35))
EYE, TARGET = (-278.0, 273.0, 800.0), (-278.0, 273.0, 0.0)
CORNELL_VIEW = {"look_from": EYE, "look_at": TARGET, "fov": FOV}  # the original Cornell camera
# written by scenes/lights/make_lights.py (main(folder), CAMERAS) into a temporary folder
LIGHTS_SCENES = ("many-lights", "large-light")
INDIRECT_SCENES = ("indirect",)  # written by scenes/indirect/make_indirect.py, likewise
TITLES = {"cornell-box": "Cornell box", "cornell-spheres": "Cornell box with a mirror and a glass sphere",
          "many-lights": "many lights: 64 lamps in an occluded hall", "large-light": "large light: a panel in a room",
          "indirect": "indirect: a room lit through a lamp shade"}
LLVM_CANDIDATES = ["/usr/lib/x86_64-linux-gnu/libLLVM-19.so", "/usr/lib/llvm-19/lib/libLLVM-19.so",
                   "/usr/lib/aarch64-linux-gnu/libLLVM-19.so"]
OURS_SAMPLERS = ("sobol", "independent")
MITSUBA_SAMPLERS = ("independent", "stratified", "multijitter")  # exact at 16, 64, 256 spp
# --all-samplers: ldsampler (biased here, see above) and orthogonal (rounds the sample count to a
# prime squared: never at equal spp), information only
INFO_SAMPLERS = ("ldsampler", "orthogonal")
REF_SAMPLERS = ("sobol", "multijitter")  # reference: this project's and Mitsuba's stratified samplers


def scene_files(names, folder: str) -> dict:
    """{name: (OBJ path, view: look_from, look_at, vertical fov in degrees)} of the scenes named; the
    light-sampling ones written into folder."""
    known = list(SCENES) + list(LIGHTS_SCENES) + list(INDIRECT_SCENES)
    unknown = [name for name in names if name not in known]
    if unknown:
        raise ValueError(f"unknown scene(s) {', '.join(unknown)}: not in {', '.join(known)}")
    files = {name: (path, CORNELL_VIEW) for name, path in SCENES.items()}
    for made, maker in ((LIGHTS_SCENES, make_lights), (INDIRECT_SCENES, make_indirect)):
        if any(name in made for name in names):
            module = maker()
            files.update({name: (path, module.CAMERAS[name]) for name, path in module.main(folder).items()})
    return {name: files[name] for name in names}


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


def mitsuba_bsdf(scene, m: int) -> dict:
    """Material m of this renderer's scene as the Mitsuba BSDF that computes the same thing: this
    renderer's surfaces reflect on both sides, Mitsuba's diffuse and conductor on their front alone,
    so those two are wrapped in `twosided` (the lamp shade of the indirect scene is lit from behind
    its quads' fronts; the Cornell and light-sampling scenes are seen and lit from the fronts only)."""
    from pathtracer.materials.registry import KIND_DIELECTRIC, KIND_DIFFUSE, KIND_MIRROR
    mats = scene.materials
    kind = int(mats.kind[m])
    rgb = lambda value: {"type": "rgb", "value": [float(x) for x in value]}
    if kind == KIND_DIFFUSE:
        return {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": rgb(mats.albedo[m])}}
    if kind == KIND_MIRROR:  # perfect specular reflection, weight = tint
        return {"type": "twosided", "bsdf": {"type": "conductor", "material": "none",
                                             "specular_reflectance": rgb(mats.specular[m])}}
    if kind == KIND_DIELECTRIC:  # smooth, exact Fresnel, the tint on both lobes, 1/eta^2 in radiance mode
        return {"type": "dielectric", "int_ior": float(mats.ior[m]), "ext_ior": 1.0,
                "specular_reflectance": rgb(mats.specular[m]), "specular_transmittance": rgb(mats.specular[m])}
    raise ValueError(f"material {mats.names[m]!r}: kind {kind} has no Mitsuba mapping here")


def mitsuba_scene_dict(mi, scene, size: int, tmp: str, sampler: str = "independent", view: dict = CORNELL_VIEW) -> dict:
    """The scene for Mitsuba: one PLY per material, seen from view (look_from, look_at, fov: this
    project's vertical fov, so fov_axis "y"; up +y as this project's look-at camera)."""
    corners = scene.corners().astype(np.float64) + scene.center
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 8},
         "sensor": {"type": "perspective", "fov": float(view["fov"]), "fov_axis": "y",
                    "to_world": mi.ScalarTransform4f().look_at(origin=[float(x) for x in view["look_from"]],
                                                               target=[float(x) for x in view["look_at"]], up=[0, 1, 0]),
                    "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "box"},
                             "pixel_format": "rgb"},
                    "sampler": {"type": sampler, "sample_count": 4}}}
    for m in np.unique(scene.material):
        sel = np.flatnonzero(scene.material == m)
        path = os.path.join(tmp, f"m{m}.ply")
        _write_ply(path, corners[sel].reshape(-1, 3))
        shape = {"type": "ply", "filename": path, "face_normals": True, "bsdf": mitsuba_bsdf(scene, m)}
        if scene.materials.emission[m].max() > 0:
            shape["emitter"] = {"type": "area", "radiance": {"type": "rgb", "value": scene.materials.emission[m].tolist()}}
        d[f"shape{m}"] = shape
    return d


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--quick", action="store_true", help="small sizes: a smoke test, not a measurement")
    parser.add_argument("--all-samplers", action="store_true",
                        help="also Mitsuba's ldsampler and orthogonal (llvm_ad_rgb), for information")
    parser.add_argument("--report-only", action="store_true",
                        help="rewrite OUT/report.md from the OUT/results.json of an earlier run, measuring nothing")
    parser.add_argument("--scenes", default=",".join(SCENES),
                        help=f"comma-separated, of {', '.join(list(SCENES) + list(LIGHTS_SCENES) + list(INDIRECT_SCENES))} "
                             "(default: %(default)s)")
    args = parser.parse_args()
    if args.report_only:
        return report_from(args.out)
    os.makedirs(args.out, exist_ok=True)
    wall_start = time.perf_counter()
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

    size = 64 if args.quick else 256
    spps = (4, 16, 64) if args.quick else (16, 64, 256)
    repeats = 1 if args.quick else 3
    check_spp = spps[-1]  # agreement: 16x16 block means at 256 spp (64 when quick)
    # reference: this project's sobol + Mitsuba's multijitter (fastest variant), each as two halves
    # with independent seeds (their difference estimates the reference's own noise)
    ref_spp = (256, 2048) if args.quick else (1024, 8192)  # halves of squares: exact for multijitter
    variants = ["scalar_rgb"]
    if os.environ.get("DRJIT_LIBLLVM_PATH") and os.path.exists(os.environ["DRJIT_LIBLLVM_PATH"]):
        variants.append("llvm_ad_rgb")
    else:
        print("llvm_ad_rgb skipped: install Debian's libllvm19 and set DRJIT_LIBLLVM_PATH to libLLVM-19.so",
              file=sys.stderr)
    fast = variants[-1]
    info_samplers = INFO_SAMPLERS if args.all_samplers else ()

    results = {}
    with tempfile.TemporaryDirectory() as folder:  # the light-sampling scenes' OBJ files
        try:
            files = scene_files([name for name in args.scenes.split(",") if name], folder)
        except ValueError as error:
            sys.exit(str(error))
        for scene_name, (scene_path, view) in files.items():
            print(f"== {scene_name}", file=sys.stderr, flush=True)
            results[scene_name] = measure_scene(mi, pathtracer, scene_name, scene_path, view, size, spps, repeats,
                                                check_spp, ref_spp, variants, fast, info_samplers, args.out)
    measure_seconds = time.perf_counter() - wall_start
    text = report(results, mi.__version__, size, spps, repeats, check_spp, ref_spp, variants, fast, info_samplers,
                  measure_seconds)
    with open(os.path.join(args.out, "report.md"), "w") as handle:
        handle.write(text)
    with open(os.path.join(args.out, "results.json"), "w") as handle:
        json.dump({"scenes": {k: {key: v for key, v in r.items() if key != "images"} for k, r in results.items()},
                   "agree": all(r["agree"] for r in results.values()), "size": size, "spps": list(spps),
                   "repeats": repeats, "reference_spp": {"pathtracer sobol": ref_spp[0],
                                                         f"mitsuba {fast} multijitter": ref_spp[1]},
                   "variants": variants, "seconds_total": measure_seconds, "mitsuba": mi.__version__,
                   "info_samplers": list(info_samplers)}, handle, indent=1)
    print(text)
    if not all(r["agree"] for r in results.values()):
        sys.exit("the images disagree: the timings above compare different images")


def measure_scene(mi, pathtracer, scene_name, scene_path, view, size, spps, repeats, check_spp, ref_spp,
                  variants, fast, info_samplers, out) -> dict:
    from pathtracer.scene.camera import look_at
    scene = pathtracer.load_scene(scene_path)
    camera = look_at(view["look_from"], view["look_at"], (0, 1, 0), view["fov"])
    tmp = tempfile.mkdtemp()

    def ours(spp, seed, sampler="sobol"):
        r = pathtracer.render(scene, size, size, spp=spp, seed=seed, max_depth=8, camera=camera, sampler=sampler)
        # Embree's share of the wall time: its seconds summed over the workers (render's default:
        # one per core) / the workers
        return r.image, r.seconds, r.variance, spp, r.embree_seconds / (os.cpu_count() or 1)

    def mitsuba_renderer(variant, sampler):
        mi.set_variant(variant)
        mscene = mi.load_dict(mitsuba_scene_dict(mi, scene, size, tmp, sampler, view))
        np.asarray(mi.render(mscene, spp=1))  # JIT warm-up and BVH

        def mitsuba(spp, seed):
            mi.set_variant(variant)
            start = time.perf_counter()
            image = np.asarray(mi.render(mscene, spp=spp, seed=seed))
            seconds = time.perf_counter() - start
            return image.astype(np.float32), seconds, None, int(mscene.sensors()[0].sampler().sample_count()), None
        return mitsuba

    renderers = {f"pathtracer {s}": (lambda spp, seed, s=s: ours(spp, seed, s)) for s in OURS_SAMPLERS}
    for warm in renderers.values():  # warm-up, as for Mitsuba: first-call costs out of the timings
        warm(4, 0)

    # the reference, cached per scene, size and spp
    cache = os.path.join(out, f"reference-{scene_name}-{size}-{ref_spp[0]}+{ref_spp[1]}.npz")
    if os.path.exists(cache):
        with np.load(cache) as data:
            reference, reference_noise, sample_variance = data["reference"], float(data["noise"]), data["sample_variance"]
    else:
        print(f"reference {ref_spp[0]} + {ref_spp[1]} spp", file=sys.stderr, flush=True)
        ref_mitsuba = mitsuba_renderer(fast, REF_SAMPLERS[1])
        halves = [ours(ref_spp[0] // 2, 777 + k, REF_SAMPLERS[0]) for k in (0, 2)]
        # this project's per-sample variance from its ref_spp[0] samples, for the agreement's sigma
        sample_variance = 0.5 * (halves[0][2] + halves[1][2]) * (ref_spp[0] // 2)
        mitsuba_halves = [ref_mitsuba(ref_spp[1] // 2, 778 + k) for k in (0, 2)]
        if mitsuba_halves[0][3] != ref_spp[1] // 2:
            raise ValueError(f"Mitsuba's {REF_SAMPLERS[1]} sampler rounds {ref_spp[1] // 2} spp to {mitsuba_halves[0][3]}")
        parts = [(ref_spp[0], [h[0].astype(np.float64) for h in halves]),
                 (ref_spp[1], [h[0].astype(np.float64) for h in mitsuba_halves])]
        total = sum(n for n, _ in parts)
        reference = sum(n * 0.5 * (a + b) for n, (a, b) in parts) / total
        # variance of each part's mean from its two halves: (a - b)^2 / 4, weighted as in the reference
        variance = sum((n / total) ** 2 * (a - b) ** 2 / 4 for n, (a, b) in parts)
        reference_noise = float(np.mean(variance / (reference ** 2 + 1e-2)))  # its expected relMSE
        np.savez(cache, reference=reference, noise=reference_noise, sample_variance=sample_variance)

    rows, images = [], {}

    def record(name, spp, runs):
        if spp == check_spp:  # the first run, and the variance of its block means from every run's pixels
            stack = np.stack([r[0].astype(np.float64) for r in runs])
            spread = block_means(stack.var(axis=0, ddof=1)) / 256.0 if len(runs) > 1 else None
            images[name] = (runs[0][0], spread)
        seconds = statistics.median(r[1] for r in runs)
        err = statistics.median(relmse(r[0], reference) for r in runs)
        actual = runs[0][3]
        rows.append({"renderer": name, "spp": spp, "actual_spp": actual, "seconds": seconds, "relmse": err,
                     "samples_per_second": size * size * actual / seconds, "efficiency": 1.0 / (err * seconds)})
        if runs[0][4] is not None:  # the ceiling: the efficiency if nothing but Embree took time
            embree = statistics.median(r[4] for r in runs)
            rows[-1].update(embree_seconds=embree, embree_efficiency=1.0 / (err * embree))
        print(f"  {name} {spp} spp: {seconds:.3f} s relMSE {err:.4g}", file=sys.stderr, flush=True)

    # every renderer and sampler, interleaved: for each spp and repeat, one run of each in turn, so
    # that a shared machine's changes of speed fall on all of them alike
    named = dict(renderers)
    for variant in variants:
        for sampler in MITSUBA_SAMPLERS + (info_samplers if variant == fast else ()):
            named[f"mitsuba {variant} {sampler}"] = mitsuba_renderer(variant, sampler)
    # a JIT variant compiles a kernel per sample count (its samplers bake it in): one untimed run at
    # each spp first, so that no timing includes a compilation
    jit = [fn for name, fn in named.items() if name.startswith("mitsuba llvm")]
    runs = {(name, spp): [] for name in named for spp in spps}
    for spp in spps:
        for fn in jit:
            fn(spp, 9)
        for k in range(repeats):
            for name, fn in named.items():
                runs[name, spp].append(fn(spp, 10 + k))
    for name in named:
        for spp in spps:
            record(name, spp, runs[name, spp])
    del runs
    err = {(r["renderer"], r["spp"]): r["relmse"] for r in rows}
    best_ours = {spp: min(OURS_SAMPLERS, key=lambda s: err[f"pathtracer {s}", spp]) for spp in spps}
    # Mitsuba's lowest-error sampler at each spp, chosen in the fastest variant (error is a property of
    # the sampler, not of the variant)
    best_mitsuba = {spp: min(MITSUBA_SAMPLERS, key=lambda s: err[f"mitsuba {fast} {s}", spp]) for spp in spps}

    # agreement at check_spp: this project's default (own seed) against every other renderer's first
    # run; the variance of its pixels from the reference's ref_spp[0] samples of this project, scaled
    # to check_spp (the image's own 256-sample estimate misses the rare caustic paths through the
    # glass sphere often enough to fail blocks of this project's own independent render)
    image = ours(check_spp, 5)[0]
    ours_blocks, ours_var = block_means(image), block_means(sample_variance / check_spp) / 256.0
    agreement = {}
    for name, (other, spread) in images.items():
        # sigma of the difference: this project's block variance plus the other image's, the larger
        # of this project's and the other renderer's own from its runs' per-pixel variance (a
        # renderer of higher variance, as Mitsuba choosing among many emitters uniformly, needs its
        # own; three runs can miss rare caustic paths, so never below this project's); with one run
        # (--quick), a second one gives it: (a - b)^2 / 2 per pixel
        if spread is None:
            second = named[name](check_spp, 99)[0].astype(np.float64)
            spread = block_means((other.astype(np.float64) - second) ** 2 / 2) / 256.0
        other_var = np.maximum(spread, ours_var)
        z = np.abs(block_means(other) - ours_blocks) / np.maximum(np.sqrt(ours_var + other_var), 1e-12)
        agreement[name] = float(z.max())
    info_names = {f"mitsuba {fast} {s}" for s in info_samplers}
    ok = all(z < 5.0 for name, z in agreement.items() if name not in info_names)

    # whole process: start-up, scene load, BVH build and a 64x64 x 4 spp render
    out_exr = os.path.join(tmp, "small.exr")
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "pathtracer.cli", "render", scene_path, "-o", out_exr, "--width", "64",
                    "--spp", "4", "-q", "--look-from", ",".join(map(str, view["look_from"])),
                    "--look-at", ",".join(map(str, view["look_at"])), "--fov", str(view["fov"])], check=True)
    process = {"pathtracer": time.perf_counter() - start}  # default sampler (sobol)
    for variant in variants:
        code = (f"import mitsuba as mi, sys; mi.set_variant('{variant}'); sys.path.insert(0, {ROOT!r}); "
                f"sys.path.insert(0, {os.path.join(ROOT, 'benchmarks')!r}); import vs_mitsuba as v, pathtracer; "
                f"s = pathtracer.load_scene({scene_path!r}); import numpy as np, tempfile; "
                f"np.asarray(mi.render(mi.load_dict(v.mitsuba_scene_dict(mi, s, 64, tempfile.mkdtemp(), "
                f"view={dict(view)!r})), spp=4))")
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, env=dict(os.environ))
        process[f"mitsuba {variant}"] = time.perf_counter() - start
    return {"rows": rows, "agreement": agreement, "agree": ok, "best_ours": best_ours, "best_mitsuba": best_mitsuba,
            "reference_noise_relmse": reference_noise, "process_seconds": process,
            "view": {key: list(v) if isinstance(v, tuple) else v for key, v in view.items()},
            "materials": {scene.materials.names[m]: mitsuba_bsdf(scene, m)["type"] for m in np.unique(scene.material)}}


def report_from(out: str) -> None:
    """report.md again from results.json (e.g. after a change to the report), nothing measured."""
    with open(os.path.join(out, "results.json")) as handle:
        data = json.load(handle)
    spps, variants = tuple(data["spps"]), data["variants"]
    ref = data["reference_spp"]
    ref_spp = (ref["pathtracer sobol"], ref[f"mitsuba {variants[-1]} multijitter"])
    results = {name: dict(r, best_ours={int(k): v for k, v in r["best_ours"].items()},
                          best_mitsuba={int(k): v for k, v in r["best_mitsuba"].items()})
               for name, r in data["scenes"].items()}
    version = data.get("mitsuba")  # older results.json files lack it: the installed one's
    if version is None:
        try:
            import mitsuba
            version = mitsuba.__version__
        except ImportError:
            version = "unknown"
    text = report(results, version, data["size"], spps, data["repeats"], spps[-1], ref_spp,
                  variants, variants[-1], tuple(data.get("info_samplers", ())), data["seconds_total"])
    with open(os.path.join(out, "report.md"), "w") as handle:
        handle.write(text)
    print(text)


def most_efficient(r: dict, prefix: str, samplers, spp: int) -> str:
    """The sampler of `samplers` whose renderer `prefix sampler` reached the highest 1/(relMSE s) at spp."""
    eff = {(row["renderer"], row["spp"]): row["efficiency"] for row in r["rows"]}
    return max(samplers, key=lambda s: eff[f"{prefix} {s}", spp])


def report(results, version, size, spps, repeats, check_spp, ref_spp, variants, fast, info_samplers, seconds_total) -> str:
    cornell = all(name in SCENES for name in results)
    lines = ["# pathtracer vs Mitsuba 3 (" + "; ".join(TITLES.get(name, name) for name in results) + ")", "",
             f"{size}x{size}, max depth 8, box filter, " +
             ("original Cornell camera" if cornell else "each scene's camera (below)") + f"; {os.cpu_count()} cores; "
             f"mitsuba {version}; median of {repeats} run(s). Reference per scene: this project's sobol "
             f"at {ref_spp[0]} spp and Mitsuba {fast} multijitter at {ref_spp[1]} spp, averaged weighted by spp "
             "(each as two halves with independent seeds; their difference gives the reference's own noise, "
             "which adds to every relMSE below and is listed per scene). "
             f"Measured in {seconds_total / 60:.1f} min.", "",
             "Efficiency ratio = (1/(relMSE s)) this project / Mitsuba, the speed-up at equal error "
             "(> 1: this project reaches equal error sooner). \"most efficient each\": each renderer with its "
             "sampler of the highest efficiency at that spp, Mitsuba's per variant; \"lowest error each\": each with "
             f"its lowest-error sampler (Mitsuba's chosen in {fast}). Mitsuba's samplers: "
             f"{', '.join(MITSUBA_SAMPLERS)}, each run in every variant; the renderers interleaved, one run of each "
             "in turn; its ldsampler is left out as biased here, orthogonal as unable to take 16, 64 or 256 spp: "
             "see the script's docstring and --all-samplers.", "",
             "| scene | comparison | variant | " + " | ".join(f"{spp} spp" for spp in spps) + " |",
             "|---|---|---|" + "---:|" * len(spps)]
    def best(r, spp, variant):  # the most efficient sampler each
        return ("pathtracer " + most_efficient(r, "pathtracer", OURS_SAMPLERS, spp),
                most_efficient(r, f"mitsuba {variant}", MITSUBA_SAMPLERS, spp))
    kinds = (("most efficient each", best),
             ("lowest error each", lambda r, spp, v: (f"pathtracer {r['best_ours'][spp]}", r["best_mitsuba"][spp])),
             ("independent / independent", lambda r, spp, v: ("pathtracer independent", "independent")),
             ("defaults (sobol / independent)", lambda r, spp, v: ("pathtracer sobol", "independent")))
    for label, pick in kinds:
        for scene_name, r in results.items():
            eff = {(row["renderer"], row["spp"]): row["efficiency"] for row in r["rows"]}
            for variant in variants:
                cells = []
                for spp in spps:
                    ours_name, sampler = pick(r, spp, variant)
                    ratio = eff[ours_name, spp] / eff[f"mitsuba {variant} {sampler}", spp]
                    named = label.endswith(" each")
                    cells.append(f"{ratio:.2f}x" + (f" ({ours_name.split()[1]} / {sampler})" if named else ""))
                lines.append(f"| {scene_name} | {label} | {variant} | " + " | ".join(cells) + " |")
    lines += ["", "The ceiling within embreex: the most-efficient-each ratio if this project's time were its Embree calls "
              "alone (rtcIntersect1 / rtcOccluded1 per ray, the only calls embreex has), everything else free: "
              "1 / (relMSE x Embree seconds of the wall time) this project / Mitsuba's efficiency. A target above "
              "it cannot be met by less work outside Embree.", "",
              "| scene | variant | " + " | ".join(f"{spp} spp" for spp in spps) + " | Embree share of our time |",
              "|---|---|" + "---:|" * (len(spps) + 1)]
    for scene_name, r in results.items():
        by = {(row["renderer"], row["spp"]): row for row in r["rows"]}
        ours = {spp: by[best(r, spp, fast)[0], spp] for spp in spps}
        share = ", ".join(f"{ours[spp]['embree_seconds'] / ours[spp]['seconds']:.0%}" for spp in spps)
        for variant in variants:
            theirs = {spp: by[f"mitsuba {variant} " + best(r, spp, variant)[1], spp] for spp in spps}
            cells = [f"{ours[spp]['embree_efficiency'] / theirs[spp]['efficiency']:.2f}x" for spp in spps]
            lines.append(f"| {scene_name} | {variant} | " + " | ".join(cells) + f" | {share} |")
    for scene_name, r in results.items():
        smallest = min(row["relmse"] for row in r["rows"])
        view = r.get("view")  # results.json files of before --scenes lack it: the Cornell camera
        camera = (f"Camera: from {tuple(view['look_from'])} at {tuple(view['look_at'])}, vertical fov "
                  f"{view['fov']:.4g} degrees." if view else "Camera: the original Cornell one.")
        lines += ["", f"## {scene_name}", "",
                  "Materials -> Mitsuba: " + ", ".join(f"{k} -> {v}" for k, v in r["materials"].items()) + ".", "",
                  camera, "",
                  f"Agreement (max |block mean difference| / sigma over 16x16 blocks, {check_spp} spp, against this "
                  f"project's sobol; sigma^2 its block variance from {ref_spp[0]} spp plus the other's, the larger of "
                  "that and the one from its runs' per-pixel variance): " +
                  ", ".join(f"{k} {v:.2f}" + (" (information only)" if k.split()[-1] in info_samplers else "")
                            for k, v in r["agreement"].items()) +
                  (" — agree" if r["agree"] else " — DISAGREE"), "",
                  f"Reference noise (its expected relMSE, included in each relMSE below): "
                  f"{r['reference_noise_relmse']:.3g}, {100 * r['reference_noise_relmse'] / smallest:.1f}% of the "
                  "smallest relMSE measured.", "",
                  "| renderer | spp | seconds | samples/s | relMSE | efficiency 1/(relMSE s) | Embree seconds |",
                  "|---|---:|---:|---:|---:|---:|---:|"]
        for row in r["rows"]:
            spp = str(row["spp"]) if row["actual_spp"] == row["spp"] else f"{row['actual_spp']} (asked {row['spp']})"
            lines.append(f"| {row['renderer']} | {spp} | {row['seconds']:.3f} | {row['samples_per_second']:,.0f} | "
                         f"{row['relmse']:.4g} | {row['efficiency']:.4g} | " +
                         (f"{row['embree_seconds']:.3f} |" if "embree_seconds" in row else " |"))
        eff = {(row["renderer"], row["spp"]): row["efficiency"] for row in r["rows"]}
        if info_samplers:
            info = []
            for s in info_samplers:
                rel = [eff[f"mitsuba {fast} {s}", spp] / eff[f"mitsuba {fast} " + r["best_mitsuba"][spp], spp]
                       for spp in spps]
                info.append(f"{s} " + ", ".join(f"{x:.2f}x" for x in rel))
            lines += ["", f"Information only, Mitsuba {fast} (orthogonal at its rounded sample counts): efficiency "
                      f"relative to the chosen best sampler at {', '.join(map(str, spps))} spp: " + "; ".join(info) + "."]
        lines += ["",
                  "Whole process, 64x64 x 4 spp (start-up, load, BVH, render): " +
                  ", ".join(f"{k} {v:.2f} s" for k, v in r["process_seconds"].items())]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
