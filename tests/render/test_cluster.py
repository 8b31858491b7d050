"""Rendering on a Dask cluster (pathtracer/cluster.py): a LocalCluster of two single-threaded
worker processes, started here and shared by the module, renders the Cornell box to the same image,
bit for bit, as this machine does; with one worker too, and with a worker killed mid-render. The
CLI's --scheduler with --time-limit, Ctrl-C, an unreachable scheduler and a worker whose versions
differ."""
import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

import pathtracer  # noqa: E402
from pathtracer.render import cluster as cluster_module  # noqa: E402
from pathtracer.core.errors import PathtracerError, SettingsError  # noqa: E402
from pathtracer.io.exr import read_exr  # noqa: E402

from tests.conftest import CORNELL_OBJ  # noqa: E402

WAIT = 60  # seconds a test waits for the cluster to reach a state before it gives up (not a measurement)


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  silence_logs=50) as local, distributed.Client(local) as client:
        yield local, client


@pytest.fixture(scope="module")
def cornell():
    return pathtracer.load_scene(CORNELL_OBJ)


@pytest.fixture
def small_tasks(monkeypatch):
    """Tasks of a few batches (the client groups batches by TASK_LANES): many tasks per render,
    finishing in any order on the two workers."""
    monkeypatch.setattr(cluster_module, "TASK_LANES", 2048)


def _workers(client, n: int) -> None:
    deadline = time.monotonic() + WAIT
    while len(client.nthreads()) != n:
        assert time.monotonic() < deadline, f"the cluster did not reach {n} worker(s)"
        time.sleep(0.1)


def _same_bits(a, b) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_cluster_image_is_the_local_image_bit_for_bit(cluster, cornell, small_tasks):
    local, client = cluster
    options = dict(spp=16, seed=7, batch_size=256)  # 4 batches a pass, 64 in all, in 32 tasks
    here = pathtracer.render(cornell, 32, 32, **options)
    there = pathtracer.render(cornell, 32, 32, **options, scheduler=client)
    by_address = pathtracer.render(cornell, 32, 32, **options, scheduler=local.scheduler_address)
    assert _same_bits(here.image, there.image) and _same_bits(here.variance, there.variance)
    assert _same_bits(here.image, by_address.image)
    assert there.spp == 16 and there.settings["workers"] == 2
    assert there.settings["scheduler"] == local.scheduler_address and "workers" not in here.settings
    assert not _same_bits(here.image, pathtracer.render(cornell, 32, 32, spp=16, seed=8, scheduler=client).image)


def test_several_samples_per_pass_and_paired_sequences_too(cluster, cornell, small_tasks):
    """16x16 pixels, batch 1024: four samples per pixel and pass; a target error (Sobol: two
    sequences per pixel) that stops the render: the same passes, the same image."""
    _, client = cluster
    options = dict(spp=400, seed=3, batch_size=1024, target_error=0.12)
    here = pathtracer.render(cornell, 16, 16, **options)
    there = pathtracer.render(cornell, 16, 16, **options, scheduler=client)
    assert here.stopped_by == there.stopped_by == "target-error" and here.spp == there.spp < 400
    assert _same_bits(here.image, there.image) and _same_bits(here.paired_variance, there.paired_variance)


def test_one_worker_renders_the_same_image(cluster, cornell, small_tasks):
    local, client = cluster
    options = dict(spp=8, seed=5, batch_size=512)
    two = pathtracer.render(cornell, 24, 24, **options, scheduler=client)
    local.scale(1)
    try:
        _workers(client, 1)
        one = pathtracer.render(cornell, 24, 24, **options, scheduler=client)
    finally:
        local.scale(2)
        _workers(client, 2)
    assert one.settings["workers"] == 1 and two.settings["workers"] == 2
    assert _same_bits(one.image, two.image)


