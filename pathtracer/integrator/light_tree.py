"""A light tree over the emissive triangles, as pbrt-v4's BVHLightSampler (after Conty Estevez and
Kulla 2018, "Importance Sampling of Many Lights with Adaptive Tree Splitting"): a binary tree whose
nodes bound their lights' positions (a box), power and emission directions (a cone of normals
widened by the emission spread theta_e), so that each shading point (p, n) descends it choosing a
child by its importance phi cos(theta') cos(theta'_i) / d^2 and ends at one light with the product
of its choices as the probability.

Measures: `sample` and `probability` give P(light | p, n), a probability over the lights (the
caller divides by the triangle's area for a density per unit area). Both evaluate the same
importance of the same nodes in the same order, so the probability of the light a lane picked and
the probability recomputed for a BSDF-sampled hit of it are equal to the last bit.

The tree is built once on the host in float64 (pbrt-v4's split: the widest-cost-saving plane of
BUCKETS per axis by the surface-area-orientation heuristic, evaluated for all nodes of one depth
at once) and stored as flat float32 node arrays; traversal runs level by level over all lanes
together, in float32 (the two children of a node side by side, one gather per column).
"""
from __future__ import annotations

import numpy as np

BUCKETS = 12  # candidate split planes per axis and node (pbrt-v4)
MAX_DEPTH = 64  # a light's bit trail is one uint64


def cone_measure(cos_o: np.ndarray, cos_e: np.ndarray) -> np.ndarray:
    """pbrt-v4's M_Omega: the solid-angle-like measure of emission cone (theta_o) widened by
    theta_e, 2 pi (1 - cos theta_o) + pi/2 (2 theta_w sin theta_o - cos(theta_o - 2 theta_w)
    - 2 theta_o sin theta_o + cos theta_o), theta_w = min(theta_o + theta_e, pi). float64."""
    theta_o = np.arccos(np.clip(cos_o, -1.0, 1.0))
    theta_e = np.arccos(np.clip(cos_e, -1.0, 1.0))
    theta_w = np.minimum(theta_o + theta_e, np.pi)
    sin_o = np.sin(theta_o)
    return 2 * np.pi * (1 - cos_o) + np.pi / 2 * (2 * theta_w * sin_o - np.cos(theta_o - 2 * theta_w)
                                                  - 2 * theta_o * sin_o + cos_o)


def _unit_rows(v: np.ndarray):
    """(v / |v|, |v|) for rows of v (..., 3) float64, 0 where |v| = 0."""
    norm = np.sqrt(np.sum(v * v, axis=-1))
    return v / np.where(norm > 0, norm, 1.0)[..., None], norm


def union_cones(wa, cos_a, wb, cos_b):
    """The smallest cone holding cones (wa (m, 3) unit axes, cos_a (m,)) and (wb, cos_b), as
    pbrt-v4's DirectionCone Union; cos -1 is the whole sphere. float64."""
    theta_a, theta_b = np.arccos(np.clip(cos_a, -1, 1)), np.arccos(np.clip(cos_b, -1, 1))
    normal, sin_d = _unit_rows(np.cross(wa, wb))
    theta_d = np.arctan2(sin_d, np.sum(wa * wb, axis=-1))
    b_in_a = np.minimum(theta_d + theta_b, np.pi) <= theta_a
    a_in_b = ~b_in_a & (np.minimum(theta_d + theta_a, np.pi) <= theta_b)
    theta_o = (theta_a + theta_d + theta_b) / 2
    sphere = ~b_in_a & ~a_in_b & ((theta_o >= np.pi) | (sin_d == 0))
    # rotate wa towards wb by theta_o - theta_a about wa x wb: (wa x wb) x wa points at wb
    theta_r = (theta_o - theta_a)[:, None]
    w = wa * np.cos(theta_r) + np.cross(normal, wa) * np.sin(theta_r)
    w = np.where(b_in_a[:, None], wa, np.where(a_in_b[:, None], wb, w))
    cos = np.where(b_in_a, cos_a, np.where(a_in_b, cos_b, np.cos(theta_o)))
    return np.where(sphere[:, None], wa, w), np.where(sphere, -1.0, cos)


