"""The guided BSDF sample: a one-sample mixture of the guide (integrator/guiding.py SDTree) and a
smooth lobe, and the records that train the guide.

At a lane whose spatial leaf has learned something, the direction comes from the guide with
probability alpha (guiding.GUIDE_FRACTION), else from the lobe; its density is the mixture's,

    p_sa = alpha p_guide_sa + (1 - alpha) p_lobe_sa,  p_proj = p_sa / |cos theta|,

stated as a measures.Density (sa = alpha p_guide + (1 - alpha) sa_lobe, proj = proj_lobe with
q = (1 - alpha) q_lobe), so that every pdf convention and MIS against next-event estimation see
the exact density of the direction taken, and the weight is f |cos| / p_sa (f / p_proj). Lanes of
leaves with nothing learned, and delta lobes, are sampled by the lobe alone, as without a guide.

Training records: at every smooth vertex, the point, the direction taken, its p_sa and the
throughput after the bounce; when the path ends, the radiance that arrived along the direction
is (what the path added to the image after the vertex) / (throughput after it), and the record's
value is its mean over the channels / p_sa (Mueller et al.'s estimate of the incident radiance
integrated over a cell). Radiance next-event estimation brings in at the vertex itself is not
in it (the guide learns what the BSDF sample must find, MIS-weighted).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.measures import Convention, Density, density_in, estimator_weight
from pathtracer.core.vector import dot, stack3
from pathtracer.integrator.guiding import GUIDE_FRACTION

F1 = np.float32(1.0)
SAMPLE_GUIDE = True  # False: the guide drives Russian roulette only (benchmarks/guiding.py compares)


def mixture_density(density: Density, p_guide_sa: np.ndarray, alpha: np.ndarray) -> Density:
    """The Density alpha p_guide + (1 - alpha) p_lobe of lanes whose lobe density is `density`,
    p_guide_sa (m,) per unit solid angle, alpha (m,) float32."""
    sa, proj, q, valid = density
    keep = (F1 - alpha) if valid is None else np.where(valid, F1 - alpha, np.float32(0.0))
    mixed_sa = alpha * p_guide_sa if sa is None else alpha * p_guide_sa + keep * sa
    mixed_q = None if proj is None else keep if q is None else keep * q
    return Density(sa=mixed_sa.astype(np.float32), proj=proj, q=mixed_q)


def to_local(d: np.ndarray, tangent, bitangent, shade) -> np.ndarray:
    return stack3(dot(d, tangent), dot(d, bitangent), dot(d, shade))


def to_world(w: np.ndarray, tangent, bitangent, shade) -> np.ndarray:
    d = tangent * w[0]
    d += bitangent * w[1]
    d += shade * w[2]
    return d


class GuidedLanes:
    """The guide at a bounce's lanes: guide (SDTree), leaf (m,) the spatial leaf of each hit,
    guided (m,) bool whether that leaf's tree has learned something, and where `fold` (m,) bool
    (lobes that only reflect) the guide folded onto the hemisphere of the shading normal `normal`
    (3, m): a guide sample d below it is mirrored, d - 2 (d . n) n, so none is wasted below a
    surface that only reflects; the folded density is p(w) + p(mirror of w) above, 0 below."""

    def __init__(self, guide, p: np.ndarray, normal: np.ndarray, fold: np.ndarray) -> None:
        self.guide, self.normal, self.fold = guide, normal, fold
        self.leaf = guide.leaf_of(p)
        self.guided = guide.is_guided(self.leaf) & SAMPLE_GUIDE

    def alpha(self, lanes) -> np.ndarray:
        """(k,) float32 the probability of the guide at `lanes`: alpha where guided, else 0."""
        return np.where(self.guided[lanes], GUIDE_FRACTION, np.float32(0.0))

    def sample(self, lanes, u: np.ndarray) -> np.ndarray:
        """World directions (3, k) from the guide at `lanes` (u (4, k) float64), folded where fold."""
        d = self.guide.sample(self.leaf[lanes], u)
        n = self.normal[:, lanes]
        cos = dot(d, n)
        flip = np.flatnonzero((cos < 0) & self.fold[lanes])
        if len(flip):
            d[:, flip] -= (2 * cos[flip]) * n[:, flip]
        return d

    def pdf_sa(self, lanes, d: np.ndarray) -> np.ndarray:
        """(k,) float32 the density per unit solid angle of world directions d (3, k) at `lanes`
        (folded lanes: p(d) + p(mirror of d) above the surface, 0 below, not looked up)."""
        leaf, fold = self.leaf.take(lanes), self.fold.take(lanes)
        n = self.normal.take(lanes, axis=1)
        cos = dot(d, n)
        p = self.guide.pdf_sa(leaf, d)  # every lane looked up: cheaper than gathering the ones that count
        up = fold & (cos > 0)
        p *= ~fold | up
        if up.any():
            mirrored = n * (-2 * cos)
            mirrored += d
            p += up * self.guide.pdf_sa(leaf, mirrored)
        return p

    def density(self, lobe_density: Density, lanes, d_world: np.ndarray) -> Density:
        """The mixture Density at `lanes` for world directions d_world (3, k), the lobe's being
        lobe_density (lanes not guided: alpha = 0, the lobe's own values)."""
        alpha = self.alpha(lanes)
        p_guide = np.zeros(len(alpha), np.float32)
        g = np.flatnonzero(alpha > 0)
        if len(g):
            p_guide[g] = self.pdf_sa(lanes[g], d_world[:, g])
        return mixture_density(lobe_density, p_guide, alpha)


def mix(kind: tuple, sample, frame: tuple, lanes: np.ndarray, guide: GuidedLanes, rng, measure: Convention) -> tuple:
    """The lobe's sample (a BsdfSample at one kind's lanes, `lanes` their indices in the bounce;
    kind = (lobe, P, wo, entering) there) turned into the mixture's at its guided lanes: (rows, wi (3, k), weight (3, k), density (k,)
    in `measure`, p_sa (k,)) for rows, the positions within the kind of the lanes guided (empty:
    none is, the lobe's sample stands; slice(None): all are). frame: (tangent, bitangent, shade) (3, m) of the kind."""
    lobe, P, wo, entering = kind
    rows = np.flatnonzero(guide.guided[lanes])
    if not len(rows):
        return rows, None, None, None, None
    if len(rows) == len(lanes):  # every lane guided (the common case): views, no gathers
        rows, at, Pg, wo_g, ent, (tangent, bitangent, shade) = slice(None), lanes, P, wo, entering, frame
    else:
        at = lanes[rows]
        Pg, wo_g, ent = P.take(rows), None if wo is None else wo[:, rows], None if entering is None else entering[rows]
        tangent, bitangent, shade = (v[:, rows] for v in frame)
    wi = sample.wi[:, rows].copy()
    pick = np.flatnonzero(rng.random(len(at), dtype=np.float32) < GUIDE_FRACTION)
    if len(pick):
        d = guide.sample(at[pick], rng.random((4, len(pick))))
        wi[:, pick] = to_local(d, tangent[:, pick], bitangent[:, pick], shade[:, pick])
    d_world = to_world(wi, tangent, bitangent, shade)
    mixed = guide.density(lobe.density(Pg, wo_g, wi, ent), at, d_world)
    density = density_in(mixed, wi[2], measure)
    weight = estimator_weight(lobe.eval(Pg, wo_g, wi, ent), wi[2], density, measure)
    if sample.invalid is not None:  # the lobe's failed samples stay failed (the guide's are new)
        failed = sample.invalid[rows]
        failed[pick] = False
        weight[:, failed] = 0
    p_sa = density_in(mixed, wi[2], Convention.SOLID_ANGLE)
    return rows, wi, weight, density, p_sa


class Recorder:
    """The training records of one batch (see the module): add() at each bounce, values() at the end."""

    def __init__(self) -> None:
        self.parts = []  # (lanes, p, d, p_sa, beta, result at lanes when recorded)

    def add(self, lanes, p, d, p_sa, beta, result: np.ndarray, leaf=None) -> None:
        """A bounce's vertices (leaf: their spatial leaves where known, else None)."""
        keep = np.flatnonzero((p_sa > 0) & (beta.max(axis=0) > 0))
        if len(keep):
            at = lanes[keep]
            self.parts.append((at, p[:, keep], d[:, keep], p_sa[keep], beta[:, keep], result[:, at].copy(),
                               None if leaf is None else leaf[keep]))

    def records(self, result: np.ndarray) -> tuple:
        """(p (3, k), d (3, k), value (k,) float64, arrived (k,) float64, leaf (k,) or None): every
        record's radiance estimate (channel mean) / p_sa, the estimate itself, and the spatial
        leaves where every bounce knew them."""
        if not self.parts:
            return np.zeros((3, 0), np.float32), np.zeros((3, 0), np.float32), np.zeros(0), np.zeros(0), None
        p, d, arrived = [], [], []
        for at, p_k, d_k, p_sa, beta, before, _ in self.parts:
            p.append(p_k)
            d.append(d_k)
            arrived.append(np.maximum(((result[:, at].astype(np.float64) - before) / beta).mean(axis=0), 0.0))
        p_sa = np.concatenate([part[3] for part in self.parts])
        arrived = np.concatenate(arrived)
        leaves = [part[6] for part in self.parts]
        leaf = None if any(x is None for x in leaves) else np.concatenate(leaves)
        return np.concatenate(p, axis=1), np.concatenate(d, axis=1), arrived / p_sa, arrived, leaf
