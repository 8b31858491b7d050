"""io/loader.py: READERS, the scene formats by suffix, each read by the function of one io module;
load_scene dispatches on the suffix whatever its case, and an unknown one names those it knows."""
from __future__ import annotations

import importlib
import shutil

import pytest

import pathtracer
from pathtracer.io.loader import READERS, suffixes

from tests.conftest import CORNELL_GLTF


def test_every_reader_is_a_function_of_an_io_module():
    for suffix, (module, function) in READERS.items():
        assert suffix.startswith(".") and suffix == suffix.lower()
        assert module.startswith("pathtracer.io.")
        assert callable(getattr(importlib.import_module(module), function))
    assert suffixes() == ".obj, .gltf or .glb"


def test_the_suffix_chooses_the_reader_whatever_its_case(tmp_path):
    upper = tmp_path / "BOX.GLTF"
    shutil.copy(CORNELL_GLTF, upper)
    assert pathtracer.load_scene(upper).n_triangles == pathtracer.load_scene(CORNELL_GLTF).n_triangles
    (tmp_path / "x.ply").write_text("ply\n")
    with pytest.raises(pathtracer.SceneError, match=r"unknown scene format \(expected \.obj, \.gltf or \.glb\)"):
        pathtracer.load_scene(tmp_path / "x.ply")
