"""benchmarks/floor.py's minimal path tracer is a second, independent implementation of the
renderer's estimator for diffuse scenes: its images must have the renderer's expectation."""
from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

import pathtracer
from pathtracer.scene.camera import RayGenerator

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SIZE, SPP, SEEDS = 32, 32, 8


def _floor():
    spec = importlib.util.spec_from_file_location("floor_bench", os.path.join(ROOT, "benchmarks", "floor.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def floor():
    return _floor()


def _quadrant_means(image: np.ndarray) -> np.ndarray:
    """(4,) mean radiance (all channels) of the image's quadrants; image (3, SIZE * SIZE)."""
    q = image.reshape(3, 2, SIZE // 2, 2, SIZE // 2).mean(axis=(0, 2, 4))
    return q.ravel()


def test_the_minimal_tracer_has_the_renderers_expectation(floor):
    """Cornell box 16x16, 16 spp, 8 seeds each: every quadrant's mean agrees within 5 standard
    errors (pooled over the seeds; t with 14 degrees of freedom), and so does the whole image."""
    scene = pathtracer.load_scene(floor.SCENE)
    m = floor.Minimal(scene)
    gen = RayGenerator(floor.CAMERA, SIZE, SIZE, scene.center)
    ours, minimal = [], []
    for seed in range(SEEDS):
        r = pathtracer.render(scene, SIZE, SIZE, spp=SPP, max_depth=8, seed=seed, threads=1, camera=floor.CAMERA,
                              sampler="independent")
        ours.append(_quadrant_means(r.image.reshape(-1, 3).T))
        minimal.append(_quadrant_means(floor.minimal_render(m, gen, SIZE, SPP, 100 + seed)[0]))
    ours, minimal = np.array(ours), np.array(minimal)
    se = np.sqrt(ours.var(axis=0, ddof=1) / SEEDS + minimal.var(axis=0, ddof=1) / SEEDS)
    z = (minimal.mean(axis=0) - ours.mean(axis=0)) / se
    assert np.all(np.abs(z) < 5), z
    whole = (minimal.mean(axis=1).mean() - ours.mean(axis=1).mean()) / np.sqrt(
        ours.mean(axis=1).var(ddof=1) / SEEDS + minimal.mean(axis=1).var(ddof=1) / SEEDS)
    assert abs(whole) < 5, whole


def test_the_minimal_tracer_refuses_what_it_does_not_model(floor):
    scene = pathtracer.load_scene(os.path.join(ROOT, "scenes", "cornell-spheres", "cornell-spheres.obj"))
    with pytest.raises(SystemExit, match="only untextured"):
        floor.Minimal(scene)
