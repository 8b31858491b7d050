"""BSDF lobes, one class per material kind, all vectorised over lanes.

Convention of the project (see measures.py for the three integrator conventions):
- ``sample(params, u1, u2, convention)`` -> (wi_local (n, 3), weight (n, 3), density (n,))
  where ``density`` is in the convention's measure (p_sa, p_proj or 1/p_proj) and
  ``weight`` is the estimator weight f |cos| / p_sa = f / p_proj.
- ``eval(params, cos_i)`` -> f (n, 3), *without* the cosine.
- ``density(cos_i, convention)`` -> (n,) the density ``sample`` would report for wi.
Local frames have the shading normal on +z and the outgoing direction above it.
"""
from __future__ import annotations

import numpy as np

from .measures import Convention, estimator_weight
from .sampling import INV_PI, PI, cosine_hemisphere_pdf_proj, cosine_hemisphere_pdf_sa, \
    square_to_cosine_hemisphere
from .scene import KIND_DIFFUSE


class Diffuse:
    """Lambertian reflection f = albedo / pi, sampled cosine-weighted (p_perp = 1/pi)."""

    kind = KIND_DIFFUSE

    @staticmethod
    def sample(albedo: np.ndarray, u1: np.ndarray, u2: np.ndarray, convention: Convention):
        x, y, z = square_to_cosine_hemisphere(u1, u2)
        wi = np.stack([x, y, z], axis=1)
        if convention is Convention.PROJECTED:
            # f / p_perp = (albedo/pi) / (1/pi) = albedo exactly: no cosine, no division.
            density = np.full(len(u1), INV_PI, dtype=np.float32)
            return wi, albedo.astype(np.float32, copy=True), density
        density = Diffuse.density(z, convention)
        return wi, estimator_weight(Diffuse.eval(albedo, z), z, density, convention), density

    @staticmethod
    def eval(albedo: np.ndarray, cos_i: np.ndarray) -> np.ndarray:
        """f = albedo/pi for wi above the surface, 0 below (no cosine)."""
        return np.where((cos_i > 0)[:, None], albedo * INV_PI, np.float32(0.0)).astype(np.float32)

    @staticmethod
    def density(cos_i: np.ndarray, convention: Convention) -> np.ndarray:
        if convention is Convention.SOLID_ANGLE:
            return cosine_hemisphere_pdf_sa(cos_i)                       # cos/pi
        if convention is Convention.PROJECTED:
            return cosine_hemisphere_pdf_proj(cos_i)                     # 1/pi
        return np.where(cos_i > 0, PI, np.float32(0.0)).astype(np.float32)  # 1/p_perp = pi


LOBES = {KIND_DIFFUSE: Diffuse}
