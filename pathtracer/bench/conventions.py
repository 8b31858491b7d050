"""The pdf-convention benchmark: sampling kernels and whole renders under the three conventions.

    python benchmarks/pdf_conventions.py --out DIR      (or: pathtracer bench conventions --out DIR)

writes DIR/report.md, DIR/results.json and DIR/*.png (matplotlib, the ``bench`` extra).

Kernels: every lobe samples 10^6 directions and weights per convention (median time of repeated
runs); the float32 weights are compared with the float64 references of references.py, computed
from the closed forms independently of the lobes in materials/: exact-match rate, relative error in float32 ulps,
NaN, Inf and negative counts; once with uniform random numbers, once with hard cases.
Renders: per scene and convention, relative MSE against a cached high-spp reference versus wall
time, over a range of spp; an equal-time table; fireflies and non-finite pixels.
"""
from __future__ import annotations

import json
import os
import platform
import statistics
import time

import numpy as np

from pathtracer import __version__
from pathtracer.core.measures import (
    Convention,
    flagged_light_density,
    light_density,
    power_heuristic,
)
from pathtracer.core.vector import LUMINANCE
from pathtracer.io.loader import load_scene
from pathtracer.materials.base import sample_in
from pathtracer.materials.registry import KIND_GLTF
from pathtracer.render import render
from pathtracer.scene.camera import look_at

from .metrics import relmse  # re-exported: benchmarks/guiding.py imports it from here
from .references import LOBES, lane_params, reference_weight
from .scenes import BUNDLED, bundled_scene, make_scene, quad

CONVENTIONS = [Convention.PROJECTED, Convention.SOLID_ANGLE, Convention.RECIPROCAL]
RENDER_CONVENTIONS = CONVENTIONS + [Convention.FLAGGED]

# ------------------------------------------------------------------------------ kernels


def _inputs(kind: str, m: int, rng, dtype):
    """(wo (3, m), u (3, m)): 'uniform' random, or 'hard' cases: u at 0 and 1 - 2^-24, outgoing
    directions within 1e-4 of the horizon and at 89.9 / 89.99 degrees."""
    if kind == "uniform":
        theta = np.arccos(rng.random(m))  # wo uniform in cos theta
        u = rng.random((3, m))
    else:
        edge = np.array([0.0, 2.0 ** -24, 0.5, 1.0 - 2.0 ** -24])
        u = rng.random((3, m))
        pick = rng.integers(0, 4, size=(2, m))
        hard_u = rng.random(m) < 0.5
        u[:2, hard_u] = edge[pick[:, hard_u]]
        z = np.where(rng.random(m) < 0.5, 10.0 ** rng.uniform(-8, -4, m),
                     np.cos(np.radians(np.where(rng.random(m) < 0.5, 89.9, 89.99))))
        theta = np.arccos(z)
    phi = rng.random(m) * 2 * np.pi
    wo = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=0)
    return wo.astype(dtype), np.minimum(u, 1 - 2.0 ** -24).astype(dtype)


def _ulps(value: np.ndarray, reference: np.ndarray) -> np.ndarray:
    ref32 = reference.astype(np.float32)
    spacing = np.spacing(np.abs(ref32)).astype(np.float64)
    spacing[spacing == 0] = np.spacing(np.float32(0))
    return np.abs(value.astype(np.float64) - reference) / spacing


def kernel_benchmark(n: int = 1_000_000, repeats: int = 5, seed: int = 0) -> list:
    rows = []
    for name, lobe, values in LOBES:
        for case in ("uniform", "hard"):
            rng = np.random.default_rng(seed)
            wo, u = _inputs(case, n, rng, np.float32)
            entering = np.ones(n, bool)
            P = lane_params(lobe, values, n, np.float32)
            if name == "lambertian":  # every float32 albedo in [0, 1), not one lucky value
                P.albedo = rng.random((3, n), dtype=np.float32)
            for conv in CONVENTIONS:
                times = []
                for _ in range(repeats if case == "uniform" else 1):
                    start = time.perf_counter()
                    wi, weight, density, delta = sample_in(lobe, P, wo, u, conv, entering)
                    times.append(time.perf_counter() - start)
                reference = reference_weight(name, values, wo, wi, entering, P)
                kept = reference.max(axis=0) > 0
                ulps = _ulps(weight[:, kept], reference[:, kept])
                row = {"lobe": name, "inputs": case, "convention": conv.value,
                       "seconds_per_million": statistics.median(times) * 1e6 / n if case == "uniform" else None,
                       "exact_rate": float(np.mean(weight[:, kept] == reference[:, kept].astype(np.float32))) if kept.any() else None,
                       "max_ulps": float(ulps.max()) if kept.any() else None,
                       "mean_ulps": float(ulps.mean()) if kept.any() else None,
                       "nan": int(np.isnan(weight).sum()), "inf": int(np.isinf(weight).sum()),
                       "negative": int((weight < 0).sum())}
                if case == "uniform":
                    P64 = P.map(lambda v: v.astype(np.float64))
                    wo64, u64 = wo.astype(np.float64), u.astype(np.float64)
                    t64 = []
                    for _ in range(repeats):
                        start = time.perf_counter()
                        sample_in(lobe, P64, wo64, u64, conv, entering)
                        t64.append(time.perf_counter() - start)
                    row["seconds_per_million_f64_inputs"] = statistics.median(t64) * 1e6 / n
                rows.append(row)
    return rows


