"""Fresnel reflectance.

fresnel_dielectric: exact unpolarised reflectance of a smooth interface, eta = eta_t / eta_i,
    cos_i >= 0 the cosine on the incident side; returns (F, cos_t) with F = 1 and cos_t = 0 under
    total internal reflection (sin^2 t = (1 - cos_i^2) / eta^2 >= 1).
schlick: F = F0 + (1 - F0) (1 - cos)^5, the glTF specification's approximation.
"""
from __future__ import annotations

import numpy as np

F32_0, F32_1 = np.float32(0.0), np.float32(1.0)


def fresnel_dielectric(cos_i: np.ndarray, eta: np.ndarray):
    cos_i = np.clip(cos_i, F32_0, F32_1)
    sin2_t = (F32_1 - cos_i * cos_i) / (eta * eta)
    tir = sin2_t >= F32_1
    cos_t = np.sqrt(np.maximum(F32_1 - sin2_t, np.float32(0.0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        r_s = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
        r_p = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    f = np.float32(0.5) * (r_s * r_s + r_p * r_p)
    f = np.where(tir | ~np.isfinite(f), F32_1, f).astype(np.float32)
    return f, cos_t.astype(np.float32)


def schlick(f0: np.ndarray, cos: np.ndarray) -> np.ndarray:
    """f0 (m,) or (3, m), cos (m,) -> same shape as f0."""
    m = np.clip(F32_1 - cos, F32_0, F32_1)  # float32 bounds: np.clip's int ones cost 2 us a call
    m5 = (m * m) * (m * m) * m
    return (f0 + (F32_1 - f0) * m5).astype(np.float32)


def ior_to_f0(ior: np.ndarray) -> np.ndarray:
    """Normal-incidence reflectance ((ior - 1) / (ior + 1))^2 (0.04 for ior 1.5)."""
    r = (ior - F32_1) / (ior + F32_1)
    return (r * r).astype(np.float32)
