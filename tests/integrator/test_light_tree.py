"""The light tree (integrator/light_tree.py, used by integrator/lights.py from LIGHT_TREE_MIN emissive
triangles on): the frequency with which traversal picks each light equals the probability it
reports and the probability recomputed along the light's bit trail (chi-square, many receivers:
far, among the lights, on a light's plane, at a light's centre, grazing normals); the two are equal
to the last bit; the nodes bound what is below them; direct lighting through the tree equals
Lambert's polygon formula in every convention (MIS with BSDF-sampled hits included); and every
benchmark scene the tree is used on has the expectation of the power table's image (16x16 block
means within 5 SE)."""
from __future__ import annotations


import numpy as np
import pytest

import pathtracer
from pathtracer.integrator import lights
from pathtracer.integrator.light_tree import LightTree, union_cones

from pathtracer.integrator.path import PathIntegrator
from pathtracer.render.settings import RenderSettings

from tests.conftest import block_z, chi2_test, make_lights, make_scene, quad
from tests.integrator import test_analytic as analytic


def _triangles(rng, k):
    """k one-sided triangles: random sizes, places and facing; 6 of them stacked at one spot (no
    plane separates their centroids) and 4 coplanar facing +y."""
    centre = rng.uniform(-4, 4, (k, 3))
    centre[:6] = (1.0, 0.5, -0.5)
    centre[6:10, 1] = 0.0
    size = rng.uniform(0.05, 0.8, (k, 1))
    e1, e2 = rng.normal(size=(k, 3)) * size, rng.normal(size=(k, 3)) * size
    normal = np.cross(e1, e2)
    normal[6:10] = (0, 1, 0)
    normal /= np.linalg.norm(normal, axis=1)[:, None]
    v0 = centre - (e1 + e2) / 3
    corners = np.stack([v0, v0 + e1, v0 + e2])
    power = 10 ** rng.uniform(-1, 1, k)
    return corners.min(axis=0), corners.max(axis=0), power, normal, centre


def _tree(k=60, seed=3):
    lo, hi, power, normal, centre = _triangles(np.random.default_rng(seed), k)
    return LightTree(lo, hi, power, normal, np.ones(k), np.zeros(k)), centre


RECEIVERS = {  # (point, normal)
    "far above": ((0.0, 30.0, 0.0), (0.0, -1.0, 0.0)),
    "among the lights": ((0.3, -0.2, 0.4), (0.0, 1.0, 0.0)),
    "on the coplanar lights' plane": ((0.5, 0.0, 0.2), (0.0, 1.0, 0.0)),
    "grazing normal": ((2.0, 1.0, -3.0), (1.0, 0.0, 0.0)),
    "at the stacked lights' centre": ((1.0, 0.5, -0.5), (0.0, 0.0, 1.0)),
}


@pytest.mark.parametrize("name", RECEIVERS)
def test_traversal_picks_each_light_with_the_probability_it_reports(name):
    tree, _ = _tree()
    point, normal = RECEIVERS[name]
    m = 200_000
    p = np.repeat(np.float32(point)[:, None], m, axis=1)
    n = np.repeat(np.float32(normal)[:, None], m, axis=1)
    u = np.random.default_rng(11).random(m, dtype=np.float32)
    light, prob, rest = tree.sample(u, p, n)
    expected = tree.probability(np.arange(tree.count), p[:, :tree.count], n[:, :tree.count]).astype(np.float64)
    assert expected.sum() <= 1 + 1e-5
    picked = light >= 0
    observed = np.append(np.bincount(light[picked], minlength=tree.count), np.sum(~picked))
    pvalue, dof = chi2_test(observed, m * np.append(expected, max(0.0, 1 - expected.sum())))
    assert pvalue > 1e-4 and dof > 10, (pvalue, dof)
    # the probability a lane reports is the one recomputed for its light, to the last bit
    assert np.array_equal(prob[picked], tree.probability(light[picked], p[:, picked], n[:, picked]))
    assert np.all(prob[~picked] == 0)
    # the remainder of u is uniform again: reused for the point on the light
    counts = np.histogram(rest[picked], bins=20, range=(0, 1))[0]
    assert chi2_test(counts, np.full(20, picked.sum() / 20))[0] > 1e-4


def test_probabilities_match_per_lane_receivers():
    """Each lane its own point and normal: the probability sample() reports equals probability()."""
    tree, _ = _tree(k=200, seed=8)
    rng = np.random.default_rng(2)
    m = 50_000
    p = rng.uniform(-5, 5, (3, m)).astype(np.float32)
    n = rng.normal(size=(3, m)).astype(np.float32)
    n /= np.linalg.norm(n, axis=0)
    light, prob, _ = tree.sample(rng.random(m, dtype=np.float32), p, n)
    ok = light >= 0
    assert ok.mean() > 0.8
    assert np.array_equal(prob[ok], tree.probability(light[ok], p[:, ok], n[:, ok]))
    assert np.all(prob[ok] > 0)


