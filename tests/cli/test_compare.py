"""`pathtracer compare TEST.exr... REF.exr` end to end (click's CliRunner): the table, --json,
several test files, the error map, the errors it must give, and its FLIP figure against
flip-evaluator's own command-line tool."""
import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from pathtracer.bench import metrics
from pathtracer.cli import main
from pathtracer.core.errors import PathtracerError
from pathtracer.io.exr import read_exr, write_exr

H, W = 20, 24


def run(*args):
    return CliRunner().invoke(main, ["compare"] + [str(a) for a in args])


@pytest.fixture
def images(tmp_path):
    """{name: path} of a reference and two noisy renders of it (one 10% bright, one with 2
    non-finite pixels), as EXR files."""
    rng = np.random.default_rng(5)
    reference = rng.gamma(1.0, 0.5, (H, W, 3)).astype(np.float32)
    noisy = (reference * rng.uniform(0.8, 1.2, reference.shape)).astype(np.float32)
    bright = noisy * np.float32(1.1)
    broken = noisy.copy()
    broken[2, 3, 1], broken[4, 5] = np.nan, np.inf
    paths = {}
    for name, image in (("ref", reference), ("noisy", noisy), ("bright", bright), ("broken", broken)):
        paths[name] = tmp_path / f"{name}.exr"
        write_exr(str(paths[name]), image)
    return paths


def _rows(output: str) -> dict:
    """{file: [cells]} of the table in compare's human output."""
    return {cells[0]: cells[1:] for cells in map(str.split, output.splitlines()[2:]) if cells and cells[0].endswith(".exr")}


def test_table_has_a_row_per_test_file_and_states_relmse(images):
    result = run(images["noisy"], images["bright"], images["broken"], images["ref"], "--no-flip")
    assert result.exit_code == 0, result.output
    lines = result.output.splitlines()
    assert "R^2 + 0.01" in lines[0] and str(images["ref"]) in lines[0] and f"{W}x{H}" in lines[0]
    assert lines[1].split() == ["file", "MSE", "relMSE", "mean", "ratio", "block", "bias", "non-finite", "FLIP"]
    rows = _rows(result.output)
    assert list(rows) == [str(images[name]) for name in ("noisy", "bright", "broken")]
    reference = read_exr(str(images["ref"]))[0]
    for name, cells in zip(("noisy", "bright", "broken"), rows.values()):
        expected = metrics.image_metrics(read_exr(str(images[name]))[0], reference)
        assert cells == [format(expected["mse"], ".4g"), format(expected["relmse"], ".4g"),
                         format(expected["mean_ratio"], ".6f"), format(expected["worst_block_bias"], ".4g"),
                         str(expected["nonfinite"]), "-"]
    assert rows[str(images["broken"])][4] == "2"
    assert "FLIP" not in result.output.splitlines()[-1]  # --no-flip: no note


def test_json_parses_and_matches_the_metrics(images):
    result = run(images["noisy"], images["broken"], images["ref"], "--json", "--no-flip")
    assert result.exit_code == 0, result.output
    rows = json.loads(result.output)
    assert [row["test"] for row in rows] == [str(images["noisy"]), str(images["broken"])]
    reference = read_exr(str(images["ref"]))[0]
    for row in rows:
        expected = metrics.image_metrics(read_exr(row["test"])[0], reference)
        assert row == dict(test=row["test"], reference=str(images["ref"]), width=W, height=H, **expected)
        assert set(row) == {"test", "reference", "width", "height", "mse", "relmse", "mean_ratio",
                            "worst_block_bias", "worst_block", "block", "nonfinite", "compared_pixels", "flip"}
    assert rows[1]["nonfinite"] == 2 and rows[1]["compared_pixels"] == H * W - 2 and rows[1]["flip"] is None
    # hand check of one figure: the relMSE of the noisy image, by its formula
    test = read_exr(rows[0]["test"])[0].astype(np.float64)
    assert rows[0]["relmse"] == pytest.approx(np.mean((test - reference) ** 2 / (reference.astype(np.float64) ** 2
                                                                                  + 0.01)), rel=1e-12)


def test_size_mismatch_names_both_files_and_sizes(images, tmp_path):
    small = tmp_path / "small.exr"
    write_exr(str(small), np.ones((H, W - 1, 3), np.float32))
    result = run(small, images["ref"])
    assert result.exit_code == 1
    assert str(small) in result.output and str(images["ref"]) in result.output
    assert f"{W - 1}x{H}" in result.output and f"{W}x{H}" in result.output and "error:" in result.output


