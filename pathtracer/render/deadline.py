"""A time limit that holds: which passes may start, and the pass the limit cuts.

A pass starts only if it is predicted to end within the limit: from now, every lane in flight and
the new pass's at the rate of the passes since the first (seconds between their ends per lane:
passes run one after another on all the workers), or, with one pass in, the time so far per lane
(it includes the pool's start, so it errs long). Before any pass is in, passes start until every
worker has a batch. The pass being waited for when the limit comes is cut at a batch boundary:
the batches finished by then are kept (their pixels have one pass's samples more, counted per
pixel: Film.extra), the rest are dropped; a cluster's film on its workers and a paired film keep
whole passes. The first pass is never cut (every pixel gets a sample), so a limit shorter than
one sample per pixel is overrun by that pass.
"""
from __future__ import annotations

import time

POLL_SECONDS = 0.002  # how often a pass's batches are looked at while the limit nears


class Deadline:
    """The time limit of one render: start (perf_counter seconds), limit (seconds), workers."""

    def __init__(self, start: float, limit: float, workers: int) -> None:
        self.start, self.limit, self.workers = start, limit, workers
        self.done_at = []  # (time, lanes accumulated so far) at each pass's end

    def pass_done(self, lanes: int) -> None:
        self.done_at.append((time.perf_counter(), lanes + (self.done_at[-1][1] if self.done_at else 0)))

    def measured(self) -> bool:
        """Whether a pass is in (a rate to predict from)."""
        return bool(self.done_at)

    def first_round(self, pending) -> bool:
        """Before any pass is in: whether another may start (until every worker has a batch)."""
        return not pending or sum(len(jobs) for _, jobs in pending) < self.workers

    def fits(self, pending, lanes: int) -> bool:
        """Once a pass is in: whether a pass of `lanes` lanes, after the passes `pending` ((count,
        [(lo, hi, future)])), is predicted to end within the limit (see the module)."""
        (t0, n0), (t1, n1) = self.done_at[0], self.done_at[-1]
        seconds_per_lane = (t1 - t0) / (n1 - n0) if n1 > n0 else (t1 - self.start) / n1
        in_flight = sum(hi - lo for _, jobs in pending for lo, hi, _ in jobs)
        return time.perf_counter() - self.start + (in_flight + lanes) * seconds_per_lane <= self.limit

    def wait(self, jobs: list) -> list | None:
        """Waits for a pass's batches [(lo, hi, future)] until the limit: None if they are all
        in by then (or this is the first pass), else the batches finished, in batch order."""
        deadline = self.start + self.limit
        while not all(future.done() for _, _, future in jobs):
            if self.done_at and time.perf_counter() >= deadline:
                return [job for job in jobs if job[2].done()]
            time.sleep(POLL_SECONDS)
        return None
