"""The film of a cluster render kept on the workers (issue 25): what reaches the client grows with
the pixels, not with the samples.

The image is cut into the tiles of render/film.py (TILE_PIXELS consecutive pixels; no batch
crosses a tile's edge). Each tile's sums are a Film of its own that lives on a worker as the
result of a chain of Dask tasks, one a pass: _add_to_tile(the tile after the pass before, the
render tasks' results holding the pass's batches of the tile) adds the batches in batch order
with Film.add_lanes, the very additions a local film makes on the same pixels, so the sums are
the local render's bit for bit whichever worker ran which task and when. The client submits the
chain links in pass order once the pass's render tasks are done (it waits for them as a local
pass loop waits for its batches; no data comes back) and does not wait for the links, which the
workers run ahead of queued render tasks; with a target error each pass's tiles send back two
floats each (Film.error_sums, summed in tile order as a local film
sums them); the tiles themselves come to the client once, at the end, and at the end of each
iteration of a path guide's training only what render/guiding.py reads then: each tile's owner
computes its iteration_summary (_end_iteration: 4 bytes a pixel, the pixel means, and two sums a
tile), and the guide's records of the iteration, which _add_stats sums on the workers in batch order.

A worker that dies takes its tiles with it: Dask recomputes them from their lineage (the chain's
earlier links and the render tasks they used, all pure), so nothing is lost and the image does
not change; it costs the lost tiles' passes again. A worker that joins takes tasks at once (the
scheduler places them by load) and the pass loop sizes its queue by the workers of the moment
(cluster.DaskPool.passes_in_flight).
"""
from __future__ import annotations

import copy

from pathtracer.render import film as film_layout
from pathtracer.render.film import Film, relative_error_of, tiles
from pathtracer.render.guiding import iteration_summary


class _TileState:
    """What a worker holds of a tile: its Film (one row of pixels), the Embree seconds and rays of
    the batches added to it, and for a guide's training the tile's sums when the iteration began
    (start, None: empty), iteration 0's sample variances (baseline) and, after an iteration's
    end, its render/guiding.py iteration_summary (summary). A state is never changed once made
    (_add_to_tile copies the film), so start may hold the arrays of an earlier state."""

    __slots__ = ("film", "embree_seconds", "rays", "start", "baseline", "summary")

    def __init__(self, film: Film, embree_seconds: float = 0.0, rays: int = 0, start=None, baseline=None,
                 summary=None) -> None:
        self.film, self.embree_seconds, self.rays = film, embree_seconds, rays
        self.start, self.baseline, self.summary = start, baseline, summary


def _new_tile(pixels: int, paired: bool, aov_rows: int) -> _TileState:
    return _TileState(Film(pixels, 1, paired, aov_rows))


def _add_to_tile(tile: _TileState, t0: int, count: int, first: int, parts: list) -> _TileState:
    """A task: the tile after a pass, a new object (the one before is a dependency that a rerun
    may need unchanged). parts: [(a render task's results, [(index, lo, hi), ...])] the pass's
    batches of this tile in batch order, lanes [lo, hi) of the whole image's pass."""
    film = copy.deepcopy(tile.film)
    embree_seconds, rays, base = tile.embree_seconds, tile.rays, t0 * count
    for results, picks in parts:
        for index, lo, hi in picks:
            value, batch_embree, batch_rays, aov = results[index][:4]
            film.add_lanes(lo - base, hi - base, count, value, first)
            if aov is not None:
                film.add_aov_lanes(lo - base, hi - base, count, aov)
            embree_seconds += batch_embree
            rays += batch_rays
    film.samples += count
    return _TileState(film, embree_seconds, rays, tile.start, tile.baseline)


def _end_iteration(tile: _TileState, first: bool) -> _TileState:
    """A task at the end of a guide's training iteration: the tile with its iteration_summary
    (estimate, guided, base) and the next iteration's start; first: iteration 0, whose sample
    variances become the baseline."""
    film = tile.film
    estimate, variance, guided, base = iteration_summary((film.sum, film.sum_sq, film.samples), tile.start,
                                                         tile.baseline)
    return _TileState(film, tile.embree_seconds, tile.rays, (film.sum, film.sum_sq, film.samples),
                      variance if first else tile.baseline, ((estimate, guided, base), tile.rays))


def _summary(tile: _TileState) -> tuple:
    return tile.summary


def _add_stats(stats, parts: list):
    """A task: the guide's binned records (energy, count, arrived) summed in batch order, as
    render/guiding.py GuideTraining.add sums them on a local render; parts as _add_to_tile's, of
    the whole pass in batch order. None while no batch has recorded."""
    for results, picks in parts:
        for index, _, _ in picks:
            batch = results[index][4]
            if batch is not None:
                stats = list(batch) if stats is None else [a + b for a, b in zip(stats, batch)]
    return stats


