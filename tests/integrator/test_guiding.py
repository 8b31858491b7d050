"""The SD-tree (integrator/guiding.py) and the guided mixture (integrator/guided.py): the quadtree's
density integrates to 1 and is what its sampling draws (chi-square), the mixture with a Lambertian
lobe draws what its density says, records are binned where they belong, the tree refines."""
import numpy as np
import pytest

from pathtracer.core.measures import Convention, Density, density_in
from pathtracer.integrator import guiding
from pathtracer.integrator.guided import GuidedLanes, mix, mixture_density
from pathtracer.integrator.guiding import SDTree, direction_to_square, square_to_direction
from pathtracer.materials.diffuse import Diffuse
from pathtracer.materials.params import Parameters

from tests.conftest import chi2_test


def _records(rng, k: int):
    """Points in the unit box and directions whose radiance peaks towards +x where x < 1/2 and
    towards (0, 0.6, 0.8) elsewhere, valued as if sampled uniformly (value = L / (1 / 4 pi))."""
    p = rng.random((3, k))
    d = rng.normal(size=(3, k))
    d /= np.linalg.norm(d, axis=0)
    towards = np.where(p[0] < 0.5, np.array([1.0, 0, 0])[:, None], np.array([0, 0.6, 0.8])[:, None])
    radiance = np.exp(8 * ((d * towards).sum(axis=0) - 1)) + 0.02
    return p, d, radiance * 4 * np.pi


def _trained(iterations: int = 3, k: int = 60_000, seed: int = 1) -> SDTree:
    rng = np.random.default_rng(seed)
    tree = SDTree.start([0, 0, 0], [1, 1, 1])
    for _ in range(iterations):
        tree = tree.next(*tree.bin_records(*_records(rng, k)))
    return tree


def _cell_masses(trees, leaf: int, depth: int):
    """(2^depth, 2^depth) probability of each dyadic cell of the square under leaf's tree (midpoint
    of a 4x finer grid: exact while the tree is no deeper than depth + 2)."""
    n = 4 << depth
    a, b = np.meshgrid((np.arange(n) + 0.5) / n, (np.arange(n) + 0.5) / n, indexing="ij")
    pdf = trees.pdf_square(np.full(a.size, leaf), a.ravel(), b.ravel()).reshape(n, n) / n ** 2
    return pdf.reshape(1 << depth, 4, 1 << depth, 4).sum(axis=(1, 3))


def test_quadtree_density_integrates_to_one():
    tree = _trained()
    assert tree.guided.all() and tree.sampling.depth() <= 7
    for leaf in range(tree.leaves):
        assert _cell_masses(tree.sampling, leaf, 6).sum() == pytest.approx(1.0, abs=1e-12)
    empty = SDTree.start([0, 0, 0], [1, 1, 1])  # nothing learned: uniform over the square
    assert np.all(empty.sampling.pdf_square(np.zeros(5, int), np.linspace(0, 0.99, 5), np.full(5, 0.3)) == 1.0)


def test_grid_integrates_to_one_and_its_sampling_matches_its_density():
    tree = _trained()
    rng = np.random.default_rng(7)
    n, g = 400_000, guiding.GRID
    centre = (np.arange(g) + 0.5) / g
    for leaf in (0, tree.leaves - 1):
        density = tree.pdf_square(np.full(g * g, leaf), np.repeat(centre, g), np.tile(centre, g)).reshape(g, g)
        assert density.mean() == pytest.approx(1.0, rel=1e-5)
        # the grid is the tree's density at the cells' centres (cells no finer than the grid: exact)
        np.testing.assert_allclose(density, tree.sampling.pdf_square(np.full(g * g, leaf), np.repeat(centre, g),
                                                                     np.tile(centre, g)).reshape(g, g)
                                   / tree.sampling.pdf_square(np.full(g * g, leaf), np.repeat(centre, g),
                                                              np.tile(centre, g)).mean(), rtol=1e-5)
        a, b = tree.sample_square(np.full(n, leaf), rng.random((4, n)))
        assert np.all((a >= 0) & (a < 1) & (b >= 0) & (b < 1))
        observed = np.histogram2d(a, b, bins=g, range=[[0, 1], [0, 1]])[0]
        p, dof = chi2_test(observed, density / (g * g) * n)
        assert dof > 1000 and p > 1e-4, (p, dof)


