"""How fast NumPy + embreex can go: a minimal path tracer for Lambertian scenes against the renderer.

    python benchmarks/floor.py [--scene PATH] [--size 256] [--spp 8] [--rounds 5]

The estimator is the renderer's for diffuse-only scenes with triangle emitters (next-event
estimation to an area-sampled emitter point + cosine-weighted BSDF sampling, power-heuristic MIS,
Russian roulette from depth 5 with q = min(max(beta), 0.95), max depth 8, pseudo-random numbers),
written with as few array passes a bounce as we could: one gather of a 20-row triangle table, no
kind dispatch, no textures, no shading normals, no convention or measure bookkeeping, no AOVs.
It is not a renderer (no film, filter or progressive passes, no generality): it answers "what
share of a bounce can Embree have when the NumPy side is as lean as it gets?", the question behind
issue 11's 60%-in-Embree target.

Both run in this process, 1 thread, interleaved round by round (the host's speed drifts); the
table gives medians of samples/s and of the Embree share (time inside embreex calls / total), and
the two images' means with their ratio (the same estimator gives the same mean within noise).
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import time

import numpy as np

import pathtracer
from pathtracer.integrator.accel import EPS_REL, Accelerator, RayOffsets
from pathtracer.scene.camera import RayGenerator, look_at
from pathtracer.core.vector import add_columns, dot, max3, orthonormal_basis
from pathtracer.core.warps import square_to_cosine_hemisphere
from pathtracer.materials.registry import KIND_DIFFUSE

F32 = np.float32
INV_PI = F32(1 / math.pi)
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCENE = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")
CAMERA = look_at((-278.0, 273.0, 800.0), (-278.0, 273.0, 0.0), (0.0, 1.0, 0.0), 2 * math.degrees(math.atan(12.5 / 35)))
BATCH = 1 << 15  # the renderer's batch size


class Minimal:
    """Tables for a diffuse-only scene: rows[0:3] v0, [3:6] e1, [6:9] e2, [9:12] unit normal,
    [12] offset error term, [13:16] albedo / pi, [16:19] Le, [19] emitter pdf_area (emitters
    picked by power, then uniform in area: 0 for the others); the emitters' own table and cdf."""

    def __init__(self, scene) -> None:
        used = scene.materials.kind[scene.material]
        if np.any(used != KIND_DIFFUSE) or scene.lights is not None or scene.shading_normal is not None \
                or any(slot is not None for slot in scene.materials.slots.values()):
            raise SystemExit("floor.py: only untextured, flat-shaded diffuse scenes with emitting triangles")
        self.acc = Accelerator(scene.corners())
        offsets = RayOffsets(scene)
        self.eps_abs = offsets.eps_abs
        albedo = scene.materials.albedo[scene.material]
        le = scene.materials.emission[scene.material]
        area = scene.area.astype(np.float64)
        power = le.sum(axis=1) * area
        light = np.flatnonzero(power > 0)
        if not len(light):
            raise SystemExit("floor.py: the scene has no emitting triangles")
        select = power[light] / power[light].sum()  # P(emitter k)
        pdf_area = np.zeros(len(area))
        pdf_area[light] = select / area[light]  # P(k) / area_k
        self.rows = np.ascontiguousarray(np.concatenate(
            [scene.v0.T, scene.e1.T, scene.e2.T, scene.normal.T, offsets.err[None], albedo.T * INV_PI, le.T,
             pdf_area[None]]).astype(F32))
        self.cdf = np.cumsum(select).astype(F32)
        self.cdf[-1] = 1.0
        self.light_geometry = np.ascontiguousarray(self.rows[:12, light])
        self.light_le, self.light_pdf_area = self.rows[16:19, light].copy(), self.rows[19, light].copy()

    def trace(self, o, d, rng) -> np.ndarray:
        """Radiance (3, n) float32 along the rays (o, d) (3, n)."""
        n = d.shape[1]
        result = np.zeros((3, n), F32)
        lane, beta = np.arange(n), np.ones((3, n), F32)
        pdf_sa = None  # solid-angle density of the BSDF sample that made the ray (None: camera ray)
        for depth in range(1, 9):
            t, prim, bu, bv = self.acc.intersect(o, d)
            hit = np.flatnonzero(prim >= 0)
            if len(hit) < len(lane):  # escaped: black background
                lane, beta, d, t, prim, bu, bv = (np.take(a, hit, axis=-1) for a in (lane, beta, d, t, prim, bu, bv))
                pdf_sa = None if pdf_sa is None else pdf_sa[hit]
                if not len(lane):
                    break
            tri = np.take(self.rows, prim.astype(np.intp), axis=1)
            cos_o = -dot(d, tri[9:12])
            self._emission(result, lane, beta, tri, cos_o, t, pdf_sa)
            if depth == 8:
                break
            p = tri[3:6] * bu  # v0 + u e1 + v e2
            p += tri[0:3]
            p += bv * tri[6:9]
            nrm = tri[9:12] * np.copysign(F32(1), cos_o)
            o = nrm * (tri[12] + EPS_REL * max3(np.abs(p)) + self.eps_abs)
            o += p
            self._nee(result, lane, beta, tri, o, nrm, rng)
            x, y, z = square_to_cosine_hemisphere(*rng.random((2, len(lane)), dtype=F32))
            tangent, bitangent = orthonormal_basis(nrm)
            d = tangent * x
            d += bitangent * y
            d += nrm * z
            beta *= tri[13:16]
            beta *= F32(math.pi)  # f / p_proj = (albedo / pi) / (1 / pi)
            pdf_sa = z * INV_PI
            bmax = max3(beta)
            if depth + 1 > 5:  # roulette past rr_depth = 5, as the renderer
                q = np.minimum(bmax, F32(0.95))
                live = rng.random(len(lane), dtype=F32) < q
                beta /= np.where(live, q, F32(1))
                bmax = np.where(live, bmax, F32(0))
            alive = np.flatnonzero(bmax > 0)
            if len(alive) < len(lane):
                lane, beta, d, o, pdf_sa = (np.take(a, alive, axis=-1) for a in (lane, beta, d, o, pdf_sa))
        return result

    @staticmethod
    def _emission(result, lane, beta, tri, cos_o, t, pdf_sa) -> None:
        """Le of front-face emitter hits, power-heuristic weighted against NEE (camera rays: weight 1)."""
        e = np.flatnonzero((tri[19] > 0) & (cos_o > 0))
        if not len(e):
            return
        le = np.take(tri[16:19], e, axis=1)
        le *= np.take(beta, e, axis=1)
        if pdf_sa is not None:
            light_sa = tri[19, e] * t[e] * t[e] / cos_o[e]  # p_area r^2 / cos_l
            bsdf2 = pdf_sa[e] * pdf_sa[e]
            le *= bsdf2 / (bsdf2 + light_sa * light_sa)
        add_columns(result, lane[e], le)

    def _nee(self, result, lane, beta, tri, o, nrm, rng) -> None:
        """One emitter point per lane and its shadow ray, power-heuristic weighted against the BSDF."""
        u = rng.random((3, len(lane)), dtype=F32)
        if len(self.cdf) <= 8:  # the number of cdf entries <= u: comparisons beat a binary search
            k = np.zeros(len(lane), dtype=np.intp)
            for c in self.cdf[:-1]:
                k += u[0] >= c
        else:
            k = np.searchsorted(self.cdf, u[0], side="right")
        L = np.take(self.light_geometry, k, axis=1)
        s = np.sqrt(u[1])
        q = L[3:6] * (s * (F32(1) - u[2]))  # uniform on the triangle
        q += L[0:3]
        q += L[6:9] * (s * u[2])
        w = q - o
        dist2 = dot(w, w)
        dist = np.sqrt(dist2)
        w /= dist
        cos_x, cos_l = dot(nrm, w), -dot(L[9:12], w)
        ok = np.flatnonzero((cos_x > 0) & (cos_l > 0))
        if not len(ok):
            return
        k, cos_x = k[ok], cos_x[ok]
        light_sa = np.take(self.light_pdf_area, k) * dist2[ok] / cos_l[ok]
        bsdf_sa = cos_x * INV_PI
        # f Le cos_x / p_sa x w_light = f Le cos_x p_sa / (p_sa^2 + p_bsdf^2)
        c = np.take(tri[13:16], ok, axis=1)
        c *= np.take(beta, ok, axis=1)
        c *= np.take(self.light_le, k, axis=1)
        c *= cos_x * light_sa / (light_sa * light_sa + bsdf_sa * bsdf_sa)
        blocked = self.acc.occluded(np.take(o, ok, axis=1), np.take(w, ok, axis=1), dist[ok] * F32(1 - 1e-4))
        free = np.flatnonzero(~blocked)
        add_columns(result, lane[ok[free]], np.take(c, free, axis=1))


