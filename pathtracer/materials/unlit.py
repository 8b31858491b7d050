"""KHR_materials_unlit: emits its base colour, reflects nothing.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.measures import Convention
from pathtracer.materials.base import BsdfSample, Lobe
from pathtracer.materials.specular import Mirror


class Unlit(Lobe):
    """KHR_materials_unlit: the surface shows its base colour as emission (the loader sets
    emission = base colour) and reflects nothing: a delta lobe of weight 0, so a path ends there,
    and next-event estimation skips it."""

    columns, smooth, needs_wo = ("albedo",), False, False
    natural = Convention.PROJECTED  # delta: the density is a discrete probability in every convention

    @staticmethod
    def sample(P, wo, u, entering=None):
        m = u.shape[1]
        wi = np.zeros((3, m), np.float32)
        wi[2] = 1
        return BsdfSample(wi, np.zeros((3, m), np.float32), np.ones(m, np.float32), np.ones(m, bool))

    @staticmethod
    def eval(P, wo, wi, entering=None):
        return np.zeros((3, wi.shape[1]), np.float32)

    density = staticmethod(Mirror.density)

    @staticmethod
    def albedo(P):
        return P["albedo"]
