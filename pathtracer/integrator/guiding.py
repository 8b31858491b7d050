"""Path guiding: the SD-tree of Mueller, Gross and Novak 2017 ("Practical Path Guiding for Efficient
Light-Transport Simulation"), as flat arrays that all lanes descend together, one level a step.

- The spatial tree: a binary tree over the scene's bounding box, each level halving its node along
  x, y, z in turn; a leaf is split (after an iteration) where it recorded more than
  SPATIAL_THRESHOLD x sqrt(2^k) path vertices in iteration k.
- The directional trees: per spatial leaf a quadtree over the square [0, 1)^2 of the cylindrical
  map (a, b) = ((cos theta + 1) / 2, phi / (2 pi)) of the sphere of directions, which preserves
  area: a density p_sq on the square is p_sa = p_sq / (4 pi) per unit solid angle. A cell is
  split where it holds more than QUAD_FRACTION of its tree's energy, to QUAD_DEPTH levels; the
  tree's density of a point is the product of 4 e_child / e_node down to its leaf.
- What the paths sample: each leaf's tree drawn on a GRID x GRID grid of the square (its density
  at the cells' centres, normalised), sampled by one search in cumulative sums and looked up by
  one gather, where a descent of the tree took a NumPy step per level (3-4x the time).

Each leaf holds two directional trees: the sampling one (the energies of the iteration before)
and the building one (the structure refined from it, its energies summed from this iteration's
records). Records are binned in the worker that made them (`bin_records`, by np.bincount in
record order) and summed by the pass loop in batch order, so the trees and the images do not depend
on how many workers there are. Densities are float64 while descending a tree (a product of up to
QUAD_DEPTH factors) and in the grids' cumulative sums (offset by a leaf index, they need the
bits), returned float32.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

SPATIAL_THRESHOLD = 12000  # Mueller et al.'s c: a leaf splits above c sqrt(2^k) records in iteration k
QUAD_FRACTION = 0.01       # rho: a cell splits above this fraction of its tree's energy
QUAD_DEPTH = 20            # the deepest level of a directional tree
GRID = 64                  # the guide samples from its trees drawn on a GRID x GRID grid of the square
VOXEL_DEPTH = 16           # spatial trees up to this deep get a voxel grid of their leaves (2^16 voxels at most)
SPATIAL_DEPTH = 48         # the deepest level of the spatial tree (16 halvings of each axis)
GUIDE_FRACTION = np.float32(0.5)  # alpha: the probability of sampling the guide, not the BSDF
INV_4PI = 1.0 / (4.0 * np.pi)


# atan(t) / (2 pi) = t (c0 + c1 t^2 + ... + c7 t^14) on [0, 1]: a minimax fit, within 6e-9 turns of
# atan2 (float32 evaluation: 6e-8), 4x faster than NumPy's arctan2, which has no SIMD loop
_ATAN_TURNS = tuple(np.float32(c / (2.0 * np.pi)) for c in (
    0.99999934, -0.33329861, 0.19946565, -0.13908628, 0.09642192, -0.05591225, 0.0218629, -0.00405455))
_F2, _QUARTER, _HALF, _ONE = np.float32(2.0), np.float32(0.25), np.float32(0.5), np.float32(1.0)


def turns(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(m,) float32 phi / (2 pi) in [0, 1] of points (x, y) float32 (1 only as 1 - 0: callers wrap
    it to 0): the octant's atan by the polynomial, then reflected into its octant by arithmetic
    (a bool times a float, 4x faster than np.where on mixed masks)."""
    ax, ay = np.abs(x), np.abs(y)
    t = np.minimum(ax, ay)
    t /= np.maximum(np.maximum(ax, ay), np.finfo(np.float32).smallest_subnormal)  # 0 / 0 -> 0
    s = t * t
    r = _ATAN_TURNS[-1] * s
    for c in _ATAN_TURNS[-2:0:-1]:
        r += c
        r *= s
    r += _ATAN_TURNS[0]
    r *= t
    r += (ay > ax) * (_QUARTER - _F2 * r)
    r += (x < 0) * (_HALF - _F2 * r)
    r += (y < 0) * (_ONE - _F2 * r)
    return r