def test_the_sphere_map_preserves_area_and_inverts():
    rng = np.random.default_rng(3)
    a, b = rng.random(100_000), rng.random(100_000)
    d = square_to_direction(a, b)
    np.testing.assert_allclose(np.linalg.norm(d.astype(np.float64), axis=0), 1, atol=1e-6)
    a2, b2 = direction_to_square(d)
    np.testing.assert_allclose(a2, a, atol=2e-6)
    np.testing.assert_allclose(np.minimum(np.abs(b2 - b), 1 - np.abs(b2 - b)), 0, atol=2e-6)
    # uniform on the square is uniform on the sphere: each octant gets 1/8
    octant = (d[0] > 0) * 1 + (d[1] > 0) * 2 + (d[2] > 0) * 4
    assert np.allclose(np.bincount(octant) / len(a), 1 / 8, atol=0.005)


def test_the_polynomial_angle_is_atan2_to_float32_everywhere_and_cells_agree_with_the_map():
    rng = np.random.default_rng(4)
    d = rng.normal(size=(3, 200_000)).astype(np.float32)
    # the hard cases: axes, signed zeros, octant diagonals, tiny components, float32's largest
    edge = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [-1, -0.0, 0], [-1, 1e-30, 0], [1, -1e-30, 0],
                     [1, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0], [0, 0, 1], [0, 0, -1], [0, -0.0, -1],
                     [3e38, 1e38, 0], [1e-38, -1e-38, 0.5]], np.float32).T
    d = np.concatenate([d, edge], axis=1)
    exact = np.arctan2(d[1].astype(np.float64), d[0].astype(np.float64)) / (2 * np.pi) % 1.0
    t = guiding.turns(d[0], d[1]).astype(np.float64)
    assert t.min() >= 0 and t.max() <= 1
    gap = np.abs(t - exact)
    assert np.minimum(gap, 1 - gap).max() < 1.2e-7
    unit = d / np.maximum(np.linalg.norm(d.astype(np.float64), axis=0), 1e-300).astype(np.float32)
    a, b = direction_to_square(unit)
    assert a.min() >= 0 and a.max() < 1 and b.min() >= 0 and b.max() < 1
    cells = guiding.grid_cells(unit)
    expected = np.floor(a * guiding.GRID).astype(np.int64) * guiding.GRID + np.floor(b * guiding.GRID).astype(np.int64)
    assert np.mean(cells != expected) < 1e-4  # only where a or b is within rounding of a cell's edge
    assert cells.min() >= 0 and cells.max() < guiding.GRID ** 2


def test_records_land_in_their_leaf_and_cell_and_the_tree_refines():
    rng = np.random.default_rng(5)
    tree = SDTree.start([0, 0, 0], [1, 1, 1])
    p, d, value = _records(rng, 50_000)
    arrived = value / (4 * np.pi)
    energy, count, radiance = tree.bin_records(p, d, value, arrived)
    assert count.sum() == 50_000 and energy.sum() == pytest.approx(value.sum())
    assert radiance.sum() == pytest.approx(arrived.sum())
    nxt = tree.next(energy, count, radiance)
    # each new leaf keeps its parent's mean arrived radiance (for the guide's Russian roulette)
    np.testing.assert_allclose(nxt.radiance, arrived.mean(), rtol=1e-6)
    # 50,000 records > SPATIAL_THRESHOLD: the root splits until halves hold no more than it
    assert nxt.leaves == 1 << int(np.ceil(np.log2(50_000 / guiding.SPATIAL_THRESHOLD)))
    assert nxt.guided.all() and len(nxt.building.child) > nxt.leaves  # refined by energy
    # the building trees' cells where energy was recorded: each leaf's total is what it received
    leaf = nxt.leaf_of(p)
    e2, c2, _ = nxt.bin_records(p, d, value)
    assert np.array_equal(c2, np.bincount(leaf, minlength=nxt.leaves))
    totals = e2.reshape(-1, 4)[nxt.building.root].sum(axis=1)  # roots only hold their leaf cells here
    assert np.all(totals <= np.bincount(leaf, weights=value, minlength=nxt.leaves) * (1 + 1e-12))


