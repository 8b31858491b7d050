"""Render passes on a Dask cluster: the pool that render/passes.py's pass loop submits batches to when
RenderSettings.scheduler is set (the `distributed` extra: pip install 'pathtracer[distributed]').

The design (docs/cluster.md gives the figures):
- The scene goes to the cluster once per render: the client pickles the render's JobRecipe (scene
  arrays, textures, camera, trace settings) into one task, pathtracer-scene-<render id>; a worker
  fetches its result from a peer (Dask moves dependencies worker to worker) before its first task
  of the render, and builds the job (integrator and Embree BVH) once per render (_worker_job, a
  cache keyed by the render id) for all of that render's tasks. The scheduler keeps the task's
  bytes, so a recipe lost with a worker is rebuilt, not lost.
- A task is a run of one tile's consecutive batches (render/film.py tiles: no batch crosses one),
  at least TASK_LANES lanes (~0.3 s of one worker thread; 2^19 lanes measured no better), possibly
  from several passes; every batch still draws from its own stream (seed, pass, batch), so the
  grouping changes no sample.
- The film stays on the workers (render/cluster_film.py): each tile a Film grown by a chain of
  tasks in batch order, the local film's additions; the client gathers no batch's samples, only
  the tiles at the end (and at a path guide's iteration ends, with its records). Adaptive sampling
  alone still has its batches' per-lane radiance (12 bytes a sample) gathered and added to the
  client's film in batch order (value()).
- Tasks are pure (their result is a function of their arguments), so the tasks of a worker that
  dies are rerun by Dask elsewhere with the same result, and the image does not change.
"""
from __future__ import annotations

import functools
import importlib.metadata
import itertools
import math
import pickle
import threading
import uuid
import warnings
from collections import OrderedDict, deque
from concurrent.futures import CancelledError

from pathtracer.core.errors import PathtracerError
from pathtracer.render import film as film_layout

TASK_LANES = 1 << 18         # lanes a task renders at least: ~0.3 s of one worker thread on the Cornell box (~1M samples/s)
TASKS_PER_THREAD = 2         # tasks in flight per worker thread: one running, one queued behind it
LANE_BYTES = 12              # a lane's result: three float32
MAX_BYTES_IN_FLIGHT = 1 << 30  # bound on the results of the passes in flight (held by workers and client)
PREFETCH_TASKS = 64          # finished tasks gathered in one round trip at most
WORKER_RENDERS = 2           # renders whose jobs (and BVHs) a worker keeps built


def versions() -> dict:
    """The versions that must be the same on the client and every worker: pathtracer's and
    embreex's make the image, and numpy's can change its last bits."""
    import numpy

    from pathtracer import __version__
    return {"pathtracer": __version__, "embreex": _embreex_version(), "numpy": numpy.__version__}


@functools.lru_cache(maxsize=1)
def _embreex_version() -> str:
    return importlib.metadata.version("embreex")  # without importing it (integrator/accel.py alone imports embreex)


def _version_problem(where: str, found: dict, expected: dict) -> str | None:
    """What differs between the versions found on a worker and those expected, or None."""
    differ = [f"{name} {found.get(name)} (the client has {version})"
              for name, version in expected.items() if found.get(name) != version]
    if not differ:
        return None
    return (f"Dask worker {where} runs {', '.join(differ)}; install the same pathtracer, embreex and numpy "
            "versions on the client and every worker (numpy versions can change the last bits of an image)")


# --- on a worker -------------------------------------------------------------------------------

_WORKER_JOBS: OrderedDict = OrderedDict()  # render id -> workers._BatchJob built on this worker
_WORKER_LOCK = threading.Lock()


# glibc mallopt parameters (malloc.h): Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536,
# which also freezes glibc's mmap threshold at 128 KiB, so every temporary array of a batch (a (3,
# 32768) float32 is 384 KiB) is mmapped, page-faulted in and unmapped again: 25-30% slower renders.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
MMAP_THRESHOLD = 32 << 20  # glibc's own upper bound of its dynamic threshold (64-bit); trim at twice it, as glibc does


@functools.lru_cache(maxsize=1)
def _batch_friendly_malloc() -> bool:
    """Restores, in this worker process, what glibc's dynamic thresholds reach for a renderer that
    allocates and frees the same few-hundred-KiB arrays every bounce: reuse from the heap, no trim
    after every free (the process keeps up to ~64 MiB of freed heap instead of returning it to the
    system at once). False where the C library is not glibc (nothing to do)."""
    import ctypes
    import ctypes.util
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD))


