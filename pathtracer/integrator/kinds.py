"""The kind queues: a bounce's lanes grouped by material kind, and the one owner of the order the
grouping relies on (pbrt-v4's wavefront work queues, one per material type).

The escape stage compacts the lanes that hit something into kind order (`sorted`, or `order` where
no lane escaped): a stable sort by the rank of each hit triangle's kind, smooth kinds first, so
that every kind's lanes are a slice of the batch (views, no selection) and the lanes next-event
estimation serves are a prefix. The surface stage cuts the slices (`slices`), checking that order;
next-event estimation finds a kind's light samples among them (`rank_of`).
"""
from __future__ import annotations

import numpy as np

from pathtracer.core.vector import take
from pathtracer.materials.base import lobe_columns
from pathtracer.materials.registry import LOBES


class KindQueues:
    """kinds: the codes of the kinds a scene uses, smooth first (then by code); lobes: theirs, in
    that order; n_smooth: how many are smooth; prim_rank (n,) int8: the rank of each triangle's
    kind in `kinds`, one gather per hit (None: one kind, nothing to sort); columns: lobe -> the
    columns its parameters gather (materials/base.py lobe_columns); rank_of: lobe -> its rank."""

    def __init__(self, scene) -> None:
        self.kinds = sorted(scene.kinds_present(), key=lambda k: (not LOBES[k].smooth, k))
        self.lobes = [LOBES[k] for k in self.kinds]
        self.n_smooth = sum(lobe.smooth for lobe in self.lobes)
        self.prim_rank = None
        if len(self.kinds) > 1:
            rank = np.zeros(max(LOBES) + 1, dtype=np.int8)
            rank[self.kinds] = np.arange(len(self.kinds))
            self.prim_rank = rank[scene.materials.kind[scene.material]]
        self.columns = {lobe: lobe_columns(lobe, scene.materials, k) for k, lobe in zip(self.kinds, self.lobes)}
        self.rank_of = {lobe: rank for rank, lobe in enumerate(self.lobes)}

    def sorted(self, hit: np.ndarray, prim: np.ndarray) -> np.ndarray:
        """The lane indices `hit` in kind order (stable), for hit triangles prim[hit]."""
        if self.prim_rank is None:
            return hit
        return hit[np.argsort(take(self.prim_rank, prim[hit]), kind="stable")]

    def order(self, prim: np.ndarray):
        """Where no lane escaped: the lanes in kind order (stable sort of the kind ranks), or None
        when the scene has one kind or they are in that order already. Slice groups pay: cornell-
        spheres closed by a front wall renders 1.18x faster with this compaction than without."""
        if self.prim_rank is None:
            return None
        rank = take(self.prim_rank, prim)
        return None if np.all(rank[1:] >= rank[:-1]) else np.argsort(rank, kind="stable")

    def slices(self, prim: np.ndarray) -> tuple:
        """(rank (m,) int8 or None, [(lobe, lanes: a slice)] of the kinds with lanes, smooth_end: the
        lanes [0, smooth_end) are the smooth kinds', None: all) for lanes in kind order; lanes out of
        that order raise (they reach the surface stage only through `sorted` or `order`)."""
        if self.prim_rank is None:
            return None, [(self.lobes[0], slice(None))], None
        rank = take(self.prim_rank, prim)
        if not np.all(rank[1:] >= rank[:-1]):
            raise AssertionError("lanes not in kind order: they reach the surface stage through the escape stage")
        ends = np.searchsorted(rank, np.arange(len(self.kinds)), side="right")
        smooth_end = int(ends[self.n_smooth - 1]) if self.n_smooth else 0
        groups = [(lobe, slice(int(start), int(end))) for lobe, start, end in zip(self.lobes, [0, *ends[:-1]], ends)
                  if end > start]
        return rank, groups, smooth_end