def mis_benchmark(n: int = 1_000_000, repeats: int = 7, seed: int = 0) -> list:
    """Cost of what MIS needs per lane, in each convention: the light's density converted from per
    area to the BSDF's measure, and the power-heuristic weight. FLAGGED is timed with all lanes in
    one measure and with a 50/50 mix (its per-lane select and both conversions)."""
    rng = np.random.default_rng(seed)
    pdf_a = rng.random(n, dtype=np.float32) + np.float32(0.1)
    d2 = rng.random(n, dtype=np.float32) * 10 + np.float32(0.1)
    cx, cy = rng.random(n, dtype=np.float32), rng.random(n, dtype=np.float32)
    p_bsdf = rng.random(n, dtype=np.float32)
    cases = [(conv.value, lambda conv=conv: power_heuristic(light_density(pdf_a, d2, cx, cy, conv), p_bsdf, conv))
             for conv in CONVENTIONS]
    for label, fraction in (("flagged (all p_proj)", 0.0), ("flagged (half p_sa)", 0.5)):
        lane_sa = rng.random(n) < fraction
        cases.append((label, lambda lane_sa=lane_sa: power_heuristic(
            flagged_light_density(pdf_a, d2, cx, cy, lane_sa), p_bsdf, Convention.PROJECTED)))
    rows = []
    for label, fn in cases:
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        rows.append({"case": label, "seconds_per_million": statistics.median(times) * 1e6 / n})
    return rows


# ------------------------------------------------------------------------------ renders


def _scenes():
    """name -> (scene, camera) for the whole-render comparison."""
    cornell = load_scene(bundled_scene("cornell-box.obj"))
    scenes = {"cornell": (cornell, None)}

    floor = (quad((-100, 0, -100), (-100, 0, 100), (100, 0, 100), (100, 0, -100)), {"albedo": (0.7, 0.7, 0.7)})
    # grazing: a camera 0.05 above a huge plane looking 89 degrees from the normal, lit by a light
    # whose direction is 89 degrees from the normal too
    light = quad((-2, 0.9, -60), (-2, 0.0, -60), (2, 0.0, -60), (2, 0.9, -60))
    scenes["grazing"] = (make_scene([floor, (light, {"albedo": (0, 0, 0), "emission": (50, 50, 50)})], source="grazing"),
                         look_at((0, 0.05, 2), (0, 0.05 - np.tan(np.radians(1)) * 2, 0), (0, 1, 0), 30))
    # tiny and close: a 1e-3 x 1e-3 light 1e-3 above the plane, same power as a 1 x 1 light
    s, h = 1e-3, 1e-3
    tiny = quad((-s / 2, h, -s / 2), (s / 2, h, -s / 2), (s / 2, h, s / 2), (-s / 2, h, s / 2))
    scenes["tiny-light"] = (make_scene([floor, (tiny, {"albedo": (0, 0, 0), "emission": (1e6 * 0.5,) * 3})],
                                       source="tiny-light"),
                            look_at((0, 0.02, 0.02), (0, 0, 0), (0, 1, 0), 60))
    # large and close: a 2 x 2 light facing down 0.25 above the plane, seen past its edge, where the
    # geometry term cos cos / d^2 of a point uniform on the light varies most over the light
    w, h = 1.0, 0.25
    panel = quad((-w, h, -w), (w, h, -w), (w, h, w), (-w, h, w))
    scenes["large-light"] = (make_scene([floor, (panel, {"albedo": (0, 0, 0), "emission": (2, 2, 2)})],
                                        source="large-light"),
                             look_at((0, 0.6, 3.0), (0, 0, 0.6), (0, 1, 0), 50))
    glossy = load_scene(bundled_scene("cornell-box.gltf"))
    m = glossy.materials
    emitting = np.any(m.emission > 0, axis=1)
    m.kind[~emitting] = KIND_GLTF
    m.metallic[~emitting] = 1.0
    m.roughness[~emitting] = 0.3
    scenes["glossy"] = (glossy, None)
    return scenes


