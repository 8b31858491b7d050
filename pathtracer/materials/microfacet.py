"""The GGX (Trowbridge-Reitz) microfacet distribution in a local frame (normal = +z).

D(h)   = alpha^2 / (pi (h_z^2 (alpha^2 - 1) + 1)^2)              per unit solid angle of h, times h_z
Lambda = (sqrt(1 + alpha^2 (w_x^2 + w_y^2) / w_z^2) - 1) / 2     Smith, uncorrelated slopes
G1(w)  = 1 / (1 + Lambda(w)),  G2(wo, wi) = 1 / (1 + Lambda(wo) + Lambda(wi))   (height-correlated,
as the glTF specification's V_GGX).
Visible normals are sampled by the spherical-cap method of Dupuy & Benyoub (2023): the density of
h is D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo_z, so a reflected direction has
p_sa(wi) = G1(wo) D(h) / (4 wo_z)   and   p_proj(wi) = G1(wo) D(h) / (4 wo_z wi_z).
Arrays: directions (3, m) float32, alpha (m,) float32.

Anisotropic GGX (the ``*_aniso`` functions; KHR_materials_anisotropy), in a frame whose x axis is
the anisotropy direction (``to_aniso_frame`` rotates a lobe's local frame about z into it), with
roughnesses alpha_x along x and alpha_y along y:
D(h)   = 1 / (pi alpha_x alpha_y (h_x^2 / alpha_x^2 + h_y^2 / alpha_y^2 + h_z^2)^2)
Lambda = (sqrt(1 + (alpha_x^2 w_x^2 + alpha_y^2 w_y^2) / w_z^2) - 1) / 2
G1, G2 and the densities as above. Visible normals are sampled by stretching (Heitz 2018,
"Sampling the GGX distribution of visible normals": w -> (alpha_x w_x, alpha_y w_y, w_z) maps the
configuration to alpha = 1, where the visible normals are those of a hemisphere), the hemisphere
step by the same spherical cap: with alpha_x = alpha_y every function is its isotropic twin's
formula up to float32 rounding (the isotropic functions stay the ones isotropic lanes use).
Lobes hold a distribution object, ``Isotropic`` or ``Anisotropic`` (``gltf_ggx`` picks it per
batch of lanes: anisotropic only if some lane is), with the same methods d, g1, g2, sample in the
lobe's local frame.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pathtracer.core.vector import INV_PI, TWO_PI, dot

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
    """Microfacet normals h (3, m) distributed as D_wo(h), for wo above the surface (the
    anisotropic sampler with alpha_x = alpha_y: the same operations, bit for bit)."""
    return sample_visible_normal_aniso(wo, alpha, alpha, u1, u2)


def _sample_stretched_cap(v: np.ndarray, u1: np.ndarray, u2: np.ndarray):
    """(hx, hy, hz) of a visible normal of the alpha = 1 configuration seen from unit v: a point
    uniform on the spherical cap z >= -v_z of the unit sphere plus v (Dupuy & Benyoub 2023)."""
    phi = TWO_PI * u1
    z = (np.float32(1.0) - u2) * (np.float32(1.0) + v[2]) - v[2]  # uniform on the spherical cap
    sin_t = np.sqrt(np.clip(np.float32(1.0) - z * z, np.float32(0.0), np.float32(1.0)))
    return sin_t * np.cos(phi) + v[0], sin_t * np.sin(phi) + v[1], z + v[2]


def visible_normal_reflection_pdf_sa(g1: np.ndarray, d: np.ndarray, cos_o: np.ndarray) -> np.ndarray:
    """p_sa of wi = reflect(wo, h) for h ~ D_wo (sample_visible_normal): G1(wo) D(h) / (4 cos_o),
    given g1 = G1(wo) and d = D(h) (Heitz 2018; the 1 / (4 wo.h) Jacobian cancels D_wo's wo.h)."""
    return g1 * d / (np.float32(4.0) * cos_o)


def reflect(wo: np.ndarray, h: np.ndarray) -> np.ndarray:
    """wi = 2 (wo.h) h - wo."""
    return (np.float32(2.0) * dot(wo, h)) * h - wo


# ---- anisotropic GGX: x = the anisotropy direction (alpha_x), y the bitangent (alpha_y) ----------


def to_aniso_frame(w: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray) -> np.ndarray:
    """w (3, m) in the frame whose x axis is (cos_a, sin_a, 0): a rotation about z by -angle,
    w' = (c w_x + s w_y, c w_y - s w_x, w_z) (cosines with the normal unchanged)."""
    out = np.empty_like(w)
    out[0] = cos_a * w[0] + sin_a * w[1]
    out[1] = cos_a * w[1] - sin_a * w[0]
    out[2] = w[2]
    return out


def from_aniso_frame(w: np.ndarray, cos_a: np.ndarray, sin_a: np.ndarray) -> np.ndarray:
    """The inverse of to_aniso_frame: w = (c w'_x - s w'_y, s w'_x + c w'_y, w'_z)."""
    return to_aniso_frame(w, cos_a, -sin_a)


def ggx_d_aniso(h: np.ndarray, alpha_x: np.ndarray, alpha_y: np.ndarray) -> np.ndarray:
    """D(h) = 1 / (pi ax ay (h_x^2/ax^2 + h_y^2/ay^2 + h_z^2)^2) for unit h (3, m), 0 below."""
    hx, hy = h[0] / alpha_x, h[1] / alpha_y
    t = hx * hx + hy * hy + h[2] * h[2]
    d = INV_PI / (alpha_x * alpha_y * (t * t))
    return np.where(h[2] > 0, d, np.float32(0.0)).astype(np.float32)


def ggx_lambda_aniso(w: np.ndarray, alpha_x: np.ndarray, alpha_y: np.ndarray) -> np.ndarray:
    """Lambda(w) = (sqrt(1 + (ax^2 w_x^2 + ay^2 w_y^2) / w_z^2) - 1) / 2 (inf at the horizon)."""
    sx, sy = alpha_x * w[0], alpha_y * w[1]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        tan2 = (sx * sx + sy * sy) / (w[2] * w[2])  # inf at the horizon: Lambda = inf, G = 0
    return (np.sqrt(np.float32(1.0) + tan2) - np.float32(1.0)) * np.float32(0.5)


def ggx_g1_aniso(w: np.ndarray, alpha_x: np.ndarray, alpha_y: np.ndarray) -> np.ndarray:
    return np.float32(1.0) / (np.float32(1.0) + ggx_lambda_aniso(w, alpha_x, alpha_y))


def ggx_g2_aniso(wo: np.ndarray, wi: np.ndarray, alpha_x: np.ndarray, alpha_y: np.ndarray) -> np.ndarray:
    """Height-correlated Smith: 1 / (1 + Lambda(wo) + Lambda(wi))."""
    return np.float32(1.0) / (np.float32(1.0) + ggx_lambda_aniso(wo, alpha_x, alpha_y)
                              + ggx_lambda_aniso(wi, alpha_x, alpha_y))


def sample_visible_normal_aniso(wo: np.ndarray, alpha_x: np.ndarray, alpha_y: np.ndarray,
                                u1: np.ndarray, u2: np.ndarray) -> np.ndarray:
    """Microfacet normals h (3, m) distributed as D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo_z."""
    v = np.stack([alpha_x * wo[0], alpha_y * wo[1], wo[2]], axis=0)  # stretch to alpha = 1
    v /= np.sqrt(dot(v, v))
    hx, hy, hz = _sample_stretched_cap(v, u1, u2)
    h = np.stack([alpha_x * hx, alpha_y * hy, np.maximum(hz, np.float32(0.0))], axis=0)  # unstretch
    norm = np.sqrt(dot(h, h))
    h /= np.where(norm > 0, norm, np.float32(1.0))
    return h.astype(np.float32, copy=False)


def visible_normal_pdf_aniso(wo: np.ndarray, h: np.ndarray, alpha_x: np.ndarray,
                             alpha_y: np.ndarray) -> np.ndarray:
    """D_wo(h) = G1(wo) max(0, wo.h) D(h) / wo_z, the density of sample_visible_normal_aniso's h
    per unit solid angle of h (0 where wo_z <= 0)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        p = (ggx_g1_aniso(wo, alpha_x, alpha_y) * np.maximum(dot(wo, h), np.float32(0.0))
             * ggx_d_aniso(h, alpha_x, alpha_y) / wo[2])
    return np.where((wo[2] > 0) & np.isfinite(p), p, np.float32(0.0)).astype(np.float32)


def visible_normal_reflection_pdf_sa_aniso(wo: np.ndarray, wi: np.ndarray, alpha_x: np.ndarray,
                                           alpha_y: np.ndarray) -> np.ndarray:
    """p_sa of wi = reflect(wo, h), h ~ sample_visible_normal_aniso: G1(wo) D(h) / (4 wo_z) with
    h = normalize(wo + wi); 0 where wo or wi is not above the surface."""
    h = wo + wi
    h = h / np.maximum(np.sqrt(dot(h, h)), np.float32(1e-30))
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        p = visible_normal_reflection_pdf_sa(ggx_g1_aniso(wo, alpha_x, alpha_y),
                                             ggx_d_aniso(h, alpha_x, alpha_y), wo[2])
    ok = (wo[2] > 0) & (wi[2] > 0) & np.isfinite(p)
    return np.where(ok, p, np.float32(0.0)).astype(np.float32)


class Isotropic(NamedTuple):
    """GGX of roughness alpha (m,) as an object a lobe can hold: the isotropic functions, bit
    for bit. Directions (3, m) in the lobe's local frame."""

    alpha: np.ndarray

    @property
    def albedo_alpha(self):
        """The alpha at which isotropic albedo tables describe this GGX: alpha itself."""
        return self.alpha

    def d(self, h):
        return ggx_d(h[2], self.alpha)

    def g1(self, w):
        return ggx_g1(w, self.alpha)

    def g2(self, wo, wi):
        return ggx_g2(wo, wi, self.alpha)

    def sample(self, wo, u1, u2):
        return sample_visible_normal(wo, self.alpha, u1, u2)

    def lanes(self, index) -> "Isotropic":
        return Isotropic(self.alpha[index])


class Anisotropic(NamedTuple):
    """GGX of roughness alpha_x along the unit direction (cos, sin, 0) of the lobe's local frame and
    alpha_y across it (all (m,) float32): the same methods as Isotropic, taking and returning
    directions in the lobe's frame (rotated into the anisotropy frame and back here). Its
    directional albedo, by polar angle and azimuth from (cos, sin), is materials/albedo_aniso.py's table
    (what bsdf's energy-conserving diffuse layer reads for a lobe holding this GGX)."""

    alpha_x: np.ndarray
    alpha_y: np.ndarray
    cos: np.ndarray
    sin: np.ndarray

    def _local(self, w):
        return to_aniso_frame(w, self.cos, self.sin)

    def d(self, h):
        return ggx_d_aniso(self._local(h), self.alpha_x, self.alpha_y)

    def g1(self, w):
        return ggx_g1_aniso(self._local(w), self.alpha_x, self.alpha_y)

    def g2(self, wo, wi):
        return ggx_g2_aniso(self._local(wo), self._local(wi), self.alpha_x, self.alpha_y)

    def sample(self, wo, u1, u2):
        h = sample_visible_normal_aniso(self._local(wo), self.alpha_x, self.alpha_y, u1, u2)
        return from_aniso_frame(h, self.cos, self.sin)

    def lanes(self, index) -> "Anisotropic":
        return Anisotropic(*(a[index] for a in self))


def gltf_ggx(alpha: np.ndarray, strength=None, cos_a=None, sin_a=None):
    """The GGX of a glTF lobe: Isotropic(alpha) unless some lane has KHR_materials_anisotropy
    strength > 0, else Anisotropic with the extension's alpha_t = mix(alpha, 1, strength^2) along
    the anisotropy direction (cos_a, sin_a) and alpha_b = alpha across it (alpha >= ALPHA_MIN)."""
    if strength is None or not np.any(strength > 0):
        return Isotropic(alpha)
    if cos_a is None or sin_a is None:
        raise ValueError("anisotropic GGX needs the anisotropy direction (aniso_cos, aniso_sin)")
    alpha_t = (alpha + (np.float32(1.0) - alpha) * (strength * strength)).astype(np.float32)
    return Anisotropic(alpha_t, alpha, cos_a, sin_a)