def _store_job(recipe, render_id: str):
    """The render's job on this worker, built (with its BVH) from the recipe unless it is already."""
    _batch_friendly_malloc()
    with _WORKER_LOCK:
        job = _WORKER_JOBS.get(render_id)
        if job is None:
            job = _WORKER_JOBS[render_id] = recipe.build()
            while len(_WORKER_JOBS) > WORKER_RENDERS:
                _WORKER_JOBS.popitem(last=False)
        return job


def _prepare_render(recipe, render_id: str) -> None:
    """A task, one for each worker before the render's first: the recipe (its dependency) arrives
    from a peer, and the job and BVH are built."""
    _store_job(recipe, render_id)


def _worker_job(recipe_key: str, render_id: str):
    """The render's job on this worker. A worker that joined after the start (or was restarted)
    fetches the recipe, published under recipe_key, from a worker holding it (the scheduler
    recomputes it if it was lost). The recipe is no dependency of the render tasks, which leaves
    the scheduler free to place them by load alone (it sends a task to a worker that holds its
    dependencies when one does)."""
    with _WORKER_LOCK:
        job = _WORKER_JOBS.get(render_id)
    if job is not None:
        return job
    from distributed import worker_client
    with worker_client() as client:  # seceded from the worker's threads while it waits, so no deadlock
        recipe = client.gather(client.get_dataset(recipe_key))
    return _store_job(recipe, render_id)


def _render_batches(recipe_key: str, render_id: str, expected_versions: dict, batches: list) -> list:
    """A task, on a worker: [job(*args) for args in batches], each (radiance (3, lanes) float32,
    Embree seconds, rays); refused (PathtracerError) where the versions differ from the client's."""
    problem = _version_problem("here", versions(), expected_versions)
    if problem is not None:
        raise PathtracerError(problem)
    job = _worker_job(recipe_key, render_id)
    return [job(*args) for args in batches]


def _forget_render(render_id: str) -> None:
    """Frees a finished render's job on a worker."""
    with _WORKER_LOCK:
        _WORKER_JOBS.pop(render_id, None)


# --- on the client -----------------------------------------------------------------------------

def _connect(scheduler, timeout: float) -> tuple:
    """(client, owned): a distributed.Client as given (not owned), or a new one connected to the
    address within timeout seconds; PathtracerError if distributed is missing or the scheduler
    cannot be reached."""
    try:
        import distributed
    except ImportError:
        raise PathtracerError("rendering on a Dask scheduler needs the distributed package: "
                              "pip install 'pathtracer[distributed]'") from None
    if not isinstance(scheduler, str):
        return scheduler, False
    problem = _tls_problem(scheduler)
    if problem is not None:
        raise PathtracerError(problem)
    try:
        # direct_to_workers: results come from the workers, not through the scheduler
        client = distributed.Client(scheduler, timeout=timeout, set_as_default=False, direct_to_workers=True)
    except (OSError, TimeoutError, ValueError) as exc:  # refused, unreachable, timed out, bad address
        raise PathtracerError(f"cannot reach the Dask scheduler at {scheduler} within {timeout:g} s ({exc})") from None
    return client, True


# Dask's configuration keys (and environment variables) a client's TLS credentials come from
TLS_CONFIG = (("distributed.comm.tls.ca-file", "DASK_DISTRIBUTED__COMM__TLS__CA_FILE"),
              ("distributed.comm.tls.client.cert", "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT"),
              ("distributed.comm.tls.client.key", "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY"))


def _tls_problem(scheduler: str) -> str | None:
    """For a tls:// address, what is missing from Dask's configuration for distributed.Client to
    make its TLS context (a CA and a client certificate; the key may be in the certificate's file),
    or None: without them distributed fails with a TypeError, not a message."""
    if not scheduler.lower().startswith("tls://"):
        return None
    from distributed.security import Security
    security = Security()  # what distributed.Client reads when given no security=
    if security.tls_ca_file and security.tls_client_cert:
        return None
    keys = ", ".join(key for key, _ in TLS_CONFIG)
    variables = ", ".join(variable for _, variable in TLS_CONFIG)
    return (f"the Dask scheduler at {scheduler} needs TLS, and Dask's configuration has no TLS credentials: "
            f"set {keys} (the key unless the certificate's file holds it), in Dask's configuration "
            f"or as the environment variables {variables}")


def _check_workers(client, timeout: float) -> None:
    """At least one worker within timeout seconds, and every worker with the client's versions."""
    try:
        client.wait_for_workers(1, timeout=timeout)
    except TimeoutError:
        raise PathtracerError(f"the Dask scheduler at {client.scheduler.address} has no worker "
                              f"(waited {timeout:g} s)") from None
    expected = versions()
    for address, found in sorted(client.run(versions, on_error="return").items()):
        if isinstance(found, BaseException):
            raise PathtracerError(f"Dask worker {address} cannot run pathtracer ({type(found).__name__}: {found}); "
                                  "install pathtracer[distributed] on every worker")
        problem = _version_problem(address, found, expected)
        if problem is not None:
            raise PathtracerError(problem)


