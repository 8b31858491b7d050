"""pathtracer.bench.metrics: every metric against figures worked out by hand or by plain loops
over the pixels (not by the functions under test), relMSE bit for bit the benchmarks' former
formula, the handling of non-finite pixels, edge blocks and black reference blocks, the error map."""
import math

import numpy as np
import pytest

from pathtracer.bench import metrics


def _old_relmse(image, reference):
    """The relmse of pathtracer/bench/conventions.py before it moved, verbatim."""
    return float(np.mean((image.astype(np.float64) - reference) ** 2 / (reference ** 2 + 1e-2)))


def _loop_metrics(image, reference):
    """(mse, relmse, mean ratio) by plain Python loops over the pixels finite in both."""
    squared = relative = total_test = total_reference = 0.0
    count = 0
    for y in range(image.shape[0]):
        for x in range(image.shape[1]):
            i, r = [float(v) for v in image[y, x]], [float(v) for v in reference[y, x]]
            if not all(math.isfinite(v) for v in i + r):
                continue
            for a, b in zip(i, r):
                squared += (a - b) ** 2
                relative += (a - b) ** 2 / (b * b + 0.01)
                total_test += a
                total_reference += b
                count += 1
    return squared / count, relative / count, total_test / total_reference


def _loop_block_bias(image, reference, block):
    """{(y0, x0): |mean I - mean R| / mean R} of each block (partial ones at the edges), by loops."""
    out = {}
    for y0 in range(0, image.shape[0], block):
        for x0 in range(0, image.shape[1], block):
            i = image[y0:y0 + block, x0:x0 + block].astype(np.float64)
            r = reference[y0:y0 + block, x0:x0 + block].astype(np.float64)
            mean_i, mean_r = sum(i.ravel().tolist()) / i.size, sum(r.ravel().tolist()) / r.size
            if mean_r > 0:
                out[(y0, x0)] = abs(mean_i - mean_r) / mean_r
    return out


def test_relmse_is_bit_for_bit_the_former_formula():
    rng = np.random.default_rng(3)
    reference = rng.gamma(0.5, 2.0, (37, 29, 3))  # float64, as every benchmark passes it
    image = (reference * rng.uniform(0.5, 1.5, reference.shape)).astype(np.float32)
    assert metrics.relmse(image, reference) == _old_relmse(image, reference)
    reference32 = reference.astype(np.float32)
    assert metrics.relmse(image, reference32) == _old_relmse(image, reference32)
    masked = rng.random((37, 29)) < 0.5  # benchmarks/lights.py passes (n, 3) pixel lists
    assert metrics.relmse(image[masked], reference[masked]) == _old_relmse(image[masked], reference[masked])
    from pathtracer.bench.conventions import relmse  # the benchmarks' import still works
    assert relmse is metrics.relmse


def test_two_by_two_by_hand():
    reference = np.array([[[1.0, 1.0, 1.0], [0.5, 0.5, 0.5]],
                          [[2.0, 2.0, 2.0], [0.0, 0.0, 0.0]]])
    image = reference.copy()
    image[0, 0] = (2.0, 2.0, 2.0)  # +1 where R = 1
    image[1, 1] = (0.1, 0.1, 0.1)  # +0.1 where R = 0
    # MSE: (3 x 1^2 + 3 x 0.1^2) / 12; relMSE: (3 x 1 / (1 + 0.01) + 3 x 0.01 / (0 + 0.01)) / 12
    # mean ratio: sum(I) / sum(R) = (3 x (2 + 0.5 + 2 + 0.1)) / (3 x (1 + 0.5 + 2 + 0))
    # one 2x2 block (the image is smaller than 16): |mean I - mean R| / mean R = |4.6 - 3.5| / 3.5
    got = metrics.image_metrics(image, reference)
    assert got["mse"] == pytest.approx((3 + 0.03) / 12, rel=1e-12)
    assert got["relmse"] == pytest.approx((3 / 1.01 + 3) / 12, rel=1e-12)
    assert got["mean_ratio"] == pytest.approx(4.6 / 3.5, rel=1e-12)
    assert got["worst_block_bias"] == pytest.approx(1.1 / 3.5, rel=1e-12) and got["worst_block"] == [0, 0]
    assert got["nonfinite"] == 0 and got["compared_pixels"] == 4 and got["flip"] is None
    # 1x1 blocks: R's black pixel is left out; the worst is (0, 0), |2 - 1| / 1
    assert metrics.worst_block_bias(image, reference, block=1) == pytest.approx(1.0)
    assert metrics.image_metrics(image, reference, block=1)["worst_block"] == [0, 0]
    assert metrics.mse(image, reference) == got["mse"] and metrics.mean_ratio(image, reference) == got["mean_ratio"]


def test_thirty_two_square_with_one_biased_block():
    reference = np.full((32, 32, 3), 0.5)
    image = reference.copy()
    image[16:32, 0:16] *= 1.1  # the bottom-left block 10% bright, the other three exact
    got = metrics.image_metrics(image.astype(np.float32), reference)
    assert got["mse"] == pytest.approx(0.05 ** 2 / 4, rel=1e-6)  # a quarter of the pixels off by 0.05
    assert got["relmse"] == pytest.approx(0.05 ** 2 / (0.25 + 0.01) / 4, rel=1e-6)
    assert got["mean_ratio"] == pytest.approx((3 * 0.5 + 0.55) / (4 * 0.5), rel=1e-6)  # 1.025
    assert got["worst_block_bias"] == pytest.approx(0.1, rel=1e-6) and got["worst_block"] == [16, 0]
    expected = _loop_metrics(image, reference)
    assert (got["mse"], got["relmse"], got["mean_ratio"]) == pytest.approx(expected, rel=1e-6)


