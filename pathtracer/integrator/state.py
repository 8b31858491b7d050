"""The integrator's struct-of-arrays records: PathState (the paths alive) and Interaction (their hits).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from pathtracer.core.vector import take

Lanes = np.ndarray    # (m,): one value per lane
Vectors = np.ndarray  # (3, m) float32: one vector or colour per lane, component-major


@dataclass
class PathState:
    """The paths still alive, m lanes:

    lane (m,) int64          the column of the batch result the path adds to
    origin (3, m) float32    where the next ray starts (None once the ray is traced)
    direction (3, m) float32 its unit direction
    beta (3, m) float32      throughput: the product of the estimator weights so far
    density (m,) float32     density of the last BSDF sample, in the convention's measure (under
                             FLAGGED in the lobe's own: per solid angle where density_sa, else per
                             projected solid angle)
    cos (m,) float32         |cos theta| of that sample at its vertex (p_area -> the BSDF measure)
    no_mis (m,) bool         count the emission the ray finds with full weight: the camera ray, a
                             delta lobe's sample, or a transmitted one where NEE lit the wo side only
    density_sa (m,) bool     FLAGGED only (else None): density is p_sa, not p_proj
    eta_scale (m,) float32   product of (eta_t / eta_i)^2 over refractions, with which Russian
                             roulette undoes the 1/eta^2 radiance scaling (None: no refraction)
    aov_pending (m,) bool    AOVs asked for (else None): the albedo and normal are still to be
                             recorded (the camera ray, and delta bounces since it)
    sigma_a (3, m) float32   absorption coefficient per unit length of the medium the ray travels
                             in (0: vacuum; None: no used material absorbs)
    prev_p, prev_n (3, m)    the last vertex's point and shading normal, where triangle lights are
                             sampled by solid angle (the MIS density of a light hit depends on
                             them; None otherwise)
    """

    lane: Lanes
    origin: Vectors | None
    direction: Vectors
    beta: Vectors
    density: Lanes
    cos: Lanes
    no_mis: Lanes
    density_sa: Lanes | None = None
    eta_scale: Lanes | None = None
    aov_pending: Lanes | None = None
    sigma_a: Vectors | None = None
    prev_p: Vectors | None = None
    prev_n: Vectors | None = None

    @staticmethod
    def start(origin, direction, per_lane_measure: bool, refracts: bool, aovs: bool = False) -> "PathState":
        """Camera rays: throughput 1, emission counted with full weight."""
        n = direction.shape[1]
        return PathState(lane=np.arange(n), origin=np.asarray(origin, dtype=np.float32),
                         direction=np.ascontiguousarray(direction, dtype=np.float32),
                         beta=np.ones((3, n), dtype=np.float32), density=np.zeros(n, dtype=np.float32),
                         cos=np.ones(n, dtype=np.float32), no_mis=np.ones(n, dtype=bool),
                         density_sa=np.zeros(n, dtype=bool) if per_lane_measure else None,
                         eta_scale=np.ones(n, dtype=np.float32) if refracts else None,
                         aov_pending=np.ones(n, dtype=bool) if aovs else None)

    def compact(self, idx: np.ndarray) -> "PathState":
        """The lanes idx of every field (fields that are None stay None)."""
        return PathState(**{f.name: None if (v := getattr(self, f.name)) is None else take(v, idx)
                            for f in fields(self)})


@dataclass
class Interaction:
    """The hits of the lanes of one bounce, m lanes (fields after `mat` are set by the surface stage):

    t, prim, bu, bv (m,)        hit distance, triangle, barycentrics (p = v0 + bu e1 + bv e2)
    tri (13, m) float32         the hit triangles' rows of the integrator's table (v0, e1, e2, n, err)
    p (3, m) float32            hit point; cos_o (m,): -dir . n_g, > 0 on the front face
    mat (m,) int32              material
    normal, shade (3, m)        geometric and shading normal, both turned towards wo
    tangent, bitangent (3, m)   the shading frame; wo_local (3, m) wo in it (None if no lobe needs it)
    entering (m,) bool          wo on the front face (outside a dielectric)
    eps (m,), origin (3, m)     the ray offset and p + eps n: where reflected and shadow rays start
    below (3, m) or None        p - eps n: where refracted rays and shadow rays below start (None:
                                no lobe transmits)
    rank (m,) int8 or None      per lane, the rank of its material's kind in the integrator's kinds
                                (smooth kinds first; None: one kind in the scene)
    groups                      [(lobe, lanes (a slice: the escape stage leaves the lanes in kind
                                order), parameters P)] per kind
    smooth_end int or None      the lanes [0, smooth_end) are those of smooth kinds (None: all)
    guided                      integrator/guided.py GuidedLanes: the guide at these lanes (None:
                                no guide)
    """

    t: Lanes
    prim: Lanes
    bu: Lanes
    bv: Lanes
    tri: np.ndarray  # (13, m) float32
    p: Vectors
    cos_o: Lanes
    mat: Lanes
    normal: Vectors = None
    shade: Vectors = None
    tangent: Vectors = None
    bitangent: Vectors = None
    wo_local: Vectors = None
    entering: Lanes = None
    eps: Lanes = None
    origin: Vectors = None
    below: Vectors = None
    rank: Lanes = None
    groups: list = None
    smooth_end: int | None = None
    guided: object = None
