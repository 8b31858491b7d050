"""Write the indirect-lit benchmark scene of issue 24 as OBJ + MTL (diffuse materials, made here,
nothing hand-tuned to a result):

- indirect.obj: a room 6 x 3 x 6 whose only emitter is a lamp inside a box-shaped shade hung under
  the ceiling near the wall x = +3, closed on every side but the one facing that wall, 0.8 from
  it: the lamp lights a patch of that wall (and the inside of the shade), and every other lit point
  of the room, the floor, the other walls, two boxes and a low table, is reached after two or more
  bounces. The camera looks into the room from the far corner, the lit wall on its right.

Run: python scenes/indirect/make_indirect.py [OUT_DIR]   (default: this folder; the files are not in
git: the benchmarks write them to a temporary folder). CAMERAS gives the view for --look-from,
--look-at, --fov.
"""
import importlib.util
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
CAMERAS = {"indirect": {"look_from": (-2.7, 1.6, 2.7), "look_at": (0.8, 1.0, -0.8), "fov": 65.0}}


def _obj_class():
    """The OBJ writer of scenes/lights/make_lights.py (one copy of it)."""
    spec = importlib.util.spec_from_file_location("make_lights", os.path.join(HERE, "..", "lights", "make_lights.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.Obj


def indirect(name: str = "indirect"):
    obj = _obj_class()(name)
    wall, floor = obj.material("wall", kd=(0.7, 0.7, 0.7)), obj.material("floor", kd=(0.5, 0.45, 0.4))
    shade, cloth = obj.material("shade", kd=(0.6, 0.6, 0.6)), obj.material("cloth", kd=(0.2, 0.35, 0.6))
    wood = obj.material("wood", kd=(0.55, 0.35, 0.2))
    lamp = obj.material("lamp", ke=(20.0, 18.0, 15.0))
    obj.box(wall, (-3.0, 0.0, -3.0), (3.0, 3.0, 3.0), inward=True)
    obj.quad(floor, (-2.999, 0.001, -2.999), (0, 0, 5.998), (5.998, 0, 0))  # the floor, facing up
    # the shade: x 1.2 .. 2.2, y 1.9 .. 2.8, z -1 .. 1, open towards +x (the wall at 3.0)
    x0, x1, y0, y1, z0, z1 = 1.2, 2.2, 1.9, 2.8, -1.0, 1.0
    obj.quad(shade, (x0, y0, z0), (0, 0, z1 - z0), (0, y1 - y0, 0))          # back, -x
    obj.quad(shade, (x0, y0, z0), (x1 - x0, 0, 0), (0, 0, z1 - z0))          # bottom
    obj.quad(shade, (x0, y1, z0), (0, 0, z1 - z0), (x1 - x0, 0, 0))          # top
    obj.quad(shade, (x0, y0, z0), (0, y1 - y0, 0), (x1 - x0, 0, 0))          # side -z
    obj.quad(shade, (x0, y0, z1), (x1 - x0, 0, 0), (0, y1 - y0, 0))          # side +z
    obj.quad(shade, (x0, y1, -0.05), (0, 0, 0.1), (0, 3.0 - y1, 0))          # its stem to the ceiling
    obj.quad(lamp, (x0 + 0.05, y0 + 0.15, z0 + 0.2), (0, y1 - y0 - 0.3, 0), (0, 0, z1 - z0 - 0.4))  # facing +x
    obj.box(cloth, (-1.5, 0.0, -2.2), (-0.5, 0.9, -1.2))
    obj.box(wood, (0.3, 0.0, 0.6), (1.1, 1.4, 1.4))
    obj.box(wood, (-0.8, 0.6, 0.0), (0.2, 0.65, 1.0))   # a table top
    return obj


def main(folder: str = HERE) -> dict:
    """{name: OBJ path} of the scene written into folder."""
    os.makedirs(folder, exist_ok=True)
    obj = indirect()
    return {obj.name: obj.write(folder)}


if __name__ == "__main__":
    for name, path in main(sys.argv[1] if len(sys.argv) > 1 else HERE).items():
        print(path)