def _code_digest() -> str:
    """12 hex digits of the SHA-1 of the renderer's sources (pathtracer/**/*.py, by their paths
    in the package), so that a cached reference is only reused by the code that rendered it."""
    import hashlib

    import pathtracer
    folder = os.path.dirname(pathtracer.__file__)
    digest = hashlib.sha1()
    names = sorted(os.path.relpath(os.path.join(d, n), folder) for d, _, files in os.walk(folder)
                   for n in files if n.endswith(".py"))
    for name in names:
        with open(os.path.join(folder, name), "rb") as handle:
            digest.update(name.encode() + b"\0" + handle.read())
    return digest.hexdigest()[:12]


def render_benchmark(out: str, size: int = 64, spps=(1, 2, 4, 8, 16, 32, 64), reference_spp: int = 4096,
                     repeats: int = 3, threads=None) -> dict:
    results = {}
    for name, (scene, camera) in _scenes().items():
        cache = os.path.join(out, f"reference-{name}-{size}-{reference_spp}-{_code_digest()}.npy")
        if os.path.exists(cache):
            reference = np.load(cache)
        else:
            reference = render(scene, size, size, spp=reference_spp, seed=12345, camera=camera,
                               threads=threads).image.astype(np.float64)
            np.save(cache, reference)
        ref_lum = reference @ LUMINANCE
        rows = []
        for conv in RENDER_CONVENTIONS:
            for spp in spps:
                runs = [render(scene, size, size, spp=spp, seed=rep + 1, camera=camera, pdf_convention=conv,
                               threads=threads) for rep in range(repeats)]
                lum = [r.image.astype(np.float64) @ LUMINANCE for r in runs]
                rows.append({
                    "convention": conv.value, "spp": spp,
                    "seconds": statistics.median(r.seconds for r in runs),
                    "relmse": statistics.median(relmse(r.image, reference) for r in runs),
                    "fireflies": int(np.median([np.sum(l > 10 * ref_lum + 0.1) for l in lum])),
                    "non_finite": int(sum(np.sum(~np.isfinite(r.image)) for r in runs)),
                    "negative": int(sum(np.sum(r.image < 0) for r in runs)),
                })
        results[name] = rows
    return results


def equal_time(rows: list) -> dict:
    """relMSE of each convention interpolated (log-log) at the time the projected convention took
    at its largest spp."""
    target = max(r["seconds"] for r in rows if r["convention"] == "projected")
    out = {}
    for conv in RENDER_CONVENTIONS:
        pts = sorted((r["seconds"], r["relmse"]) for r in rows if r["convention"] == conv.value)
        t = np.log([p[0] for p in pts])
        e = np.log([max(p[1], 1e-300) for p in pts])
        out[conv.value] = float(np.exp(np.interp(np.log(target), t, e)))
    return {"seconds": target, "relmse": out}


# ------------------------------------------------------------------------------ report