def _bucket_cones(axis_sum, key, axis, theta_o, size):
    """Per bucket (key (P,) of the lights (P,), size buckets): a cone holding its lights' cones,
    axis the normalised sum of their axes (m, 3), cos of the largest angle from it (1 if empty,
    -1 where the axes cancel)."""
    w, norm = _unit_rows(axis_sum)
    spread = np.arccos(np.clip(np.sum(w[key] * axis, axis=1), -1, 1)) + theta_o
    cos = np.ones(size)
    np.minimum.at(cos, key, np.cos(np.minimum(spread, np.pi)))
    return w, np.where(norm > 1e-9, cos, -1.0)


def _area_of_boxes(lo, hi):
    """Surface area of boxes (..., 3) float64, 0 for empty ones (lo > hi)."""
    e = np.maximum(hi - lo, 0.0)
    return 2 * (e[..., 0] * e[..., 1] + e[..., 1] * e[..., 2] + e[..., 2] * e[..., 0])


def _plane_costs(count, power, lo_b, hi_b, ce_b, axis_sum, w_b, theta_b) -> np.ndarray:
    """(n, BUCKETS - 1) pbrt-v4's cost of each plane between buckets, phi M_Omega area summed over
    the two sides, from per-bucket sums (n, BUCKETS[, 3]): count, power, box, cos theta_e, the sum
    of the axes and the bucket's cone (w_b, theta_b); inf where a side is empty."""
    n = len(count)
    cost = np.zeros((n, BUCKETS - 1))
    before = (np.arange(BUCKETS)[None, :] <= np.arange(BUCKETS - 1)[:, None])[None]  # (1, plane, bucket)
    for side in (0, 1):  # 0: buckets below the plane, 1: above (arrays reversed along buckets)
        f = (lambda a: a) if side == 0 else (lambda a: a[:, ::-1])
        cnt = np.cumsum(f(count), axis=1)[:, :-1]
        pw = np.cumsum(f(power), axis=1)[:, :-1]
        blo = np.minimum.accumulate(f(lo_b), axis=1)[:, :-1]
        bhi = np.maximum.accumulate(f(hi_b), axis=1)[:, :-1]
        ce = np.minimum.accumulate(f(ce_b), axis=1)[:, :-1]
        w, norm = _unit_rows(np.cumsum(f(axis_sum), axis=1)[:, :-1])  # (n, B-1, 3)
        # the cone of buckets 0..s: min over those buckets j of cos(angle(w_s, w_j) + theta_j)
        ang = np.arccos(np.clip(np.einsum("nsk,njk->nsj", w, f(w_b)), -1, 1)) + f(theta_b)[:, None, :]
        inside = before & (f(count) > 0)[:, None, :]
        cos = np.min(np.where(inside, np.cos(np.minimum(ang, np.pi)), 1.0), axis=2)
        cos = np.where(norm > 1e-9, cos, -1.0)
        with np.errstate(invalid="ignore"):
            part = np.where(cnt > 0, pw * cone_measure(cos, ce) * _area_of_boxes(blo, bhi), np.inf)
        cost += part if side == 0 else part[:, ::-1]
    return cost