def direction_to_square(d: np.ndarray) -> tuple:
    """(a, b) float32 in [0, 1)^2 of unit directions d (3, m): a = (z + 1) / 2, b = phi / (2 pi)
    (to 6e-8: finer than the deepest cell, 2^-QUAD_DEPTH)."""
    below_one = np.nextafter(_ONE, np.float32(0.0))
    a = np.clip((d[2] + _ONE) * _HALF, np.float32(0.0), below_one)
    b = turns(d[0], d[1])
    return a, np.minimum(b - (b >= _ONE), below_one)


def grid_cells(d: np.ndarray) -> np.ndarray:
    """(m,) int64 the cell (row a, column b) of a GRID x GRID grid of the square holding unit
    directions d (3, m), as direction_to_square would give, without its float64 or its clip."""
    row = ((d[2] + _ONE) * np.float32(GRID / 2)).astype(np.int64)
    np.clip(row, 0, GRID - 1, out=row)
    col = (turns(d[0], d[1]) * np.float32(GRID)).astype(np.int64)
    col &= GRID - 1  # b = 1 is b = 0
    row *= GRID
    row += col
    return row


def square_to_direction(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Unit directions (3, m) float32 of points (a, b) of the square (the inverse map, in float32:
    the direction is float32, and float64's sin and cos take longer)."""
    z = _F2 * a.astype(np.float32) - _ONE
    r = np.sqrt(np.maximum(_ONE - z * z, np.float32(0.0)))
    phi = np.float32(2.0 * np.pi) * b.astype(np.float32)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z])


@dataclass
class Quadtrees:
    """Directional trees in one pool: child (Q, 4) int32, the node of each quadrant's cell (0: the
    cell is a leaf; a root is never a child), energy (Q, 4) float64 per cell (a cell's energy
    includes its subtree's), root (D,) int32 the root of each tree. Quadrant q = (a >= 1/2) + 2 (b >= 1/2)."""

    child: np.ndarray
    energy: np.ndarray
    root: np.ndarray

    @staticmethod
    def flat(count: int) -> "Quadtrees":
        """`count` trees of one node each (four leaf cells), no energy."""
        return Quadtrees(np.zeros((count, 4), np.int32), np.zeros((count, 4)), np.arange(count, dtype=np.int32))

    def total(self) -> np.ndarray:
        """(D,) float64 the energy of each tree."""
        return self.energy[self.root].sum(axis=1)

    def cells(self, tree: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m,) int64 the leaf cell (node * 4 + quadrant) of the points (a, b) in trees `tree`."""
        walk, _, depth = self._tables()
        sentinel = len(self.child)
        node, cell = self.root[tree].astype(np.int64), np.zeros(len(tree), np.int64)
        code = _morton(a, b)
        for level in range(depth):
            c = node * 4 + ((code >> (2 * (QUAD_DEPTH - 1 - level))) & 3)
            inner = node != sentinel
            if not inner.any():
                break
            cell = np.where(inner, c, cell)
            node = walk[c]
        return cell

    def pdf_square(self, tree: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m,) float64 the density per unit area of the square of the points (a, b) under trees
        `tree`: the product of 4 e_cell / e_node down to the leaf (a node without energy: 1)."""
        walk, factor, depth = self._tables()
        node, pdf = self.root[tree].astype(np.int64), np.ones(len(tree))
        code = _morton(a, b)
        for level in range(depth):
            c = node * 4 + ((code >> (2 * (QUAD_DEPTH - 1 - level))) & 3)
            pdf *= factor[c]
            node = walk[c]
        return pdf

    def _tables(self) -> tuple:
        """What the descents read, made once per tree: walk (Q * 4 + 4,) the node a cell leads to,
        leaf cells leading to a sentinel node (index Q) that leads to itself with four cells of
        probability 1/4, so all lanes take the same number of steps and none is dropped (below a
        leaf the density is unchanged); factor 4 p per cell (p the cell's share of its node's energy, 1/4 in a node
        without energy); depth the levels to walk."""
        tables = getattr(self, "_cached", None)
        if tables is None:
            q = len(self.child)
            s = self.energy.sum(axis=1, keepdims=True)
            p = np.vstack([np.where(s > 0, self.energy / np.where(s > 0, s, 1.0), 0.25), np.full((1, 4), 0.25)])
            walk = np.append(np.where(self.child.ravel() != 0, self.child.ravel(), q), [q] * 4).astype(np.int64)
            tables = self._cached = (walk, (4.0 * p).ravel(), self.depth() + 1)
        return tables

    def depth(self) -> int:
        """The deepest level of a node below a root (0: every tree is one node): the roots' children,
        their children, ..., one NumPy step a level."""
        nodes, deepest = np.unique(self.root), 0
        while True:
            nodes = self.child[nodes].ravel()
            nodes = nodes[nodes != 0]
            if not len(nodes):
                return deepest
            deepest += 1

