"""Stratification (issue 11): the Sobol sampler's cost and quality, and image error against the
number of stratified bounces.

    python benchmarks/stratification.py timing  [--lanes 32768] [--reps 400]
    python benchmarks/stratification.py quality [--pixels 16384] [--ideal]
    python benchmarks/stratification.py render  [--size 64] [--seeds 8] [--ref-spp 4096] [--ref-seeds 8]
                                                [--scenes box,spheres,emissive] [--spp 16,64] [--configs ...]
                                                [--cache DIR] [--json FILE]

timing: microseconds per pair(d) and triple(d) of pathtracer.sampler.SobolSampler for `--lanes`
lanes (16 samples per pixel), all lanes and a sorted random half (as after path compaction), against
the sampler this one replaced (OldSobolSampler below: a copy, same values); medians of `--reps`
interleaved runs in random order, since the machine may be shared.

quality: RMS error over `--pixels` pixels of per-pixel means of test integrands at N = 16, 64, 256
samples: 2-D ones over pair 1 (smooth exp(-3xy), a disk indicator, a Gaussian bump), one across
pairs 1 and 2 (exp(-3xy) of their first numbers: the padding), 3-D ones over a bounce's three
numbers (exp(-(xy + yz + zx)), and a "lobe choice": z < 0.3 picks the disk, else the bump). The
samplers: independent, the old sampler, the new one (its third number from the generator as the
integrator does today, or triple()) and, with --ideal, the new structure with an exact nested
uniform scramble (one strong hash per digit): what a hash-based Owen scramble should reach.

render: relMSE against a reference (independent sampler, `--ref-seeds` x `--ref-spp` spp) at 16 and
64 spp, mean over `--seeds` seeds with its standard error, its ratio to the default renderer's ("pair"
at LD_BOUNCES = 1; same seeds, so a paired standard error), and seconds per render (median, 1 thread;
the configurations interleaved seed by seed, so that a shared machine's load falls on all alike), as
pathtracer.integrator.path.LD_BOUNCES (the bounces whose light sample and BSDF direction come from the
sampler) goes 0, 1, 2, 3, all; "triple" also takes each bounce's third number (light source /
lobe choice) from SobolSampler.triple, as PathIntegrator._uniforms does (the default since this
benchmark chose it); "pair" replaces _uniforms by pair_uniforms, the third number from the generator. Scenes: "box", the Lambertian Cornell box (original camera);
"spheres", the Cornell box with a mirror and a glass sphere (default camera); "emissive", the textured
glTF EmissiveStrengthTest from ../shared/scenes (a textured glTF PBR backdrop, roughness 0.5, lit by
five emissive cubes; background 0.05 as in docs/make_gallery.sh); and, not by default, "lamp",
LightsPunctualLamp (textures, point lights, transmission), whose error is dominated by the rare
paths through its glass shade (relMSE varies more between seeds than between samplers).
64x64, max depth 8. Renders run in this process (threads), so the patched module attributes apply.
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import statistics
import sys
import time

import numpy as np

import pathtracer
from pathtracer.scene.camera import look_at
from pathtracer.core.sobol import SOBOL2, SobolSampler, hash_u32, reverse_bits, sobol1_reversed, sobol_values

integrator_module = importlib.import_module("pathtracer.integrator.path")
render_module = importlib.import_module("pathtracer.render.workers")  # where batch jobs make their SobolSampler
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHARED = os.path.join(os.path.dirname(ROOT), "shared", "scenes")
U32 = np.uint32


# --- the sampler this one replaced (pathtracer/sampler.py before issue 11; its helpers reverse_bits,
# hash_u32 and sobol1_reversed are unchanged and imported): the same values ---------------------------

def _old_laine_karras(x, seed):
    x = x + seed
    x ^= x * U32(0x6C50B47C)
    x ^= x * U32(0xB82F1E52)
    x ^= x * U32(0xC7AFE638)
    x ^= x * U32(0x8D22F6E6)
    return x


def _old_sobol_pair(index, seed_shuffle, seed0, seed1):
    k = reverse_bits(_old_laine_karras(reverse_bits(index), seed_shuffle))
    x0 = reverse_bits(_old_laine_karras(k, seed0))
    x1 = reverse_bits(_old_laine_karras(sobol1_reversed(k), seed1))
    inv = np.float32(2.0 ** -24)
    return (x0 >> U32(8)).astype(np.float32) * inv, (x1 >> U32(8)).astype(np.float32) * inv


class OldSobolSampler:
    """Shuffled Owen-scrambled Sobol pairs, 32-bit, Burley's LK hash, 4 bit reversals per pair."""

    def __init__(self, pixel, sample_index, seed, replicates=1):
        base = hash_u32(np.array([seed & 0xFFFFFFFF], dtype=U32))[0]
        sample_index = np.asarray(sample_index, dtype=np.int64)
        self.pixel_hash = hash_u32(np.asarray(pixel, dtype=np.int64).astype(U32) ^ base)
        if replicates > 1:
            self.pixel_hash = hash_u32(self.pixel_hash ^ hash_u32((sample_index % replicates).astype(U32) + U32(1)))
            sample_index = sample_index // replicates
        self.index = sample_index.astype(U32)

    def pair(self, d, lanes=None):
        ph = self.pixel_hash if lanes is None else self.pixel_hash[lanes]
        index = self.index if lanes is None else self.index[lanes]
        key = U32((3 * d + 1) * 0x9E3779B9 & 0xFFFFFFFF)
        s = hash_u32(ph ^ key)
        return _old_sobol_pair(index, s, s * U32(0x68E31DA5), s * U32(0xB5297A4D))


