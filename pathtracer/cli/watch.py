"""What `pathtracer render` does after each pass besides its progress: the image streamed to a
running tev (--display-server, io/tev.py), and the error against a reference (--ref) on the
status line and, with --error-log, a CSV row per pass, so that an error-versus-time curve is one
command (`pathtracer plot` draws it).

The error log's columns: seconds (the render's time at the end of the pass, less the time spent
measuring the relative MSE until then), spp, relmse (bench/metrics.relmse of the image so far
against the reference, mean((I - R)^2 / (R^2 + 0.01))), flip (HDR-FLIP's mean where
flip-evaluator is installed, else empty), measure_seconds. The relative MSE is measured at once
(a few NumPy passes over the image); FLIP, which costs far more than a pass of a small image, is
not measured while the render runs (it would hold up the pass loop and leave the workers idle):
each pass's image is kept in a temporary folder (12 bytes a pixel a pass) and measured when the
render ends, and the log is then written again with the column filled.
"""
from __future__ import annotations

import csv
import os
import shutil
import tempfile
import time

import numpy as np

LOG_COLUMNS = ("seconds", "spp", "relmse", "flip", "measure_seconds")


def read_reference(path: str, limits):
    """The reference's (H, W, 3) image (io/exr.py read_exr), PathtracerError if unreadable."""
    from pathtracer.io.exr import read_exr
    image, _attributes = read_exr(path, limits)
    return image


class Watchers:
    """The per-pass watchers of one render (the reference's size checked by the caller, before the
    render: cli _check_reference_size): __call__(status, images) is render()'s `watch`,
    error_text() the status line's addition, finish(result) the last image (after denoising)
    and the end of the stream and the log."""

    def __init__(self, name: str, display_server: str | None, reference=None, error_log: str | None = None,
                 flip: bool = False) -> None:
        self.name, self.address, self.reference = name, display_server, reference
        self.stream, self.layers, self.last = None, (), None  # last: the last pass's relative MSE
        self.measure_seconds = 0.0
        self.log_path, self.rows = error_log, []
        self.snapshots = tempfile.mkdtemp(prefix="pathtracer-flip-") if flip and error_log is not None else None
        if error_log is not None:
            self._write_log()

    @property
    def active(self) -> bool:
        """Whether there is anything to do after a pass (a viewer or a reference)."""
        return self.address is not None or self.reference is not None

    def __call__(self, status, images) -> None:
        image = None
        if self.address is not None:
            image = images.image()
            self._stream(image, images.layers())
        if self.reference is not None:
            begin = time.perf_counter()
            self._measure(status, images.image() if image is None else image)
            self.measure_seconds += time.perf_counter() - begin

    def _stream(self, image, layers: dict) -> None:
        if self.stream is None:
            from pathtracer.io.tev import TevStream, exr_layer_channels
            self.layers = tuple(layers)
            height, width = image.shape[:2]
            self.stream = TevStream(self.address, self.name, width, height, exr_layer_channels(self.layers))
        self.stream.update(image, {name: layers[name] for name in self.layers if name in layers})

    def _measure(self, status, image) -> None:
        from pathtracer.bench import metrics
        self.last = metrics.relmse(image, self.reference)
        if self.log_path is None:
            return
        if self.snapshots is not None:
            np.save(os.path.join(self.snapshots, f"{len(self.rows)}.npy"), image)
        self.rows.append([f"{status.seconds - self.measure_seconds:.4f}", status.samples, f"{self.last:.6g}", "",
                          f"{self.measure_seconds:.4f}"])
        with open(self.log_path, "a", newline="") as f:  # a row a pass; the whole log is written again at the end
            csv.writer(f).writerow(self.rows[-1])

    def _write_log(self) -> None:
        from pathtracer.io.files import atomic_write

        def write(path: str) -> None:
            with open(path, "w", newline="") as f:
                log = csv.writer(f)
                log.writerow(LOG_COLUMNS)
                log.writerows(self.rows)
        atomic_write(self.log_path, write)

    def _measure_flip(self) -> None:
        """FLIP of each pass's kept image, into the log (see the module)."""
        from pathtracer.bench import metrics
        for number, row in enumerate(self.rows):
            image = np.load(os.path.join(self.snapshots, f"{number}.npy"))
            row[3] = f"{metrics.flip_error(image, self.reference)[0]:.6f}"
        self._write_log()

    def error_text(self) -> str:
        """The last pass's error against the reference, for the status line ("" without --ref)."""
        return "" if self.last is None else f"relMSE {self.last:.3g} vs --ref"

    def finish(self, result) -> None:
        """The final image (denoised, if it was) to the viewer; the log's FLIP column; the stream closed."""
        if self.stream is not None:
            self.stream.update(result.image, {name: result.aovs[name] for name in self.layers if name in result.aovs})
        if self.snapshots is not None and self.rows:
            self._measure_flip()
        self.close()

    def close(self) -> None:
        if self.stream is not None:
            self.stream.close()
        if self.snapshots is not None:
            shutil.rmtree(self.snapshots, ignore_errors=True)
            self.snapshots = None


def check_log_path(error_log: str, reference) -> None:
    """--error-log needs --ref and a .csv path that can be written (click errors otherwise)."""
    import click
    if reference is None:
        raise click.UsageError("--error-log needs --ref REF.exr (the error is measured against it)")
    if not error_log.lower().endswith(".csv"):
        raise click.BadParameter(f"{error_log!r}: the error log is a .csv file", param_hint="'--error-log'")
    directory = os.path.dirname(os.path.abspath(error_log))
    if not os.path.isdir(directory):
        raise click.BadParameter(f"{error_log!r}: no directory {directory!r}", param_hint="'--error-log'")
