"""float64 closed-form estimator weights of the lobes, written independently of the lobes in materials/: the
yardstick of the pdf-convention benchmark's float32 error measurement and of the tests that check
the lobes against them (tests/bench/test_conventions.py).

Layout as in the renderer: directions and colours (3, m) component-major, per-lane scalars (m,).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.vector import LUMINANCE
from pathtracer.materials.albedo import ggx_albedo, ggx_albedo_average
from pathtracer.materials.diffuse import Diffuse
from pathtracer.materials.gltf_base import GltfPBR
from pathtracer.materials.params import Parameters
from pathtracer.materials.phong import Phong
from pathtracer.materials.specular import Dielectric, Mirror

SPEC = {"spec_weight": 1.0, "spec_color": (1.0, 1.0, 1.0)}  # no KHR_materials_specular
# (name, lobe, parameter values): the lobes that have a reference, as the benchmark measures them
LOBES = [
    ("lambertian", Diffuse, {"albedo": (0.8, 0.6, 0.4)}),
    ("mirror", Mirror, {"specular": (0.9, 0.8, 0.7)}),
    ("dielectric", Dielectric, {"specular": (1.0, 1.0, 1.0), "ior": 1.5}),
    ("phong n=10", Phong, {"albedo": (0, 0, 0), "specular": (0.9, 0.9, 0.9), "exponent": 10.0}),
    ("phong n=100", Phong, {"albedo": (0, 0, 0), "specular": (0.9, 0.9, 0.9), "exponent": 100.0}),
    ("phong n=1000", Phong, {"albedo": (0, 0, 0), "specular": (0.9, 0.9, 0.9), "exponent": 1000.0}),
    ("ggx r=0.1", GltfPBR, {"albedo": (0.9, 0.7, 0.5), "metallic": 1.0, "roughness": 0.1, "ior": 1.5, **SPEC}),
    ("ggx r=0.3", GltfPBR, {"albedo": (0.9, 0.7, 0.5), "metallic": 1.0, "roughness": 0.3, "ior": 1.5, **SPEC}),
    ("ggx r=0.7", GltfPBR, {"albedo": (0.9, 0.7, 0.5), "metallic": 1.0, "roughness": 0.7, "ior": 1.5, **SPEC}),
    ("gltf mixture", GltfPBR, {"albedo": (0.8, 0.6, 0.4), "metallic": 0.0, "roughness": 0.5, "ior": 1.5, **SPEC}),
]


def lane_params(lobe, values: dict, m: int, dtype=np.float32) -> Parameters:
    """The lobe's per-lane columns from one set of values: (m,) scalars, (3, m) colours."""
    out = {}
    for k in lobe.columns:
        v = np.asarray(values[k], dtype=dtype)
        out[k] = np.broadcast_to(v[..., None], v.shape + (m,)).copy()
    return Parameters(**out)


def _schlick64(f0, c):
    m = np.clip(1.0 - c, 0.0, 1.0)
    return f0 + (1.0 - f0) * m ** 5


def _lambda64(w, alpha):
    with np.errstate(divide="ignore", invalid="ignore"):
        tan2 = (w[0] ** 2 + w[1] ** 2) / w[2] ** 2
    return (np.sqrt(1.0 + alpha ** 2 * tan2) - 1.0) / 2.0


def _ggx_d64(hz, alpha):
    a2 = alpha ** 2
    t = hz * hz * (a2 - 1.0) + 1.0
    return np.where(hz > 0, a2 / (np.pi * t * t), 0.0)


def _tables(lookup, mu, alpha, m=None):
    """materials/albedo.py's (A, B) at (mu, alpha) (or at alpha for m lanes, mu None), as float64."""
    if mu is None:
        return (x.astype(np.float64) for x in lookup(np.full(m, alpha, np.float32)))
    return (x.astype(np.float64) for x in lookup(mu.astype(np.float32), np.full(mu.shape, alpha, np.float32)))


