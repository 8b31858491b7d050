"""Lanes in kind order: where some rays escape, the integrator's compaction also sorts the lanes
by material kind, so that each kind's group is a slice (views, no gathers). The slice groups must
give exactly what the index-array groups give for the same lanes in any order."""
from __future__ import annotations

import os

import numpy as np
import pytest

import pathtracer
from pathtracer.integrator import PathIntegrator, PathState, TraceSettings
from pathtracer.scene import KIND_DIELECTRIC, KIND_DIFFUSE, KIND_PHONG

from conftest import ROOT

SPHERES = os.path.join(ROOT, "scenes", "cornell-spheres", "cornell-spheres.obj")
F32 = np.float32


@pytest.fixture(scope="module")
def spheres(tmp_path_factory):
    """The Cornell box with a glass sphere (delta) and the mirror sphere made glossy (MTL Phong, a
    smooth kind after the diffuse and dielectric ones: its group starts past lane 0)."""
    folder = tmp_path_factory.mktemp("kinds")
    with open(SPHERES.replace(".obj", ".mtl")) as handle:
        mtl = handle.read().replace("Ns 1000\nillum 3", "Ns 50\nillum 2")
    (folder / "cornell-spheres.mtl").write_text(mtl)
    with open(SPHERES) as handle:
        (folder / "cornell-spheres.obj").write_text(handle.read())
    return pathtracer.load_scene(str(folder / "cornell-spheres.obj"))


def _first_hits(integrator, n: int, seed: int):
    """Rays from inside the open box in uniform directions, intersected and compacted by the
    integrator's escape stage: (state, hits)."""
    rng = np.random.default_rng(seed)
    scene = integrator.scene
    centre = np.mean(scene.v0, axis=0).astype(F32)
    d = rng.normal(size=(3, n)).astype(F32)
    d /= np.sqrt(np.sum(d * d, axis=0)).astype(F32)
    state = PathState.start(np.repeat(centre[:, None], n, axis=1), d, integrator.measures.per_lane,
                            integrator.transmits)
    hits = integrator.visibility.intersect(state.origin, state.direction, rng)
    assert np.any(hits[1] < 0) and np.any(hits[1] >= 0)  # some escape through the open front
    result = np.zeros((3, n), dtype=F32)
    return integrator._escaped(state, hits, result)


def _interaction(integrator, state, hits):
    it = integrator._hit_points(state, hits)
    integrator._surface(state, it)
    return it


def test_compaction_sorts_by_kind_and_groups_become_slices(spheres):
    integrator = PathIntegrator(spheres, TraceSettings())
    assert integrator.kinds == [KIND_DIFFUSE, KIND_PHONG, KIND_DIELECTRIC]  # smooth kinds first
    state, hits = _first_hits(integrator, 20000, 1)
    kind = spheres.materials.kind[spheres.material[hits[1]]]
    rank = np.array([integrator.kinds.index(k) for k in kind])
    assert np.all(np.diff(rank) >= 0)
    for k in integrator.kinds:  # stable: lane order kept within a kind
        assert np.all(np.diff(state.lane[kind == k]) > 0)
    it = _interaction(integrator, state, hits)
    assert [lobe.kind for lobe, _, _ in it.groups] == integrator.kinds
    assert all(isinstance(idx, slice) for _, idx, _ in it.groups)
    assert sum(idx.stop - idx.start for _, idx, _ in it.groups) == len(state.lane)
    assert it.smooth_end == np.sum(kind != KIND_DIELECTRIC) > 0  # NEE's lanes: a prefix


def test_slice_groups_sample_and_evaluate_exactly_as_index_groups(spheres):
    """The same lanes, once in kind order (slices) and once shuffled (index arrays), with the same
    random numbers per lane: sampled directions, weights, densities and NEE's f and density agree
    bit for bit, lane by lane."""
    integrator = PathIntegrator(spheres, TraceSettings())
    state, hits = _first_hits(integrator, 20000, 2)
    m = len(state.lane)
    perm = np.random.default_rng(3).permutation(m)
    shuffled = state.compact(perm)
    it_sorted = _interaction(integrator, state, hits)
    it_shuffled = _interaction(integrator, shuffled, tuple(h[perm] for h in hits))
    assert all(not isinstance(idx, slice) for _, idx, _ in it_shuffled.groups)

    u = np.random.default_rng(4).random((3, m), dtype=F32)
    sorted_out = integrator._sample_lobes(state, it_sorted, u)
    shuffled_out = integrator._sample_lobes(shuffled, it_shuffled, u[:, perm])
    for a, b in zip(sorted_out[:4], shuffled_out[:4]):
        np.testing.assert_array_equal(a[..., perm], b)

    v = np.random.default_rng(5).random((3, m), dtype=F32)
    lights = integrator.lights
    ls_sorted = lights.sample(v, it_sorted.p, it_sorted.shade, it_sorted.normal, it_sorted.origin, it_sorted.eps,
                              False, None)
    ls_shuffled = lights.sample(v[:, perm], it_shuffled.p, it_shuffled.shade, it_shuffled.normal,
                                it_shuffled.origin, it_shuffled.eps, False, None)
    f_sorted, density_sorted = integrator._eval_lobes(it_sorted, ls_sorted)
    f_shuffled, density_shuffled = integrator._eval_lobes(it_shuffled, ls_shuffled)
    # light sample rows -> batch lanes (state.lane), then compare per lane
    by_lane = {}
    for ls, f, density, st in ((ls_sorted, f_sorted, density_sorted, state),
                               (ls_shuffled, f_shuffled, density_shuffled, shuffled)):
        order = np.argsort(st.lane[ls.lane])
        by_lane[id(ls)] = (st.lane[ls.lane][order], f[:, order], density[order])
    (lanes_a, f_a, d_a), (lanes_b, f_b, d_b) = by_lane.values()
    assert len(lanes_a) > 1000
    np.testing.assert_array_equal(lanes_a, lanes_b)
    np.testing.assert_array_equal(f_a, f_b)
    np.testing.assert_array_equal(d_a, d_b)

    # the whole NEE stage: with slice groups it samples lights at the smooth prefix of the lanes only
    assert it_sorted.smooth_end < m and it_shuffled.smooth_end is None
    results = []
    for st, it, w in ((state, it_sorted, v), (shuffled, it_shuffled, v[:, perm])):
        result = np.zeros((3, 20000), dtype=F32)
        integrator._next_event(st, it, w, False, np.random.default_rng(8), result)
        results.append(result)
    assert np.sum(results[0][0] > 0) > 1000
    np.testing.assert_array_equal(results[0], results[1])


