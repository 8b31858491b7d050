"""`pathtracer compare TEST.exr [TEST2.exr ...] REF.exr`: error metrics of images against a
reference (pbrt-v4's `imgtool diff` and `imgtool flip`), one row per test image, or --json.

The metrics are pathtracer.bench.metrics's. The command's helpers (_fail, the exit statuses) are
pathtracer.cli's, imported inside the command: pathtracer/cli/__init__.py imports this module to add the command, so
importing cli here at the top would make an import cycle.
"""
from __future__ import annotations

import json
import math

import click

from pathtracer.bench import metrics
from pathtracer.core.errors import PathtracerError
from pathtracer.core.limits import InputLimits
from pathtracer.io.exr import channel_names, read_exr
from pathtracer.io.files import check_writable, same_file

# (--json key, table heading, format) of the table's metric columns, in order
COLUMNS = (("mse", "MSE", ".4g"), ("relmse", "relMSE", ".4g"), ("mean_ratio", "mean ratio", ".6f"),
           ("worst_block_bias", "block bias", ".4g"), ("nonfinite", "non-finite", "d"), ("flip", "FLIP", ".6f"))


def _read(path: str):
    """The (H, W, 3) float32 RGB image of an EXR file (its main layer); PathtracerError if missing,
    unreadable or not an RGB EXR."""
    image, _attributes = read_exr(path, InputLimits())
    return image


def _size(image) -> str:
    return f"{image.shape[1]}x{image.shape[0]}"


def _flip_module(use_flip):
    """flip_evaluator when FLIP is to be computed (--flip, or by default when it imports), else
    None; --flip without it is an error (PathtracerError with the install hint)."""
    if use_flip is False:
        return None
    try:
        return metrics.require_flip()
    except PathtracerError:
        if use_flip:
            raise
        return None


def _compare_all(test_paths, reference_path, with_flip: bool, block: int) -> tuple:
    """(a row per test file: {"test", "reference", "width", "height", then image_metrics's keys},
    the reference image, the last test image, its FLIP map or None without FLIP). Every file is
    read and checked before anything is written."""
    reference = _read(reference_path)
    if metrics.nonfinite_count(reference):
        click.echo(f"warning: {reference_path}: {metrics.nonfinite_count(reference)} pixels of the reference are not "
                   "finite; every metric leaves them out", err=True)
    rows, image, flip_map = [], None, None
    for path in test_paths:
        image = _read(path)
        if image.shape != reference.shape:
            raise PathtracerError(f"{path} is {_size(image)} pixels but the reference {reference_path} is "
                                  f"{_size(reference)}: compare needs images of one size")
        row = {"test": path, "reference": reference_path, "width": image.shape[1], "height": image.shape[0]}
        row.update(metrics.image_metrics(image, reference, block=block))
        if with_flip:
            row["flip"], flip_map = metrics.flip_error(image, reference)
        rows.append(row)
    return rows, reference, image, flip_map


def _check_channels(test_paths, reference_path) -> None:
    """Every TEST file must have the reference's channels (PathtracerError naming the difference)."""
    wanted = set(channel_names(reference_path, InputLimits()))
    for path in test_paths:
        have = set(channel_names(path, InputLimits()))
        if have != wanted:
            extra, missing = sorted(have - wanted), sorted(wanted - have)
            difference = "; ".join(part for part in (f"only it has {', '.join(extra)}" if extra else "",
                                                     f"it lacks {', '.join(missing)}" if missing else "") if part)
            raise PathtracerError(f"{path} and the reference {reference_path} have different layers ({difference}): "
                                  "compare needs images of the same layers (--rgb-only compares their RGB images)")


def _cell(value, spec: str) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return format(value, spec)


def table_lines(rows, reference_path: str, reference_size: str, block: int, flip_note: str | None) -> list:
    """The human output: a header line (the reference, relMSE's denominator), the table (file, then
    COLUMNS; '-' for a figure that is undefined or not computed), and the FLIP note if any."""
    header = (f"reference {reference_path} ({reference_size}); relMSE = mean((I - R)^2 / (R^2 + 0.01)); "
              f"block bias: worst {block}x{block} block; over the pixels finite in both")
    cells = [["file"] + [heading for _, heading, _ in COLUMNS]]
    cells += [[row["test"]] + [_cell(row[key], spec) for key, _, spec in COLUMNS] for row in rows]
    widths = [max(len(line[c]) for line in cells) for c in range(len(cells[0]))]
    lines = [header] + ["  ".join(text.ljust(widths[0]) if c == 0 else text.rjust(widths[c])
                                  for c, text in enumerate(line)).rstrip() for line in cells]
    return lines + ([flip_note] if flip_note else [])


