"""Shared helpers: small scenes built in code, statistics without SciPy."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from pathtracer.bench.scenes import make_scene, quad  # noqa: F401  (shared with the benchmark)

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
CORNELL_OBJ = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")
CORNELL_GLTF = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.gltf")
SHARED_SCENES = os.path.normpath(os.path.join(ROOT, "..", "shared", "scenes"))


def shared_scene(relative: str) -> str:
    """The path of a third-party scene under ../shared/scenes; where it is missing the test skips,
    or fails when the CI environment variable is set (a missing folder must not hide tests there)."""
    path = os.path.join(SHARED_SCENES, relative)
    if not os.path.exists(path):
        message = f"shared scene {relative} not available (looked for {path})"
        if os.environ.get("CI"):
            pytest.fail(message + "; CI is set, so this is an error, not a skip", pytrace=False)
        pytest.skip(message)
    return path


# The everyday loop is `python -m pytest -q -m "not slow"` (docs/testing.md; under 3 minutes on 2
# cores), CI runs everything. These tests are slow: every case of a function listed with 0, and
# every case but the first `keep` of one listed with keep > 0 (so that each still runs once in the
# everyday loop). Their times, in seconds over all cases, from `pytest --durations=0` on the
# 2-core development VM (2026-12-22).
SLOW = {
    "test_layered_chi2_sampling_matches_density": 1,                # 75.5
    "test_chi2_sampling_matches_density": 1,                        # 63.3 lobes, 52.9 diffuse transmission
    "test_layered_white_furnace_is_at_most_one": 1,                 # 37.3
    "test_layered_anisotropic_furnace": 1,                          # 36.4
    "test_chi2_layered_anisotropic_sampling_matches_density": 1,    # 34.0
    "test_no_lobe_returns_more_than_it_receives": 1,                # 26.9
    "test_fuzz_cli": 0,                                             # 26.1
    "test_tilted_coat_chi2_sampling_matches_density": 1,            # 15.1
    "test_white_anisotropic_dielectric_reflects_everything": 1,     # 14.6
    "test_light_through_a_rough_pane_matches_quadrature": 1,        # 13.8
    "test_memory_does_not_grow_with_passes": 1,                     # 13.1
    "test_tilted_coat_white_furnace_is_at_most_one": 1,             # 12.0
    # cluster tests that restart or add workers, or run the CLI twice (render/cluster_film.py)
    "test_a_worker_that_joins_mid_render_takes_tasks": 0,
    "test_a_worker_killed_mid_render_loses_no_tile": 0,
    "test_cli_denoise_and_aovs_with_a_scheduler_write_the_local_file": 0,
    # issue 26: subprocess renders against the clock, and a plot of two renders' logs
    "test_time_limit_holds_on_a_loaded_machine": 0,
    "test_plot_draws_several_logs": 0,
    "test_sobol_target_error_estimate_tracks_the_actual_error": 0,                  # 9.1 (loaded machine)
    # the everyday loop ran 2:39-3:08 on an idle machine at a44e629: the bench's quick run (16.5 s) leaves it
    "test_bench_conventions_quick": 0,
}


def pytest_collection_modifyitems(config, items):
    seen = {}
    for item in items:
        name = getattr(item, "originalname", item.name)
        if name not in SLOW:
            continue
        key = (item.module.__name__, name)
        seen[key] = seen.get(key, 0) + 1
        if seen[key] > SLOW[name]:
            item.add_marker(pytest.mark.slow)


def make_lights():
    """scenes/lights/make_lights.py as a module (it is a script, not in the package)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_lights", os.path.join(ROOT, "scenes", "lights", "make_lights.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def make_indirect():
    """scenes/indirect/make_indirect.py as a module (a script, like make_lights.py)."""
    import importlib.util
    spec = importlib.util.spec_from_file_location("make_indirect", os.path.join(ROOT, "scenes", "indirect", "make_indirect.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def block_z(a, b, block: int = 16) -> np.ndarray:
    """|difference| / standard error of the block x block means of two independent renders a and b
    (RenderResults with their variance layers: the variance of each pixel's mean)."""
    def blocks(x):
        h, w = x.shape[:2]
        return x.reshape(h // block, block, w // block, block, -1).mean(axis=(1, 3))
    se = np.sqrt(blocks(a.variance) / block ** 2 + blocks(b.variance) / block ** 2)
    return np.abs(blocks(a.image) - blocks(b.image)) / se


def box_triangles(lo, hi, inward: bool):
    """12 triangles of an axis-aligned box, wound to face out (or in)."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    faces = [  # outward counter-clockwise
        quad((x0, y0, z0), (x0, y1, z0), (x1, y1, z0), (x1, y0, z0)),  # -z
        quad((x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1)),  # +z
        quad((x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)),  # -y
        quad((x0, y1, z0), (x0, y1, z1), (x1, y1, z1), (x1, y1, z0)),  # +y
        quad((x0, y0, z0), (x0, y0, z1), (x0, y1, z1), (x0, y1, z0)),  # -x
        quad((x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)),  # +x
    ]
    tris = [t for f in faces for t in f]
    if inward:
        tris = [[t[0], t[2], t[1]] for t in tris]
    return tris


def chi2_pvalue(statistic: float, dof: int) -> float:
    """Upper tail of the chi-square distribution (Wilson-Hilferty; accurate for dof >= 30)."""
    k = float(dof)
    z = ((statistic / k) ** (1.0 / 3.0) - (1.0 - 2.0 / (9.0 * k))) / math.sqrt(2.0 / (9.0 * k))
    return 0.5 * math.erfc(z / math.sqrt(2.0))


def chi2_test(observed: np.ndarray, expected: np.ndarray, min_expected: float = 5.0):
    """Pearson's statistic with low-expectation cells pooled (as Mitsuba's chi2 harness does).

    Returns (p-value, dof). Observed mass in cells of zero expectation fails outright.
    """
    observed = np.asarray(observed, dtype=np.float64).ravel()
    expected = np.asarray(expected, dtype=np.float64).ravel()
    if np.any(observed[expected == 0] > 0):
        return 0.0, 0
    order = np.argsort(expected)
    obs, exp = observed[order], expected[order]
    stat, dof, pool_o, pool_e = 0.0, -1, 0.0, 0.0
    for o, e in zip(obs, exp):
        if e == 0:
            continue
        if e < min_expected or pool_e > 0:
            pool_o += o
            pool_e += e
            if pool_e >= min_expected:
                stat += (pool_o - pool_e) ** 2 / pool_e
                dof += 1
                pool_o = pool_e = 0.0
            continue
        stat += (o - e) ** 2 / e
        dof += 1
    if pool_e > 0:
        stat += (pool_o - pool_e) ** 2 / pool_e
        dof += 1
    return chi2_pvalue(stat, dof), dof
