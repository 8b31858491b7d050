"""Write the two light-sampling benchmark scenes of issue 23 as OBJ + MTL (diffuse materials, made
here, nothing hand-tuned to a result):

- many-lights.obj: a hall 24 x 4 x 16 with 64 square ceiling lamps (0.3 wide, 2.6 apart on an 8 x 8
  grid) whose radiances spread over two decades (Le = 10^(2 k / 63) x 0.5 for lamp k, assigned in a
  fixed shuffled order), and occluders: three partition walls of half the hall's height across it
  and 12 pillars. The hall is several times larger than the lamps' spacing.
- large-light.obj: a room 4 x 3 x 4 whose back wall holds a light panel of 2 x 1.5 (a quarter of
  the wall), a table 0.4 from the panel, a low box on the floor beside it and a shelf on the side
  wall, all within one panel width of it.

Run: python scenes/lights/make_lights.py [OUT_DIR]   (default: this folder; the files are not in git,
the benchmarks write them to a temporary folder; main(folder, halls=True) also writes the hall with
2 x 2 and 4 x 4 lamps, HALLS, and the room with its panel cut into 8 x 8 quads, PANELS). CAMERAS gives each scene's view for --look-from,
--look-at, --fov.
"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CAMERAS = {"many-lights": {"look_from": (-11.0, 2.2, 7.0), "look_at": (6.0, 1.0, -5.0), "fov": 60.0},
           "large-light": {"look_from": (3.6, 1.6, 3.6), "look_at": (0.8, 1.0, 0.2), "fov": 60.0}}


class Obj:
    """Quads and boxes in OBJ text, one usemtl group each, counter-clockwise seen from the front."""

    def __init__(self, name: str) -> None:
        self.lines, self.count, self.name = [f"# {name}, written by scenes/lights/make_lights.py",
                                             f"mtllib {name}.mtl"], 0, name
        self.materials = {}

    def material(self, name: str, kd=(0.0, 0.0, 0.0), ke=(0.0, 0.0, 0.0)) -> str:
        self.materials[name] = (kd, ke)
        return name

    def quad(self, material: str, corner, edge_u, edge_v) -> None:
        """The quad corner, corner + edge_u, corner + edge_u + edge_v, corner + edge_v: its front
        is the side edge_u x edge_v points to."""
        c, u, v = (np.asarray(x, float) for x in (corner, edge_u, edge_v))
        for p in (c, c + u, c + u + v, c + v):
            self.lines.append(f"v {p[0]:.6g} {p[1]:.6g} {p[2]:.6g}")
        n = self.count
        self.lines += [f"usemtl {material}", f"f {n + 1} {n + 2} {n + 3} {n + 4}"]
        self.count += 4

    def box(self, material: str, lo, hi, inward: bool = False) -> None:
        """An axis-aligned box, faces out (inward: faces in, a room)."""
        (x0, y0, z0), (x1, y1, z1) = lo, hi
        dx, dy, dz = (x1 - x0, 0, 0), (0, y1 - y0, 0), (0, 0, z1 - z0)
        faces = [((x0, y0, z0), dy, dx), ((x0, y0, z1), dx, dy),   # -z, +z
                 ((x0, y0, z0), dx, dz), ((x0, y1, z0), dz, dx),   # -y, +y
                 ((x0, y0, z0), dz, dy), ((x1, y0, z0), dy, dz)]   # -x, +x
        for corner, u, v in faces:
            self.quad(material, corner, *((v, u) if inward else (u, v)))

    def write(self, folder: str) -> str:
        path = os.path.join(folder, f"{self.name}.obj")
        with open(path, "w") as handle:
            handle.write("\n".join(self.lines) + "\n")
        with open(os.path.join(folder, f"{self.name}.mtl"), "w") as handle:
            for name, (kd, ke) in self.materials.items():
                handle.write(f"newmtl {name}\nKd {kd[0]:.6g} {kd[1]:.6g} {kd[2]:.6g}\n")
                if max(ke) > 0:
                    handle.write(f"Ke {ke[0]:.6g} {ke[1]:.6g} {ke[2]:.6g}\n")
        return path


def many_lights(grid: int = 8, name: str = "many-lights") -> Obj:
    """The hall with grid x grid lamps over the same ceiling area (8: the benchmark scene)."""
    obj = Obj(name)
    wall, stone = obj.material("wall", kd=(0.6, 0.6, 0.6)), obj.material("stone", kd=(0.45, 0.4, 0.35))
    obj.box(wall, (-12.0, 0.0, -8.0), (12.0, 4.0, 8.0), inward=True)
    count = grid * grid
    order = np.random.default_rng(23).permutation(count)  # which lamp gets which of the radiances
    step = 7 / max(grid - 1, 1)  # 1 for the 8 x 8 grid
    xs, zs = -9.1 + 2.6 * step * np.arange(grid), -9.1 * 16 / 24 + 1.733 * step * np.arange(grid)
    for k, (i, j) in enumerate((i, j) for i in range(grid) for j in range(grid)):
        le = 0.5 * 10 ** (2 * order[k] / max(count - 1, 1))
        lamp = obj.material(f"lamp{k:02d}", ke=(le, 0.9 * le, 0.75 * le))
        x, z = xs[i], zs[j]
        obj.quad(lamp, (x - 0.15, 3.999, z - 0.15), (0.3, 0, 0), (0, 0, 0.3))  # facing down
    for x in (-6.0, 0.0, 6.0):  # partitions of half the height across two thirds of the hall
        obj.box(stone, (x - 0.1, 0.0, -8.0), (x + 0.1, 2.0, 3.0))
    for i in range(12):  # pillars
        x, z = -10.5 + 1.9 * i, 5.5 if i % 2 else -5.5
        obj.box(stone, (x - 0.25, 0.0, z - 0.25), (x + 0.25, 3.2, z + 0.25))
    return obj


def large_light(grid: int = 1, name: str = "large-light") -> Obj:
    """The room with its panel as grid x grid quads (1: the benchmark scene; the same light)."""
    obj = Obj(name)
    wall = obj.material("wall", kd=(0.7, 0.7, 0.7))
    wood, cloth = obj.material("wood", kd=(0.55, 0.35, 0.2)), obj.material("cloth", kd=(0.2, 0.35, 0.6))
    panel = obj.material("panel", ke=(6.0, 6.0, 5.5))
    obj.box(wall, (0.0, 0.0, 0.0), (4.0, 3.0, 4.0), inward=True)
    for i in range(grid):  # on the back wall z = 0, facing +z
        for j in range(grid):
            obj.quad(panel, (1.0 + 2.0 * i / grid, 0.75 + 1.5 * j / grid, 0.001), (2.0 / grid, 0, 0), (0, 1.5 / grid, 0))
    obj.box(wood, (1.2, 0.0, 0.4), (2.8, 0.8, 1.4))       # a table 0.4 from the panel
    obj.box(cloth, (0.2, 0.0, 0.3), (0.9, 0.4, 1.1))      # a low box beside it
    obj.box(wood, (3.999 - 0.4, 1.6, 0.2), (3.999, 1.65, 1.5))  # a shelf on the side wall
    return obj


# fewer lamps in the same hall (2 x 2 and 4 x 4: 8 and 32 emissive triangles), for measuring from how
# many emitters on the light tree pays; and the large light cut into 8 x 8 quads (128 triangles), for
# measuring what a tree over parts of a large light gains (benchmarks/lights.py)
HALLS = {"hall-4": 2, "hall-16": 4}
PANELS = {"large-light-8x8": 8}
CAMERAS.update({name: CAMERAS["many-lights"] for name in HALLS})
CAMERAS.update({name: CAMERAS["large-light"] for name in PANELS})


def main(folder: str = HERE, halls: bool = False) -> dict:
    """{name: OBJ path} of the scenes written into folder (halls: also HALLS' and PANELS')."""
    os.makedirs(folder, exist_ok=True)
    objs = [many_lights(), large_light()]
    if halls:
        objs += [many_lights(grid, name) for name, grid in HALLS.items()] + [large_light(g, name) for name, g in PANELS.items()]
    return {obj.name: obj.write(folder) for obj in objs}


if __name__ == "__main__":
    for name, path in main(sys.argv[1] if len(sys.argv) > 1 else HERE).items():
        print(path)
