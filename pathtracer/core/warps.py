"""Warps from the unit square with their pdf twins, each pdf named by its measure (pdf_proj,
pdf_sa, pdf_area), vectorised over lanes (float32).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.vector import INV_PI, TWO_PI


def square_to_cosine_hemisphere(u1: np.ndarray, u2: np.ndarray):
    """Cosine-weighted directions about +z (Malley: disk point lifted to the hemisphere).

    u1, u2 : (n,) float32 in [0, 1). Returns (x, y, z) each (n,) float32, z >= 0.
    Density: cos(theta)/pi per solid angle, i.e. exactly 1/pi per projected solid angle.
    """
    r = np.sqrt(u1)
    phi = TWO_PI * u2
    z = np.sqrt(np.maximum(np.float32(1.0) - u1, np.float32(0.0)))
    return r * np.cos(phi), r * np.sin(phi), z


def cosine_hemisphere_pdf_proj(z: np.ndarray) -> np.ndarray:
    """p_perp = 1/pi above the horizon, 0 below."""
    return np.where(z > 0, INV_PI, np.float32(0.0)).astype(np.float32)


def cosine_hemisphere_pdf_sa(z: np.ndarray) -> np.ndarray:
    """p_omega = cos(theta)/pi above the horizon, 0 below."""
    return np.where(z > 0, z * INV_PI, np.float32(0.0)).astype(np.float32)


def square_to_uniform_triangle(u1: np.ndarray, u2: np.ndarray):
    """Uniform barycentrics (b1, b2) on a triangle: b1 = 1 - sqrt(u1), b2 = u2 sqrt(u1).

    Density: 1 / area per unit area.
    """
    s = np.sqrt(u1)
    return np.float32(1.0) - s, u2 * s


def uniform_triangle_pdf_area(area: np.ndarray) -> np.ndarray:
    """The density of square_to_uniform_triangle's points: 1 / area per unit area."""
    return (np.float32(1.0) / np.asarray(area, dtype=np.float32)).astype(np.float32)
