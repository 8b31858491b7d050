"""Triangle lights sampled by the solid angle they subtend from the shading point, warped towards the
receiver's cosine (Arvo 1995 with pbrt-v4's bilinear warp: core/warps.py), and the density of a
direction so sampled, for the MIS weight of a BSDF-sampled ray that hits the light.

Densities are stated as area densities of the point the direction hits, pdf_area = p_sa cos_y / d^2
(y the point, d its distance), so that light samples keep one measure (measures.light_density_in
converts them back). Where a triangle subtends less than SOLID_ANGLE_MIN or more than
SOLID_ANGLE_MAX the caller samples it uniformly by area instead: the switch depends on the point
and the triangle alone, so sampling and density agree on both sides of it. float64 inside: the
spherical triangle's angles cancel (core/warps.py).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.vector import cross, dot, unit
from pathtracer.core.warps import (
    bilinear_pdf,
    spherical_triangle_area,
    spherical_triangle_to_square,
    square_to_bilinear,
    square_to_spherical_triangle,
)

SOLID_ANGLE_MIN, SOLID_ANGLE_MAX = 3e-4, 6.22  # sr: pbrt-v4's bounds for sampling by solid angle
WEIGHT_MIN = 0.01  # floor of the bilinear weights: every direction of the triangle keeps a density


def candidates(p, v0, e1, e2, area) -> np.ndarray:
    """(m,) bool: the lanes whose triangle (v0, e1, e2 (3, m), area (m,)) may subtend SOLID_ANGLE_MIN
    or more from p (3, m): area / d^2 to its centroid >= SOLID_ANGLE_MIN, a cheap float32 test
    that spares the far lights (most of a many-light scene) the spherical geometry. Part of the
    rule, so sampling and density apply it alike."""
    centre = v0 + (e1 + e2) * np.float32(1.0 / 3.0) - p
    return area >= np.float32(SOLID_ANGLE_MIN) * dot(centre, centre)


class Frame:
    """A triangle (v0, e1, e2 (3, m)) seen from points p (3, m) with shading normals n (3, m): the
    unit directions a, b, c to its corners, its solid angle, whether it is sampled by solid angle
    (`use`), and the bilinear weights |n.w| at the directions the unit square's corners map to
    (b, b, a, c), floored at WEIGHT_MIN. All float64."""

    def __init__(self, p, n, v0, e1, e2) -> None:
        p, n = np.asarray(p, np.float64), np.asarray(n, np.float64)
        self.v0, self.e1, self.e2 = (np.asarray(x, np.float64) for x in (v0, e1, e2))
        self.p = p
        self.a, self.b, self.c = unit(self.v0 - p), unit(self.v0 + self.e1 - p), unit(self.v0 + self.e2 - p)
        with np.errstate(invalid="ignore", divide="ignore"):
            self.solid_angle = spherical_triangle_area(self.a, self.b, self.c)
        self.use = (self.solid_angle >= SOLID_ANGLE_MIN) & (self.solid_angle <= SOLID_ANGLE_MAX)
        cos = [np.maximum(np.abs(dot(n, w)), WEIGHT_MIN) for w in (self.b, self.a, self.c)]
        self.weights = np.stack([cos[0], cos[0], cos[1], cos[2]])

    def sample(self, u1, u2):
        """Directions (3, m) float64 and their density p_sa (m,) float64: (u1, u2) warped by the
        bilinear weights, then to the spherical triangle."""
        x, y = square_to_bilinear(self.weights, np.asarray(u1, np.float64), np.asarray(u2, np.float64))
        with np.errstate(invalid="ignore", divide="ignore"):
            w, area = square_to_spherical_triangle(self.a, self.b, self.c, x, y, self.solid_angle)
            return w, bilinear_pdf(self.weights, x, y) / area

    def density_sa(self, w):
        """p_sa (m,) float64 of directions w (3, m) inside the triangle, as `sample` reports it."""
        with np.errstate(invalid="ignore", divide="ignore"):
            x, y = spherical_triangle_to_square(self.a, self.b, self.c, np.asarray(w, np.float64), self.solid_angle)
            return bilinear_pdf(self.weights, x, y) / self.solid_angle

    def hit(self, w):
        """Where directions w (3, m) from p meet the triangle's plane: (point (3, m), b1, b2, d^2,
        |cos_y|) float64, the barycentrics clamped into the triangle (rounding only: w points into it)."""
        normal = cross(self.e1, self.e2)
        with np.errstate(invalid="ignore", divide="ignore"):
            t = dot(self.v0 - self.p, normal) / dot(w, normal)
        y = self.p + t * w
        rel = y - self.v0
        n2 = dot(normal, normal)
        b1 = np.clip(dot(cross(rel, self.e2), normal) / n2, 0.0, 1.0)
        b2 = np.clip(dot(cross(self.e1, rel), normal) / n2, 0.0, 1.0 - b1)
        return y, b1, b2, t * t, np.abs(dot(w, normal)) / np.sqrt(n2)