def _morton(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(m,) int64 the QUAD_DEPTH-level quadrant code of points (a, b) of [0, 1)^2: the quadrant at
    level l, (a bit) + 2 (b bit), in bits 2 (QUAD_DEPTH - 1 - l) and up."""
    return _spread(np.floor(a * (1 << QUAD_DEPTH)).astype(np.int64)) | (_spread(np.floor(b * (1 << QUAD_DEPTH)).astype(np.int64)) << 1)


def _spread(x: np.ndarray) -> np.ndarray:
    """The bits of x (< 2^32) spread to the even bit positions."""
    x = (x | (x << 16)) & 0x0000FFFF0000FFFF
    x = (x | (x << 8)) & 0x00FF00FF00FF00FF
    x = (x | (x << 4)) & 0x0F0F0F0F0F0F0F0F
    x = (x | (x << 2)) & 0x3333333333333333
    return (x | (x << 1)) & 0x5555555555555555


@dataclass
class SDTree:
    """The guide of one training iteration: the spatial tree (child (S,) int32, the first of a
    node's two children, 0 for a leaf; leaf (S,) int32, a leaf's index, -1 for inner nodes), over
    the box lo + [0, size)^3 (float64 (3,)); per spatial leaf a sampling tree (`sampling`, its
    energies those recorded in the iteration before) and a building tree (`building`: the structure
    records are binned into, its energies unused); the iteration index; `guided` (L,) bool per
    leaf: whether its sampling tree has energy (else the BSDF alone samples there); `radiance`
    (L,) float32 per leaf the mean radiance its records of the iteration before found arriving
    along the direction taken (channel mean; 0: none recorded), for Russian roulette; `grid`
    (L, GRID * GRID) float32 the density per unit area of the square that the guide samples and
    reports: each leaf's sampling tree evaluated at the centres of a GRID x GRID grid, normalised to
    integrate to 1 (one gather a lookup instead of a descent a level a step; a tree's cells finer
    than the grid are averaged by where the centres fall, and the grid is then the distribution:
    its sampling and its density agree exactly). Row i of a leaf's grid: a in [i, i + 1) / GRID.
    `voxels` (nx, ny, nz) int16 or int32: the leaf of each voxel of a grid as fine as the spatial
    tree's deepest split along each axis (so each voxel lies in one leaf), for trees no deeper than
    VOXEL_DEPTH (None: leaf_of descends the tree)."""

    lo: np.ndarray
    size: np.ndarray
    child: np.ndarray
    leaf: np.ndarray
    sampling: Quadtrees
    building: Quadtrees
    iteration: int
    guided: np.ndarray
    radiance: np.ndarray
    grid: np.ndarray | None = None
    voxels: np.ndarray | None = None

    @staticmethod
    def start(lo, hi) -> "SDTree":
        """Iteration 0: one spatial leaf, nothing learned (no lane is guided)."""
        lo = np.asarray(lo, np.float64)
        size = np.maximum(np.asarray(hi, np.float64) - lo, 1e-6) * (1 + 1e-6)
        return SDTree(lo, size, np.zeros(1, np.int32), np.zeros(1, np.int32), Quadtrees.flat(1), Quadtrees.flat(1),
                      0, np.zeros(1, bool), np.zeros(1, np.float32))

    @property
    def leaves(self) -> int:
        return len(self.guided)

    def leaf_of(self, p: np.ndarray) -> np.ndarray:
        """(m,) int32 the spatial leaf of points p (3, m) (outside the box: clamped into it): from
        the voxel grid where the tree has one (one gather), else by descending the tree."""
        x = np.clip((p.astype(np.float64) - self.lo[:, None]) / self.size[:, None], 0.0, np.nextafter(1.0, 0.0))
        if self.voxels is not None:
            n = self.voxels.shape
            return self.voxels.ravel()[((x[0] * n[0]).astype(np.int64) * n[1] + (x[1] * n[1]).astype(np.int64)) * n[2]
                                       + (x[2] * n[2]).astype(np.int64)].astype(np.int32)
        return self._descend_spatial(x)

    def _descend_spatial(self, x: np.ndarray) -> np.ndarray:
        """The leaves of points x (3, m) float64 of the unit box, a level a step."""
        x = x.copy()
        node = np.zeros(x.shape[1], np.int64)
        live = np.flatnonzero(self.child[node] != 0)
        level = 0
        while len(live):
            axis = level % 3
            side = x[axis, live] >= 0.5
            x[axis, live] = 2.0 * x[axis, live] - side
            node[live] = self.child[node[live]] + side
            live = live[self.child[node[live]] != 0]
            level += 1
        return self.leaf[node]

    def is_guided(self, leaf: np.ndarray) -> np.ndarray:
        return self.guided[leaf]

    def pdf_sa(self, leaf: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(m,) float32 the guide's density per unit solid angle of world directions d (3, m)."""
        return self.grid.ravel()[leaf.astype(np.int64) * (GRID * GRID) + grid_cells(d)] * np.float32(INV_4PI)

    def pdf_square(self, leaf: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m,) float32 the density per unit area of the square of points (a, b) at leaves `leaf`."""
        cell = (a * GRID).astype(np.int64) * GRID + (b * GRID).astype(np.int64)
        return self.grid.ravel()[leaf.astype(np.int64) * (GRID * GRID) + cell]

    def sample(self, leaf: np.ndarray, u: np.ndarray) -> np.ndarray:
        """World directions (3, m) float32 drawn from the leaves' grids, u (4, m) float64."""
        return square_to_direction(*self.sample_square(leaf, u))

    def sample_square(self, leaf: np.ndarray, u: np.ndarray) -> tuple:
        """Points (a, b) float64 of the square drawn from the leaves' grids: the row by u[0] from the
        rows' masses, the column by u[1] from the row's cells, the point in the cell by u[2], u[3]."""
        rows, cells = self._cumulative()
        leaf = leaf.astype(np.int64)
        row = _search(rows, leaf * GRID, u[0])
        col = _search(cells, (leaf * GRID + row) * GRID, u[1])
        return (row + u[2]) / GRID, (col + u[3]) / GRID

    def _cumulative(self) -> tuple:
        """The grids' cumulative sums, float64, made once per tree: rows (L * GRID,) each leaf's
        cumulative row masses, cells (L * GRID * GRID,) each row's cumulative cell masses; each
        sequence's last value exactly 1."""
        cached = getattr(self, "_cached", None)
        if cached is None:
            mass = self.grid.reshape(-1, GRID, GRID).astype(np.float64)
            row_mass = mass.sum(axis=2)
            rows = np.cumsum(row_mass, axis=1) / np.maximum(row_mass.sum(axis=1, keepdims=True), 1e-300)
            rows[:, -1] = 1.0
            cells = np.cumsum(mass, axis=2) / np.maximum(row_mass[..., None], 1e-300)
            cells[..., -1] = 1.0
            cached = self._cached = (rows.ravel(), cells.ravel())
        return cached

    def bin_records(self, p: np.ndarray, d: np.ndarray, value: np.ndarray, arrived: np.ndarray | None = None,
                    leaf: np.ndarray | None = None) -> tuple:
        """Records (points p (3, k), directions d (3, k), value (k,) float the radiance estimate /
        p_sa, arrived (k,) the radiance estimate itself or None, leaf (k,) their leaves or None: found
        here) binned: (energy (Qb * 4,) float64 per building cell, count (L,) float64 per leaf,
        arrived (L,) float64 summed per leaf)."""
        leaf = self.leaf_of(p) if leaf is None else leaf
        cell = self.building.cells(leaf, *direction_to_square(d))
        energy = np.bincount(cell, weights=value.astype(np.float64), minlength=self.building.child.size)
        arrived = np.zeros(len(value)) if arrived is None else arrived.astype(np.float64)
        return (energy, np.bincount(leaf, minlength=self.leaves).astype(np.float64),
                np.bincount(leaf, weights=arrived, minlength=self.leaves))

    def next(self, energy: np.ndarray, count: np.ndarray, arrived: np.ndarray | None = None) -> "SDTree":
        """The guide of the next iteration from this one's summed records: the building trees with
        their energies become the sampling trees, leaves that recorded more than SPATIAL_THRESHOLD
        sqrt(2^iteration) vertices split (the halves share the tree), and each leaf's building tree
        is refined from its sampling tree by energy."""
        built = Quadtrees(self.building.child, energy.reshape(-1, 4).copy(), self.building.root)
        _sum_up(built)
        child, leaf, of = _split_spatial(self.child, self.leaf, count, SPATIAL_THRESHOLD * np.sqrt(2.0 ** self.iteration))
        sampling = _subset(built, of)
        building = _refined(sampling)
        mean = np.zeros(len(count)) if arrived is None else arrived / np.maximum(count, 1)
        tree = SDTree(self.lo, self.size, child, leaf, sampling, building, self.iteration + 1, sampling.total() > 0,
                      mean[of].astype(np.float32), _grids(sampling))
        tree.voxels = tree._voxels()
        return tree

    def _voxels(self):
        """The voxel grid of the leaves (see the class), or None for a tree deeper than VOXEL_DEPTH."""
        depth = max(_node_depths(self.child).values())
        if depth > VOXEL_DEPTH:
            return None
        n = [1 << -(-(depth - axis) // 3) for axis in range(3)]  # the splits along x, y, z
        centres = [(np.arange(k) + 0.5) / k for k in n]
        x = np.stack([g.ravel() for g in np.meshgrid(*centres, indexing="ij")])
        return self._descend_spatial(x).astype(np.int16 if self.leaves < 32768 else np.int32).reshape(n)


def _search(cumulative: np.ndarray, start: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(m,) int64 the cell i of each lane's sequence cumulative[start : start + GRID] (increasing,
    last 1) with cumulative[i - 1] <= x < cumulative[i]: cells of no mass are never chosen. A
    binary search of log2(GRID) gathers inside each lane's own sequence."""
    pos = np.zeros(len(x), np.int64)
    step = GRID // 2
    while step:
        pos += step * (cumulative[start + pos + step - 1] <= x)
        step //= 2
    return pos


def _grids(trees: Quadtrees) -> np.ndarray:
    """(D, GRID * GRID) float32 each tree's density at the centres of the grid's cells, normalised
    to integrate to 1 over the square (a tree without energy: uniform, 1)."""
    centre = (np.arange(GRID) + 0.5) / GRID
    a, b = (np.repeat(centre, GRID), np.tile(centre, GRID))
    d = len(trees.root)
    grid = trees.pdf_square(np.repeat(np.arange(d), GRID * GRID), np.tile(a, d), np.tile(b, d)).reshape(d, -1)
    mean = grid.mean(axis=1, keepdims=True)
    return np.where(mean > 0, grid / np.where(mean > 0, mean, 1.0), 1.0).astype(np.float32)


def _sum_up(trees: Quadtrees) -> None:
    """Every inner cell's energy becomes the sum of its subtree's leaf cells (children have
    larger indices than their parents: one pass from the last node back)."""
    inner = np.flatnonzero(trees.child.ravel())
    for cell in inner[::-1]:
        trees.energy.ravel()[cell] = trees.energy[trees.child.ravel()[cell]].sum()


def _split_spatial(child: np.ndarray, leaf: np.ndarray, count: np.ndarray, threshold: float) -> tuple:
    """The spatial tree with leaves above `threshold` records split (again, while half the count
    stays above it): (child, leaf, of) with of (L',) the old leaf each new leaf inherits its tree from."""
    child, old_leaf = list(child), list(leaf)
    work = [(node, count[leaf[node]], 0) for node in range(len(child)) if leaf[node] >= 0]
    depth = _node_depths(np.asarray(child))
    while work:
        node, n, _ = work.pop()
        if n <= threshold or depth.get(node, 0) >= SPATIAL_DEPTH:
            continue
        first = len(child)
        child[node] = first
        child += [0, 0]
        old_leaf += [old_leaf[node], old_leaf[node]]
        old_leaf[node] = -1
        depth[first] = depth[first + 1] = depth.get(node, 0) + 1
        work += [(first, n / 2, 0), (first + 1, n / 2, 0)]
    old = np.asarray(old_leaf, np.int64)
    is_leaf = old >= 0
    new_leaf = np.full(len(old), -1, np.int32)
    new_leaf[is_leaf] = np.arange(int(is_leaf.sum()), dtype=np.int32)
    return np.asarray(child, np.int32), new_leaf, old[is_leaf]


def _node_depths(child: np.ndarray) -> dict:
    depth, stack = {0: 0}, [0]
    while stack:
        node = stack.pop()
        if child[node]:
            for c in (child[node], child[node] + 1):
                depth[int(c)] = depth[node] + 1
                stack.append(int(c))
    return depth


def _subset(trees: Quadtrees, of: np.ndarray) -> Quadtrees:
    """The trees `of` (repeats allowed: leaves that share a tree get their own copy), one pool."""
    child, energy, root = [], [], []
    base = 0
    for d in of:
        nodes = np.asarray(_tree_nodes(trees, int(trees.root[d])), np.int64)
        order = np.argsort(nodes)
        c = trees.child[nodes].astype(np.int64)
        renamed = base + order[np.minimum(np.searchsorted(nodes[order], c), len(nodes) - 1)]  # old node -> its place in `nodes`
        child.append(np.where(c != 0, renamed, 0).astype(np.int32))
        energy.append(trees.energy[nodes])
        root.append(base)
        base += len(nodes)
    return Quadtrees(np.concatenate(child), np.concatenate(energy), np.asarray(root, np.int32))


def _tree_nodes(trees: Quadtrees, root: int) -> list:
    """The nodes of one tree, parents before children (breadth first)."""
    nodes, i = [root], 0
    while i < len(nodes):
        nodes += [int(c) for c in trees.child[nodes[i]] if c]
        i += 1
    return nodes


def _refined(sampling: Quadtrees) -> Quadtrees:
    """Building trees refined from the sampling trees: a cell is a node where it holds more than
    QUAD_FRACTION of its tree's energy (a leaf cell split so shares its energy in four), breadth
    first, to QUAD_DEPTH levels; a tree without energy is one node."""
    total = sampling.total()
    child, root = [], []
    for d in range(len(sampling.root)):
        root.append(len(child))
        child.append([0, 0, 0, 0])
        if total[d] <= 0:
            continue
        queue = deque([(root[-1], int(sampling.root[d]), sampling.energy[sampling.root[d]], 1)])
        while queue:
            new, src, e, level = queue.popleft()
            for q in range(4):
                if e[q] > QUAD_FRACTION * total[d] and level < QUAD_DEPTH:
                    child[new][q] = len(child)
                    child.append([0, 0, 0, 0])
                    c = int(sampling.child[src, q]) if src >= 0 else 0
                    e_child = sampling.energy[c] if c else np.full(4, e[q] / 4)
                    queue.append((child[new][q], c if c else -1, e_child, level + 1))
    child = np.asarray(child, np.int32)
    return Quadtrees(child, np.zeros(child.shape), np.asarray(root, np.int32))
