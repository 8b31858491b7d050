"""The Lobe interface: what every material kind's lobe does (sample, eval, density, albedo: static
methods vectorised over lanes) and what it declares (the columns it reads, whether it is smooth,
transmits or reads wo, the measure its sampling is exact in), so that the integrator asks a lobe
instead of probing it for attributes or reading material columns by name (pbrt-v4's
Material::GetBxDF and BxDF flags). One module a lobe family; materials/registry.py gives each
lobe its kind.

Every lobe works in a local frame whose +z is the shading normal turned towards the outgoing
direction wo (so wo_z >= 0), directions and colours (3, m) component-major; ``entering`` (m,) bool
says whether wo is on the front (outside) side of the surface, which dielectrics need. ``P`` is the
record of per-lane material columns ((m,) or (3, m): materials/params.py Parameters), made by the
lobe's ``parameters``.

- ``sample(P, wo, u, entering)`` -> BsdfSample: the direction, its density in the lobe's natural
  measures (a measures.Density), and its weight where the lobe states it exactly (else f).
- ``eval(P, wo, wi, entering)`` -> f (3, m), *without* the cosine (0 for delta components).
- ``density(P, wo, wi, entering)`` -> the measures.Density of wi, what ``sample`` reports.

Lobes know no pdf convention: ``sample_in`` and ``density_in`` below state a lobe's sample or
density in one, by measures.sample_in / measures.density_in (the one place measures change).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pathtracer.core.measures import Convention, Density
from pathtracer.core.measures import density_in as _density_in
from pathtracer.core.measures import reported as measures_reported
from pathtracer.core.measures import sample_in as _sample_in
from pathtracer.core.vector import LUMINANCE, dot
from pathtracer.materials.params import Parameters, params


class BsdfSample(NamedTuple):
    """A sample of m lanes: wi (3, m) float32 the sampled direction in the local frame; weight
    (3, m) float32 the estimator weight f |cos| / p_sa = f / p_proj in the lobe's natural measure
    (None: to be computed from f); density a measures.Density, or for delta components (m,) float32
    the discrete probability of the component chosen; delta (m,) bool; f (3, m) the BSDF value
    (None: weight given, or computed by eval if another measure asks for it); invalid (m,) bool
    lanes whose sample failed (weight 0), or None."""

    wi: np.ndarray
    weight: np.ndarray | None
    density: Density | np.ndarray
    delta: np.ndarray
    f: np.ndarray | None = None
    invalid: np.ndarray | None = None


class Surface(NamedTuple):
    """One kind's lanes at the surface stage, what its lobe's parameters are made from: the hits
    mat, prim, bu, bv (m,); the shading frame shade, tangent, bitangent (3, m); the geometric normal
    facing wo (3, m) and cos_o (m,), > 0 on the front face; the ray's direction (3, m), and wo
    (3, m) in the local frame, or None where no lobe of the scene reads wo."""

    mat: np.ndarray
    prim: np.ndarray
    bu: np.ndarray
    bv: np.ndarray
    shade: np.ndarray
    tangent: np.ndarray
    bitangent: np.ndarray
    normal: np.ndarray
    cos_o: np.ndarray
    direction: np.ndarray
    wo: np.ndarray | None

    @property
    def hit(self) -> tuple:
        return self.mat, self.prim, self.bu, self.bv


class Lobe:
    """The base of every material kind's lobe: static methods vectorised over lanes, and what the
    lobe can do declared as class attributes (defaults here), which the integrator reads:

    columns    the material columns its parameters hold (scene/materials.py COLUMNS)
    optional   column groups it also reads where a material of its kind has the group's first > 0
    smooth     False for purely delta lobes (next-event estimation skips them)
    needs_wo   whether it reads wo
    natural    the measure its sampling is exact in (the one FLAGGED keeps)
    transmits  whether it can sample wi below the surface; then eta_squared gives the
               (eta_t / eta_i)^2 of refracted samples (Russian roulette's eta scale), and
               lights_below, refracts_into_volume and absorption say where, per material
    emission_times_vertex_colour  its emission is its base colour, so the vertex colour (glTF
               COLOR_0, which multiplies base colours) multiplies its emission too
    """

    columns: tuple = ()
    optional: tuple = ()
    smooth: bool = True
    needs_wo: bool = True
    natural: Convention = Convention.PROJECTED
    transmits: bool = False
    emission_times_vertex_colour: bool = False

    @staticmethod
    def sample(P: Parameters, wo, u, entering) -> BsdfSample:
        raise NotImplementedError

    @staticmethod
    def eval(P: Parameters, wo, wi, entering) -> np.ndarray:
        """f (3, m), without the cosine."""
        raise NotImplementedError

    @staticmethod
    def density(P: Parameters, wo, wi, entering) -> Density:
        """What sample reports for wi."""
        raise NotImplementedError

    @staticmethod
    def albedo(P: Parameters) -> np.ndarray:
        """(3, m) reflectance colour, for the albedo AOV."""
        raise NotImplementedError

    @classmethod
    def parameters(cls, scene, frames, columns: tuple, surface: Surface) -> Parameters:
        """P at the surface's lanes: `columns` (lobe_columns) gathered with their textures
        (materials/params.py), then what prepare adds (frames: the scene's materials/frames.py
        ShadingFrames, for lobes that need more of the frame than its normal)."""
        P = params(scene, columns, *surface.hit)
        cls.prepare(P, surface.wo)
        return P

    @staticmethod
    def prepare(P: Parameters, wo) -> None:
        """Adds to P what depends on wo alone (e.g. albedo_wo), once per interaction, for the
        sample, eval and density calls that follow at the same lanes and wo (P sub-gathered with
        them); nothing by default."""

    @staticmethod
    def eta_squared(P: Parameters, wi, entering):
        """(eta_t / eta_i)^2 (m,) float32 of samples wi, or None: the lobe refracts nothing."""
        return None

    @classmethod
    def lights_below(cls, materials) -> np.ndarray:
        """(n,) bool per material: next-event estimation samples lights below the surface too, and
        MIS-weights them against the lobe's transmitted samples (a smooth lobe that transmits)."""
        return np.full(len(materials), cls.transmits and cls.smooth)

    @classmethod
    def refracts_into_volume(cls, materials) -> np.ndarray:
        """(n,) bool per material: a ray refracted through the surface enters or leaves a volume
        (not a thin wall)."""
        return np.full(len(materials), cls.transmits)

    @classmethod
    def absorption(cls, materials) -> np.ndarray:
        """(n, 3) float32 per material: the absorption coefficient sigma_a per unit length inside
        its volume (Beer-Lambert), 0 where it has none."""
        sigma = materials.sigma_a if materials.sigma_a is not None else np.zeros((len(materials), 3))
        return np.where(cls.refracts_into_volume(materials)[:, None], sigma, 0).astype(np.float32)


class Sampled(NamedTuple):
    """A BsdfSample stated in a pdf convention: wi, weight (3, m), density (m,) float32 in the
    convention's measure (p_sa, p_proj or 1/p_proj; FLAGGED: the lobe's natural), delta (m,)."""

    wi: np.ndarray
    weight: np.ndarray
    density: np.ndarray
    delta: np.ndarray


def sample_in(lobe, P: Parameters, wo, u, convention: Convention, entering=None) -> Sampled:
    """lobe.sample stated in the convention (measures.sample_in converts)."""
    s = lobe.sample(P, wo, u, entering)
    weight, density = _sample_in(s, lobe.natural, convention, lambda: lobe.eval(P, wo, s.wi, entering))
    return Sampled(s.wi, weight, density, s.delta)


def density_in(lobe, P: Parameters, wo, wi, convention: Convention, entering=None) -> np.ndarray:
    """lobe.density as (m,) float32 in the convention (FLAGGED: the lobe's natural measure)."""
    return _density_in(lobe.density(P, wo, wi, entering), wi[2], measures_reported(lobe.natural, convention))


F0_ = np.float32(0.0)
F1_ = np.float32(1.0)
_LUMINANCE32 = LUMINANCE.astype(np.float32)


def _luminance(rgb: np.ndarray) -> np.ndarray:
    """(m,) float32 luminance of (3, m) float32 colours."""
    return rgb[0] * _LUMINANCE32[0] + rgb[1] * _LUMINANCE32[1] + rgb[2] * _LUMINANCE32[2]


def _normalized(v):
    """v / |v| per lane (0 stays 0): half vectors."""
    return v / np.maximum(np.sqrt(dot(v, v)), np.float32(1e-30))


MIRROR_Z = np.float32([1, 1, -1])[:, None]  # w -> (w_x, w_y, -w_z): reflection through the surface


def lobe_columns(lobe, materials, kind: int) -> tuple:
    """The columns the integrator gathers for `lobe`: its columns, and each of its optional groups
    whose first column is > 0 in some material of `kind` (a feature no material has costs no gather)."""
    columns = lobe.columns
    of_kind = materials.kind == kind
    for group in lobe.optional:
        values = getattr(materials, group[0], None)
        if values is not None and np.any(values[of_kind] > 0):
            columns = columns + group
    return columns