def _plot(results: dict, path: str) -> bool:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import matplotlib.ticker
    except ImportError:
        return False
    names = list(results)
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.6))
    for ax, name in zip(np.atleast_1d(axes), names):
        for conv, style in zip(RENDER_CONVENTIONS, ("-o", "--s", ":^", "-.d")):
            pts = sorted((r["seconds"], r["relmse"]) for r in results[name] if r["convention"] == conv.value)
            ax.loglog([p[0] for p in pts], [p[1] for p in pts], style, label=conv.value, markersize=4)
        ax.set_title(name)
        ax.set_xlabel("wall time (s)")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.grid(True, which="both", alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("relative MSE")
    np.atleast_1d(axes)[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def _fmt(v, spec):
    return "—" if v is None else format(v, spec)


def write_report(out: str, kernels: list, renders: dict, meta: dict, mis: list | None = None) -> str:
    lines = ["# pdf-convention benchmark", "",
             f"Machine: {meta['machine']}; {meta['date']}; pathtracer {meta['version']}.", "",
             "## Sampling kernels (10^6 samples, float32)", "",
             "Seconds per 10^6 samples (direction + weight + density), median of repeated runs, float32",
             "inputs and float64 inputs (lobes keep float32 constants, so the latter is mixed precision).",
             "Errors: the float32 weight against the float64 closed form (references.py): exact = equal",
             "to the reference rounded to float32; ulps of the float32 reference; hard inputs: u at 0 and",
             "1 - 2^-24, wo within 1e-4 of the horizon or at 89.9 and 89.99 degrees. The Lambertian lobe",
             "uses a random albedo per sample.", "",
             "| lobe | convention | s / 10^6 (f32) | s / 10^6 (f64 inputs) | exact | max ulps | mean ulps | hard: exact | hard: max ulps | hard: NaN/Inf/neg |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    by = {(r["lobe"], r["inputs"], r["convention"]): r for r in kernels}
    for name, _, _ in LOBES:
        for conv in CONVENTIONS:
            u, h = by[(name, "uniform", conv.value)], by[(name, "hard", conv.value)]
            lines.append(f"| {name} | {conv.value} | {_fmt(u['seconds_per_million'], '.4f')} | "
                         f"{_fmt(u.get('seconds_per_million_f64_inputs'), '.4f')} | {_fmt(u['exact_rate'], '.4f')} | "
                         f"{_fmt(u['max_ulps'], '.3g')} | {_fmt(u['mean_ulps'], '.3g')} | {_fmt(h['exact_rate'], '.4f')} | "
                         f"{_fmt(h['max_ulps'], '.3g')} | {h['nan']}/{h['inf']}/{h['negative']} |")
    if mis:
        lines += ["", "## What MIS costs per convention", "",
                  "Light density (per area -> the BSDF's measure) and power-heuristic weight for 10^6 lanes,",
                  "median of repeated runs. `flagged` lobes report their natural measure; MIS converts per lane.", "",
                  "| case | s / 10^6 lanes |", "|---|---:|"]
        lines += [f"| {r['case']} | {r['seconds_per_million']:.4f} |" for r in mis]
    lines += ["", "## Whole renders", "",
              "relMSE = mean((I - R)^2 / (R^2 + 0.01)) against a high-spp reference; median of runs.", ""]
    for name, rows in renders.items():
        eq = equal_time(rows)
        lines += [f"### {name}", "", f"Equal time ({eq['seconds']:.2f} s): " +
                  ", ".join(f"{k} {v:.4g}" for k, v in eq["relmse"].items()), "",
                  "| convention | spp | seconds | relMSE | fireflies | non-finite | negative |",
                  "|---|---:|---:|---:|---:|---:|---:|"]
        for r in rows:
            lines.append(f"| {r['convention']} | {r['spp']} | {r['seconds']:.3f} | {r['relmse']:.4g} | "
                         f"{r['fireflies']} | {r['non_finite']} | {r['negative']} |")
        lines.append("")
    if meta.get("plot"):
        lines += ["![error against time](error_vs_time.png)", ""]
    text = "\n".join(lines) + "\n"
    with open(os.path.join(out, "report.md"), "w") as handle:
        handle.write(text)
    return text


def run(out: str, quick: bool = False, threads=None) -> str:
    """Run the whole benchmark (quick: small sizes, a smoke test), write OUT/report.md,
    OUT/results.json and (with matplotlib) OUT/error_vs_time.png; return the report's text."""
    bundled_scene(BUNDLED[0])  # a broken install fails here, not after the kernel benchmark
    os.makedirs(out, exist_ok=True)
    n = 100_000 if quick else 1_000_000
    kernels = kernel_benchmark(n=n, repeats=2 if quick else 5)
    mis = mis_benchmark(n=n, repeats=3 if quick else 7)
    renders = render_benchmark(out, size=24 if quick else 64, spps=(1, 2, 4) if quick else (1, 2, 4, 8, 16, 32, 64),
                               reference_spp=256 if quick else 4096, repeats=1 if quick else 3, threads=threads)
    meta = {"machine": f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, "
                       f"numpy {np.__version__}",
            "date": time.strftime("%Y-%m-%d %H:%M"), "version": __version__, "quick": quick}
    meta["plot"] = _plot(renders, os.path.join(out, "error_vs_time.png"))
    with open(os.path.join(out, "results.json"), "w") as handle:
        json.dump({"meta": meta, "kernels": kernels, "mis": mis, "renders": renders,
                   "equal_time": {k: equal_time(v) for k, v in renders.items()}}, handle, indent=1)
    return write_report(out, kernels, renders, meta, mis)