# --- references for the quality check --------------------------------------------------------

def _owen_exact(reversed_value, seed, digits):
    """Nested uniform scramble of bit-reversed uint32 values: digit p flipped by a strong hash of
    (seed, p, the p digits before it)."""
    out = reversed_value.copy()
    for p in range(digits):
        prefix = reversed_value & U32((1 << p) - 1)
        h = hash_u32(hash_u32(prefix ^ seed ^ U32((p * 0x9E3779B9 + 0x632BE5AB) & 0xFFFFFFFF)) + seed)
        out ^= (h >> U32(31)) << U32(p)
    return out


class IdealOwenSampler:
    """The new sampler's construction (shuffled index, Sobol dimensions 0-2) with exact nested
    uniform scrambles of 24 digits (the shuffle of 16): slow, a yardstick."""

    def __init__(self, pixel, sample_index, seed, replicates=1):
        self.pixel_hash = hash_u32(np.asarray(pixel, dtype=np.int64).astype(U32) ^ U32(seed * 0x2545F491 & 0xFFFFFFFF))
        self.index = np.asarray(sample_index, dtype=U32)

    def triple(self, d, lanes=None):
        keys = [((3 * d + 1) * 0x9E3779B9 + 0x1000193 * j) & 0xFFFFFFFF for j in range(4)]
        seeds = [hash_u32(self.pixel_hash ^ U32(key)) for key in keys]
        k = reverse_bits(_owen_exact(reverse_bits(self.index) >> U32(16), seeds[0], 16)) >> U32(16)  # 16-bit index
        rev = [k, sobol1_reversed(k), reverse_bits(sobol_values(k, SOBOL2))]
        return tuple((reverse_bits(_owen_exact(r, s, 24)) >> U32(8)).astype(np.float32) * np.float32(2.0 ** -24)
                     for r, s in zip(rev, seeds[1:]))

    def pair(self, d, lanes=None):
        return self.triple(d)[:2]


class IndependentSampler:
    def __init__(self, pixel, sample_index, seed, replicates=1):
        self.rng, self.n = np.random.default_rng([seed, 99]), len(pixel)

    def pair(self, d, lanes=None):
        return tuple(self.rng.random((2, self.n), dtype=np.float32))

    def triple(self, d, lanes=None):
        return tuple(self.rng.random((3, self.n), dtype=np.float32))


# --- timing ------------------------------------------------------------------------------------

def interleaved_medians(fns: dict, reps: int) -> dict:
    """Median microseconds of each function over reps rounds, the functions in random order each round."""
    times = {k: [] for k in fns}
    order = np.random.default_rng(0)
    for _ in range(reps):
        for k in order.permutation(list(fns)):
            t0 = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t0)
    return {k: 1e6 * statistics.median(v) for k, v in times.items()}


