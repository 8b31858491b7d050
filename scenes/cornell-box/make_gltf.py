"""Write cornell-box.gltf from cornell-box.obj/.mtl: the same triangles and materials, plus the
original camera (278, 273, -800 in the measured frame, here rotated to -278, 273, 800) and the light
as emissiveFactor * KHR_materials_emissive_strength. Run: python scenes/cornell-box/make_gltf.py"""
import base64
import json
import math
import os

import numpy as np

from pathtracer.io.obj import parse_obj

HERE = os.path.dirname(os.path.abspath(__file__))
corners, face_material, rows, _, _ = parse_obj(os.path.join(HERE, "cornell-box.obj"))
meshes, accessors, views, blob = [], [], [], b""
primitives = []
for m, row in enumerate(rows):
    tris = corners[face_material == m].reshape(-1, 3).astype(np.float32)
    if not len(tris):
        continue
    data = tris.tobytes()
    views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data), "target": 34962})
    accessors.append({"bufferView": len(views) - 1, "componentType": 5126, "count": len(tris), "type": "VEC3",
                      "min": tris.min(axis=0).tolist(), "max": tris.max(axis=0).tolist()})
    blob += data
    primitives.append({"attributes": {"POSITION": len(accessors) - 1}, "material": m, "mode": 4})
materials = []
for row in rows:
    material = {"name": row["name"], "pbrMetallicRoughness": {
        "baseColorFactor": list(row["albedo"]) + [1.0], "metallicFactor": 0.0, "roughnessFactor": 1.0}}
    emission = np.array(row["emission"])
    if emission.max() > 0:
        strength = float(emission.max())
        material["emissiveFactor"] = (emission / strength).tolist()
        material["extensions"] = {"KHR_materials_emissive_strength": {"emissiveStrength": strength}}
    materials.append(material)
gltf = {
    "asset": {"version": "2.0", "generator": "pathtracer scenes/cornell-box/make_gltf.py"},
    "extensionsUsed": ["KHR_materials_emissive_strength"],
    "scene": 0,
    "scenes": [{"nodes": [0, 1]}],
    "nodes": [{"name": "box", "mesh": 0},
              {"name": "camera", "camera": 0, "translation": [-278.0, 273.0, 800.0]}],
    "cameras": [{"type": "perspective", "name": "cornell",
                 "perspective": {"yfov": 2 * math.atan(12.5 / 35.0), "aspectRatio": 1.0,
                                 "znear": 1.0, "zfar": 1e5}}],
    "meshes": [{"name": "cornell-box", "primitives": primitives}],
    "materials": materials,
    "accessors": accessors,
    "bufferViews": views,
    "buffers": [{"byteLength": len(blob),
                 "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
}
with open(os.path.join(HERE, "cornell-box.gltf"), "w") as handle:
    json.dump(gltf, handle, indent=1)
    handle.write("\n")
