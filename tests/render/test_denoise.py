"""Denoising with Open Image Denoise (pathtracer/denoise.py, render --denoise): it moves a low-spp
render closer to a converged one, the CLI writes the noisy layer and the header fields, and a
missing `denoise` extra is one clear error before anything is read. The tests that run OIDN skip
without pyoidn; the others need nothing but the package."""
import sys

import numpy as np
import pytest
from click.testing import CliRunner

import pathtracer
from pathtracer.cli import main
from pathtracer.render.denoise import NOISY_LAYER, denoise
from pathtracer.core.errors import PathtracerError
from pathtracer.io.exr import read_exr

from tests.conftest import CORNELL_OBJ

SIZE = 64  # 64x64 pixels: 4 spp in ~0.1 s, the 256-spp reference in ~2-4 s on 2 cores


def relative_mse(image, reference, epsilon=1e-2):
    """mean((x - ref)^2 / (ref^2 + epsilon)) over pixels and channels: the usual relMSE of denoising
    papers, epsilon keeping the black pixels around the box from dominating."""
    image, reference = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    return float(np.mean((image - reference) ** 2 / (reference ** 2 + epsilon)))


@pytest.fixture(scope="module")
def cornell_reference():
    """(scene, 256-spp render of another seed): its own relMSE against the converged image is ~1/64 of
    the 4-spp render's, small beside the denoised error it is compared with (~1/7 of the 4-spp's).
    Only rendered where OIDN can run."""
    pytest.importorskip("pyoidn")
    scene = pathtracer.load_scene(CORNELL_OBJ)
    return scene, pathtracer.render(scene, width=SIZE, height=SIZE, spp=256, seed=1000)


@pytest.mark.parametrize("sampler", ["sobol", "independent"])
def test_denoising_moves_a_low_spp_render_closer_to_the_reference(cornell_reference, sampler):
    scene, reference = cornell_reference
    noisy = pathtracer.render(scene, width=SIZE, height=SIZE, spp=4, seed=3, sampler=sampler,
                              aovs=("albedo", "normal"))
    denoised = denoise(noisy)
    noisy_error, denoised_error = relative_mse(noisy.image, reference.image), relative_mse(denoised.image, reference.image)
    # measured 6.5-10x over seeds and both samplers; 3x leaves room and is still a clear gain
    assert denoised_error < noisy_error / 3, (noisy_error, denoised_error)
    # the denoiser redistributes light, it does not lose or add it: mean brightness within 3 %
    assert abs(denoised.image.mean() / reference.image.mean() - 1) < 0.03
    assert denoised.image.shape == noisy.image.shape and denoised.image.dtype == np.float32
    assert np.all(np.isfinite(denoised.image))
    assert np.array_equal(denoised.aovs[NOISY_LAYER], noisy.image) and NOISY_LAYER not in noisy.aovs
    assert denoised.settings["denoised"] == "true" and denoised.settings["oidn_version"].count(".") == 2
    # the error estimate stays the noisy render's own (its variance over its power)
    assert denoised.relative_error == noisy.relative_error


def test_denoise_needs_the_albedo_and_normal_layers_and_refuses_twice():
    """Checked before pyoidn is imported: these errors hold without the extra too."""
    scene = pathtracer.load_scene(CORNELL_OBJ)
    plain = pathtracer.render(scene, width=8, height=8, spp=1, aovs="albedo")
    with pytest.raises(PathtracerError, match="needs the normal AOV"):
        denoise(plain)
    plain.aovs.update(normal=plain.aovs["albedo"], noisy=plain.image)
    with pytest.raises(PathtracerError, match="already denoised"):
        denoise(plain)


def test_cli_writes_the_denoised_image_the_noisy_layer_and_the_header(tmp_path):
    pytest.importorskip("pyoidn")
    import OpenEXR
    from PIL import Image
    from pathtracer.io.preview import display
    out, png = tmp_path / "d.exr", tmp_path / "d.png"
    result = CliRunner().invoke(main, ["render", CORNELL_OBJ, "-o", str(out), "--width", "32", "--spp", "2",
                                       "--denoise", "--preview", str(png), "-q"])
    assert result.exit_code == 0, result.output
    image, header = read_exr(str(out))
    assert header["denoised"] == "true" and header["oidn_version"].count(".") == 2
    assert float(header["denoise_seconds"]) >= 0
    channels = OpenEXR.File(str(out), separate_channels=True).channels()
    for name in ("noisy.R", "noisy.G", "noisy.B", "albedo.R", "normal.X"):  # albedo, normal: asked for by --denoise
        assert name in channels, sorted(channels)
    noisy = np.stack([channels[f"noisy.{c}"].pixels for c in "RGB"], axis=-1)
    assert noisy.shape == image.shape and not np.array_equal(noisy, image)
    # the preview shows the denoised image (the main layer), not the noisy one
    assert np.array_equal(np.asarray(Image.open(png).convert("RGB")), display(image))


def test_missing_extra_is_one_clear_error_before_the_scene_is_read(tmp_path, monkeypatch):
    """Without pyoidn (simulated: None in sys.modules makes `import pyoidn` raise ImportError) the
    render stops with one error line naming the extra, exit status 1 (like --scheduler without the
    distributed extra: nothing is wrong with the command line), having read and rendered nothing."""
    monkeypatch.setitem(sys.modules, "pyoidn", None)
    monkeypatch.setattr("pathtracer.io.loader.load_scene", lambda *a, **k: pytest.fail("the scene was read"))
    out = tmp_path / "d.exr"
    result = CliRunner().invoke(main, ["render", CORNELL_OBJ, "-o", str(out), "--width", "8", "--denoise"])
    assert result.exit_code == 1, result.output
    lines = result.output.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:") and "pip install 'pathtracer[denoise]'" in lines[0]
    assert not out.exists()


def test_a_wrong_command_line_is_still_status_2_with_denoise(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyoidn", None)
    result = CliRunner().invoke(main, ["render", CORNELL_OBJ, "--spp", "0", "--denoise"])
    assert result.exit_code == 2 and result.output.startswith("error:"), result.output
