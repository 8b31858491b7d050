"""What `pathtracer render` does after each pass besides its progress: the image streamed to a
running tev (--display-server, io/tev.py), and the error against a reference (--ref) on the
status line and, with --error-log, a CSV row per pass, so that an error-versus-time curve is one
command (`pathtracer plot` draws it).

The error log's columns: seconds (the render's time at the end of the pass, less the time spent
measuring errors until then: the workers go on rendering while the client measures, so it errs
low by at most that), spp, relmse (bench/metrics.relmse of the image so far against the
reference, mean((I - R)^2 / (R^2 + 0.01))), flip (HDR-FLIP's mean, with --flip; empty without),
measure_seconds (the measuring time so far).
"""
from __future__ import annotations

import csv
import os
import time

from pathtracer.core.errors import PathtracerError

LOG_COLUMNS = ("seconds", "spp", "relmse", "flip", "measure_seconds")


def read_reference(path: str, limits):
    """The reference's (H, W, 3) image (io/exr.py read_exr), PathtracerError if unreadable."""
    from pathtracer.io.exr import read_exr
    image, _attributes = read_exr(path, limits)
    return image


class Watchers:
    """The per-pass watchers of one render: __call__(status, images) is render()'s `watch`,
    error_text() the status line's addition, finish(result) the last image (after denoising)
    and the end of the stream and the log."""

    def __init__(self, name: str, display_server: str | None, reference=None, error_log: str | None = None,
                 flip: bool = False) -> None:
        self.name, self.address, self.reference, self.flip = name, display_server, reference, flip
        self.stream, self.layers, self.last = None, (), None  # last: (relmse, flip) of the last pass
        self.measure_seconds = 0.0
        self.log_file = self.log = None
        if error_log is not None:
            self.log_file = open(error_log, "w", newline="")
            self.log = csv.writer(self.log_file)
            self.log.writerow(LOG_COLUMNS)
            self.log_file.flush()

    @property
    def active(self) -> bool:
        """Whether there is anything to do after a pass (a viewer or a reference)."""
        return self.address is not None or self.reference is not None

    def __call__(self, status, images) -> None:
        begin = time.perf_counter()
        image = None
        if self.address is not None:
            image = images.image()
            self._stream(image, images.layers())
        if self.reference is not None:
            image = images.image() if image is None else image
            self._measure(status, image)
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
        if image.shape != self.reference.shape:
            height, width = self.reference.shape[:2]
            raise PathtracerError(f"the reference is {width}x{height} pixels but the render is "
                                  f"{image.shape[1]}x{image.shape[0]}: --ref needs an image of the render's size")
        relmse = metrics.relmse(image, self.reference)
        flip = metrics.flip_error(image, self.reference)[0] if self.flip else None
        self.last = (relmse, flip)
        if self.log is not None:
            self.log.writerow((f"{status.seconds - self.measure_seconds:.4f}", status.samples, f"{relmse:.6g}",
                               "" if flip is None else f"{flip:.6f}", f"{self.measure_seconds:.4f}"))
            self.log_file.flush()

    def error_text(self) -> str:
        """The last pass's error against the reference, for the status line ("" without --ref)."""
        if self.last is None:
            return ""
        relmse, flip = self.last
        return f"relMSE {relmse:.3g}" + ("" if flip is None else f", FLIP {flip:.4f}") + " vs --ref"

    def finish(self, result) -> None:
        """The final image (denoised, if it was) to the viewer; the stream and the log closed."""
        if self.stream is not None:
            self.stream.update(result.image, {name: result.aovs[name] for name in self.layers if name in result.aovs})
        self.close()

    def close(self) -> None:
        if self.stream is not None:
            self.stream.close()
        if self.log_file is not None:
            self.log_file.close()
            self.log_file = None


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
