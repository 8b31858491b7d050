"""render --ref / --error-log / --display-server (cli/watch.py), and pathtracer plot (cli/plot.py)."""
import csv

import numpy as np
import pytest
from click.testing import CliRunner

from pathtracer.cli import main
from pathtracer.io.exr import read_exr
from tests.conftest import CORNELL_GLTF
from tests.io.test_tev import Viewer, _bits


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.exr"
    assert run("render", CORNELL_GLTF, "-o", path, "--width", 96, "--spp", 32, "-q").exit_code == 0
    return path


def _rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_error_log_has_a_row_per_pass_whose_last_is_the_image_written(tmp_path, reference):
    out, log = tmp_path / "t.exr", tmp_path / "log.csv"
    result = run("render", CORNELL_GLTF, "-o", out, "--width", 96, "--spp", 9, "--ref", reference, "--error-log", log)
    assert result.exit_code == 0, result.output
    rows = _rows(log)
    assert [int(r["spp"]) for r in rows] == [3, 6, 9]  # 96 x 96 pixels: passes of 3 spp (32,768 lanes or fewer)
    seconds = [float(r["seconds"]) for r in rows]
    assert seconds == sorted(seconds) and all(s >= 0 for s in seconds)
    image, _ = read_exr(str(out))
    ref, _ = read_exr(str(reference))
    i, r = image.astype(np.float64), ref.astype(np.float64)
    by_hand = np.sum((i - r) ** 2 / (r * r + 0.01)) / i.size  # relMSE, written out
    assert float(rows[-1]["relmse"]) == pytest.approx(by_hand, rel=1e-5)
    errors = [float(r["relmse"]) for r in rows]
    assert errors[-1] < errors[0]  # more samples, less error
    assert set(rows[0]) == {"seconds", "spp", "relmse", "flip", "measure_seconds"}


def test_a_reference_of_another_size_is_refused_before_rendering(tmp_path, reference):
    out, log = tmp_path / "t.exr", tmp_path / "log.csv"
    result = run("render", CORNELL_GLTF, "-o", out, "--width", 20, "--spp", 2, "--ref", reference, "--error-log", log)
    assert result.exit_code == 1 and "96x96 pixels but the render is 20x20" in result.output
    assert not out.exists() and not log.exists()


def test_an_error_log_needs_a_reference(tmp_path):
    result = run("render", CORNELL_GLTF, "-o", tmp_path / "t.exr", "--error-log", tmp_path / "log.csv")
    assert result.exit_code == 2 and "--error-log needs --ref" in result.output


@pytest.mark.parametrize("address", ["localhost", "host:0", "host:99999", ":14158"])
def test_a_malformed_display_server_is_a_usage_error(tmp_path, address):
    result = run("render", CORNELL_GLTF, "-o", tmp_path / "t.exr", "--display-server", address)
    assert result.exit_code == 2 and "HOST:PORT" in result.output


def _final_canvas(packets, height, width):
    """Each channel as the viewer shows it after every update packet, painted in order."""
    canvas = {}
    for packet in packets:
        for name, tile in packet.get("pixels", {}).items():
            h, w = tile.shape
            canvas.setdefault(name, np.full((height, width), np.nan, np.float32))
            canvas[name][packet["y"]:packet["y"] + h, packet["x"]:packet["x"] + w] = tile
    return canvas


def test_the_viewer_shows_each_pass_and_ends_with_the_image_written(tmp_path):
    pytest.importorskip("tevclient")
    viewer = Viewer()
    out = tmp_path / "shown.exr"
    result = run("render", CORNELL_GLTF, "-o", out, "--width", 96, "--spp", 9, "--aov", "albedo",
                 "--display-server", viewer.address)
    assert result.exit_code == 0, result.output
    packets = viewer.packets()
    creates = [p for p in packets if "pixels" not in p]
    assert len(creates) == 1 and creates[0]["name"] == "shown.exr"
    assert creates[0]["width"] == 96 and creates[0]["height"] == 96
    assert len(packets) == 1 + 3 + 1  # created, its three passes, the final image
    canvas = _final_canvas(packets, 96, 96)
    image, _ = read_exr(str(out))
    for c, name in enumerate("RGB"):
        assert np.array_equal(_bits(canvas[name]), _bits(image[:, :, c]))
    assert "albedo.R" in canvas and np.all(np.isfinite(canvas["albedo.R"]))


def test_a_viewer_that_goes_away_costs_one_warning(tmp_path):
    pytest.importorskip("tevclient")
    viewer = Viewer(close_after=2)  # the create packet and one update, then it hangs up
    out = tmp_path / "t.exr"
    result = run("render", CORNELL_GLTF, "-o", out, "--width", 96, "--spp", 12, "--display-server", viewer.address)
    assert result.exit_code == 0, result.output
    assert result.output.count("display server") == 1 and "closed the connection" in result.output
    assert out.exists()


def test_no_viewer_costs_one_warning(tmp_path):
    pytest.importorskip("tevclient")
    import socket
    with socket.create_server(("127.0.0.1", 0)) as s:
        port = s.getsockname()[1]  # bound, then closed: nothing listens there
    result = run("render", CORNELL_GLTF, "-o", tmp_path / "t.exr", "--width", 16, "--spp", 16,
                 "--display-server", f"127.0.0.1:{port}")
    assert result.exit_code == 0, result.output
    assert result.output.count("display server") == 1 and "unreachable" in result.output


def test_plot_draws_several_logs(tmp_path, reference):
    pytest.importorskip("matplotlib")
    logs = []
    for seed in (1, 2):
        log = tmp_path / f"seed{seed}.csv"
        assert run("render", CORNELL_GLTF, "-o", tmp_path / f"{seed}.exr", "--width", 96, "--spp", 9, "-q",
                   "--seed", seed, "--ref", reference, "--error-log", log).exit_code == 0
        logs.append(log)
    png = tmp_path / "curves.png"
    result = run("plot", *logs, "-o", png)
    assert result.exit_code == 0, result.output
    from PIL import Image
    with Image.open(png) as im:
        assert im.format == "PNG" and im.size[0] > 100


def test_plot_refuses_what_is_not_an_error_log(tmp_path):
    pytest.importorskip("matplotlib")
    bad = tmp_path / "bad.csv"
    bad.write_text("a,b\n1,2\n")
    result = run("plot", bad, "-o", tmp_path / "p.png")
    assert result.exit_code == 1 and "not an error log" in result.output and not (tmp_path / "p.png").exists()