def test_random_images_against_loops_and_partial_edge_blocks():
    rng = np.random.default_rng(7)
    reference = rng.gamma(1.0, 1.0, (21, 35, 3))
    image = reference * rng.uniform(0.7, 1.3, reference.shape)
    image[16:, 32:] *= 3.0  # the bottom-right block, 5x3 pixels, is the worst
    got = metrics.image_metrics(image, reference)
    assert (got["mse"], got["relmse"], got["mean_ratio"]) == pytest.approx(_loop_metrics(image, reference),
                                                                           rel=1e-10)
    blocks = _loop_block_bias(image, reference, 16)
    assert len(blocks) == 6  # 2 rows x 3 columns of blocks, the last row and column partial
    worst = max(blocks, key=blocks.get)
    assert worst == (16, 32) and got["worst_block"] == [16, 32]
    assert got["worst_block_bias"] == pytest.approx(blocks[worst], rel=1e-10)
    biases = metrics.block_biases(image, reference, 16)
    assert biases.shape == (2, 3)
    assert biases == pytest.approx(np.array([[blocks[(y, x)] for x in (0, 16, 32)] for y in (0, 16)]), rel=1e-10)


def test_black_reference_blocks_are_left_out():
    reference = np.zeros((32, 16, 3))
    reference[:16] = 1.0  # the top block lit, the bottom one black
    image = reference + 0.2  # the black block now 0.2: no relative bias there, MSE sees it
    assert metrics.worst_block_bias(image, reference) == pytest.approx(0.2)
    assert metrics.mse(image, reference) == pytest.approx(0.04)
    assert math.isnan(metrics.worst_block_bias(image, np.zeros_like(reference)))
    assert metrics.image_metrics(image, np.zeros_like(reference))["worst_block"] is None
    assert math.isnan(metrics.mean_ratio(image, np.zeros_like(reference)))


def test_non_finite_pixels_are_counted_and_left_out():
    rng = np.random.default_rng(1)
    reference = rng.random((8, 8, 3)) + 0.1
    image = reference * 1.05
    image[1, 2, 0] = np.nan  # one channel of a pixel
    image[3, 4] = np.inf
    image[5, 6, 2] = -np.inf
    reference[7, 7, 1] = np.nan  # the reference's own: left out, not counted against the test image
    assert metrics.nonfinite_count(image) == 3 and metrics.nonfinite_count(reference) == 1
    got = metrics.image_metrics(image, reference)
    assert got["nonfinite"] == 3 and got["compared_pixels"] == 64 - 4
    assert (got["mse"], got["relmse"], got["mean_ratio"]) == pytest.approx(_loop_metrics(image, reference),
                                                                           rel=1e-12)
    assert got["worst_block_bias"] == pytest.approx(0.05, rel=1e-9)  # the finite pixels are all 5% up
    assert math.isnan(metrics.relmse(image, reference))  # relmse itself takes every value, as before


def test_block_means_keeps_vs_mitsubas_cropping():
    image = np.arange(20 * 33 * 3, dtype=np.float64).reshape(20, 33, 3)
    means = metrics.block_means(image)
    assert means.shape == (1, 2, 3)  # only whole 16x16 tiles
    for x0 in (0, 16):
        assert means[0, x0 // 16] == pytest.approx(image[:16, x0:x0 + 16].reshape(-1, 3).sum(axis=0) / 256)


def test_error_picture_scale():
    reference = np.ones((1, 6, 3))
    image = reference.copy()
    image[0, 1] += 1e-4 * 1.01  # e = 1e-4 (below the scale: its bottom)
    image[0, 2] += 0.1 * 1.01  # e = 0.1: t = (-1 + 3) / 4 = 0.5, halfway between anchors 4 and 5 of 0..9
    image[0, 3] += 100.0  # e ~ 99: the top
    image[0, 4, 1] = np.nan
    image[0, 5] += 1e-2 * 1.01  # e = 0.01: t = 0.25, a quarter of the way from anchor 2 to 3
    picture = metrics.error_picture(image, reference)
    assert picture.dtype == np.uint8 and picture.shape == (1, 6, 3)
    viridis = metrics.VIRIDIS
    assert picture[0, 0].tolist() == viridis[0].tolist() and picture[0, 1].tolist() == viridis[0].tolist()
    assert picture[0, 2].tolist() == np.round((viridis[4] + viridis[5]) / 2).tolist()
    assert picture[0, 3].tolist() == viridis[-1].tolist()
    assert picture[0, 4].tolist() == list(metrics.NONFINITE_COLOUR)
    assert picture[0, 5].tolist() == np.round(viridis[2] + 0.25 * (viridis[3] - viridis[2])).tolist()


def test_flip_picture_and_the_missing_extra(monkeypatch):
    assert metrics.flip_picture(np.array([[[0.0, 0.5, 1.0]]])).tolist() == [[[0, 128, 255]]]
    import builtins
    real_import = builtins.__import__

    def no_flip(name, *args, **kwargs):
        if name == "flip_evaluator":
            raise ModuleNotFoundError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_flip)
    with pytest.raises(metrics.PathtracerError, match=r"pip install 'pathtracer\[flip\]'"):
        metrics.flip_error(np.ones((4, 4, 3)), np.ones((4, 4, 3)))


def test_flip_of_identical_images_is_zero():
    pytest.importorskip("flip_evaluator")
    image = np.random.default_rng(2).random((24, 24, 3)).astype(np.float32)
    mean, error_map = metrics.flip_error(image, image)
    assert mean == 0.0 and error_map.shape == (24, 24, 3)
    assert metrics.image_metrics(image * 1.5, image, with_flip=True)["flip"] > 0
