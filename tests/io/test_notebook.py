"""Notebook display: RenderResult._repr_png_, pathtracer.show and io/preview.py Picture."""
import io

import numpy as np
import pytest
from PIL import Image

import pathtracer
from pathtracer.io.exr import write_exr
from pathtracer.io.preview import Picture, display
from tests.conftest import CORNELL_GLTF


def _decoded(png: bytes) -> np.ndarray:
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(io.BytesIO(png)) as im:
        return np.asarray(im.convert("RGB"))


def test_a_render_result_shows_its_image_as_the_preview_does():
    r = pathtracer.render(pathtracer.load_scene(CORNELL_GLTF), width=20, height=12, spp=2)
    assert np.array_equal(_decoded(r._repr_png_()), display(r.image))
    assert repr(r).startswith("<RenderResult 20x12, 2 spp")


def test_show_an_exr_with_exposure_and_tone_curve(tmp_path):
    image = np.random.default_rng(1).random((8, 6, 3), dtype=np.float32) * 4
    path = tmp_path / "x.exr"
    write_exr(str(path), image)
    picture = pathtracer.show(path, exposure=-1, tonemap="aces")  # no IPython shell here: returned
    assert isinstance(picture, Picture) and picture.name == "x.exr"
    assert np.array_equal(_decoded(picture._repr_png_()), display(image, -1, "aces"))


def test_show_a_result_layer_and_refuse_what_is_not_an_image():
    r = pathtracer.render(pathtracer.load_scene(CORNELL_GLTF), width=8, height=8, spp=1, aovs="albedo")
    assert np.array_equal(_decoded(pathtracer.show(r, layer="albedo")._repr_png_()), display(r.aovs["albedo"]))
    with pytest.raises(TypeError, match="EXR's path or a RenderResult"):
        pathtracer.show(np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="tonemap"):
        Picture(np.zeros((2, 2, 3)), tonemap="filmic")