def timing(args) -> None:
    n = args.lanes
    pixel, index = np.arange(n) // 16, np.arange(n) % 16
    new, old = SobolSampler(pixel, index, 5), OldSobolSampler(pixel, index, 5)
    half = np.sort(np.random.default_rng(1).choice(n, n // 2, replace=False))
    rng = np.random.default_rng(2)
    fns = {"old pair": lambda: old.pair(1), "new pair": lambda: new.pair(1), "new triple": lambda: new.triple(1),
           "old pair + generator row": lambda: (old.pair(1), rng.random(n, dtype=np.float32)),
           "generator (3, m)": lambda: rng.random((3, n), dtype=np.float32),
           "old pair, half": lambda: old.pair(1, half), "new pair, half": lambda: new.pair(1, half),
           "new triple, half": lambda: new.triple(1, half)}
    t = interleaved_medians(fns, args.reps)
    print(f"# microseconds per call, {n} lanes (half: {len(half)} of them), median of {args.reps} interleaved runs")
    print("| call | us |\n|---|---:|")
    for k, v in t.items():
        print(f"| {k} | {v:.0f} |")
    print(f"old/new pair: {t['old pair'] / t['new pair']:.2f}x; (old pair + generator row)/new triple: "
          f"{t['old pair + generator row'] / t['new triple']:.2f}x")


# --- quality -----------------------------------------------------------------------------------

def _gauss_1d(mu, s):
    return s * math.sqrt(math.pi / 2) * (math.erf((1 - mu) / (s * math.sqrt(2))) + math.erf(mu / (s * math.sqrt(2))))


def _quadrature(f, dims, n=64):
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = (x + 1) / 2, w / 2
    grid = np.meshgrid(*[x] * dims, indexing="ij")
    weight = np.prod(np.meshgrid(*[w] * dims, indexing="ij"), axis=0)
    return float(np.sum(weight * f(*grid)))


def _disk(x, y):
    return ((x - 0.5) ** 2 + (y - 0.5) ** 2 < 0.16).astype(np.float64)


def _bump(x, y):
    return np.exp(-((x - 0.3) ** 2 + (y - 0.6) ** 2) / (2 * 0.15 ** 2))


def _exp3(x, y):
    return np.exp(-3 * x * y)


DISK, BUMP, EXP3 = math.pi * 0.16, _gauss_1d(0.3, 0.15) * _gauss_1d(0.6, 0.15), _quadrature(_exp3, 2, 400)
# name -> (points it reads: "pair" (x, y of pair 1), "cross" (first numbers of pairs 1 and 2), "triple"), f, exact
INTEGRANDS = {
    "exp(-3xy)": ("pair", _exp3, EXP3),
    "disk r=0.4": ("pair", _disk, DISK),
    "gaussian bump": ("pair", _bump, BUMP),
    "exp(-3xy), pairs 1 x 2": ("cross", _exp3, EXP3),
    "exp(-(xy+yz+zx))": ("triple", lambda x, y, z: np.exp(-(x * y + y * z + z * x)),
                         _quadrature(lambda x, y, z: np.exp(-(x * y + y * z + z * x)), 3, 80)),
    "lobe choice z<0.3": ("triple", lambda x, y, z: np.where(z < 0.3, _disk(x, y), _bump(x, y)),
                          0.3 * DISK + 0.7 * BUMP),
}


def _points(sampler_class, N, pixels, seed, third: str):
    """{"pair", "cross", "triple"} -> float64 arrays of one sampler's points; third: where a
    bounce's third number comes from, "triple" (the sampler) or "generator"."""
    s = sampler_class(np.repeat(np.arange(pixels), N), np.tile(np.arange(N), pixels), seed)
    p1, p2 = s.pair(1), s.pair(2)
    rng = np.random.default_rng([seed, 7])
    z = s.triple(1)[2] if third == "triple" else rng.random(len(p1[0]), dtype=np.float32)
    f64 = [a.astype(np.float64) for a in (*p1, z, p2[0])]
    return {"pair": f64[:2], "cross": [f64[0], f64[3]], "triple": f64[:3]}


def _rmse(points, f, exact, N):
    err2 = (f(*points).reshape(-1, N).mean(axis=1) - exact) ** 2
    mse = err2.mean()
    return math.sqrt(mse), err2.std() / math.sqrt(len(err2)) / (2 * math.sqrt(mse))  # RMSE and its standard error


def quality(args) -> None:
    samplers = {"independent": (IndependentSampler, "generator"), "old": (OldSobolSampler, "generator"),
                "new": (SobolSampler, "generator"), "new triple": (SobolSampler, "triple")}
    if args.ideal:
        samplers["ideal Owen"] = (IdealOwenSampler, "triple")
    print(f"# RMS error of per-pixel means over {args.pixels} pixels (standard error in parentheses); "
          "3-D rows: 'old'/'new' take z from the generator, 'new triple' and 'ideal Owen' from the sampler")
    print("| integrand | N | " + " | ".join(samplers) + " | new/old | new triple/new |")
    print("|---|---:|" + "---:|" * (len(samplers) + 2))
    for N in (16, 64, 256):
        points = {name: _points(cls, N, args.pixels, 7, third) for name, (cls, third) in samplers.items()}
        for name, (kind, f, exact) in INTEGRANDS.items():
            r = {s: _rmse(points[s][kind], f, exact, N) for s in samplers}
            cells = " | ".join(f"{v:.3e} ({se / v:.1%})" for v, se in r.values())
            ratios = f"{r['new'][0] / r['old'][0]:.3f} | {r['new triple'][0] / r['new'][0]:.3f}"
            print(f"| {name} | {N} | {cells} | {ratios} |", flush=True)


# --- renders -------------------------------------------------------------------------------------

CORNELL_CAMERA = look_at((-278.0, 273.0, 800.0), (-278.0, 273.0, 0.0), (0.0, 1.0, 0.0),
                         2 * math.degrees(math.atan(12.5 / 35)))  # as benchmarks/throughput.py
SCENES = {
    "box": (os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj"), {"camera": CORNELL_CAMERA}),
    "spheres": (os.path.join(ROOT, "scenes", "cornell-spheres", "cornell-spheres.obj"), {}),
    "emissive": (os.path.join(SHARED, "EmissiveStrengthTest", "EmissiveStrengthTest.glb"),
                 {"background": (0.05, 0.05, 0.05)}),
    "lamp": (os.path.join(SHARED, "LightsPunctualLamp", "glTF", "LightsPunctualLamp.gltf"),
             {"background": (0.2, 0.2, 0.2)}),
}
ALL = 99  # LD_BOUNCES above any depth: every bounce


def pair_uniforms(rng, ld, pair: int, lane: np.ndarray, rows: tuple) -> np.ndarray:
    """PathIntegrator._uniforms as it was before the triple: rows a, b from SobolSampler.pair(pair,
    lane), the third row c from the generator (the "pair" configurations)."""
    m = len(lane)
    if ld is None:
        return rng.random((3, m), dtype=np.float32)
    (a, b), c = rows
    u = np.empty((3, m), dtype=np.float32)
    u[c] = rng.random(m, dtype=np.float32)
    u[a], u[b] = ld.pair(pair, lane)
    return u


class _Patched:
    """LD_BOUNCES, the integrator's _uniforms and the render's SobolSampler set for a block."""

    def __init__(self, ld_bounces, uniforms=None, sampler_class=None):
        self.values = {(integrator_module, "LD_BOUNCES"): ld_bounces,
                       (integrator_module.PathIntegrator, "_uniforms"): staticmethod(uniforms) if uniforms else None,
                       (render_module, "SobolSampler"): sampler_class}

    def __enter__(self):
        self.saved = {key: key[0].__dict__[key[1]] for key in self.values}
        for (obj, name), value in self.values.items():
            if value is not None:
                setattr(obj, name, value)

    def __exit__(self, *exc):
        for (obj, name), value in self.saved.items():
            setattr(obj, name, value)


def relmse(image, reference) -> float:
    return float(np.mean((image.astype(np.float64) - reference) ** 2 / (reference ** 2 + 1e-2)))


def reference(name, scene, options, args):
    """(mean image, its expected relMSE from its own noise): independent sampler, all cores."""
    cache = os.path.join(args.cache, f"{name}-{args.size}-{args.ref_spp}x{args.ref_seeds}.npz")
    if os.path.exists(cache):
        data = np.load(cache)
        return data["reference"], float(data["noise"])
    images = [pathtracer.render(scene, args.size, args.size, spp=args.ref_spp, seed=1000 + k, max_depth=8,
                                sampler="independent", threads=os.cpu_count(), **options).image.astype(np.float64)
              for k in range(args.ref_seeds)]
    mean = np.mean(images, axis=0)
    noise = float(np.mean(np.var(images, axis=0, ddof=1) / len(images) / (mean ** 2 + 1e-2)))
    os.makedirs(args.cache, exist_ok=True)
    np.savez(cache, reference=mean, noise=noise)
    return mean, noise


CONFIGS = "independent:0,old pair:1,pair:0,pair:1,pair:2,pair:3,pair:all,triple:1,triple:2,triple:3,triple:all"


def _configs(spec: str = CONFIGS):
    """(label, sampler, LD_BOUNCES, _uniforms replacement, render SobolSampler replacement) for
    each label:bounces of spec; "pair:1" (the default renderer) is always included."""
    kinds = {"independent": ("independent", None, None), "old pair": ("sobol", pair_uniforms, OldSobolSampler),
             "pair": ("sobol", pair_uniforms, None), "triple": ("sobol", None, None)}
    items = spec.split(",")
    for item in items if "pair:1" in items else ["pair:1"] + items:
        label, bounces = item.split(":")
        sampler, uniforms, sampler_class = kinds[label]
        yield label, sampler, ALL if bounces == "all" else int(bounces), uniforms, sampler_class


def _ratio(a, b):
    """mean(a) / mean(b) of paired per-seed values, with its standard error (delta method)."""
    ratio = statistics.mean(a) / statistics.mean(b)
    d = [x - ratio * y for x, y in zip(a, b)]
    return ratio, statistics.stdev(d) / math.sqrt(len(d)) / statistics.mean(b)


def _render_scene(name, args) -> list:
    """Every configuration at 16 and 64 spp for seeds 0 .. args.seeds - 1, the configurations
    interleaved within each seed (fair timings on a shared machine; paired errors)."""
    path, options = SCENES[name]
    scene = pathtracer.load_scene(path)
    ref, noise = reference(name, scene, options, args)
    print(f"| {name} | (reference noise: its expected relMSE {noise:.2e}) | | | | | | |", flush=True)
    configs, rows = list(_configs(args.configs)), []
    for spp in (int(x) for x in args.spp.split(",")):
        errors, seconds = {c: [] for c in range(len(configs))}, {c: [] for c in range(len(configs))}
        for seed in range(args.seeds):
            for c, (label, sampler, ld, uniforms, sampler_class) in enumerate(configs):
                with _Patched(ld, uniforms, sampler_class):
                    r = pathtracer.render(scene, args.size, args.size, spp=spp, seed=seed, max_depth=8,
                                          sampler=sampler, threads=1, **options)
                errors[c].append(relmse(r.image, ref))
                seconds[c].append(r.seconds)
        base = next(c for c, cfg in enumerate(configs) if cfg[0] == "pair" and cfg[2] == 1)
        for c, (label, _, ld, _, _) in enumerate(configs):
            ratio, ratio_se = _ratio(errors[c], errors[base])
            row = {"scene": name, "sampler": label, "ld_bounces": "all" if ld == ALL else ld, "spp": spp,
                   "relmse": statistics.mean(errors[c]), "se": statistics.stdev(errors[c]) / math.sqrt(args.seeds),
                   "vs_pair_ld1": ratio, "vs_pair_ld1_se": ratio_se, "seconds": statistics.median(seconds[c]),
                   "errors": errors[c], "reference_noise": noise}
            rows.append(row)
            print(f"| {name} | {label} | {row['ld_bounces']} | {spp} | {row['relmse']:.4e} | {row['se']:.1e} | "
                  f"{ratio:.3f} +- {ratio_se:.3f} | {row['seconds']:.3f} |", flush=True)
    return rows


def render_table(args) -> None:
    print(f"# relMSE (mean over {args.seeds} seeds, standard error), its ratio to 'pair' at LD_BOUNCES = 1 (the "
          f"default; same seeds, paired standard error) and seconds per render (median, 1 thread, configurations "
          f"interleaved); {args.size}x{args.size}, max depth 8; reference: independent sampler "
          f"{args.ref_seeds} x {args.ref_spp} spp")
    print("| scene | sampler | LD bounces | spp | relMSE | s.e. | / pair LD 1 | seconds |\n"
          "|---|---|---:|---:|---:|---:|---:|---:|")
    rows = [row for name in args.scenes.split(",") for row in _render_scene(name, args)]
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    t = sub.add_parser("timing")
    t.add_argument("--lanes", type=int, default=32768)
    t.add_argument("--reps", type=int, default=400)
    q = sub.add_parser("quality")
    q.add_argument("--pixels", type=int, default=16384)
    q.add_argument("--ideal", action="store_true")
    r = sub.add_parser("render")
    r.add_argument("--size", type=int, default=64)
    r.add_argument("--seeds", type=int, default=8)
    r.add_argument("--ref-spp", type=int, default=4096)
    r.add_argument("--ref-seeds", type=int, default=8)
    r.add_argument("--scenes", default="box,spheres,emissive")
    r.add_argument("--cache", default=os.path.join(ROOT, "build", "stratification"))
    r.add_argument("--spp", default="16,64")
    r.add_argument("--configs", default=CONFIGS, help="comma-separated sampler:LD_BOUNCES, sampler one of "
                   "independent, old pair, pair, triple (default: %(default)s)")
    r.add_argument("--json")
    args = parser.parse_args()
    {"timing": timing, "quality": quality, "render": render_table}[args.command](args)


if __name__ == "__main__":
    sys.exit(main())