def test_aovs_of_slice_groups_follow_their_lanes(spheres):
    """The AOVs of a first hit on a smooth (non-delta) surface do not depend on random numbers:
    the same rays traced in another order give them exactly, lane by lane."""
    from pathtracer.integrator import AOV_ROWS
    integrator = PathIntegrator(spheres, TraceSettings(max_depth=2))
    rng = np.random.default_rng(6)
    n = 20000
    centre = np.mean(spheres.v0, axis=0).astype(F32)
    origin = np.repeat(centre[:, None], n, axis=1)
    d = rng.normal(size=(3, n)).astype(F32)
    d /= np.sqrt(np.sum(d * d, axis=0)).astype(F32)
    perm = rng.permutation(n)
    aovs = []
    for o, w in ((origin, d), (origin[:, perm], d[:, perm])):
        aov = np.zeros((AOV_ROWS, n), dtype=F32)
        integrator.trace(o, np.ascontiguousarray(w), np.random.default_rng(7), None, aov)
        aovs.append(aov)
    _, prim, _, _ = integrator.visibility.intersect(origin, d, rng)
    kind_of_prim = spheres.materials.kind[spheres.material]
    smooth = np.flatnonzero((prim >= 0) & integrator.smooth_kind[kind_of_prim[np.maximum(prim, 0)]])
    kinds = kind_of_prim[prim[smooth]]
    assert np.sum(kinds == KIND_PHONG) > 100 and np.sum(kinds == KIND_DIFFUSE) > 1000
    np.testing.assert_array_equal(aovs[0][:, smooth], aovs[1][:, np.argsort(perm)][:, smooth])


def test_without_escapes_the_lanes_are_still_put_in_kind_order(spheres):
    """Closed scenes: no lane escapes, so the escape stage compacts for the kind order alone (and
    not at all when the lanes are in it already)."""
    integrator = PathIntegrator(spheres, TraceSettings())
    rng = np.random.default_rng(9)
    n = 20000
    centre = np.mean(spheres.v0, axis=0).astype(F32)
    d = rng.normal(size=(3, n)).astype(F32)
    d /= np.sqrt(np.sum(d * d, axis=0)).astype(F32)
    d = np.ascontiguousarray(d[:, integrator.visibility.intersect(np.repeat(centre[:, None], n, axis=1), d, rng)[1] >= 0])
    m = d.shape[1]
    state = PathState.start(np.repeat(centre[:, None], m, axis=1), d, integrator.measures.per_lane,
                            integrator.transmits)
    hits = integrator.visibility.intersect(state.origin, state.direction, rng)
    assert np.all(hits[1] >= 0)
    kind = spheres.materials.kind[spheres.material[hits[1]]]
    assert len(np.unique(kind)) == 3 and np.any(np.diff([integrator.kinds.index(k) for k in kind]) < 0)
    sorted_state, sorted_hits = integrator._escaped(state, hits, np.zeros((3, m), dtype=F32))
    assert len(sorted_state.lane) == m and sorted(sorted_state.lane) == list(range(m))
    np.testing.assert_array_equal(sorted_hits[1], hits[1][sorted_state.lane])
    rank = [integrator.kinds.index(k) for k in spheres.materials.kind[spheres.material[sorted_hits[1]]]]
    assert np.all(np.diff(rank) >= 0)
    it = _interaction(integrator, sorted_state, sorted_hits)
    assert all(isinstance(idx, slice) for _, idx, _ in it.groups)
    again, _ = integrator._escaped(sorted_state, sorted_hits, np.zeros((3, m), dtype=F32))
    assert again is sorted_state  # already in kind order: no compaction