def _tile_error_sums(tile: _TileState, paired: bool) -> tuple:
    return tile.film.error_sums(paired)


class RemoteFilm:
    """The pass loop's film for a cluster render (see the module): add_pass(count, jobs) with the
    pass's batch futures from cluster.DaskPool, samples, relative_error(paired), and gather_into(film)
    at the end."""

    def __init__(self, pool, film: Film) -> None:
        self.pool, self.client = pool, pool.client
        self.width, self.height, self.samples = film.width, film.height, 0
        self.tiles = tiles(film.width * film.height)
        self.paired = film.sum_odd is not None
        self.aov_rows = 0 if film.aov_sum is None else len(film.aov_sum)
        self.states = [self.client.submit(_new_tile, t1 - t0, self.paired, self.aov_rows, pure=False,
                                          key=f"pathtracer-tile-{pool.render_id}-{i}-start")
                       for i, (t0, t1) in enumerate(self.tiles)]
        self.stats = None  # the future of the guide's records summed on the workers this iteration, or None
        self._passes = 0

    def add_pass(self, count: int, jobs: list, record: bool = False) -> None:
        """A pass's batches [(lo, hi, future)] added to their tiles' chains once rendered: waits for
        the render tasks (as a local pass loop waits for its batches), not for the additions,
        which run ahead of the render tasks queued on the workers (a higher priority) while the
        pass loop goes on."""
        parts = self.pool.parts_by_tile(count, jobs, film_layout.TILE_PIXELS)
        self._wait([future for groups in parts.values() for future, _ in groups])
        for tile, groups in sorted(parts.items()):
            key = f"pathtracer-tile-{self.pool.render_id}-{tile}-{self._passes}"
            self.states[tile] = self.client.submit(_add_to_tile, self.states[tile], self.tiles[tile][0], count,
                                                   self.samples, groups, key=key, pure=False, priority=1)
        if record:  # the guide's records, summed on the workers in batch order (tiles in order)
            ordered = [group for tile in sorted(parts) for group in parts[tile]]
            self.stats = self.client.submit(_add_stats, self.stats, ordered, pure=False, priority=1,
                                            key=f"pathtracer-stats-{self.pool.render_id}-{self._passes}")
        self._passes += 1
        self.samples += count

    def take_stats(self):
        """The guide's records of the iteration (energy, count, arrived) summed, or None; the next
        iteration's sum starts afresh."""
        stats, self.stats = self.stats, None
        if stats is None:
            return None
        value = self._gather([stats])[0]
        return value

    def end_iteration(self, first: bool) -> tuple:
        """(each tile's (estimate, guided, base) in tile order, rays of every batch so far): what a
        guide's training reads at the end of an iteration, computed where the tiles are (4 bytes
        a pixel and three numbers a tile reach the client); first: iteration 0 (its variances
        stay on the workers as the baseline)."""
        self.states = [self.client.submit(_end_iteration, state, first, pure=False, priority=1,
                                          key=f"pathtracer-tile-{self.pool.render_id}-{i}-end-{self._passes}")
                       for i, state in enumerate(self.states)]
        summaries = self._gather([self.client.submit(_summary, state, pure=False, priority=1)
                                  for state in self.states])
        return [part for part, _ in summaries], sum(rays for _, rays in summaries)

    def relative_error(self, paired: bool) -> float:
        sums = self._gather([self.client.submit(_tile_error_sums, state, paired, pure=False, priority=1)
                             for state in self.states])
        return relative_error_of(sums)

    def gather_into(self, film: Film) -> tuple:
        """The tiles' sums copied into `film` (its samples set), tile by tile; returns (Embree
        seconds, rays) of every batch added."""
        embree_seconds, rays = 0.0, 0
        for (t0, t1), state in zip(self.tiles, self.states):
            tile = self._gather([state])[0]
            for name in ("sum", "sum_sq", "sum_odd", "aov_sum"):
                part = getattr(tile.film, name)
                if part is not None:
                    getattr(film, name)[:, t0:t1] = part
            embree_seconds += tile.embree_seconds
            rays += tile.rays
        film.samples = self.samples
        return embree_seconds, rays

    def _wait(self, futures: list) -> None:
        import distributed
        with self.client.as_current():  # wait() asks for the default client, which ours need not be
            distributed.wait(futures)
        for future in futures:
            if future.status == "error":
                self._gather([future])  # raises the task's exception

    def _gather(self, futures: list) -> list:
        return self.pool.gather_futures(futures)