def test_mixture_density_is_alpha_guide_plus_the_rest_of_the_lobe():
    cos = np.float32([0.5, 0.9, -0.2])
    lobe = Density(proj=np.float32(1 / np.pi), valid=cos > 0)
    alpha, p_guide = np.float32([0.5, 0.0, 0.5]), np.float32([0.3, 0.7, 0.4])
    mixed = mixture_density(lobe, p_guide, alpha)
    p_sa = density_in(mixed, cos, Convention.SOLID_ANGLE)
    expected = alpha * p_guide + (1 - alpha) * np.where(cos > 0, cos / np.pi, 0)
    np.testing.assert_allclose(p_sa, expected, rtol=1e-6)
    np.testing.assert_allclose(density_in(mixed, cos, Convention.PROJECTED), expected / np.abs(cos), rtol=1e-6)


@pytest.mark.parametrize("convention", [Convention.PROJECTED, Convention.SOLID_ANGLE], ids=lambda c: c.value)
def test_guided_lambertian_mixture_matches_its_density(convention):
    """Directions of the one-sample mixture (guide folded onto the hemisphere, and the cosine lobe)
    against alpha p_fold + (1 - alpha) cos / pi, binned on the square of the upper hemisphere;
    the weight f |cos| / p_sa of every sample is exact."""
    tree = _trained()
    n = 300_000
    rng = np.random.default_rng(11)
    point = np.full((3, n), 0.25)  # all in one leaf
    up = np.zeros((3, n), np.float32)
    up[2] = 1
    guided = GuidedLanes(tree, point, up, np.ones(n, bool))
    P = Parameters(albedo=np.full((3, n), 0.8, np.float32))
    sample = Diffuse.sample(P, None, rng.random((3, n), dtype=np.float32))
    frame = (np.float32([[1], [0], [0]]).repeat(n, 1), np.float32([[0], [1], [0]]).repeat(n, 1), up)
    rows, wi, weight, density, p_sa = mix((Diffuse, P, None, None), sample, frame, np.arange(n), guided, rng, convention)
    assert rows == slice(None) and np.all(wi[2] >= 0)  # every lane guided
    leaf = tree.leaf_of(point[:, :1])[0]
    a, b = direction_to_square(wi)
    observed = np.histogram2d(a, b, bins=[16, 32], range=[[0.5, 1], [0, 1]])[0]
    # expected: alpha (p(a, b) + p(1 - a, b)) + (1 - alpha) (2a - 1) / pi x 4 pi, per unit square area
    fine = 32
    ga, gb = np.meshgrid(0.5 + (np.arange(16 * fine) + 0.5) / (32 * fine), (np.arange(32 * fine) + 0.5) / (32 * fine),
                         indexing="ij")
    ga, gb = ga.ravel(), gb.ravel()
    trees = tree  # what the guide samples: its grid
    ids = np.full(ga.size, leaf)
    density_sq = 0.5 * (trees.pdf_square(ids, ga, gb) + trees.pdf_square(ids, 1 - ga, gb)) + 0.5 * (2 * ga - 1) * 4
    expected = (density_sq / (32 * fine) ** 2).reshape(16, fine, 32, fine).sum(axis=(1, 3)) * n
    p, dof = chi2_test(observed, expected)
    assert dof > 400 and p > 1e-4, (p, dof)
    # p_sa is the mixture's density of each direction, the weight f |cos| / p_sa
    exact = 0.5 * (trees.pdf_square(np.full(n, leaf), a, b) + trees.pdf_square(np.full(n, leaf), 1 - a, b)) / (4 * np.pi) \
        + 0.5 * wi[2].astype(np.float64) / np.pi
    np.testing.assert_allclose(p_sa, exact, rtol=2e-4)
    np.testing.assert_allclose(weight[0], 0.8 / np.pi * wi[2] / exact, rtol=5e-4)


def test_the_voxel_grid_gives_the_leaves_the_tree_gives():
    tree = _trained(iterations=4, k=80_000)
    assert tree.voxels is not None and tree.leaves > 4
    p = np.random.default_rng(9).random((3, 100_000)) * 1.2 - 0.1  # outside the box too: clamped
    x = np.clip((p - tree.lo[:, None]) / tree.size[:, None], 0.0, np.nextafter(1.0, 0.0))
    assert np.array_equal(tree.leaf_of(p), tree._descend_spatial(x))
