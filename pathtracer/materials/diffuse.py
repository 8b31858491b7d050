"""The Lambertian lobe.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.measures import Convention, Density
from pathtracer.core.vector import INV_PI, stack3
from pathtracer.core.warps import square_to_cosine_hemisphere
from pathtracer.materials.base import F0_, BsdfSample, Lobe


class Diffuse(Lobe):
    """Lambertian reflection f = albedo / pi, sampled cosine-weighted (p_perp = 1/pi)."""

    columns, smooth, needs_wo = ("albedo",), True, False
    natural = Convention.PROJECTED  # p_perp = 1/pi: the measure its sampling is exact in

    @staticmethod
    def sample(P, wo, u, entering=None):
        x, y, z = square_to_cosine_hemisphere(u[0], u[1])
        # f / p_perp = (albedo/pi) / (1/pi) = albedo exactly: no cosine, no division.
        return BsdfSample(stack3(x, y, z), P.albedo.astype(np.float32, copy=True), Density(proj=INV_PI),
                          np.zeros(len(z), dtype=bool))

    @staticmethod
    def eval(P, wo, wi, entering=None):
        """f = albedo/pi for wi above the surface, 0 below (no cosine)."""
        return np.where((wi[2] > 0), P.albedo * INV_PI, F0_).astype(np.float32)

    @staticmethod
    def density(P, wo, wi, entering=None):
        return Density(proj=INV_PI, valid=wi[2] > 0)  # p_perp = 1/pi above the surface

    @staticmethod
    def albedo(P):
        return P.albedo
