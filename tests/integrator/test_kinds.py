"""Lanes in kind order: the integrator's escape stage sorts the lanes by material kind (smooth kinds
first), so that each kind's group is a slice (views, no gathers). A lane's result must not depend
on where in its kind's slice it sits."""
from __future__ import annotations

import os

import numpy as np
import pytest

import pathtracer
from pathtracer.materials.registry import LOBES
from pathtracer.integrator.path import PathIntegrator
from pathtracer.render.settings import RenderSettings
from pathtracer.integrator.state import PathState
from pathtracer.materials.registry import KIND_DIELECTRIC, KIND_DIFFUSE, KIND_PHONG

from tests.conftest import ROOT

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
    integrator = PathIntegrator(spheres, RenderSettings())
    assert integrator.queues.kinds == [KIND_DIFFUSE, KIND_PHONG, KIND_DIELECTRIC]  # smooth kinds first
    state, hits = _first_hits(integrator, 20000, 1)
    kind = spheres.materials.kind[spheres.material[hits[1]]]
    rank = np.array([integrator.queues.kinds.index(k) for k in kind])
    assert np.all(np.diff(rank) >= 0)
    for k in integrator.queues.kinds:  # stable: lane order kept within a kind
        assert np.all(np.diff(state.lane[kind == k]) > 0)
    it = _interaction(integrator, state, hits)
    assert [lobe for lobe, _, _ in it.groups] == [LOBES[k] for k in integrator.queues.kinds]
    assert all(isinstance(idx, slice) for _, idx, _ in it.groups)
    assert sum(idx.stop - idx.start for _, idx, _ in it.groups) == len(state.lane)
    assert it.smooth_end == np.sum(kind != KIND_DIELECTRIC) > 0  # NEE's lanes: a prefix


def test_lane_order_within_a_kind_changes_no_lane_result(spheres):
    """The same lanes in two orders (the escape stage's, and a shuffle that the escape stage puts
    back in kind order, lanes now in another order within each kind and so at other positions of
    the slices), with the same random numbers per lane: sampled directions, weights, densities,
    NEE's f and density and the whole NEE stage agree bit for bit, lane by lane."""
    integrator = PathIntegrator(spheres, RenderSettings())
    n = 20000
    state, hits = _first_hits(integrator, n, 2)
    perm = np.random.default_rng(3).permutation(len(state.lane))
    shuffled, shuffled_hits = integrator._escaped(state.compact(perm), tuple(h[perm] for h in hits),
                                                  np.zeros((3, n), dtype=F32))
    assert not np.array_equal(shuffled.lane, state.lane)
    states = (state, shuffled)
    its = (_interaction(integrator, state, hits), _interaction(integrator, shuffled, shuffled_hits))

    def by_lane(st, values, lanes=None):  # per-position values -> columns indexed by batch lane
        lanes = st.lane if lanes is None else st.lane[lanes]
        order = np.argsort(lanes)
        return lanes[order], values[..., order]

    u = np.random.default_rng(4).random((3, n), dtype=F32)  # per batch lane
    samples = [integrator._sample_lobes(st, it, u[:, st.lane], None, False) for st, it in zip(states, its)]
    for a, b in zip(samples[0][:4], samples[1][:4]):
        np.testing.assert_array_equal(by_lane(state, a)[1], by_lane(shuffled, b)[1])

    v = np.random.default_rng(5).random((3, n), dtype=F32)
    evals = []
    for st, it in zip(states, its):
        ls = integrator.lights.sample(v[:, st.lane], it.p, it.shade, it.normal, it.origin, it.eps, False, None)
        f, density = integrator._eval_lobes(it, ls)
        evals.append((by_lane(st, f, ls.lane), by_lane(st, density, ls.lane)))
    (fa, da), (fb, db) = evals
    assert len(fa[0]) > 1000
    np.testing.assert_array_equal(fa[0], fb[0])
    np.testing.assert_array_equal(fa[1], fb[1])
    np.testing.assert_array_equal(da[1], db[1])

    # the whole NEE stage, which samples lights at the smooth prefix of the lanes only
    assert 0 < its[0].smooth_end < len(state.lane)
    results = []
    for st, it in zip(states, its):
        result = np.zeros((3, n), dtype=F32)
        integrator._next_event(st, it, v[:, st.lane], False, np.random.default_rng(8), result)
        results.append(result)
    assert np.sum(results[0][0] > 0) > 1000
    np.testing.assert_array_equal(results[0], results[1])


def test_lanes_out_of_kind_order_are_refused(spheres):
    """The surface stage relies on the escape stage's kind order; lanes out of it are an error,
    not silently mis-grouped."""
    integrator = PathIntegrator(spheres, RenderSettings())
    state, hits = _first_hits(integrator, 2000, 2)
    perm = np.random.default_rng(3).permutation(len(state.lane))
    with pytest.raises(AssertionError, match="kind order"):
        _interaction(integrator, state.compact(perm), tuple(h[perm] for h in hits))


def test_aovs_of_slice_groups_follow_their_lanes(spheres):
    """The AOVs of a first hit on a smooth (non-delta) surface do not depend on random numbers:
    the same rays traced in another order give them exactly, lane by lane."""
    from pathtracer.integrator.path import AOV_ROWS
    integrator = PathIntegrator(spheres, RenderSettings(max_depth=2))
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
    smooth_kind = np.array([LOBES[k].smooth if k in LOBES else False for k in range(max(LOBES) + 1)])
    smooth = np.flatnonzero((prim >= 0) & smooth_kind[kind_of_prim[np.maximum(prim, 0)]])
    kinds = kind_of_prim[prim[smooth]]
    assert np.sum(kinds == KIND_PHONG) > 100 and np.sum(kinds == KIND_DIFFUSE) > 1000
    np.testing.assert_array_equal(aovs[0][:, smooth], aovs[1][:, np.argsort(perm)][:, smooth])


def test_without_escapes_the_lanes_are_still_put_in_kind_order(spheres):
    """Closed scenes: no lane escapes, so the escape stage compacts for the kind order alone (and
    not at all when the lanes are in it already)."""
    integrator = PathIntegrator(spheres, RenderSettings())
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
    assert len(np.unique(kind)) == 3 and np.any(np.diff([integrator.queues.kinds.index(k) for k in kind]) < 0)
    sorted_state, sorted_hits = integrator._escaped(state, hits, np.zeros((3, m), dtype=F32))
    assert len(sorted_state.lane) == m and sorted(sorted_state.lane) == list(range(m))
    np.testing.assert_array_equal(sorted_hits[1], hits[1][sorted_state.lane])
    rank = [integrator.queues.kinds.index(k) for k in spheres.materials.kind[spheres.material[sorted_hits[1]]]]
    assert np.all(np.diff(rank) >= 0)
    it = _interaction(integrator, sorted_state, sorted_hits)
    assert all(isinstance(idx, slice) for _, idx, _ in it.groups)
    again, _ = integrator._escaped(sorted_state, sorted_hits, np.zeros((3, m), dtype=F32))
    assert again is sorted_state  # already in kind order: no compaction
