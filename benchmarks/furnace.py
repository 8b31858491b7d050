"""White furnace of the glTF lobes: the directional albedo of white materials (base colour,
sheen colour and clearcoat 1) at incidence 0-89 degrees, Monte Carlo of the lobes' own sampling.

    python benchmarks/furnace.py [--samples 1000000] [--seed 5]

For each mixture and angle: the mean of the sampled weights f |cos| / p (projected measure, the
renderer's estimator for a surface under uniform unit radiance), float64 sums of float32 weights,
max over the three channels, and the largest standard error of the row. Energy-conserving models
(white dielectrics, isotropic or anisotropic) read 1, the others at most 1 (issue 14; the tests
assert both: tests/materials/test_gltf_layered.py, tests/materials/test_anisotropy.py, tests/materials/test_coat_normal.py). Prints a
markdown table.
"""
from __future__ import annotations

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path[:] = [p for p in sys.path if os.path.abspath(p or os.curdir) != HERE]

import numpy as np  # noqa: E402

from pathtracer.bench.references import lane_params  # noqa: E402
from pathtracer.materials.gltf_layered import GltfLayered  # noqa: E402
from pathtracer.materials.gltf_base import GltfPBR
from pathtracer.materials.base import sample_in
from pathtracer.core.measures import Convention  # noqa: E402

ANGLES = (0.0, 30.0, 60.0, 80.0, 86.0, 89.0)
WHITE = {"albedo": (1.0, 1.0, 1.0), "metallic": 0.0, "roughness": 0.3, "ior": 1.5, "spec_weight": 1.0,
         "spec_color": (1.0, 1.0, 1.0), "transmission": 0.0, "thin": 1.0, "clearcoat": 0.0,
         "clearcoat_roughness": 0.0, "sheen_color": (0.0, 0.0, 0.0), "sheen_roughness": 0.0, "anisotropy": 0.0}
TILT = np.array([np.sin(np.radians(25)) * np.cos(np.radians(40)), np.sin(np.radians(25)) * np.sin(np.radians(40)),
                 np.cos(np.radians(25))], np.float32)  # a coat normal 25 degrees off, towards azimuth 40
# (name, lobe, values, extra per-lane parameters the integrator supplies, expected: "= 1" or "<= 1")
MIXTURES = (
    ("dielectric, roughness 0.05", GltfPBR, {"roughness": 0.05}, {}, "= 1"),
    ("dielectric, roughness 0.3", GltfPBR, {}, {}, "= 1"),
    ("dielectric, roughness 1", GltfPBR, {"roughness": 1.0}, {}, "= 1"),
    ("dielectric, ior 2.5", GltfPBR, {"ior": 2.5}, {}, "= 1"),
    ("dielectric, specular weight 0.5", GltfPBR, {"spec_weight": 0.5}, {}, "= 1"),
    ("anisotropic dielectric (0.3, strength 0.6), wo along the direction", GltfLayered, {"anisotropy": 0.6},
     {"aniso_cos": 1.0, "aniso_sin": 0.0}, "= 1"),
    ("anisotropic dielectric (0.3, strength 0.6), wo across it", GltfLayered, {"anisotropy": 0.6},
     {"aniso_cos": 0.0, "aniso_sin": 1.0}, "= 1"),
    ("clearcoat 1 (roughness 0.3) over the dielectric", GltfLayered, {"clearcoat": 1.0, "clearcoat_roughness": 0.3}, {},
     "<= 1"),
    ("clearcoat, coat normal tilted 25°", GltfLayered, {"clearcoat": 1.0, "clearcoat_roughness": 0.3},
     {"coat_normal": TILT}, "<= 1"),
    ("sheen 1 (roughness 0.5) over the dielectric", GltfLayered, {"sheen_color": (1.0, 1.0, 1.0), "sheen_roughness": 0.5},
     {}, "<= 1"),
    ("metal, roughness 0.3 (single scattering)", GltfPBR, {"metallic": 1.0}, {}, "<= 1"),
)


def albedo(lobe, values: dict, extra: dict, theta: float, n: int, seed: int) -> tuple:
    """(max over channels of the mean weight, its standard error) at incidence theta (degrees)."""
    rng = np.random.default_rng(seed)
    P = lane_params(lobe, {**WHITE, **values}, n)
    for name, v in extra.items():
        v = np.asarray(v, np.float32)
        setattr(P, name, np.broadcast_to(v[..., None], v.shape + (n,)).copy())
    t = np.radians(theta)
    wo = np.repeat(np.array([[np.sin(t)], [0.0], [np.cos(t)]], np.float32), n, axis=1)
    u = rng.random((3, n), dtype=np.float32)
    _, weight, _, _ = sample_in(lobe, P, wo, u, Convention.PROJECTED, np.ones(n, bool))
    weight = weight.astype(np.float64)
    mean, err = weight.mean(axis=1), weight.std(axis=1) / np.sqrt(n)
    k = int(np.argmax(mean))
    return float(mean[k]), float(err[k])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=1_000_000)
    parser.add_argument("--seed", type=int, default=5)
    args = parser.parse_args()
    header = "| white material | model | " + " | ".join(f"{a:g}°" for a in ANGLES) + " | largest std. error |"
    lines = [header, "|---|---|" + "---:|" * (len(ANGLES) + 1)]
    for name, lobe, values, extra, expected in MIXTURES:
        cells, worst = [], 0.0
        for theta in ANGLES:
            mean, err = albedo(lobe, values, extra, theta, args.samples, args.seed)
            cells.append(f"{mean:.4f}")
            worst = max(worst, err)
        lines.append(f"| {name} | {expected} | " + " | ".join(cells) + f" | {worst:.4f} |")
    print(f"{args.samples:,} samples per cell, seed {args.seed}\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