def reference_weight(name: str, values: dict, wo: np.ndarray, wi: np.ndarray, entering: np.ndarray,
                     P: dict | None = None) -> np.ndarray:
    """(3, m) float64 estimator weight f |cos| / p_sa of the directions wi (3, m) sampled for wo
    (3, m) by lobe `name` of LOBES with parameters `values` (P: per-lane parameters, (3, m) colours,
    instead of values["albedo"] for the Lambertian lobe, which is benchmarked with random albedos)."""
    wo, wi = wo.astype(np.float64), wi.astype(np.float64)
    m = wo.shape[1]
    if name == "lambertian":
        albedo = P.albedo.astype(np.float64) if P is not None else np.asarray(values["albedo"], float)[:, None]
        return np.where(wi[2] > 0, albedo, 0.0) * np.ones((1, m))
    if name == "mirror":
        return np.asarray(values["specular"], float)[:, None] * np.ones((1, m))
    if name == "dielectric":
        ior = values["ior"]
        scale = np.where(wi[2] > 0, 1.0, np.where(entering, 1.0 / ior ** 2, ior ** 2))
        return np.ones((3, 1)) * scale
    if name.startswith("phong"):
        n, ks = values["exponent"], np.asarray(values["specular"], float)
        # pure Phong lobe, sampled around the mirror direction: f cos / p = Ks (n+2)/(n+1) cos(theta_i)
        return np.where(wi[2] > 0, ks[:, None] * ((n + 2) / (n + 1) * wi[2]), 0.0)
    # glTF metallic-roughness: f cos / p_mixture in float64
    base = np.asarray(values["albedo"], float)[:, None]
    metal, alpha = values["metallic"], max(values["roughness"] ** 2, 1e-3)
    f0_d = ((values["ior"] - 1) / (values["ior"] + 1)) ** 2
    h = wo + wi
    h /= np.linalg.norm(h, axis=0, keepdims=True)
    vh = np.clip(np.sum(wo * h, axis=0), 0, 1)
    cos_o, cos_i = wo[2], wi[2]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = _ggx_d64(h[2], alpha)
        g2 = 1.0 / (1.0 + _lambda64(wo, alpha) + _lambda64(wi, alpha))
        g1 = 1.0 / (1.0 + _lambda64(wo, alpha))
        spec = d * g2 / (4 * cos_o * cos_i)
        fd = _schlick64(f0_d, vh)
        fm = _schlick64(base, vh)
        # the diffuse layer's energy-conserving share (gltf_base._diffuse_share): the model's own
        # albedo tables (float32 lookups) as inputs, the arithmetic in float64
        a_o, b_o = _tables(ggx_albedo, cos_o, alpha)
        a_i, b_i = _tables(ggx_albedo, cos_i, alpha)
        a_avg, b_avg = _tables(ggx_albedo_average, None, alpha, m)
        e_o, e_i, e_avg = f0_d * a_o + b_o, f0_d * a_i + b_i, f0_d * a_avg + b_avg
        share = np.maximum(1 - e_o, 0) * np.maximum(1 - e_i, 0) / (1 - e_avg)
        f = (1 - metal) * (share * base / np.pi + fd * spec) + metal * fm * spec
        lum_base = float(LUMINANCE @ base[:, 0])
        w_spec = (1 - metal) * e_o + metal * (lum_base * a_o + b_o)
        w_diff = (1 - metal) * lum_base * np.maximum(1 - e_o, 0)
        p_spec = np.where(w_spec + w_diff > 0, w_spec / (w_spec + w_diff), 1.0)
        pdf_sa = p_spec * g1 * d / (4 * cos_o) + (1 - p_spec) * cos_i / np.pi
        w = f * (cos_i / pdf_sa)
    return np.where((cos_i > 0) & (cos_o > 0) & np.isfinite(w).all(axis=0), w, 0.0)