def test_a_worker_killed_mid_render_changes_nothing(cluster, cornell, small_tasks):
    _, client = cluster
    options = dict(spp=48, seed=9, batch_size=512)
    pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    killed = []

    def kill_after_the_first_pass(done, total):
        if not killed:
            os.kill(victim, signal.SIGKILL)  # its tasks, running or queued, are rerun elsewhere
            killed.append(done)

    there = pathtracer.render(cornell, 32, 32, **options, scheduler=client, progress=kill_after_the_first_pass)
    here = pathtracer.render(cornell, 32, 32, **options)
    assert killed == [1] and there.spp == 48 and there.stopped_by == "spp"
    assert _same_bits(here.image, there.image)
    _workers(client, 2)  # the nanny starts a new worker process
    assert victim not in client.run(os.getpid).values()


def test_a_worker_with_other_versions_is_refused(cluster, cornell):
    _, client = cluster
    address = sorted(client.nthreads())[0]

    def pretend(version):
        import pathtracer as worker_pathtracer
        previous, worker_pathtracer.__version__ = worker_pathtracer.__version__, version
        return previous

    real = client.run(pretend, "0.0.0+other", workers=[address])[address]
    try:
        with pytest.raises(PathtracerError, match=rf"Dask worker {address} runs pathtracer 0\.0\.0\+other "
                                                  rf"\(the client has {pathtracer.__version__}\)"):
            pathtracer.render(cornell, 8, 8, spp=1, scheduler=client)
    finally:
        client.run(pretend, real, workers=[address])
    assert pathtracer.render(cornell, 8, 8, spp=1, scheduler=client).spp == 1


def test_scheduler_settings_are_checked():
    with pytest.raises(SettingsError, match="scheduler and threads cannot be used together"):
        pathtracer.RenderSettings(scheduler="tcp://127.0.0.1:8786", threads=2)
    with pytest.raises(SettingsError, match="unknown scheme 'http'"):
        pathtracer.RenderSettings(scheduler="http://127.0.0.1:8786")
    with pytest.raises(SettingsError, match="an address or a distributed.Client"):
        pathtracer.RenderSettings(scheduler=8786)


# --- the command line --------------------------------------------------------------------------

def _cli(*args):
    return [sys.executable, "-m", "pathtracer.cli", "render", CORNELL_OBJ, *map(str, args)]


def test_cli_unreachable_scheduler_is_one_error_line(tmp_path):
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "u.exr"
    run = subprocess.run(_cli("-o", out, "--width", 8, "--spp", 1, "--scheduler", f"tcp://127.0.0.1:{port}",
                              "--scheduler-timeout", 1), capture_output=True, text=True, timeout=WAIT)
    assert run.returncode == 1, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: cannot reach the Dask scheduler at tcp://127.0.0.1:{port}")
    assert not os.listdir(tmp_path)


def test_cli_time_limit_with_a_scheduler(cluster, tmp_path):
    local, _ = cluster
    out = tmp_path / "t.exr"
    run = subprocess.run(_cli("-o", out, "--width", 32, "--time-limit", 0.5, "--scheduler", local.scheduler_address),
                         capture_output=True, text=True, timeout=WAIT)
    assert run.returncode == 0, run.stderr
    assert "stopped by --time-limit" in run.stderr and "on 2 Dask worker(s)" in run.stderr
    image, header = read_exr(str(out))
    assert header["scheduler"] == local.scheduler_address and header["workers"] == 2
    assert header["stopped_by"] == "time-limit" and int(header["spp"]) > 0 and np.all(np.isfinite(image))


def _batches_seen(client) -> int:
    """Render tasks the scheduler has been given (a render in progress)."""
    return client.run_on_scheduler(
        lambda dask_scheduler: sum(str(key).startswith("pathtracer-batches") for key in dask_scheduler.tasks))