def _quads(rng, count):
    """count axis-aligned quads split along a diagonal (2 count triangles: each quad's two share box
    and normal), facing -y, at random places, powers and sizes; and their triangles' powers."""
    corner = rng.uniform(-4, 4, (count, 3))
    size = rng.uniform(0.1, 0.6, (count, 1))
    a, c = corner, corner + size * np.array([1.0, 0.0, 1.0])
    lo, hi = np.repeat(np.minimum(a, c), 2, axis=0), np.repeat(np.maximum(a, c), 2, axis=0)
    power = 10 ** rng.uniform(-1, 1, 2 * count)
    normal = np.tile([0.0, -1.0, 0.0], (2 * count, 1))
    return lo, hi, power, normal


def test_twin_leaves_are_picked_by_power_and_probabilities_stay_exact():
    """The two triangles of a quad are twins (same box and normal): traversal stops at their parent
    and picks one by power, and the frequencies still match the reported probabilities."""
    rng = np.random.default_rng(5)
    lo, hi, power, normal = _quads(rng, 12)
    k = len(power)
    tree = LightTree(lo, hi, power, normal, np.ones(k), np.zeros(k))
    twins = np.flatnonzero(~np.isnan(tree.twin_p0))
    assert len(twins) == 12 and not tree.descend[twins].any()
    first = tree.light[tree.child[twins]]
    second = tree.light[tree.child[twins] + 1]
    np.testing.assert_allclose(tree.twin_p0[twins], power[first] / (power[first] + power[second]), rtol=1e-6)
    m = 200_000
    for point, nrm in (((0.0, -6.0, 0.0), (0.0, 1.0, 0.0)), ((1.0, -0.5, 2.0), (0.6, 0.8, 0.0))):
        p = np.repeat(np.float32(point)[:, None], m, axis=1)
        n = np.repeat(np.float32(nrm)[:, None], m, axis=1)
        light, prob, rest = tree.sample(rng.random(m, dtype=np.float32), p, n)
        picked = light >= 0
        expected = tree.probability(np.arange(k), p[:, :k], n[:, :k]).astype(np.float64)
        observed = np.append(np.bincount(light[picked], minlength=k), np.sum(~picked))
        pvalue, dof = chi2_test(observed, m * np.append(expected, max(0.0, 1 - expected.sum())))
        assert pvalue > 1e-4 and dof > 10, (pvalue, dof)
        assert np.array_equal(prob[picked], tree.probability(light[picked], p[:, picked], n[:, picked]))
        counts = np.histogram(rest[picked], bins=20, range=(0, 1))[0]
        assert chi2_test(counts, np.full(20, picked.sum() / 20))[0] > 1e-4
    # one quad: the root's children are twins, nothing to evaluate, the same choice everywhere
    one = LightTree(lo[:2], hi[:2], power[:2], normal[:2], np.ones(2), np.zeros(2))
    assert not one.descend[0]
    p = rng.uniform(-5, 5, (3, 1000)).astype(np.float32)
    n = np.tile(np.float32([[0], [1], [0]]), (1, 1000))
    light, prob, _ = one.sample(rng.random(1000, dtype=np.float32), p, n)
    share = np.float32(power[0] / (power[0] + power[1]))
    assert np.array_equal(np.sort(np.unique(prob)), np.sort(np.unique(np.where(light == 0, share, np.float32(1) - share))))
    assert np.array_equal(prob, one.probability(light, p, n))


def test_every_node_bounds_what_is_below_it():
    k = 80
    lo, hi, power, normal, _ = _triangles(np.random.default_rng(4), k)
    tree = LightTree(lo, hi, power, normal, np.ones(k), np.zeros(k))
    leaves = np.flatnonzero(tree.child < 0)
    assert len(tree.child) == 2 * k - 1 and len(leaves) == k
    assert sorted(tree.light[leaves]) == list(range(k))  # every light in exactly one leaf
    interior = np.flatnonzero(tree.child >= 0)
    a, b = tree.child[interior], tree.child[interior] + 1
    np.testing.assert_allclose(tree.phi[interior], tree.phi[a] + tree.phi[b], rtol=1e-5)
    assert np.isclose(tree.phi[0], power.sum(), rtol=1e-5)
    leaf_of = np.empty(k, np.int64)
    leaf_of[tree.light[leaves]] = leaves
    np.testing.assert_array_equal(tree.lo[leaf_of], lo)
    np.testing.assert_array_equal(tree.hi[leaf_of], hi)
    for c in (a, b):  # a child's box inside its parent's, its cone inside the parent's cone
        assert np.all(tree.lo[c] >= tree.lo[interior]) and np.all(tree.hi[c] <= tree.hi[interior])
        angle = np.arccos(np.clip(np.sum(tree.axis[:, c] * tree.axis[:, interior], axis=0), -1, 1))
        cone = np.arccos(np.clip(tree.cos_o[interior], -1, 1))
        assert np.all(np.minimum(angle + np.arccos(np.clip(tree.cos_o[c], -1, 1)), np.pi) <= cone + 1e-3)
    # each light's bit trail leads from the root to its leaf
    for light in range(k):
        node = 0
        for level in range(tree.depth[light]):
            node = tree.child[node] + int((int(tree.trail[light]) >> level) & 1)
        assert tree.light[node] == light


