"""Warps from the unit square with their pdf twins, each pdf named by its measure (pdf_proj,
pdf_sa, pdf_area), vectorised over lanes (float32).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.vector import INV_PI, TWO_PI, cross, dot, unit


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


# ------------------------------------------------------------------ spherical triangles (Arvo 1995)
# The directions from a point towards a triangle light, sampled uniformly in the solid angle the
# triangle subtends. float64 throughout: the area is a small difference of angles near pi, and
# Arvo's construction divides by quantities that vanish at the triangle's edges; float32 loses the
# density's exactness there long before the 3e-4 sr below which callers sample by area instead.


def spherical_triangle_area(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Solid angle (m,) float64 of the spherical triangles with unit corners a, b, c (3, m):
    Van Oosterom and Strackee's tan(Omega / 2) = |a . (b x c)| / (1 + a.b + b.c + c.a), stable for
    small triangles where Girard's alpha + beta + gamma - pi cancels."""
    triple = np.abs(dot(a, cross(b, c)))
    denominator = 1 + dot(a, b) + dot(b, c) + dot(c, a)
    return 2 * np.arctan2(triple, denominator) % (4 * np.pi)


def _corner_angle(at: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The interior angle (m,) at corner `at` between the great arcs to p and to q (unit (3, m))."""
    n_p, n_q = unit(cross(at, p)), unit(cross(at, q))
    return np.arccos(np.clip(dot(n_p, n_q), -1.0, 1.0))


def square_to_spherical_triangle(a: np.ndarray, b: np.ndarray, c: np.ndarray, u1: np.ndarray, u2: np.ndarray,
                                 area: np.ndarray | None = None):
    """Arvo's warp: (u1, u2) in [0, 1)^2 to a direction uniform in solid angle inside the spherical
    triangle a, b, c (unit (3, m) float64). u1 chooses the sub-triangle a, b, c_hat of area
    u1 Omega (c_hat on the arc a-c), u2 the point on the arc from b to c_hat, at 1 - w.b =
    u2 (1 - c_hat.b). Returns (w (3, m) float64 unit, Omega (m,)); its density is
    spherical_triangle_pdf_sa(Omega) = 1 / Omega per unit solid angle. (0, u2) maps to the arc
    b-a, u2 = 0 to b, (1, 1) to c. area: Omega where the caller has it."""
    alpha = _corner_angle(a, b, c)
    area = spherical_triangle_area(a, b, c) if area is None else area
    sub = u1 * area  # the area of the sub-triangle a, b, c_hat
    s, t = np.sin(sub - alpha), np.cos(sub - alpha)
    cos_alpha, sin_alpha = np.cos(alpha), np.sin(alpha)
    cos_ab = dot(a, b)  # cos of the arc a-b, the side opposite c
    u, v = t - cos_alpha, s + sin_alpha * cos_ab
    with np.errstate(divide="ignore", invalid="ignore"):
        q = ((v * t - u * s) * cos_alpha - v) / ((v * s + u * t) * sin_alpha)
    q = np.clip(np.nan_to_num(q, nan=1.0), -1.0, 1.0)  # cos of the arc a-c_hat
    c_hat = q * a + np.sqrt(np.maximum(1 - q * q, 0.0)) * unit(c - dot(c, a) * a)
    cos_b = dot(c_hat, b)
    z = 1 - u2 * (1 - cos_b)  # cos of the arc b-w
    w = z * b + np.sqrt(np.maximum(1 - z * z, 0.0)) * unit(c_hat - cos_b * b)
    return unit(w), area


def spherical_triangle_pdf_sa(area: np.ndarray) -> np.ndarray:
    """The density of square_to_spherical_triangle: 1 / Omega per unit solid angle."""
    return 1.0 / np.asarray(area, dtype=np.float64)


def spherical_triangle_to_square(a: np.ndarray, b: np.ndarray, c: np.ndarray, w: np.ndarray,
                                 area: np.ndarray | None = None):
    """The inverse of square_to_spherical_triangle: (u1, u2) (m,) float64 of directions w (3, m)
    inside the triangle. c_hat is where the great circle through b and w meets the arc a-c; u1 the
    area of a, b, c_hat over Omega, u2 = (1 - w.b) / (1 - c_hat.b). area: Omega where the caller has it."""
    area = spherical_triangle_area(a, b, c) if area is None else area
    c_hat = unit(cross(cross(b, w), cross(c, a)))
    c_hat *= np.where(dot(c_hat, (a + c)) < 0, -1.0, 1.0)  # the intersection on the arc a-c
    with np.errstate(divide="ignore", invalid="ignore"):
        u1 = np.where(area > 0, spherical_triangle_area(a, b, c_hat) / area, 0.0)
        u2 = (1 - dot(w, b)) / (1 - dot(c_hat, b))
    return np.clip(u1, 0.0, 1.0), np.clip(np.nan_to_num(u2, nan=0.0), 0.0, 1.0)


# --------------------------------------------------------------------- the bilinear warp
def _sample_linear(u: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x in [0, 1] with density 2 ((1 - x) a + x b) / (a + b): the root of the cdf's quadratic,
    x = (a - sqrt((1 - u) a^2 + u b^2)) / (a - b), and x = u where a = b."""
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (a - np.sqrt((1 - u) * a * a + u * b * b)) / (a - b)
    return np.clip(np.where(np.abs(a - b) > 1e-12 * (a + b), x, u), 0.0, 1.0)


def square_to_bilinear(weights: np.ndarray, u1: np.ndarray, u2: np.ndarray):
    """(x, y) in [0, 1]^2 with density bilinear_pdf: proportional to the bilinear interpolation of
    weights (4, m) >= 0 (not all 0) at the corners (0, 0), (1, 0), (0, 1), (1, 1); y from its
    marginal (linear in y), then x given y (linear in x)."""
    w00, w10, w01, w11 = weights
    y = _sample_linear(u2, w00 + w10, w01 + w11)
    x = _sample_linear(u1, (1 - y) * w00 + y * w01, (1 - y) * w10 + y * w11)
    return x, y


def bilinear_pdf(weights: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """4 bilerp(weights, x, y) / sum(weights) per unit area of the unit square."""
    w00, w10, w01, w11 = weights
    value = (1 - x) * (1 - y) * w00 + x * (1 - y) * w10 + (1 - x) * y * w01 + x * y * w11
    return 4 * value / (w00 + w10 + w01 + w11)