def _json_value(value):
    """A metric as JSON has it: NaN and infinities (undefined figures) as null."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _check_error_map(error_map: str, paths) -> None:
    """--error-map must name a PNG that is none of the inputs and can be written (before any work)."""
    if not error_map.lower().endswith(".png"):
        raise click.BadParameter(f"{error_map!r}: the error map is a PNG (.png)", param_hint="'--error-map'")
    if any(same_file(error_map, path) for path in paths):
        raise click.BadParameter(f"{error_map!r} is one of the input files", param_hint="'--error-map'")
    check_writable(error_map)


@click.command("compare")
@click.argument("paths", nargs=-1, metavar="TEST.exr... REF.exr")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON list, one object per TEST file (the keys: "
              "test, reference, width, height, mse, relmse, mean_ratio, worst_block_bias, worst_block [y, x], "
              "block, nonfinite, compared_pixels, flip; null for an undefined figure).")
@click.option("--error-map", default=None, metavar="OUT.png",
              help="Write a false-colour PNG of the error (one TEST file only): FLIP's own magma map when FLIP "
                   "is computed, else |I - R| / (|R| + 0.01), the mean of the channels, on a log scale from "
                   "1e-3 (dark purple) to 10 (yellow) through viridis, non-finite pixels magenta.")
@click.option("--flip/--no-flip", "use_flip", default=None,
              help="Compute HDR-FLIP (NVIDIA's flip-evaluator, pip install 'pathtracer[flip]') [default: when "
                   "installed].")
@click.option("--block", type=click.IntRange(min=1), default=metrics.BLOCK, show_default=True,
              help="Side of the blocks of the block bias, in pixels.")
@click.option("--rgb-only", is_flag=True,
              help="Compare the RGB images of files whose other layers differ (by default files with different "
                   "channels, say an --aov layer in one only, are an error).")
def compare(paths, as_json, error_map, use_flip, block, rgb_only):
    """Error metrics of each TEST.exr against REF.exr, the last file named (pbrt-v4's imgtool diff
    and flip): one row per TEST file. Images are the EXRs' main RGB layer, of one size.

    \b
    Metrics (I the test image, R the reference; float64; pixels finite in both):
      MSE         mean((I - R)^2) over pixels and channels
      relMSE      mean((I - R)^2 / (R^2 + 0.01)): the error relative to R
      mean ratio  sum(I) / sum(R): the test image's brightness against R's
      block bias  max over 16x16 blocks (--block) of |mean(I) - mean(R)| / mean(R)
                  (partial blocks at the right and bottom; mean(R) <= 0 left out)
      non-finite  pixels of TEST with a NaN or infinite channel (not compared)
      FLIP        mean HDR-FLIP error (NVIDIA's flip-evaluator): 0 = identical
    """
    from pathtracer.cli import _fail
    if len(paths) < 2:
        raise click.UsageError("compare needs at least two EXR files: TEST.exr [TEST2.exr ...] REF.exr "
                               "(the last is the reference)")
    if error_map is not None and len(paths) > 2:
        raise click.UsageError(f"--error-map takes one TEST file, not {len(paths) - 1}")
    test_paths, reference_path = list(paths[:-1]), paths[-1]
    try:
        flip_evaluator = _flip_module(use_flip)
        if error_map is not None:
            _check_error_map(error_map, paths)
        if not rgb_only:
            _check_channels(test_paths, reference_path)
        rows, reference, image, flip_map = _compare_all(test_paths, reference_path, flip_evaluator is not None,
                                                        block)
        if error_map is not None:
            metrics.write_error_map(error_map, image, reference, flip_map)
    except PathtracerError as exc:
        _fail(str(exc))
    if as_json:
        click.echo(json.dumps([{key: _json_value(value) for key, value in row.items()} for row in rows], indent=1))
        return
    if flip_evaluator is not None:
        note = f"FLIP: the mean of HDR-FLIP's error map, flip-evaluator {metrics.flip_version()}"
    else:  # not installed (said once), or --no-flip (nothing to say)
        note = None if use_flip is False else f"FLIP: not installed, {metrics.FLIP_INSTALL_HINT}"
    for line in table_lines(rows, reference_path, _size(reference), block, note):
        click.echo(line)