def test_cli_ctrl_c_with_a_scheduler_writes_the_samples_done(cluster, tmp_path):
    local, client = cluster
    out = tmp_path / "i.exr"
    process = subprocess.Popen(_cli("-o", out, "--width", 64, "--spp", 100000, "--scheduler", local.scheduler_address),
                               stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + WAIT
        while not _batches_seen(client):
            assert process.poll() is None and time.monotonic() < deadline, "the render did not start"
            time.sleep(0.1)
        process.send_signal(signal.SIGINT)
        _, stderr = process.communicate(timeout=WAIT)
    finally:
        process.kill()
    assert process.returncode == 0, stderr
    assert "interrupted" in stderr and not [line for line in stderr.splitlines() if line.startswith("error")]
    image, header = read_exr(str(out))
    assert header["interrupted"] == "true" and 0 < int(header["spp"]) < 100000 and np.all(np.isfinite(image))
    deadline = time.monotonic() + WAIT
    while _batches_seen(client):  # the passes no longer needed were cancelled, the client gone
        assert time.monotonic() < deadline, "render tasks were left on the cluster"
        time.sleep(0.1)


FAULTS = """
import resource, sys
import numpy as np
from pathtracer.render import cluster
if sys.argv[1] == "fix":
    assert cluster._batch_friendly_malloc()
def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt
np.ones((3, 32768), np.float32)  # warm up
before = faults()
for _ in range(200):
    a = np.ones((3, 32768), np.float32)  # 384 KiB, a batch's temporary
    del a
print(faults() - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_workers_undo_the_nannys_malloc_trim_threshold_for_batch_arrays():
    """Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536, which freezes glibc's mmap
    threshold at 128 KiB: each 384 KiB temporary is then mapped and page-faulted in anew (~96
    faults each). cluster._batch_friendly_malloc (run by every worker before its first render)
    lets them be reused from the heap: almost no page faults."""
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536"}
    counts = {mode: int(subprocess.run([sys.executable, "-c", FAULTS, mode], env=env, capture_output=True,
                                       text=True, check=True).stdout) for mode in ("as-is", "fix")}
    assert counts["as-is"] > 200 * 50 and counts["fix"] < 200, counts


def test_cluster_workers_apply_the_malloc_setting(cluster, cornell):
    """After a render, every worker (started by a nanny, with its MALLOC_TRIM_THRESHOLD_) has
    applied _batch_friendly_malloc."""
    _, client = cluster
    pathtracer.render(cornell, 8, 8, spp=1, scheduler=client)
    state = client.run(lambda: (os.environ.get("MALLOC_TRIM_THRESHOLD_"),
                                cluster_module._batch_friendly_malloc.cache_info().currsize))
    assert state and all(s == ("65536", 1) for s in state.values()), state


def test_a_guided_render_on_the_cluster_is_the_local_image(cluster, cornell, small_tasks):
    """Path guiding (render/guiding.py): the guide is built from records summed in batch order and
    shipped with every batch, so the cluster's image is the local one, bit for bit."""
    local, client = cluster
    options = dict(spp=24, seed=3, batch_size=256, guiding="on")
    here = pathtracer.render(cornell, 32, 32, **options)
    there = pathtracer.render(cornell, 32, 32, **options, scheduler=client)
    assert _same_bits(here.image, there.image)
    assert not _same_bits(here.image, pathtracer.render(cornell, 32, 32, **{**options, "guiding": "off"}).image)


def test_an_adaptive_render_on_the_cluster_is_the_local_image(cluster, cornell, small_tasks):
    """Adaptive sampling (render/adaptive.py): the allocated samples go to the workers as explicit
    (pixel, sample number) lists and are added in batch order, so the image is the local one."""
    local, client = cluster
    options = dict(spp=16, seed=5, batch_size=256, adaptive=True)
    here = pathtracer.render(cornell, 32, 32, **options)
    there = pathtracer.render(cornell, 32, 32, **options, scheduler=client)
    assert _same_bits(here.image, there.image) and _same_bits(here.variance, there.variance)


# --- tls:// schedulers and the dashboard address -----------------------------------------------

import dask  # noqa: E402
from distributed.security import Security  # noqa: E402

TLS_KEYS = ("distributed.comm.tls.ca-file", "distributed.comm.tls.client.cert", "distributed.comm.tls.client.key")


def _temporary_security(folder):
    """Security.temporary(): one self-signed certificate and key, in memory, for every role (it needs
    the cryptography package: the test extra brings it)."""
    pytest.importorskip("cryptography")
    return Security.temporary()


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    """(cluster, security): one in-process worker behind a tls:// scheduler, Dask's temporary certificates."""
    security = _temporary_security(tmp_path_factory.mktemp("tls"))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tls",
                                  security=security, dashboard_address=":0", silence_logs=50) as local:
        yield local, security