def test_missing_unreadable_and_usage_errors(images, tmp_path):
    missing = run(tmp_path / "nope.exr", images["ref"])
    assert missing.exit_code == 1 and "nope.exr: no such file" in missing.output
    junk = tmp_path / "junk.exr"
    junk.write_bytes(b"not an exr")
    unreadable = run(junk, images["ref"])
    assert unreadable.exit_code == 1 and "junk.exr" in unreadable.output
    assert run(images["ref"]).exit_code == 2  # a reference alone
    two = run(images["noisy"], images["bright"], images["ref"], "--error-map", tmp_path / "e.png")
    assert two.exit_code == 2 and "one TEST file" in two.output and not (tmp_path / "e.png").exists()
    assert run(images["noisy"], images["ref"], "--error-map", tmp_path / "e.jpg").exit_code == 2
    assert run(images["noisy"], images["ref"], "--error-map", images["noisy"]).exit_code == 2
    nowhere = run(images["noisy"], images["ref"], "--error-map", tmp_path / "no" / "e.png")
    assert nowhere.exit_code == 1 and "does not exist" in nowhere.output


@pytest.mark.parametrize("flip", ["--no-flip", "--flip"])
def test_error_map_is_a_png_of_the_image_size(images, tmp_path, flip):
    if flip == "--flip":
        pytest.importorskip("flip_evaluator")
    from PIL import Image
    out = tmp_path / "error.png"
    result = run(images["broken"], images["ref"], "--error-map", out, flip)
    assert result.exit_code == 0, result.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with Image.open(out) as picture:
        assert picture.format == "PNG" and picture.size == (W, H) and picture.mode == "RGB"
        pixels = np.asarray(picture)
    if flip == "--no-flip":
        assert pixels[2, 3].tolist() == list(metrics.NONFINITE_COLOUR)  # the NaN pixel
        assert pixels[4, 5].tolist() == list(metrics.NONFINITE_COLOUR)  # the infinite one
    assert not [name for name in os.listdir(tmp_path) if name.startswith(".pathtracer-")]  # no temporary left


def test_without_flip_evaluator(images, monkeypatch):
    def missing():
        raise PathtracerError(f"FLIP needs NVIDIA's flip-evaluator package, which cannot be imported: "
                              f"{metrics.FLIP_INSTALL_HINT}")

    monkeypatch.setattr(metrics, "require_flip", missing)
    result = run(images["noisy"], images["bright"], images["ref"])
    assert result.exit_code == 0, result.output
    assert result.output.count("FLIP: not installed, pip install 'pathtracer[flip]'") == 1
    assert [cells[-1] for cells in _rows(result.output).values()] == ["-", "-"]
    asked = run(images["noisy"], images["ref"], "--flip")
    assert asked.exit_code == 1 and "pip install 'pathtracer[flip]'" in asked.output


def test_help_explains_every_metric():
    result = CliRunner().invoke(main, ["compare", "--help"])
    assert result.exit_code == 0
    for text in ("MSE         mean((I - R)^2)", "relMSE      mean((I - R)^2 / (R^2 + 0.01))", "mean ratio  sum(I) / sum(R)",
                 "block bias  max over 16x16 blocks", "non-finite  pixels of TEST", "FLIP        mean HDR-FLIP"):
        assert text in result.output


def _flip_command():
    """flip-evaluator's own command-line tool: its `flip` script beside this Python, else on PATH."""
    beside = os.path.join(os.path.dirname(sys.executable), "flip")
    return beside if os.path.exists(beside) else shutil.which("flip")


def test_flip_equals_flip_evaluators_own_tool(images, tmp_path):
    pytest.importorskip("flip_evaluator")
    tool = _flip_command()
    if tool is None:
        pytest.skip("flip-evaluator's flip script is not installed")
    result = run(images["noisy"], images["bright"], images["ref"], "--flip")
    assert result.exit_code == 0, result.output
    ours = {path: cells[-1] for path, cells in _rows(result.output).items()}
    as_json = json.loads(run(images["noisy"], images["bright"], images["ref"], "--flip", "--json").output)
    for name, row in zip(("noisy", "bright"), as_json):
        # -v 1: the mean only, printed as "Mean: 0.068244"; -nerm -nexm: no error or exposure map files
        printed = subprocess.run([tool, "-r", str(images["ref"]), "-t", str(images[name]), "-v", "1", "-nerm", "-nexm"],
                                 capture_output=True, text=True, cwd=tmp_path, check=True).stdout
        theirs = re.search(r"Mean: ([0-9.]+)", printed).group(1)
        assert ours[str(images[name])] == theirs
        assert round(row["flip"], 6) == float(theirs) and row["flip"] > 0
    assert "flip-evaluator" in result.output.splitlines()[-1]


def test_images_of_different_layers_are_an_error_unless_rgb_only(tmp_path):
    image = np.full((4, 4, 3), 0.5, np.float32)
    plain, layered = tmp_path / "plain.exr", tmp_path / "layered.exr"
    write_exr(str(plain), image)
    write_exr(str(layered), image, layers={"albedo": image})
    result = run(layered, plain)
    assert result.exit_code == 1 and "different layers (only it has albedo.B, albedo.G, albedo.R)" in result.output
    assert "it lacks albedo.B" in run(plain, layered).output
    result = run("--rgb-only", "--json", layered, plain)
    assert result.exit_code == 0 and json.loads(result.output)[0]["relmse"] == 0.0
