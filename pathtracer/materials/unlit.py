"""KHR_materials_unlit: emits its base colour, reflects nothing.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.measures import Convention, Density
from pathtracer.materials.base import F0_, BsdfSample, Lobe


class Unlit(Lobe):
    """KHR_materials_unlit: the surface shows its base colour as emission (the loader sets
    emission = base colour) and reflects nothing: a delta lobe of weight 0, so a path ends there,
    and next-event estimation skips it."""

    columns, smooth, needs_wo = ("albedo",), False, False
    natural = Convention.PROJECTED  # delta: the density is a discrete probability in every convention
    emission_times_vertex_colour = True  # its emission is its base colour, which COLOR_0 multiplies

    @staticmethod
    def sample(P, wo, u, entering=None):
        m = u.shape[1]
        wi = np.zeros((3, m), np.float32)
        wi[2] = 1
        return BsdfSample(wi, np.zeros((3, m), np.float32), np.ones(m, np.float32), np.ones(m, bool))

    @staticmethod
    def eval(P, wo, wi, entering=None):
        return np.zeros((3, wi.shape[1]), np.float32)

    @staticmethod
    def density(P, wo, wi, entering=None):
        return Density(proj=F0_)  # no direction is sampled but the one of weight 0

    @staticmethod
    def albedo(P):
        return P.albedo
