"""Batched ray casts through Embree: the only module that imports embreex.

Embree starts every ray at t = 0 (embreex sets tnear = 0), so callers offset
ray origins off the surface they leave, by the rule of ``RayOffsets``.
embreex releases the GIL inside ``run``, so batches cast from several threads
run in parallel.
"""
from __future__ import annotations

import threading
import time

import numpy as np
from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh

from pathtracer.core.vector import max3

# Embree reports "no hit" as primID -1; tfar stays at the value passed in.
NO_HIT = -1

# Ray origins move off the surface along the geometric normal n by
#   |n| . ERR_REL (|v0| + |e1| + |e2|)       the float32 error bound of p = v0 + u e1 + v e2 (8 ulps
#                                            of each term for any u, v <= 1, projected on the normal:
#                                            0 for a plane through exact coordinates, whatever its size)
# + EPS_REL max|p|                           16 ulps of the point itself, for Embree's hit test
# + EPS_ABS x scene diagonal                 a floor for points at the origin.
ERR_REL = np.float32(2.0 ** -21)
EPS_REL = np.float32(2.0 ** -19)
EPS_ABS = 1e-9

# The Embree scene mode. True: RTC_SCENE_FLAG_ROBUST (embreex's default), False: RTC_SCENE_FLAG_NONE
# (Mitsuba 3's). Measured (Embree 4 via embreex 4.4.0.post1, benchmarks/throughput.py): NONE casts
# 1.1-1.4x more rays per second, but 5-17% of rays aimed exactly at a shared edge or vertex of a
# closed mesh pass between its triangles (ROBUST: none at edges, <0.5% at vertices). Of rays cast as
# the integrator casts them, from offset surface points, ROBUST leaked none and NONE 2 in 400,000
# (grazing, from within 1e-4 of an edge); none escaped a closed Cornell box in 40M (tests/integrator/test_ray_leaks.py).
# Accelerator(robust=None) reads this when it is constructed.
EMBREE_ROBUST = True


class RayOffsets:
    """The ray-offset rule above, for one scene: err (n,) float32 is the per-triangle term
    ERR_REL |n| . (|v0| + |e1| + |e2|), eps_abs the floor."""

    def __init__(self, scene) -> None:
        self.err = ERR_REL * np.sum(np.abs(scene.normal) * (np.abs(scene.v0) + np.abs(scene.e1) + np.abs(scene.e2)),
                                    axis=1)
        self.eps_abs = np.float32(EPS_ABS * max(scene.extent, 1e-30))

    def at(self, p: np.ndarray, err: np.ndarray) -> np.ndarray:
        """(m,) float32 distance to move points p (3, m) off triangles whose err terms are `err`."""
        return err + EPS_REL * max3(np.abs(p)) + self.eps_abs

    def bound(self, index: np.ndarray, corner_max: np.ndarray) -> np.ndarray:
        """(k,) the offset bounded over whole triangles `index` (corner_max: their largest |coordinate|),
        for points sampled anywhere on them (emitters)."""
        return self.err[index] + self.eps_abs + EPS_REL * corner_max


def _rows(v: np.ndarray) -> np.ndarray:
    """The (n, 3) float32 view Embree reads of a (3, n) array (a copy only for broadcast or
    non-float32 input)."""
    v = np.asarray(v, dtype=np.float32)
    if not v.flags.writeable or 0 in v.strides:
        v = np.array(v)
    return v.T


class EmbreeTimer:
    """Wall time spent inside Embree calls (seconds) and rays cast, per thread: a caller takes
    the difference of thread_totals() over its own work (threads of one process share the timer)."""

    def __init__(self) -> None:
        self._local = threading.local()

    def add(self, seconds: float, rays: int) -> None:
        local = self._local
        local.seconds = getattr(local, "seconds", 0.0) + seconds
        local.rays = getattr(local, "rays", 0) + rays

    def thread_totals(self) -> tuple:
        """(seconds, rays) added by the calling thread so far."""
        return getattr(self._local, "seconds", 0.0), getattr(self._local, "rays", 0)


class Accelerator:
    """A BVH over the scene triangles.

    vertices : (n, 3, 3) float32, triangle corners in scene coordinates.
    robust : the Embree scene mode of both intersect() and occluded() (one scene serves both):
        True RTC_SCENE_FLAG_ROBUST, False RTC_SCENE_FLAG_NONE, None the module's EMBREE_ROBUST.
        NONE is 1.1-1.4x faster per ray; ROBUST lets far fewer rays aimed exactly at shared
        edges and vertices slip between triangles (see EMBREE_ROBUST).
    """

    def __init__(self, vertices: np.ndarray, robust: bool | None = None) -> None:
        vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        self.robust = bool(EMBREE_ROBUST if robust is None else robust)
        self._scene = rtcore_scene.EmbreeScene(robust=self.robust)
        self._mesh = TriangleMesh(self._scene, vertices)
        self.timer = EmbreeTimer()
        # Embree builds the BVH lazily on the first query; build it now so
        # that the first render pass is not charged for it.
        probe = np.zeros((1, 3), dtype=np.float32)
        self._scene.run(probe, probe + np.float32(1.0), query="OCCLUDED")

    def intersect(self, origins: np.ndarray, directions: np.ndarray, t_max: np.ndarray | None = None):
        """Closest hits, on (0, t_max) if given.

        origins, directions : (3, n) float32 component-major (directions need not be unit); Embree
        reads them through the transposed (n, 3) views, strided, without a copy.
        Returns (t (n,) float32, prim (n,) int32 with NO_HIT for a miss,
        u (n,) float32, v (n,) float32): the hit point is
        v0 + u * (v1 - v0) + v * (v2 - v0).
        """
        start = time.perf_counter()
        out = self._scene.run(
            _rows(origins), _rows(directions),
            dists=None if t_max is None else np.array(t_max, dtype=np.float32, copy=True),
            output=1,
        )
        self.timer.add(time.perf_counter() - start, origins.shape[1])
        return out["tfar"], out["primID"], out["u"], out["v"]

    def occluded(self, origins: np.ndarray, directions: np.ndarray, t_max: np.ndarray) -> np.ndarray:
        """Any-hit visibility test on the open segment (0, t_max); origins, directions (3, n).

        Returns (n,) bool, True where something blocks the segment.
        """
        start = time.perf_counter()
        # embreex overwrites the distance array it is given: pass a copy.
        hit = self._scene.run(
            _rows(origins), _rows(directions),
            dists=np.array(t_max, dtype=np.float32, copy=True),
            query="OCCLUDED",
        )
        self.timer.add(time.perf_counter() - start, origins.shape[1])
        return hit != NO_HIT