def test_union_of_cones_holds_both():
    rng = np.random.default_rng(6)
    m = 5000
    wa, wb = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    wa /= np.linalg.norm(wa, axis=1)[:, None]
    wb /= np.linalg.norm(wb, axis=1)[:, None]
    ca, cb = rng.uniform(-0.2, 1, m), rng.uniform(-0.2, 1, m)
    w, c = union_cones(wa, ca, wb, cb)
    theta = np.arccos(np.clip(c, -1, 1))
    for wx, cx in ((wa, ca), (wb, cb)):
        gap = np.arccos(np.clip(np.sum(w * wx, axis=1), -1, 1)) + np.arccos(cx)
        assert np.all((c == -1) | (gap <= theta + 1e-6))  # arccos rounds by ~2e-8


@pytest.mark.parametrize("convention", analytic.CONVENTIONS, ids=lambda c: c.value)
def test_direct_lighting_through_the_tree_matches_polygon_irradiance(convention, monkeypatch):
    """The quad light's two triangles picked by the tree (twins: by power at their parent), the MIS
    weight of BSDF-sampled hits from the tree's probability at the last vertex."""
    monkeypatch.setattr(lights, "LIGHT_TREE_MIN", 2)
    analytic.test_direct_lighting_matches_polygon_irradiance(convention)


@pytest.mark.parametrize("convention", analytic.CONVENTIONS, ids=lambda c: c.value)
def test_two_lights_the_tree_prefers_differently_from_the_power_table(convention, monkeypatch):
    """A large dim panel just above the floor and a small bright one far off: the tree's
    probabilities at the floor differ from the table's (by power) several-fold, so the MIS weight of
    a BSDF-sampled hit must use the tree's at the last vertex for direct light to equal Lambert's
    formula (with the table's, the weights no longer sum to 1)."""
    monkeypatch.setattr(lights, "LIGHT_TREE_MIN", 2)
    albedo = 0.8
    near = np.array([(-2.0, 0.3, -1.0), (-0.5, 0.3, -1.0), (-0.5, 0.3, 1.0), (-2.0, 0.3, 1.0)])  # faces -y
    far = np.array([(8.0, 2.0, -0.1), (8.2, 2.0, -0.1), (8.2, 2.0, 0.1), (8.0, 2.0, 0.1)])  # never behind the near one
    floor = quad((-20, 0, -20), (-20, 0, 20), (20, 0, 20), (20, 0, -20))
    scene = make_scene([(floor, {"albedo": (albedo,) * 3}), (quad(*near), {"albedo": (0, 0, 0), "emission": (0.5,) * 3}),
                        (quad(*far), {"albedo": (0, 0, 0), "emission": (400.0,) * 3})])
    points = np.array([(-1.2, 0.0, 0.0), (-0.7, 0.0, 0.5), (1.5, 0.0, 0.0), (6.0, 0.0, 0.0)])
    integrator = PathIntegrator(scene, RenderSettings(max_depth=2, pdf_convention=convention))
    table = integrator.lights.emitters
    p = np.float32(points - scene.center).T
    n = np.repeat(np.float32([[0], [1], [0]]), len(points), axis=1)
    near_row = table.row_of_triangle[scene.emissive_triangles()[0]]
    tree_p = table.tree.probability(np.full(len(points), near_row), p, n)
    assert np.all(tree_p[:2] > 2 * table.choice[near_row])  # the tree favours the near panel there
    samples = 40_000
    rng = np.random.default_rng(3)
    origin = np.repeat(points + [0, 0.1, 0], samples, axis=0) - scene.center
    direction = np.tile(np.array([[0.0, -1.0, 0.0]], np.float32), (len(origin), 1))
    radiance = integrator.trace(origin.astype(np.float32).T, direction.T, rng)[0].reshape(len(points), samples)
    normal = np.array([0, 1.0, 0])
    for k, x in enumerate(points):
        expected = albedo / np.pi * (analytic.polygon_irradiance(x, normal, near, 0.5)
                                     + analytic.polygon_irradiance(x, normal, far, 400.0))
        mean, stderr = radiance[k].mean(), radiance[k].std() / np.sqrt(samples)
        assert abs(mean - expected) < 5 * stderr + 1e-6 * expected, (k, mean, expected, stderr)


