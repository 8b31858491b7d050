"""`pathtracer plot LOG.csv [LOG2.csv ...] -o OUT.png`: error-versus-time curves of renders'
--error-log files (cli/watch.py writes them) on one log-log plot, through matplotlib (the `plot`
extra). One line a log, named after its file; --y flip plots HDR-FLIP instead of relMSE;
--x spp plots against samples per pixel instead of seconds.
"""
from __future__ import annotations

import csv
import os

import click

from pathtracer.core.errors import PathtracerError

INSTALL_HINT = "pip install 'pathtracer[plot]'"
AXES = {"seconds": "seconds (less the time spent measuring)", "spp": "samples per pixel",
        "relmse": "relMSE, mean((I - R)^2 / (R^2 + 0.01))", "flip": "HDR-FLIP (mean)"}


def read_log(path: str, x: str, y: str) -> tuple:
    """(xs, ys) of an error log's columns x and y, the rows where both are numbers > 0 (log axes);
    PathtracerError for a file that is not an error log."""
    try:
        with open(path, newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise PathtracerError(f"{path}: cannot read it ({exc})") from None
    if not rows or x not in rows[0] or y not in rows[0]:
        raise PathtracerError(f"{path}: not an error log of pathtracer render --error-log (no {x!r} and {y!r} columns)")
    points = []
    for row in rows:
        try:
            point = float(row[x]), float(row[y])
        except (TypeError, ValueError):  # an empty flip column: FLIP was not installed
            continue
        if point[0] > 0 and point[1] > 0:
            points.append(point)
    if not points:
        raise PathtracerError(f"{path}: no row with a positive {x} and {y}")
    return [p[0] for p in points], [p[1] for p in points]


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise PathtracerError(f"pathtracer plot draws with matplotlib, which is not installed: {INSTALL_HINT}") from None
    matplotlib.use("Agg")  # files only: no display needed
    import matplotlib.pyplot as plt
    return plt


def plot_logs(paths, output: str, x: str = "seconds", y: str = "relmse", title: str | None = None) -> None:
    """The logs' curves on one log-log plot written to output (PNG, SVG or PDF by its suffix),
    through a temporary file renamed into place (io/files.py atomic_write)."""
    from pathtracer.io.files import atomic_write
    curves = [(os.path.basename(path), *read_log(path, x, y)) for path in paths]
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    for label, xs, ys in curves:
        axes.loglog(xs, ys, marker=".", label=label)
    axes.set_xlabel(AXES[x])
    axes.set_ylabel(AXES[y])
    axes.grid(True, which="both", alpha=0.3)
    axes.legend()
    if title:
        axes.set_title(title)
    figure.tight_layout()
    suffix = os.path.splitext(output)[1].lower().lstrip(".")
    atomic_write(output, lambda f: figure.savefig(f, format=suffix))
    plt.close(figure)


@click.command()
@click.argument("logs", nargs=-1, required=True, metavar="LOG.csv...")
@click.option("-o", "--output", required=True, metavar="OUT.png", help="The plot: .png, .svg or .pdf.")
@click.option("--x", "x", type=click.Choice(["seconds", "spp"]), default="seconds", show_default=True,
              help="The horizontal axis.")
@click.option("--y", "y", type=click.Choice(["relmse", "flip"]), default="relmse", show_default=True,
              help="The vertical axis (flip: the logs' FLIP column, where flip-evaluator was installed).")
@click.option("--title", default=None, help="A title over the plot.")
def plot(logs, output, x, y, title):
    """Draw the error logs of `pathtracer render --ref REF.exr --error-log LOG.csv` on one log-log
    plot: error against time (or spp), one line a log. Needs matplotlib (the plot extra)."""
    from pathtracer.cli import _fail
    if os.path.splitext(output)[1].lower() not in (".png", ".svg", ".pdf"):
        raise click.BadParameter(f"{output!r}: the plot is a .png, .svg or .pdf file", param_hint="'-o'")
    try:
        plot_logs(logs, output, x, y, title)
    except PathtracerError as exc:
        _fail(str(exc))
    click.echo(f"wrote {output}", err=True)
