"""Are two code trees' images bit-identical? Render every bundled scene and every scene in
../shared/scenes at fixed settings through the installed `pathtracer` command, and print (or
compare) a SHA-256 of each EXR's pixels, channel by channel (headers hold times, so not the files).

    python benchmarks/identical.py --out hashes-before.json          # on the code before a change
    python benchmarks/identical.py --compare hashes-before.json      # on the code after it

Several cases per scene family cover the code paths that the defaults skip: every pdf convention,
the independent sampler, every AOV layer (variance included), Russian roulette at unlimited depth,
an environment map, and 2 workers (forked processes). The exit status is 1 if any hash differs.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
SMALL = ["--width", "48", "--height", "36", "--spp", "4", "-t", "1", "-q"]
CORNELL = ["--look-from", "-278,273,800", "--look-at", "-278,273,0", "--fov", "39.3"]
AOVS = ["--aov", "albedo,normal,depth,position,variance"]


def cases(shared: str, features: str, environment: str) -> list:
    """(name, scene, extra options) of every render."""
    box, spheres = f"{ROOT}/scenes/cornell-box/cornell-box.obj", f"{ROOT}/scenes/cornell-spheres/cornell-spheres.obj"
    out = [("cornell-box-obj", box, CORNELL), ("cornell-box-gltf", f"{ROOT}/scenes/cornell-box/cornell-box.gltf", []),
           ("cornell-spheres", spheres, CORNELL)]
    for convention in ("solid-angle", "reciprocal", "flagged"):
        out.append((f"cornell-spheres-{convention}", spheres, CORNELL + ["--pdf-convention", convention]))
    out += [("cornell-spheres-independent-aov", spheres, CORNELL + ["--sampler", "independent"] + AOVS),
            ("cornell-box-unlimited", box, CORNELL + ["--max-depth", "-1"]),
            ("cornell-box-2-processes", box, CORNELL + ["-t", "2", "--parallel", "processes"]),
            ("materials", f"{features}/materials.glb", ["--background", "0.02,0.02,0.02"] + AOVS),
            ("materials-flagged", f"{features}/materials.glb", ["--pdf-convention", "flagged"]),
            ("maps", f"{features}/maps.obj", ["--look-from", "0,1.5,5", "--look-at", "0,1.2,0"] + AOVS)]
    backgrounds = {"LightsPunctualLamp": "0.2,0.2,0.2", "EmissiveStrengthTest": "0.05,0.05,0.05"}
    for name in sorted(os.listdir(shared)) if os.path.isdir(shared) else []:
        folder = os.path.join(shared, name)
        files = [os.path.join(d, f) for d, _, fs in os.walk(folder) for f in fs if f.endswith((".glb", ".gltf"))]
        for scene in sorted(files):
            label = name if len(files) == 1 else f"{name}-{os.path.basename(os.path.dirname(scene))}"
            out.append((label, scene, ["--background", backgrounds.get(name, "0.8,0.8,0.8")]))
            out.append((f"{label}-environment-flagged", scene, ["--environment", environment, "--pdf-convention",
                                                                "flagged", "--max-depth", "-1"] + AOVS))
    return out


def write_environment(path: str) -> None:
    """A small equirectangular map with a bright spot, so its importance sampling matters."""
    import OpenEXR
    h, w = 16, 32
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    rgb = np.stack([0.2 + 0.1 * x / w, 0.3 * np.ones_like(x), 0.1 + 0.2 * y / h], axis=-1).astype(np.float32)
    rgb[3:5, 20:23] = (40.0, 30.0, 20.0)
    OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, {"RGB": rgb}).write(path)


def pixel_hash(path: str) -> str:
    import OpenEXR
    digest = hashlib.sha256()
    with OpenEXR.File(path) as f:
        channels = f.channels()
        for name in sorted(channels):
            digest.update(name.encode())
            digest.update(np.ascontiguousarray(channels[name].pixels).tobytes())
    return digest.hexdigest()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--shared", default=os.path.join(ROOT, "..", "shared", "scenes"))
    parser.add_argument("--out", help="write the hashes here (JSON)")
    parser.add_argument("--compare", help="compare with hashes written by --out")
    parser.add_argument("--only", help="render only the cases whose name contains this")
    args = parser.parse_args()
    hashes = {}
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, f"{ROOT}/scenes/features/make_features.py", f"{tmp}/features"], check=True,
                       stdout=subprocess.DEVNULL)
        write_environment(f"{tmp}/sky.exr")
        for name, scene, extra in cases(args.shared, f"{tmp}/features", f"{tmp}/sky.exr"):
            if args.only and args.only not in name:
                continue
            exr = f"{tmp}/{name}.exr"
            subprocess.run(["pathtracer", "render", scene, "-o", exr] + SMALL + extra, check=True)
            hashes[name] = pixel_hash(exr)
            print(f"{name:45s} {hashes[name][:16]}", flush=True)
    if args.out:
        with open(args.out, "w") as f:
            json.dump(hashes, f, indent=1)
    if args.compare:
        with open(args.compare) as f:
            before = json.load(f)
        differ = sorted(k for k in hashes if before.get(k) != hashes[k])
        missing = sorted(set(before) - set(hashes)) if not args.only else []
        print(f"{len(hashes) - len(differ)} of {len(hashes)} images bit-identical" +
              (f"; differ: {', '.join(differ)}" if differ else "") + (f"; not rendered: {', '.join(missing)}" if missing else ""))
        return 1 if differ or missing else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