@pytest.mark.parametrize("name", ["many-lights", "hall-16", "hall-4", "large-light-8x8"])
def test_the_benchmark_scenes_have_the_expectation_of_the_power_table(name, monkeypatch, tmp_path):
    """Every benchmark scene the tree is used on: 16x16 block means of tree and table within 5 SE."""
    module = make_lights()
    scene = pathtracer.load_scene(module.main(str(tmp_path), halls=True)[name])
    settings = dict(sampler="independent", threads=1, **module.CAMERAS[name])
    monkeypatch.setattr(lights, "LIGHT_TREE_MIN", None)
    table = pathtracer.render(scene, 32, 32, spp=256, seed=1, **settings)
    monkeypatch.setattr(lights, "LIGHT_TREE_MIN", 2)
    tree = pathtracer.render(scene, 32, 32, spp=256, seed=2, **settings)
    z = block_z(tree, table)
    assert z.max() < 5, z


def test_emitters_of_zero_power_stay_out_of_the_tree(monkeypatch):
    """Emissive triangles whose mean emission is 0 (black parts of an emissive texture) are never
    chosen: the tree is built over the others, never returns them, and gives them probability 0 for
    MIS, while the others' probabilities are the tree's (sample equals tree_choice per lane)."""
    rng = np.random.default_rng(9)
    groups = []
    for k in range(10):  # ten quads facing -y above a floor
        x, z = rng.uniform(-3, 3, 2)
        groups.append((quad((x, 2.0, z), (x + 0.4, 2.0, z), (x + 0.4, 2.0, z + 0.4), (x, 2.0, z + 0.4)),
                       {"albedo": (0, 0, 0), "emission": (float(rng.uniform(1, 10)),) * 3}))
    scene = make_scene(groups)
    black = np.arange(6)  # the first six triangles (three quads) emit nothing on average
    mean = lights.EmitterTable._mean_emission

    def dimmed(self, s):
        le = mean(self, s).copy()
        le[black] = 0
        return le
    monkeypatch.setattr(lights.EmitterTable, "_mean_emission", dimmed)
    monkeypatch.setattr(lights, "LIGHT_TREE_MIN", 2)
    table = lights.EmitterTable(scene)
    assert table.tree.count == 14 and not np.isin(black, table.tree_rows).any()
    m = 20_000
    p = np.vstack([rng.uniform(-3, 3, m), np.zeros(m), rng.uniform(-3, 3, m)]).astype(np.float32)
    n = np.repeat(np.float32([[0], [1], [0]]), m, axis=1)
    _, _, slot, _, _, choice = table.sample_points(rng.random(m, dtype=np.float32), rng.random(m, dtype=np.float32),
                                                    rng.random(m, dtype=np.float32), None, p, n)
    ok = choice > 0
    assert ok.mean() > 0.99 and not np.isin(slot[ok], black).any()
    assert np.array_equal(table.tree_choice(slot[ok], p[:, ok], n[:, ok]), choice[ok])
    assert np.all(table.tree_choice(black, p[:, :6], n[:, :6]) == 0)


@pytest.mark.parametrize("intensity, kept", [(1.0, True), (1e5, False)])
def test_the_tree_only_where_the_area_emitters_have_a_share_worth_it(intensity, kept):
    """Ten quad lamps and a point light: NEE picks the source by power, and the tree is used only if
    the lamps' share is at least LIGHT_TREE_MIN_SHARE (it changes nothing else, while its
    probability for every emitter hit costs the same); without it the MIS weights stay the table's."""
    from pathtracer.scene.lights import POINT, PunctualLights
    groups = [(quad((x, 2.0, 0), (x + 0.4, 2.0, 0), (x + 0.4, 2.0, 0.4), (x, 2.0, 0.4)),
               {"albedo": (0, 0, 0), "emission": (5.0,) * 3}) for x in np.arange(10) - 5.0]
    scene = make_scene(groups + [(quad((-9, 0, -9), (-9, 0, 9), (9, 0, 9), (9, 0, -9)), {"albedo": (0.5,) * 3})])
    scene.lights = PunctualLights([POINT], [np.array([0.0, 3.0, 0.0]) - scene.center], [(0, 1, 0)], [[intensity] * 3],
                                  [1.0], [0.0], [np.inf])
    sampler = PathIntegrator(scene, RenderSettings()).lights
    share = float(sampler.source_prob[0])
    assert (share >= lights.LIGHT_TREE_MIN_SHARE) == kept
    assert (sampler.emitters.tree is not None) == kept and sampler.needs_prev == kept
