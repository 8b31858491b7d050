"""Delta lobes: the perfect mirror and the smooth dielectric interface.
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.measures import Convention, Density
from pathtracer.core.vector import stack3
from pathtracer.materials.base import F0_, F1_, BsdfSample, Lobe
from pathtracer.materials.fresnel import fresnel_dielectric


class Mirror(Lobe):
    """Perfect specular reflection, weight = tint (delta; density = discrete probability 1)."""

    columns, smooth, needs_wo = ("specular",), False, True
    natural = Convention.PROJECTED  # delta: the density is a discrete probability in every convention

    @staticmethod
    def sample(P, wo, u, entering=None):
        wi = stack3(-wo[0], -wo[1], wo[2])
        m = wo.shape[1]
        return BsdfSample(wi, P.specular.astype(np.float32, copy=True), np.ones(m, np.float32), np.ones(m, bool))

    @staticmethod
    def eval(P, wo, wi, entering=None):
        return np.zeros((3, wo.shape[1]), np.float32)

    @staticmethod
    def density(P, wo, wi, entering=None):
        return Density(proj=F0_)  # no direction but the mirror one: 0 almost everywhere

    @staticmethod
    def albedo(P):
        return P.specular


class Dielectric(Lobe):
    """Smooth dielectric interface: delta reflection with probability F (exact Fresnel), delta
    refraction otherwise. Refracted radiance is scaled by 1/eta^2 (eta = eta_t/eta_i seen from wo):
    radiance is not invariant across an interface, pbrt-v4's TransportMode::Radiance."""

    columns, smooth, needs_wo = ("specular", "ior"), False, True
    natural = Convention.PROJECTED  # delta: the density is a discrete probability in every convention
    transmits = True

    @staticmethod
    def sample(P, wo, u, entering):
        ior = P.ior
        eta = np.where(entering, ior, F1_ / ior).astype(np.float32)
        f, cos_t = fresnel_dielectric(wo[2], eta)
        refl = u[2] < f
        inv_eta = F1_ / eta
        wi = np.where(refl, stack3(-wo[0], -wo[1], wo[2]),
                      stack3(-wo[0] * inv_eta, -wo[1] * inv_eta, -cos_t)).astype(np.float32)
        # 1/eta^2 straight from the index (ior^2 or 1/ior^2), not as (1/(1/ior))^2: then going in
        # and out again multiplies to exactly 1 in float32 for common indices such as 1.5
        ior2 = ior * ior
        scale = np.where(refl, F1_, np.where(entering, F1_ / ior2, ior2))
        weight = P.specular * scale
        density = np.where(refl, f, F1_ - f).astype(np.float32)
        return BsdfSample(wi, weight.astype(np.float32), density, np.ones(wo.shape[1], bool))

    eval = staticmethod(Mirror.eval)
    density = staticmethod(Mirror.density)
    albedo = staticmethod(Mirror.albedo)

    @staticmethod
    def eta_squared(P, wi, entering):
        """(eta_t / eta_i)^2 of refracted samples (wi below), 1 for reflected ones: the factor the
        1/eta^2 radiance scaling took off the weight, for Russian roulette's eta scale."""
        ior2 = P.ior * P.ior
        return np.where(wi[2] < 0, np.where(entering, ior2, F1_ / ior2), F1_).astype(np.float32)