def test_a_tls_scheduler_given_as_a_client_renders_the_local_image(tls_cluster, cornell):
    local, security = tls_cluster
    assert local.scheduler_address.startswith("tls://")
    here = pathtracer.render(cornell, 16, 16, spp=4, seed=1)
    with distributed.Client(local, security=security) as client:
        there = pathtracer.render(cornell, 16, 16, spp=4, seed=1, scheduler=client)
    assert _same_bits(here.image, there.image) and there.settings["scheduler"] == local.scheduler_address


def test_a_tls_address_uses_dasks_tls_configuration(tls_cluster, cornell, tmp_path):
    """The address alone: distributed.Client reads the certificate files from Dask's configuration
    (here dask.config.set; DASK_DISTRIBUTED__COMM__TLS__* variables set the same keys)."""
    local, security = tls_cluster
    files = {}
    for key, text in zip(TLS_KEYS, (security.tls_ca_file, security.tls_client_cert, security.tls_client_key)):
        files[key] = tmp_path / (key.split("tls.", 1)[1] + ".pem")
        files[key].write_text(text)
    here = pathtracer.render(cornell, 16, 16, spp=4, seed=1)
    with dask.config.set({key: str(path) for key, path in files.items()}):
        there = pathtracer.render(cornell, 16, 16, spp=4, seed=1, scheduler=local.scheduler_address)
    assert _same_bits(here.image, there.image) and there.settings["scheduler"] == local.scheduler_address


def test_a_tls_address_without_tls_configuration_is_one_clear_error(tls_cluster, cornell, tmp_path):
    local, _ = tls_cluster
    expected = (rf"the Dask scheduler at {local.scheduler_address} needs TLS, and Dask's configuration has no "
                r"TLS credentials: set distributed\.comm\.tls\.ca-file, .* DASK_DISTRIBUTED__COMM__TLS__CA_FILE")
    with dask.config.set({key: None for key in TLS_KEYS}), pytest.raises(PathtracerError, match=expected):
        pathtracer.render(cornell, 8, 8, spp=1, scheduler=local.scheduler_address)
    env = {name: value for name, value in os.environ.items() if not name.startswith("DASK_DISTRIBUTED__COMM__TLS")}
    run = subprocess.run(_cli("-o", tmp_path / "t.exr", "--width", 8, "--spp", 1, "--scheduler", local.scheduler_address),
                         capture_output=True, text=True, timeout=WAIT, env=env)
    assert run.returncode == 1 and run.stderr.count("\n") == 1, run.stderr
    assert run.stderr.startswith(f"error: the Dask scheduler at {local.scheduler_address} needs TLS")
    assert not os.listdir(tmp_path)


def test_cli_prints_the_dashboard_address_once_unless_quiet(cluster, tmp_path):
    local, client = cluster
    link = client.dashboard_link
    assert link.startswith("http")
    for args, times in ((["--spp", 4], 1), (["--time-limit", 0.3], 1), (["--spp", 4, "-q"], 0)):
        run = subprocess.run(_cli("-o", tmp_path / "d.exr", "--width", 16, *args, "--scheduler", local.scheduler_address),
                             capture_output=True, text=True, timeout=WAIT)
        assert run.returncode == 0, run.stderr
        assert run.stderr.count(link) == times and run.stderr.count(f"dashboard: {link}\n") == times, (args, run.stderr)
