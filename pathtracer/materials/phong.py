"""The MTL normalised modified Phong lobe (Kd + Ks, exponent Ns).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.measures import Convention, Density
from pathtracer.core.vector import INV_PI, TWO_PI, orthonormal_basis, stack3
from pathtracer.core.warps import square_to_cosine_hemisphere
from pathtracer.materials.base import F0_, F1_, BsdfSample, Lobe, _luminance


class Phong(Lobe):
    """MTL Kd + Ks: f = Kd/pi + Ks (n + 2)/(2 pi) max(0, cos a)^n, a the angle between wi and the
    mirror direction of wo (the normalised modified Phong model, Lafortune & Willems 1994).
    The specular lobe is sampled around the mirror direction, p_sa = (n + 1)/(2 pi) cos^n a,
    chosen with probability lum(Ks) / (lum(Kd) + lum(Ks))."""

    columns, smooth, needs_wo = ("albedo", "specular", "exponent"), True, True
    natural = Convention.SOLID_ANGLE  # the lobe's p_sa = (n + 1)/(2 pi) cos^n

    @staticmethod
    def _p_spec(P):
        kd, ks = _luminance(P.albedo), _luminance(P.specular)
        total = kd + ks
        return np.where(total > 0, ks / np.where(total > 0, total, F1_), F0_).astype(np.float32)

    @staticmethod
    def sample(P, wo, u, entering=None):
        n = P.exponent
        p_spec = Phong._p_spec(P)
        spec = u[2] < p_spec
        x, y, z = square_to_cosine_hemisphere(u[0], u[1])
        wi = stack3(x, y, z)
        s = np.flatnonzero(spec)
        if len(s):
            r = stack3(-wo[0, s], -wo[1, s], wo[2, s])
            cos_a = np.power(u[0][s], F1_ / (n[s] + F1_))
            sin_a = np.sqrt(np.maximum(F1_ - cos_a * cos_a, F0_))
            phi = TWO_PI * u[1][s]
            t, b = orthonormal_basis(r)
            wi[:, s] = ((sin_a * np.cos(phi)) * t + (sin_a * np.sin(phi)) * b
                     + cos_a * r)
        return BsdfSample(wi, None, Phong._density(P, wo, wi, p_spec), np.zeros(wo.shape[1], bool),
                          Phong.eval(P, wo, wi), wi[2] <= 0)

    @staticmethod
    def _cos_alpha(wo, wi):
        return np.maximum(-wo[0] * wi[0] - wo[1] * wi[1] + wo[2] * wi[2], F0_)

    @staticmethod
    def eval(P, wo, wi, entering=None):
        n = P.exponent
        lobe = (n + np.float32(2.0)) * np.float32(0.5) * INV_PI * np.power(Phong._cos_alpha(wo, wi), n)
        f = P.albedo * INV_PI + P.specular * lobe
        valid = (wo[2] > 0) & (wi[2] > 0)
        return np.where(valid, f, F0_).astype(np.float32)

    @staticmethod
    def _density(P, wo, wi, p_spec):
        """p_spec p_sa(lobe) + (1 - p_spec) p_perp(cosine, 1/pi)."""
        n = P.exponent
        lobe_sa = (n + F1_) * np.float32(0.5) * INV_PI * np.power(Phong._cos_alpha(wo, wi), n)
        return Density(sa=p_spec * lobe_sa, proj=INV_PI, q=F1_ - p_spec, valid=wi[2] > 0)

    @staticmethod
    def density(P, wo, wi, entering=None):
        return Phong._density(P, wo, wi, Phong._p_spec(P))

    @staticmethod
    def albedo(P):
        return np.minimum(P.albedo + P.specular, F1_)  # Kd + Ks