class _Task:
    """Consecutive batches sent as one Dask task: future (None once gathered or cancelled),
    values (their results once gathered), cancelled (how many of its batches are no longer wanted)."""

    __slots__ = ("future", "values", "size", "cancelled", "consumed")

    def __init__(self, future, size: int) -> None:
        self.future, self.values, self.size, self.cancelled, self.consumed = future, None, size, 0, 0


class _BatchFuture:
    """One batch's result, as render/passes.py's pass loop sees it: result() and cancel()."""

    __slots__ = ("pool", "args", "task", "index", "cancelled")

    def __init__(self, pool, args: tuple) -> None:
        self.pool, self.args, self.task, self.index, self.cancelled = pool, args, None, 0, False

    def result(self):
        if self.task is None:  # still in the pool's buffer: send it now
            self.pool.flush()
        return self.pool.value(self.task, self.index)

    def cancel(self) -> bool:
        """Not wanted any more: a task none of whose batches is wanted is cancelled on the cluster."""
        self.cancelled = True
        task = self.task
        if task is not None:
            task.cancelled += 1
            if task.cancelled == task.size and task.future is not None:
                task.future.cancel()
                task.future = None
        return True


class DaskPool:
    """A Dask cluster as render/workers.py's pool: submit(job, *args) with job the render's JobRecipe
    returns a future of the batch job(*args); batches are buffered into tasks of TASK_LANES
    lanes or more. Connects, waits for a worker and checks every worker's versions on creation
    (PathtracerError)."""

    film_on_workers = True  # render/passes.py keeps the film on the workers (render/cluster_film.py)

    def __init__(self, recipe, settings) -> None:
        self.job = recipe
        self.client, self._owned = _connect(settings.scheduler, settings.scheduler_timeout)
        try:
            _check_workers(self.client, settings.scheduler_timeout)
            self.workers = len(self.client.nthreads())
            self.render_id = uuid.uuid4().hex
            self.versions = versions()
            with warnings.catch_warnings():  # Dask warns of large graphs: this one is the scene, sent once
                warnings.simplefilter("ignore")
                self._recipe = self.client.submit(pickle.loads, pickle.dumps(recipe, protocol=5),
                                                  key=f"pathtracer-scene-{self.render_id}", pure=False)
            self.client.publish_dataset(self._recipe, name=self._recipe.key)
            self._prepare()
        except BaseException:
            self._close()
            raise
        self._buffer, self._buffered_lanes = {}, {}  # batches not yet sent (and their lanes), by tile, in submission order
        self._sent = deque()  # tasks sent and not yet gathered, in submission order
        self._numbers = itertools.count()
        self._guide = (None, None)  # the guide the batches use (an SDTree) and its future, scattered once

    def _prepare(self) -> None:
        """Every worker gets the recipe and builds the job before the first render task."""
        prepared = [self.client.submit(_prepare_render, self._recipe, self.render_id, workers=[address],
                                       allow_other_workers=True, pure=False,
                                       key=f"pathtracer-prepare-{self.render_id}-{number}")
                    for number, address in enumerate(sorted(self.client.nthreads()))]
        self.client.gather(prepared)  # a failed build raises here
        for future in prepared:
            future.release()

    def header_fields(self) -> dict:
        """What the EXR header records of the cluster: the scheduler and the workers at the start."""
        return {"scheduler": self.client.scheduler.address, "workers": self.workers}

    def dashboard_link(self) -> str | None:
        try:
            return self.client.dashboard_link
        except Exception:  # a scheduler without a dashboard
            return None

    def passes_in_flight(self, lanes_per_pass: int) -> int:
        """Passes to keep submitted: enough for TASKS_PER_THREAD tasks of TASK_LANES per worker
        thread of the moment (asked before each pass: workers that join get a deeper queue; at
        least 2, as locally), within MAX_BYTES_IN_FLIGHT of results."""
        threads = sum(self.client.nthreads().values())
        wanted = math.ceil((TASKS_PER_THREAD * threads + 1) * TASK_LANES / lanes_per_pass)
        return max(2, min(wanted, MAX_BYTES_IN_FLIGHT // (LANE_BYTES * lanes_per_pass)))

    def submit(self, fn, *args):
        """A future of fn(*args); fn must be the pool's job (the workers build it, no pickle per task)."""
        assert fn is self.job
        future = _BatchFuture(self, args)
        count, lo, hi = args[2], args[4], args[5]  # args: pass, batch, count, first, lo, hi, options
        tile = lo // count // film_layout.TILE_PIXELS if count else 0  # allocated samples (count 0): one stream
        self._buffer.setdefault(tile, []).append(future)
        self._buffered_lanes[tile] = self._buffered_lanes.get(tile, 0) + hi - lo
        if self._buffered_lanes[tile] >= TASK_LANES:
            self.flush(tile)
        return future

    def flush(self, tile: int | None = None) -> None:
        """Sends the buffered batches (of `tile`, else of every tile) that are still wanted, a task
        for each tile's (a task never holds two tiles' batches: a tile's sums on the workers need
        only their own; a tile's batches of several passes make one task of TASK_LANES lanes)."""
        for tile in sorted(self._buffer) if tile is None else [tile]:
            batches = [future for future in self._buffer.pop(tile) if not future.cancelled]
            self._buffered_lanes.pop(tile)
            if not batches:
                continue
            key = f"pathtracer-batches-{self.render_id}-{next(self._numbers)}"
            task = _Task(self.client.submit(_render_batches, self._recipe.key, self.render_id, self.versions,
                                            [self._shared(future.args) for future in batches], key=key, pure=False),
                         len(batches))
            for index, future in enumerate(batches):
                future.task, future.index = task, index
            self._sent.append(task)

    def _shared(self, args: tuple) -> tuple:
        """A batch's args with its guide (options[0][0], an SDTree of up to tens of MB) replaced by
        the future of one copy on the cluster, sent once an iteration (not in every task's spec)."""
        options = args[6] if len(args) > 6 else None
        guiding = options[0] if options else None
        if not guiding or guiding[0] is None:
            return args
        tree = guiding[0]
        if self._guide[0] is not tree:
            self._guide = (tree, self.client.scatter(tree, hash=False))
        return (*args[:6], ((self._guide[1], *guiding[1:]), *options[1:]))

    def parts_by_tile(self, count: int, jobs: list, tile_pixels: int) -> dict:
        """A pass's batches [(lo, hi, future)] as {tile: [(render task future, [(index, lo, hi)])]}
        in batch order, for cluster_film's tiles; the tasks whose every batch is now handed on are
        let go (the tile tasks that depend on them keep them on the cluster until they ran)."""
        if any(future.task is None for _, _, future in jobs):
            self.flush()
        parts, tasks = {}, {}
        for lo, hi, future in jobs:
            groups = parts.setdefault(lo // count // tile_pixels, [])
            if not groups or groups[-1][0] is not future.task.future:
                groups.append((future.task.future, []))
            groups[-1][1].append((future.index, lo, hi))
            future.task.consumed += 1
            tasks[id(future.task)] = future.task
        for task in tasks.values():
            if task.consumed + task.cancelled >= task.size:
                task.future = None
        self._sent = deque(t for t in self._sent if t.future is not None)
        return parts

    def gather_futures(self, futures: list) -> list:
        """client.gather(futures), a lost cluster or a task that killed workers as PathtracerError."""
        import distributed
        try:
            return self.client.gather(futures)
        except distributed.KilledWorker as exc:
            raise PathtracerError(f"a render task took down several Dask workers in turn ({exc})") from None
        except (CancelledError, OSError) as exc:
            raise PathtracerError(f"lost the Dask scheduler at {self.client.scheduler.address} "
                                  f"({type(exc).__name__}: {exc})") from None

    def value(self, task: _Task, index: int):
        """The index-th batch result of task, gathered with the other tasks that have finished."""
        if task.values is None:
            self._gather(task)
        value, task.values[index] = task.values[index], None  # the film adds it once: free it
        return value

    def _gather(self, task: _Task) -> None:
        """Gathers task and up to PREFETCH_TASKS other finished ones in one round trip."""
        ready = [t for t in self._sent if t.future is not None and (t is task or t.future.done())]
        ready = [task] + [t for t in ready if t is not task][:PREFETCH_TASKS - 1]
        values = self.gather_futures([t.future for t in ready])
        for t, v in zip(ready, values):
            t.values, t.future = v, None  # releasing the future frees the result on the worker
        self._sent = deque(t for t in self._sent if t.future is not None)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        for task in self._sent:
            if task.future is not None:
                task.future.cancel()
        self._sent.clear()
        self._buffer, self._buffered_lanes = {}, {}
        try:
            self.client.run(_forget_render, self.render_id, on_error="ignore")
        except Exception:  # the cluster may be gone; its workers then forget by themselves
            pass
        self._close()

    def _close(self) -> None:
        recipe = getattr(self, "_recipe", None)
        if recipe is not None:
            try:
                self.client.unpublish_dataset(recipe.key)
            except Exception:  # never published, or the scheduler is gone
                pass
            recipe.release()
            self._recipe = None
        if self._owned:
            self.client.close()
