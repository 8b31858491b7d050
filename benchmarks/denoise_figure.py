"""Noisy / denoised / reference, side by side, with the error and the seconds of each step.

    python benchmarks/denoise_figure.py [--out docs/denoise.png] [--quick]

Runs the CLI three times on the Cornell box OBJ (256x256; --quick: 64x64 and a 64-spp reference,
a smoke test): 4 spp without --denoise, 4 spp with --denoise (same seed), and a 1024-spp reference
of another seed. Prints a Markdown table: relMSE against the reference (mean of (x - ref)^2 /
(ref^2 + 0.01) over pixels and channels) of the noisy image and of the denoised one, the render
seconds and denoise seconds from the EXR headers, the wall seconds of each command (process
start, scene load and file writes included). Writes the three images as one sRGB preview (clip
tone curve), 4 white pixels between them. Needs the `denoise` extra.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
import OpenEXR

from pathtracer.io.exr import read_exr
from pathtracer.io.preview import write_preview

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORNELL = os.path.join(ROOT, "scenes", "cornell-box", "cornell-box.obj")
# the original Cornell camera (the OBJ has none; the default view would look from outside at an angle)
CAMERA = ("--look-from", "-278,273,800", "--look-at", "-278,273,0", "--fov", "39.3")
GAP = 4  # white pixels between the panels


def relative_mse(image, reference, epsilon=1e-2) -> float:
    """mean((x - ref)^2 / (ref^2 + epsilon)): epsilon keeps the black pixels around the box from dominating."""
    image, reference = np.asarray(image, np.float64), np.asarray(reference, np.float64)
    return float(np.mean((image - reference) ** 2 / (reference ** 2 + epsilon)))


def run_cli(out: str, size: int, spp: int, seed: int, *extra: str) -> tuple:
    """pathtracer render of the Cornell box to out: (image, header, wall seconds of the command)."""
    command = [sys.executable, "-m", "pathtracer.cli", "render", CORNELL, "-o", out, "--width", str(size),
               "--spp", str(spp), "--seed", str(seed), "-q", *CAMERA, *extra]
    start = time.perf_counter()
    subprocess.run(command, check=True)
    wall = time.perf_counter() - start
    image, header = read_exr(out)
    return image, header, wall


def noisy_layer(path: str) -> np.ndarray:
    """The noisy.R/G/B layer of a --denoise EXR, (H, W, 3) float32."""
    channels = OpenEXR.File(path, separate_channels=True).channels()
    return np.stack([np.asarray(channels[f"noisy.{c}"].pixels, np.float32) for c in "RGB"], axis=-1)


def side_by_side(*images) -> np.ndarray:
    """The images left to right with GAP white (linear 1) columns between them."""
    gap = np.ones((images[0].shape[0], GAP, 3), np.float32)
    panels = [part for image in images for part in (image, gap)][:-1]
    return np.concatenate(panels, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "denoise.png"))
    parser.add_argument("--quick", action="store_true", help="64x64, 64-spp reference: a smoke test")
    args = parser.parse_args()
    size, reference_spp = (64, 64) if args.quick else (256, 1024)
    with tempfile.TemporaryDirectory() as tmp:
        plain, plain_header, plain_wall = run_cli(os.path.join(tmp, "noisy.exr"), size, 4, 0)
        denoised_path = os.path.join(tmp, "denoised.exr")
        denoised, header, denoised_wall = run_cli(denoised_path, size, 4, 0, "--denoise")
        noisy = noisy_layer(denoised_path)
        reference, reference_header, reference_wall = run_cli(os.path.join(tmp, "reference.exr"), size,
                                                              reference_spp, 1)
    write_preview(args.out, side_by_side(noisy, denoised, reference))
    rows = [("noisy, 4 spp", relative_mse(noisy, reference), plain_header["seconds"], "-", plain_wall),
            ("denoised, 4 spp + OIDN", relative_mse(denoised, reference), header["seconds"],
             header["denoise_seconds"], denoised_wall),
            (f"reference, {reference_spp} spp", float("nan"), reference_header["seconds"], "-", reference_wall)]
    print(f"Cornell box (OBJ), {size}x{size}, OIDN {header['oidn_version']}, {os.cpu_count()} cores; "
          f"the --denoise run's noisy layer is bit-identical to the plain render: {np.array_equal(noisy, plain)}\n")
    print("| image | relMSE vs reference | render s | denoise s | command wall s |\n|---|---|---|---|---|")
    for name, error, render_s, denoise_s, wall in rows:
        print(f"| {name} | {'-' if np.isnan(error) else f'{error:.5f}'} | {render_s} | {denoise_s} | {wall:.2f} |")
    print(f"\nrelMSE reduced {rows[0][1] / rows[1][1]:.1f}x; wrote {args.out}")


if __name__ == "__main__":
    main()
