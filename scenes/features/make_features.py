"""Write the feature scenes of the README gallery (all geometry and textures made here, no third-party
data):

- materials.glb: five spheres on a grey floor under an area light: clearcoat over a red base
  (KHR_materials_clearcoat), velvet (KHR_materials_sheen), brushed metal (KHR_materials_anisotropy),
  vertex colours (COLOR_0) and tinted absorbing glass (KHR_materials_volume attenuation).
- maps.obj / maps.mtl + PNGs: a brick wall with a bump map (MTL `bump -bm`), a leafy cut-out panel
  (`map_d`) and a clearcoated PBR floor (`Pr`, `Pm`, `Pc`), under an emissive quad (`Ke`).

Run: python scenes/features/make_features.py [OUT_DIR]   (default: this folder; the files are
not in git, docs/make_gallery.sh writes them)
"""
import json
import math
import os
import struct
import sys

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))


def uv_sphere(center, radius, rings=24, segments=48):
    """Positions, normals, uvs, tangents (float32) and uint16 indices of a UV sphere."""
    theta = np.linspace(0, math.pi, rings + 1)
    phi = np.linspace(0, 2 * math.pi, segments + 1)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    n = np.stack([np.sin(t) * np.cos(p), np.cos(t), -np.sin(t) * np.sin(p)], axis=-1)
    tangent = np.stack([-np.sin(p), np.zeros_like(p), -np.cos(p)], axis=-1)
    uv = np.stack([p / (2 * math.pi), t / math.pi], axis=-1)
    idx = np.arange((rings + 1) * (segments + 1)).reshape(rings + 1, segments + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    # no zero-area triangles at the poles: (a, b, c) degenerates on the last ring, (a, c, d) on the first
    tris = np.concatenate([np.stack([a, b, c], -1)[:-1].reshape(-1, 3), np.stack([a, c, d], -1)[1:].reshape(-1, 3)])
    tan4 = np.concatenate([tangent.reshape(-1, 3), np.ones(((rings + 1) * (segments + 1), 1))], axis=1)
    return {"POSITION": (np.asarray(center) + radius * n).reshape(-1, 3), "NORMAL": n.reshape(-1, 3),
            "TEXCOORD_0": uv.reshape(-1, 2), "TANGENT": tan4}, tris


def quad(corner, edge_u, edge_v):
    corner, edge_u, edge_v = (np.asarray(x, float) for x in (corner, edge_u, edge_v))
    positions = np.array([corner, corner + edge_u, corner + edge_u + edge_v, corner + edge_v])
    normal = np.cross(edge_u, edge_v)
    normal /= np.linalg.norm(normal)
    return {"POSITION": positions, "NORMAL": np.tile(normal, (4, 1)),
            "TEXCOORD_0": np.array([[0, 1], [1, 1], [1, 0], [0, 0]], float)}, np.array([[0, 1, 2], [0, 2, 3]])


class Glb:
    """A minimal glTF writer: one embedded buffer, float32 attributes, uint32 indices."""

    def __init__(self):
        self.blob, self.views, self.accessors, self.meshes = b"", [], [], []

    def _accessor(self, array, kind):
        data = np.ascontiguousarray(array, dtype=np.uint32 if kind == "SCALAR" else np.float32)
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.views.append({"buffer": 0, "byteOffset": len(self.blob), "byteLength": data.nbytes})
        self.blob += data.tobytes()
        accessor = {"bufferView": len(self.views) - 1, "componentType": 5125 if kind == "SCALAR" else 5126,
                    "count": len(data), "type": kind}
        if kind == "VEC3":
            accessor.update(min=data.min(axis=0).tolist(), max=data.max(axis=0).tolist())
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def mesh(self, name, attributes, indices, material):
        kinds = {2: "VEC2", 3: "VEC3", 4: "VEC4"}
        attrs = {key: self._accessor(value, kinds[value.shape[1]]) for key, value in attributes.items()}
        self.meshes.append({"name": name, "primitives": [{"attributes": attrs, "material": material,
                                                          "indices": self._accessor(indices.reshape(-1), "SCALAR")}]})
        return len(self.meshes) - 1

    def write(self, path, gltf):
        """A .glb: the JSON chunk, then the BIN chunk (both padded to 4 bytes)."""
        self.blob += b"\0" * (-len(self.blob) % 4)
        gltf["buffers"] = [{"byteLength": len(self.blob)}]
        text = json.dumps(gltf).encode()
        text += b" " * (-len(text) % 4)
        total = 12 + 8 + len(text) + 8 + len(self.blob)
        with open(path, "wb") as handle:
            handle.write(struct.pack("<4sII", b"glTF", 2, total))
            handle.write(struct.pack("<I4s", len(text), b"JSON") + text)
            handle.write(struct.pack("<I4s", len(self.blob), b"BIN\0") + self.blob)


def pbr(name, base, metallic=0.0, roughness=0.5, **extensions):
    material = {"name": name, "pbrMetallicRoughness": {"baseColorFactor": list(base) + [1.0],
                                                       "metallicFactor": metallic, "roughnessFactor": roughness}}
    if extensions:
        material["extensions"] = extensions
    return material


def write_materials(out):
    glb = Glb()
    materials = [
        pbr("floor", (0.6, 0.6, 0.6), roughness=0.8),
        pbr("lamp", (0, 0, 0), roughness=1.0),
        pbr("clearcoat", (0.7, 0.04, 0.03), roughness=0.7,
            KHR_materials_clearcoat={"clearcoatFactor": 1.0, "clearcoatRoughnessFactor": 0.03}),
        pbr("velvet", (0.04, 0.03, 0.15), roughness=1.0,
            KHR_materials_sheen={"sheenColorFactor": [0.9, 0.5, 0.7], "sheenRoughnessFactor": 0.35}),
        pbr("brushed", (0.95, 0.85, 0.6), metallic=1.0, roughness=0.35,
            KHR_materials_anisotropy={"anisotropyStrength": 0.9, "anisotropyRotation": 0.0}),
        pbr("vertex-colours", (1, 1, 1), roughness=0.5),
        pbr("amber", (1, 1, 1), roughness=0.0, KHR_materials_transmission={"transmissionFactor": 1.0},
            KHR_materials_volume={"thicknessFactor": 0.7, "attenuationColor": [0.95, 0.5, 0.1],
                                  "attenuationDistance": 0.35}),
    ]
    materials[1]["emissiveFactor"] = [1.0, 0.95, 0.9]
    materials[1]["extensions"] = {"KHR_materials_emissive_strength": {"emissiveStrength": 12.0}}
    nodes = [{"mesh": glb.mesh("floor", *quad((-4, 0, 3), (8, 0, 0), (0, 0, -6)), 0)},
             {"mesh": glb.mesh("lamp", *quad((-1.5, 4, 1.5), (0, 0, -2), (3, 0, 0)), 1)}]
    for i, material in enumerate(range(2, 7)):
        attributes, tris = uv_sphere((-2.4 + 1.2 * i, 0.5, 0), 0.5)
        if materials[material]["name"] == "vertex-colours":
            p = attributes["POSITION"]
            hue = np.arctan2(p[:, 2], p[:, 0] - (-2.4 + 1.2 * i)) / (2 * math.pi) + 0.5
            rgb = 0.5 + 0.5 * np.cos(2 * math.pi * (hue[:, None] - np.array([0, 1 / 3, 2 / 3])))
            attributes["COLOR_0"] = np.concatenate([rgb ** 2.2, np.ones((len(p), 1))], axis=1)
        nodes.append({"mesh": glb.mesh(materials[material]["name"], attributes, tris, material)})
    nodes.append({"name": "camera", "camera": 0, "translation": [0, 1.6, 5.2],
                  "rotation": [-math.sin(0.12), 0, 0, math.cos(0.12)]})
    gltf = {"asset": {"version": "2.0", "generator": "pathtracer scenes/features/make_features.py"},
            "extensionsUsed": ["KHR_materials_clearcoat", "KHR_materials_sheen", "KHR_materials_anisotropy",
                               "KHR_materials_transmission", "KHR_materials_volume",
                               "KHR_materials_emissive_strength"],
            "scene": 0, "scenes": [{"nodes": list(range(len(nodes)))}], "nodes": nodes,
            "cameras": [{"type": "perspective", "perspective": {"yfov": 0.6, "aspectRatio": 2.0, "znear": 0.1}}],
            "meshes": glb.meshes, "materials": materials, "accessors": glb.accessors, "bufferViews": glb.views}
    glb.write(os.path.join(out, "materials.glb"), gltf)


def write_maps(out):
    """maps.obj/.mtl and the PNGs they name (bricks height map, leaf mask and colour)."""
    y, x = np.mgrid[0:128, 0:128]
    row = y // 16
    mortar = ((y % 16) < 2) | (((x + 16 * (row % 2)) % 32) < 2)
    Image.fromarray(np.where(mortar, 0, 255).astype(np.uint8), "L").save(os.path.join(out, "bricks-height.png"))
    brick = np.stack([np.full(x.shape, 150), np.full(x.shape, 70), np.full(x.shape, 50)], -1)
    Image.fromarray(np.where(mortar[..., None], 200, brick).astype(np.uint8), "RGB").save(
        os.path.join(out, "bricks.png"))
    cx, cy = (x % 32) - 16, (y % 32) - 16
    leaf = (cx ** 2 / 180.0 + cy ** 2 / 60.0) < 1.0
    Image.fromarray(np.where(leaf, 255, 0).astype(np.uint8), "L").save(os.path.join(out, "leaves-mask.png"))
    mtl = """# written by make_features.py
newmtl bricks
Kd 1 1 1
map_Kd bricks.png
bump -bm 0.02 bricks-height.png

newmtl leaves
Kd 0.15 0.5 0.1
map_d leaves-mask.png

newmtl floor
Kd 0.2 0.25 0.4
Pr 0.6
Pm 0.0
Pc 4.0
Pcr 0.05

newmtl lamp
Kd 0 0 0
Ke 8 8 7.5
"""
    quads = {"bricks": ((-2, 0, -1), (4, 0, 0), (0, 3, 0)), "leaves": ((-1.2, 0.2, 0.2), (2.4, 0, 0), (0, 1.6, 0)),
             "floor": ((-2, 0, 2), (4, 0, 0), (0, 0, -3)), "lamp": ((-0.6, 2.9, 1.2), (0, 0, -0.8), (1.2, 0, 0))}
    lines = ["# written by make_features.py", "mtllib maps.mtl"]
    for k, (name, (o, u, v)) in enumerate(quads.items()):
        o, u, v = (np.asarray(a, float) for a in (o, u, v))
        for p in (o, o + u, o + u + v, o + v):
            lines.append("v %g %g %g" % tuple(p))
        reps = 2.0 if name == "bricks" else 1.0
        for t in ((0, 0), (reps, 0), (reps, reps), (0, reps)):
            lines.append("vt %g %g" % t)
        lines += [f"usemtl {name}", "f " + " ".join(f"{4 * k + i}/{4 * k + i}" for i in range(1, 5))]
    with open(os.path.join(out, "maps.mtl"), "w") as handle:
        handle.write(mtl)
    with open(os.path.join(out, "maps.obj"), "w") as handle:
        handle.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    target = sys.argv[1] if len(sys.argv) > 1 else HERE
    os.makedirs(target, exist_ok=True)
    write_materials(target)
    write_maps(target)
