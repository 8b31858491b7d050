"""The GGX (Trowbridge-Reitz) microfacet distribution in a local frame (normal = +z).

D(h)   = alpha^2 / (pi (h_z^2 (alpha^2 - 1) + 1)^2)              per unit solid angle of h, times h_z
Lambda = (sqrt(1 + alpha^2 (w_x^2 + w_y^2) / w_z^2) - 1) / 2     Smith, uncorrelated slopes
G1(w)  = 1 / (1 + Lambda(w)),  G2(wo, wi) = 1 / (1 + Lambda(wo) + Lambda(wi))   (height-correlated,
as the glTF specification's V_GGX).
Visible normals are sampled by the spherical-cap method of Dupuy & Benyoub (2023): the density of
h is D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo_z, so a reflected direction has
p_sa(wi) = G1(wo) D(h) / (4 wo_z)   and   p_proj(wi) = G1(wo) D(h) / (4 wo_z wi_z).
Arrays: directions (3, m) float32, alpha (m,) float32.
"""
from __future__ import annotations

import numpy as np

from .sampling import INV_PI, TWO_PI, dot

ALPHA_MIN = np.float32(1e-3)  # roughness below ~0.03: clamped, float32 keeps D finite (~3e5)


def ggx_d(hz: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    a2 = alpha * alpha
    t = hz * hz * (a2 - np.float32(1.0)) + np.float32(1.0)
    return np.where(hz > 0, a2 * INV_PI / (t * t), np.float32(0.0)).astype(np.float32)


def ggx_lambda(w: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    z2 = w[2] * w[2]
    xy2 = w[0] * w[0] + w[1] * w[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        tan2 = xy2 / z2  # inf at the horizon: Lambda = inf, G = 0
    return (np.sqrt(np.float32(1.0) + alpha * alpha * tan2) - np.float32(1.0)) * np.float32(0.5)


def ggx_g1(w: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    return np.float32(1.0) / (np.float32(1.0) + ggx_lambda(w, alpha))


def ggx_g2(wo: np.ndarray, wi: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    return np.float32(1.0) / (np.float32(1.0) + ggx_lambda(wo, alpha) + ggx_lambda(wi, alpha))


def sample_visible_normal(wo: np.ndarray, alpha: np.ndarray, u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Microfacet normals h (3, m) distributed as D_wo(h), for wo above the surface."""
    a = alpha
    v = np.stack([a * wo[0], a * wo[1], wo[2]], axis=0)  # stretch to the alpha = 1 configuration
    v /= np.sqrt(dot(v, v))
    phi = TWO_PI * u1
    z = (np.float32(1.0) - u2) * (np.float32(1.0) + v[2]) - v[2]  # uniform on the spherical cap
    sin_t = np.sqrt(np.clip(np.float32(1.0) - z * z, 0, 1))
    hx = sin_t * np.cos(phi) + v[0]
    hy = sin_t * np.sin(phi) + v[1]
    hz = z + v[2]
    h = np.stack([a * hx, a * hy, np.maximum(hz, np.float32(0.0))], axis=0)  # unstretch
    norm = np.sqrt(dot(h, h))
    h /= np.where(norm > 0, norm, np.float32(1.0))
    return h.astype(np.float32, copy=False)


def visible_normal_reflection_pdf_sa(g1: np.ndarray, d: np.ndarray, cos_o: np.ndarray) -> np.ndarray:
    """p_sa of wi = reflect(wo, h) for h ~ D_wo (sample_visible_normal): G1(wo) D(h) / (4 cos_o),
    given g1 = G1(wo) and d = D(h) (Heitz 2018; the 1 / (4 wo.h) Jacobian cancels D_wo's wo.h)."""
    return g1 * d / (np.float32(4.0) * cos_o)


def reflect(wo: np.ndarray, h: np.ndarray) -> np.ndarray:
    """wi = 2 (wo.h) h - wo."""
    return (np.float32(2.0) * dot(wo, h)) * h - wo
