"""BSDF lobes, one class per material kind, vectorised over lanes.

Every lobe works in a local frame whose +z is the shading normal turned towards the outgoing
direction wo (so wo_z >= 0), directions and colours (3, m) component-major; ``entering`` (m,) bool says whether wo is on the front (outside)
side of the surface, which dielectrics need. ``P`` is a dict of per-lane material columns ((m,) or (3, m)).

The interface is ``Lobe`` (a Protocol, below):

- ``sample(P, wo, u, entering)`` -> BsdfSample: the direction, its density in the lobe's natural
  measures (a measures.Density), and its weight where the lobe states it exactly (else f).
- ``eval(P, wo, wi, entering)`` -> f (3, m), *without* the cosine (0 for delta components).
- ``density(P, wo, wi, entering)`` -> the measures.Density of wi, what ``sample`` reports.
Lobes with ``smooth = False`` are purely delta: next-event estimation skips them.

Lobes know no pdf convention: ``sample_in`` and ``density_in`` below state a lobe's sample or
density in one, by measures.sample_in / measures.density_in (the one place measures change).
"""
from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from pathtracer.core.measures import Convention, Density
from pathtracer.core.measures import density_in as _density_in
from pathtracer.core.measures import reported as measures_reported
from pathtracer.core.measures import sample_in as _sample_in
from pathtracer.core.vector import LUMINANCE, dot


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


class Lobe(Protocol):
    """The interface every material kind's lobe implements (static methods, vectorised over lanes).

    kind : the scene.scene.KIND_* it renders; columns : the material columns its P dict holds;
    smooth : False for purely delta lobes (next-event estimation skips them); needs_wo : whether
    it reads wo; natural : the measure its sampling is exact in (the one FLAGGED keeps);
    transmits : True if it can sample wi below the surface (then eta_squared() gives the
    (eta_t / eta_i)^2 of refracted samples, for Russian roulette's eta scale); prepare(P, wo),
    optional: adds to P what depends on wo alone (e.g. ALBEDO_WO), once per interaction, for the
    sample, eval and density calls that follow at the same lanes and wo (P sub-gathered with them)."""

    kind: int
    columns: tuple
    smooth: bool
    needs_wo: bool
    natural: Convention

    def sample(self, P: dict, wo, u, entering) -> BsdfSample: ...

    def eval(self, P: dict, wo, wi, entering) -> np.ndarray: ...  # f (3, m), without the cosine

    def density(self, P: dict, wo, wi, entering) -> Density: ...  # what sample reports for wi

    def albedo(self, P: dict) -> np.ndarray: ...  # (3, m) reflectance colour, for the albedo AOV


class Sampled(NamedTuple):
    """A BsdfSample stated in a pdf convention: wi, weight (3, m), density (m,) float32 in the
    convention's measure (p_sa, p_proj or 1/p_proj; FLAGGED: the lobe's natural), delta (m,)."""

    wi: np.ndarray
    weight: np.ndarray
    density: np.ndarray
    delta: np.ndarray


def sample_in(lobe, P: dict, wo, u, convention: Convention, entering=None) -> Sampled:
    """lobe.sample stated in the convention (measures.sample_in converts)."""
    s = lobe.sample(P, wo, u, entering)
    weight, density = _sample_in(s, lobe.natural, convention, lambda: lobe.eval(P, wo, s.wi, entering))
    return Sampled(s.wi, weight, density, s.delta)


def density_in(lobe, P: dict, wo, wi, convention: Convention, entering=None) -> np.ndarray:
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
    for group in getattr(lobe, "optional", ()):
        values = getattr(materials, group[0], None)
        if values is not None and np.any(values[of_kind] > 0):
            columns = columns + group
    return columns