def _bucket_sums(key, size, lo, hi, phi, axis, theta_o, cos_e):
    """Per bucket (key (P,) of each light, size buckets): count, power, box lo, hi, cos theta_e,
    the sum of the axes, the cone (w, theta) holding its lights' cones."""
    count = np.bincount(key, minlength=size)
    power = np.bincount(key, phi, minlength=size)
    lo_b, hi_b = np.full((size, 3), np.inf), np.full((size, 3), -np.inf)
    np.minimum.at(lo_b, key, lo)
    np.maximum.at(hi_b, key, hi)
    axis_sum = np.stack([np.bincount(key, axis[:, j], minlength=size) for j in range(3)], axis=1)
    w_b, cos_b = _bucket_cones(axis_sum, key, axis, theta_o, size)
    ce_b = np.ones(size)
    np.minimum.at(ce_b, key, cos_e)
    return count, power, lo_b, hi_b, ce_b, axis_sum, w_b, np.arccos(np.clip(cos_b, -1, 1))


def _splits(lights, seg, n, data):
    """For the n nodes of one depth (their lights `lights` (P,), seg (P,) the node of each):
    (dim (n,), plane (n,) in 1..BUCKETS-1, bucket (P, 3) of every light per axis, found (n,) bool)
    the split of least pbrt-v4 cost, phi M_Omega area for each side, times the node's longest
    extent over its extent on the axis; found False where no plane separates the centroids."""
    lo, hi, phi, axis, cos_o, cos_e = (x[lights] for x in data)
    theta_o = np.arccos(np.clip(cos_o, -1, 1))
    c = (lo + hi) / 2
    cmin, cmax = np.full((n, 3), np.inf), np.full((n, 3), -np.inf)
    np.minimum.at(cmin, seg, c)
    np.maximum.at(cmax, seg, c)
    blo, bhi = np.full((n, 3), np.inf), np.full((n, 3), -np.inf)
    np.minimum.at(blo, seg, lo)
    np.maximum.at(bhi, seg, hi)
    diag = bhi - blo
    best = np.full(n, np.inf)
    dim, plane = np.zeros(n, np.int64), np.ones(n, np.int64)
    bucket = np.zeros((len(lights), 3), np.int64)
    for d in range(3):
        ext = cmax[:, d] - cmin[:, d]
        ok = ext > 0
        scale = BUCKETS / np.where(ok, ext, 1.0)
        bucket[:, d] = np.clip(((c[:, d] - cmin[seg, d]) * scale[seg]).astype(np.int64), 0, BUCKETS - 1)
        sums = _bucket_sums(seg * BUCKETS + bucket[:, d], n * BUCKETS, lo, hi, phi, axis, theta_o, cos_e)
        cost = _plane_costs(*(x.reshape(n, BUCKETS, *x.shape[1:]) for x in sums))
        with np.errstate(invalid="ignore", divide="ignore"):
            kr = np.max(diag, axis=1) / diag[:, d]
        cost = np.where(ok[:, None], cost * kr[:, None], np.inf)
        s = np.argmin(cost, axis=1)
        c_min = cost[np.arange(n), s]
        better = c_min < best
        best[better], dim[better], plane[better] = c_min[better], d, s[better] + 1
    return dim, plane, bucket, np.isfinite(best)


def _chosen(p0: np.ndarray, second: np.ndarray) -> np.ndarray:
    """The probability of the child taken, p0 for the first, 1 - p0 for the second (exact: one
    term is 0); float32."""
    return p0 * ~second + (np.float32(1.0) - p0) * second


def _choose(u: np.ndarray, p0: np.ndarray):
    """(second (m,) bool: u >= p0, the probability of the child taken, u's remainder in [0, 1)
    within it, float32)."""
    second = ~(u < p0)
    chosen = _chosen(p0, second)
    with np.errstate(divide="ignore", invalid="ignore"):
        rest = np.minimum((u - p0 * second) / chosen, np.float32(1 - 2.0 ** -24))
    return second, chosen, rest