def minimal_render(m: Minimal, gen: RayGenerator, size: int, spp: int, seed: int):
    """(image (3, size*size) float32 pixel means, seconds, Embree seconds) of one render, 1 thread."""
    rng = np.random.default_rng(seed)
    pixels = np.repeat(np.arange(size * size), spp)
    image = np.zeros((3, size * size), np.float64)
    before = m.acc.timer.thread_totals()[0]
    start = time.perf_counter()
    for i in range(0, len(pixels), BATCH):
        pix = pixels[i:i + BATCH]
        o, d = gen.generate(pix, *rng.random((2, len(pix)), dtype=F32))
        L = m.trace(np.ascontiguousarray(o, dtype=F32), d, rng)
        for c in range(3):
            image[c] += np.bincount(pix, L[c], minlength=size * size)
    seconds = time.perf_counter() - start
    return (image / spp).astype(F32), seconds, m.acc.timer.thread_totals()[0] - before


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default=SCENE)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    scene = pathtracer.load_scene(a.scene)
    camera = CAMERA if a.scene == SCENE else None
    m = Minimal(scene)
    gen = RayGenerator(camera or scene.cameras[0], a.size, a.size, scene.center)
    pathtracer.render(scene, 32, 32, spp=1, camera=camera, threads=1)  # warm-up
    minimal_render(m, gen, 32, 1, 0)
    rows = {"renderer": [], "minimal": []}
    means = {"renderer": [], "minimal": []}
    for r in range(a.rounds):
        for name in (("renderer", "minimal") if r % 2 == 0 else ("minimal", "renderer")):
            if name == "renderer":
                out = pathtracer.render(scene, a.size, a.size, spp=a.spp, max_depth=8, seed=r, threads=1,
                                        camera=camera, sampler="independent")
                rows[name].append((out.seconds, out.embree_seconds))
                means[name].append(float(np.mean(out.image)))
            else:
                image, seconds, embree = minimal_render(m, gen, a.size, a.spp, r)
                rows[name].append((seconds, embree))
                means[name].append(float(np.mean(image)))
    n = a.size * a.size * a.spp
    print(f"{os.path.relpath(a.scene, ROOT)}, {a.size}x{a.size}, {a.spp} spp, max depth 8, 1 thread, "
          f"pseudo-random numbers; medians of {a.rounds} interleaved rounds")
    print("| | samples/s | Embree share | image mean |\n|---|---:|---:|---:|")
    speed = {}
    for name, rs in rows.items():
        speed[name] = statistics.median(n / s for s, _ in rs)
        share = statistics.median(e / s for s, e in rs)
        print(f"| {name} | {speed[name]:,.0f} | {100 * share:.0f}% | {statistics.mean(means[name]):.5f} |")
    diff = statistics.mean(means["minimal"]) - statistics.mean(means["renderer"])
    se = math.sqrt(sum(statistics.variance(v) / len(v) for v in means.values())) if a.rounds > 1 else math.nan
    print(f"minimal / renderer: {speed['minimal'] / speed['renderer']:.2f}x samples/s; image means "
          f"{statistics.mean(means['minimal']) / statistics.mean(means['renderer']):.4f} ({diff / se:+.2f} standard errors "
          "of the rounds' spread)")


if __name__ == "__main__":
    main()