class LightTree:
    """Flat binary tree over k lights (k >= 2): node 0 the root, the children of node i at
    child[i] and child[i] + 1 (-1 for a leaf), light[i] the light of leaf i.

    Node arrays, float32: centre (3, N), radius2 (N,) (the squared half diagonal of the box: the
    bounding sphere, and the least squared distance importance uses), phi (N,), axis (3, N),
    cos_o, sin_o, cos_e (N,). Per light: trail (k,) uint64, the child taken at each depth (bit d
    for depth d, 1 = second child), and depth (k,).

    Twins: two leaves under one node with the same bounds (the two triangles of a quad split along
    its diagonal share their box and normal) have importances in the ratio of their powers
    wherever the point is, so traversal stops at their parent and picks one by that ratio,
    twin_p0 (N,) float32 (the first's share; NaN where a node's children are not twins), without
    evaluating importance: one level less for every quad light.
    """

    def __init__(self, lo, hi, phi, axis, cos_o, cos_e) -> None:
        """lo, hi (k, 3) each light's bounds, phi (k,) its power, axis (k, 3) its unit emission axis,
        cos_o (k,) the spread of its normals about it, cos_e (k,) of its emission about a normal
        (a one-sided Lambertian triangle: its normal, 1, 0; theta_e <= pi / 2 as in pbrt-v4). All float64."""
        data = tuple(np.asarray(x, np.float64) for x in (lo, hi, phi, axis, cos_o, cos_e))
        k = len(data[2])
        if k < 2:
            raise ValueError("a light tree needs two lights or more")
        if not np.all((data[5] >= 0) & (data[5] <= 1)):  # importance clamps cos(theta') at 0
            raise ValueError("emission spreads theta_e beyond pi / 2 (cos_e < 0) are not supported")
        order, start, end, child, levels = self._build(k, data)
        self.count, nodes = k, 2 * k - 1
        leaf = child < 0
        self.light = np.where(leaf, order[np.minimum(start, k - 1)], -1)
        n_lo, n_hi = np.zeros((nodes, 3)), np.zeros((nodes, 3))
        n_phi, n_axis = np.zeros(nodes), np.zeros((nodes, 3))
        n_cos_o, n_cos_e = np.ones(nodes), np.ones(nodes)
        li = self.light[leaf]
        n_lo[leaf], n_hi[leaf], n_phi[leaf], n_axis[leaf] = data[0][li], data[1][li], data[2][li], data[3][li]
        n_cos_o[leaf], n_cos_e[leaf] = data[4][li], data[5][li]
        for ids in reversed(levels):  # interior nodes from the deepest level up
            ids = ids[child[ids] >= 0]
            a, b = child[ids], child[ids] + 1
            n_lo[ids], n_hi[ids] = np.minimum(n_lo[a], n_lo[b]), np.maximum(n_hi[a], n_hi[b])
            n_phi[ids] = n_phi[a] + n_phi[b]
            n_axis[ids], n_cos_o[ids] = union_cones(n_axis[a], n_cos_o[a], n_axis[b], n_cos_o[b])
            n_cos_e[ids] = np.minimum(n_cos_e[a], n_cos_e[b])
        self.lo, self.hi = n_lo, n_hi  # (N, 3) float64, the boxes (for tests)
        f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
        self.child = child  # int64: np.take converts other index types first
        self.centre = f32(((n_lo + n_hi) / 2).T)
        self.radius2 = f32(np.sum((n_hi - n_lo) ** 2, axis=1) / 4)
        self.phi, self.axis = f32(n_phi), f32(n_axis.T)
        self.cos_o, self.sin_o = f32(n_cos_o), f32(np.sqrt(np.maximum(0.0, 1 - n_cos_o ** 2)))
        self.cos_e = f32(n_cos_e)
        # what importance() gathers for the two children of node q: entry q of each column holds the
        # pair (first child, second child) as one complex64, so that one gather gives (m, 2)
        first = np.maximum(self.child, 0)
        cones = (self.cos_e,) if np.any(n_cos_e > 0) else ()  # all hemispheres (theta_e = pi / 2): no test
        self.columns = tuple(np.ascontiguousarray(np.stack([c[first], c[first + 1]], axis=1)).view(np.complex64)[:, 0]
                             for c in (*self.centre, *self.axis, self.radius2, self.phi, self.cos_o, self.sin_o, *cones))
        self.trail, self.depth = self._trails(k)
        self.twin_p0 = self._twins(n_lo, n_hi, n_phi, n_axis, n_cos_o, n_cos_e)
        self.descend = (self.child >= 0) & np.isnan(self.twin_p0)  # interior, children not twins

    @staticmethod
    def _build(k, data):
        """(order (k,) the lights in leaf order, start, end (N,) each node's range of it, child (N,),
        levels: the node ids of each depth), splitting every node of a depth at once."""
        nodes = 2 * k - 1
        order = np.arange(k)
        start, end = np.zeros(nodes, np.int64), np.zeros(nodes, np.int64)
        child = np.full(nodes, -1, np.int64)
        end[0] = k
        ids, used, levels = np.array([0]), 1, []
        while len(ids):
            levels.append(ids)
            ids = ids[end[ids] - start[ids] > 1]
            if not len(ids) or len(levels) > MAX_DEPTH:
                break
            n, counts = len(ids), end[ids] - start[ids]
            seg = np.repeat(np.arange(n), counts)
            first = np.cumsum(counts) - counts
            pos = start[ids][seg] + np.arange(len(seg)) - first[seg]
            lights = order[pos]
            dim, plane, bucket, found = _splits(lights, seg, n, data)
            left = bucket[np.arange(len(seg)), dim[seg]] < plane[seg]
            middle = pos - start[ids][seg] < counts[seg] // 2  # no plane separates them: halve the list
            left = np.where(found[seg], left, middle)
            order[pos] = lights[np.lexsort((~left, seg))]
            n_left = np.bincount(seg, left, minlength=n).astype(np.int64)
            c0 = used + 2 * np.arange(n)
            used += 2 * n
            child[ids] = c0
            start[c0], end[c0] = start[ids], start[ids] + n_left
            start[c0 + 1], end[c0 + 1] = start[ids] + n_left, end[ids]
            ids = np.stack([c0, c0 + 1], axis=1).ravel()
        if len(levels) > MAX_DEPTH:
            raise ValueError(f"light tree deeper than {MAX_DEPTH}")
        return order, start, end, child, levels

    def _twins(self, lo, hi, phi, axis, cos_o, cos_e) -> np.ndarray:
        """(N,) float32: for nodes whose two children are leaves with the same box, axis and cones
        (to 1e-9 of the box's size, in float64), the first child's share of their power; NaN
        elsewhere."""
        twin = np.full(len(self.child), np.nan, np.float32)
        q = np.flatnonzero(self.child >= 0)
        a, b = self.child[q], self.child[q] + 1
        size = np.max(hi[q] - lo[q], axis=1, keepdims=True)
        same = ((self.child[a] < 0) & (self.child[b] < 0)
                & np.all(np.abs(lo[a] - lo[b]) <= 1e-9 * size, axis=1) & np.all(np.abs(hi[a] - hi[b]) <= 1e-9 * size, axis=1)
                & (np.sum(axis[a] * axis[b], axis=1) >= 1 - 1e-9)
                & (np.abs(cos_o[a] - cos_o[b]) <= 1e-9) & (np.abs(cos_e[a] - cos_e[b]) <= 1e-9))
        q, a, b = q[same], a[same], b[same]
        total = phi[a] + phi[b]
        twin[q] = np.where(total > 0, phi[a] / np.where(total > 0, total, 1), 0.5)
        return twin

    def _trails(self, k):
        """(trail (k,) uint64, depth (k,) int64) of every light, from the root down."""
        trail, depth = np.zeros(k, np.uint64), np.zeros(k, np.int64)
        node_trail, node_depth = np.zeros(len(self.child), np.uint64), np.zeros(len(self.child), np.int64)
        ids = np.array([0])
        while len(ids):
            ids = ids[self.child[ids] >= 0]
            c0 = self.child[ids].astype(np.int64)
            for bit, c in ((0, c0), (1, c0 + 1)):
                node_trail[c] = node_trail[ids] | (np.uint64(bit) << node_depth[ids].astype(np.uint64))
                node_depth[c] = node_depth[ids] + 1
            ids = np.concatenate([c0, c0 + 1])
        leaf = self.child < 0
        trail[self.light[leaf]], depth[self.light[leaf]] = node_trail[leaf], node_depth[leaf]
        return trail, depth

    def importance(self, node, p, n) -> np.ndarray:
        """(m, 2) float32 importance of the two children of nodes node (m,) for points p and
        normals n given as pairs (3, m) complex64 (each lane's twice, see `pairs`): phi cos(theta')
        |cos(theta'_i)| / max(d^2, r^2), where theta' = max(theta_w - theta_o - theta_b, 0) is the
        least angle between the cone's axis widened by the box's angular radius theta_b and the
        direction from the box's centre to p (theta_w), 0 past theta_e, and theta'_i =
        max(theta_i - theta_b, 0) the least angle between n and the box. d is the distance from the
        box's centre, r^2 its squared half diagonal (pbrt-v4 clamps d^2 at |diagonal| / 2, which is
        not invariant under a change of scale); inside the bounding sphere every direction counts
        (theta' = theta'_i = 0). Branch-free: np.where on random masks costs 15x a multiply, so
        max(cos(max(a - b, 0)), 0) is max(cos(a - b), [a < b]) (the bool as 0 or 1)."""
        one = np.float32(1.0)
        p, n = (x.view(np.float32).reshape(3, -1, 2) for x in (p, n))
        cx, cy, cz, ax, ay, az, r2, phi, cos_o, sin_o, *cos_e = (
            np.take(c, node, mode="clip").view(np.float32).reshape(-1, 2) for c in self.columns)
        dx, dy, dz = p[0] - cx, p[1] - cy, p[2] - cz
        d2 = dx * dx + dy * dy + dz * dz
        inv = one / np.sqrt(np.maximum(d2, np.float32(1e-30)))
        with np.errstate(divide="ignore", invalid="ignore"):
            sin2_b = np.fmin(r2 / d2, one)  # 1 inside the bounding sphere (and at its centre)
        cos_b = np.sqrt(one - sin2_b)
        sin_b = np.sqrt(sin2_b)
        # alpha = theta_o + theta_b; where alpha >= pi (sin alpha < 0) or p is inside, every direction is in
        cos_a = cos_o * cos_b - sin_o * sin_b
        sin_a = sin_o * cos_b + cos_o * sin_b
        cos_w = (ax * dx + ay * dy + az * dz) * inv
        sin_w = np.sqrt(np.maximum(one - cos_w * cos_w, 0))
        inside = (cos_w > cos_a) | (sin_a < 0) | (d2 <= r2)
        value = np.maximum(cos_w * cos_a + sin_w * sin_a, inside)  # max(cos theta', 0)
        if cos_e:  # some emission narrower than a hemisphere: 0 past theta_e
            value *= value > cos_e[0]
        cos_i = np.abs(n[0] * dx + n[1] * dy + n[2] * dz) * inv
        sin_i = np.sqrt(np.maximum(one - cos_i * cos_i, 0))
        value *= np.maximum(cos_i * cos_b + sin_i * sin_b, cos_i > cos_b)  # max(cos theta'_i, 0); 1 inside (theta_b = pi / 2)
        value *= phi
        value /= np.maximum(d2, r2)
        return value

    @staticmethod
    def pairs(x: np.ndarray) -> np.ndarray:
        """(3, m) complex64: each lane's column of x (3, m) twice, as importance() computes in
        (m, 2) (one complex64 per lane, so that selecting lanes moves one item each)."""
        x = np.asarray(x, np.float32)
        return np.ascontiguousarray(np.repeat(x[:, :, None], 2, axis=2)).view(np.complex64)[:, :, 0]

    def _step(self, node, p, n):
        """(first child (m,), P(first child) (m,) float32, alive (m,) bool: some child matters);
        p, n as pairs."""
        both = self.importance(node, p, n)
        first = both[:, 0]
        total = first + both[:, 1]
        with np.errstate(divide="ignore", invalid="ignore"):
            p0 = first / total
        return self.child[node], p0, total > 0

    def sample(self, u, p, n):
        """For each lane (u (m,) in [0, 1), points p (3, m), normals n (3, m)): (light (m,) int64,
        P(light | p, n) (m,) float32 (0: no light matters here, light -1), u's remainder (m,)
        float32 in [0, 1) after the choices, for reuse)."""
        m = len(u)
        node = np.zeros(m, np.int64)
        prob = np.ones(m, np.float32)
        u = np.array(u, np.float32)
        p, n = self.pairs(p), self.pairs(n)
        lanes = None
        while self.descend[0]:  # (not at all where the root's children are twins)
            at = node if lanes is None else node[lanes]
            c0, p0, alive = self._step(at, p, n)
            uu = u if lanes is None else u[lanes]
            second, chosen, rest = _choose(uu, p0)
            at = c0 + second
            keep = alive & self.descend[at]
            if lanes is None:
                u, node = rest, at
                prob *= np.where(alive, chosen, 0)
            else:
                u[lanes], node[lanes] = rest, at
                prob[lanes] *= np.where(alive, chosen, 0)
            if not keep.all():
                node[(np.arange(m) if lanes is None else lanes)[~alive]] = -1
                lanes = np.flatnonzero(keep) if lanes is None else lanes[keep]
                if not len(lanes):
                    break
                p, n = np.compress(keep, p, axis=1), np.compress(keep, n, axis=1)  # C-contiguous
        twins = np.flatnonzero(node >= 0)
        twins = twins[~np.isnan(self.twin_p0[node[twins]])]
        if len(twins):  # the twin leaves' parent: pick one by power
            second, chosen, u[twins] = _choose(u[twins], self.twin_p0[node[twins]])
            prob[twins] *= chosen
            node[twins] = self.child[node[twins]] + second
        light = np.where(node >= 0, self.light[np.maximum(node, 0)], -1)
        return light, prob, u

    def probability(self, light, p, n) -> np.ndarray:
        """(m,) float32 P(light | p, n) with which `sample` picks lights light (m,) at points p
        (3, m) with normals n (3, m): the choices along each light's bit trail, in sample's order."""
        m = len(light)
        node = np.zeros(m, np.int64)
        prob = np.ones(m, np.float32)
        trail, depth = self.trail[light], self.depth[light]
        p, n = self.pairs(p), self.pairs(n)
        lanes, level = np.arange(m), 0
        lanes = lanes[self.descend[node]]
        while len(lanes):
            c0, p0, alive = self._step(node[lanes], p, n)
            second = ((trail[lanes] >> np.uint64(level)) & np.uint64(1)).astype(bool)
            prob[lanes] *= np.where(alive, _chosen(p0, second), 0)
            node[lanes] = np.where(alive, c0 + second, 0)
            level += 1
            keep = alive & self.descend[node[lanes]]
            if not keep.all():
                p, n = np.compress(keep, p, axis=1), np.compress(keep, n, axis=1)  # C-contiguous
            lanes = lanes[keep]
        twins = np.flatnonzero(~np.isnan(self.twin_p0[node]) & (prob > 0))
        if len(twins):  # ended at the twin leaves' parent, as sample does: the last bit picks by power
            p0 = self.twin_p0[node[twins]]
            second = ((trail[twins] >> (depth[twins] - 1).astype(np.uint64)) & np.uint64(1)).astype(bool)
            prob[twins] *= _chosen(p0, second)
        return prob
