"""Seeded generator of malformed and hostile inputs for the CLI (used by test_fuzz.py).

Each ``Case`` is one run of the command line in a fresh temporary folder:

- ``klass``: the class of bad input (the fuzz report groups failures by it), ``name``: unique;
- ``files``: relative path -> bytes, written before the run (``special`` adds symlinks, FIFOs,
  directories and character devices, made at set-up time: nothing here ever opens a FIFO);
- ``args``: the CLI arguments, run with ``cwd`` (relative to the case folder) as working directory;
- ``expect``: the exit statuses allowed (0 success; 1 bad file, scene or output path, or a render
  failure; 2 bad command line); ``warn_if_ok``: the input is wrong, so an exit 0 must at least
  print a ``warning:`` line; ``secret``: files outside the scene folder must not be used (a render
  that succeeds must not show the red of ``secret.png``);
- ``keep``: paths (relative to ``cwd``, or absolute) that exist before the run and must be the same
  kind of file afterwards (and regular files the same bytes).

The hand-made cases cover every class listed in issue 9; ``mutants(n, seed)`` adds seeded byte and
JSON mutants of the bundled Cornell box (glTF, OBJ, MTL), of small shared real scenes under
../shared/scenes/ (read at generation time, never copied) and of the tiny scenes built here.
"""
from __future__ import annotations

import base64
import copy
import functools
import json
import math
import os
import random
import struct
import tempfile
import zlib
from dataclasses import dataclass, field

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
CORNELL_DIR = os.path.join(ROOT, "scenes", "cornell-box")
SHARED_SCENES = os.path.normpath(os.path.join(ROOT, "..", "shared", "scenes"))

OK, FILE, USAGE = 0, 1, 2  # the documented exit statuses
SIZE = ["--width", "16", "--height", "16", "--spp", "1", "--quiet"]
SCENE_DIR = "scene"  # cases with a secret put the scene one level down; the secret sits beside it


@dataclass
class Case:
    klass: str
    name: str
    files: dict
    args: list
    expect: frozenset = frozenset({OK, FILE})
    cwd: str = "."
    special: list = field(default_factory=list)   # (kind, relpath, target): 'symlink', 'fifo', 'dir', 'null-device'
    keep: list = field(default_factory=list)      # paths that must keep their kind (and bytes) after the run
    warn_if_ok: bool = False
    secret: bool = False
    temp_dirs: list = field(default_factory=list)  # extra (absolute) folders to scan for .pathtracer-* files

    def setup(self, root: str) -> None:
        for rel, data in self.files.items():
            path = os.path.join(root, rel)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "wb") as handle:
                handle.write(data)
        for kind, rel, target in self.special:
            path = os.path.join(root, rel)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            if kind == "symlink":
                os.symlink(target, path)
            elif kind == "fifo":
                os.mkfifo(path)
            elif kind == "dir":
                os.makedirs(path, exist_ok=True)
            elif kind == "null-device":  # a private /dev/null (root only; else a symlink to it)
                try:
                    os.mknod(path, 0o666 | 0o020000, os.makedev(1, 3))
                except (PermissionError, AttributeError):
                    os.symlink("/dev/null", path)
            else:
                raise ValueError(kind)
        os.makedirs(os.path.join(root, self.cwd), exist_ok=True)

    @property
    def command(self) -> str:
        return self.args[0] if self.args else ""

    def option_values(self, *names) -> list:
        values = []
        for i, arg in enumerate(self.args[:-1]):
            if arg in names:
                values.append(self.args[i + 1])
        for arg in self.args:
            for name in names:
                if name.startswith("--") and arg.startswith(name + "="):
                    values.append(arg.split("=", 1)[1])
        return values

    def outputs(self) -> list:
        """The -o / --preview paths of a render (relative to cwd, or absolute)."""
        if self.command != "render":
            return []
        return self.option_values("-o", "--output") + self.option_values("--preview")


def _case(klass, name, files, args, expect=(OK, FILE), **kw) -> Case:
    return Case(klass, f"{klass}/{name}", dict(files), list(args), frozenset(expect), **kw)


def render_args(scene, *extra, out="out.exr"):
    return ["render", scene, "-o", out, *SIZE, *extra]


# ---------------------------------------------------------------------------------------------
# small valid scenes built in code

def png_bytes(width=4, height=4, rgb=(255, 0, 0)) -> bytes:
    raw = b"".join(b"\x00" + bytes(rgb) * width for _ in range(height))
    return _png(width, height, 2, zlib.compress(raw))


def _png(width, height, colour_type, idat) -> bytes:
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, colour_type, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat) + chunk(b"IEND", b"")


@functools.lru_cache(maxsize=None)
def huge_png(side=12000) -> bytes:
    """A real side x side greyscale PNG of a few hundred KB (the issue's 12000 x 12000 case)."""
    z = zlib.compressobj(9)
    row = b"\x00" + bytes(side)
    parts = [z.compress(row) for _ in range(side)]
    parts.append(z.flush())
    return _png(side, side, 0, b"".join(parts))


def bomb_header_png(side=100000) -> bytes:
    """A PNG whose header claims side x side pixels, with almost no data."""
    return _png(side, side, 2, zlib.compress(b"\x00" * 64))


WHITE_PNG = png_bytes(4, 4, (255, 255, 255))
SECRET_PNG = png_bytes(4, 4, (255, 0, 0))  # pure red: a render showing red used it

# floor (y = 0, facing +y) and back wall (z = -1, facing +z), then a ceiling lamp facing down
ROOM_POS = [(-1, 0, 1), (1, 0, 1), (1, 0, -1), (-1, 0, -1), (-1, 0, -1), (1, 0, -1), (1, 2, -1), (-1, 2, -1)]
ROOM_NRM = [(0, 1, 0)] * 4 + [(0, 0, 1)] * 4
ROOM_UV = [(0, 0), (1, 0), (1, 1), (0, 1)] * 2
ROOM_IDX = [0, 1, 2, 0, 2, 3, 4, 5, 6, 4, 6, 7]
LAMP_POS = [(-0.3, 1.9, -0.3), (0.3, 1.9, -0.3), (0.3, 1.9, 0.3), (-0.3, 1.9, 0.3)]
LAMP_IDX = [0, 1, 2, 0, 2, 3]


def tiny_gltf(texture=False, punctual=False, hidden=None, lamp_pos=None, room_pos=None, room_idx=None,
              lamp_idx=None, image="embedded"):
    """(header dict, binary buffer) of a tiny renderable glTF: a floor and a wall (material 0), a
    lamp quad (material 1, emissive, strength 10), a perspective camera; optionally a base-colour
    texture (image 'embedded' in a buffer view, or a URI string), a punctual point light (node 3)
    and a hidden extra node (node 4, the room mesh again) with `hidden` merged into it (e.g.
    {'scale': [0, 0, 0]}). Spare buffer views 6 (uint16 [0, 1, 999, 65535]) and 7 (12 floats)
    serve sparse-accessor cases."""
    arrays = [
        np.array(room_pos or ROOM_POS, np.float32), np.array(ROOM_NRM, np.float32), np.array(ROOM_UV, np.float32),
        np.array(room_idx or ROOM_IDX, np.uint16), np.array(lamp_pos or LAMP_POS, np.float32),
        np.array(lamp_idx or LAMP_IDX, np.uint16), np.array([0, 1, 999, 65535], np.uint16),
        np.linspace(0, 1, 12).astype(np.float32),
    ]
    if texture and image == "embedded":
        arrays.append(np.frombuffer(WHITE_PNG, np.uint8))
    blob, views = b"", []
    for a in arrays:
        data = a.tobytes()
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob += data + b"\x00" * (-len(data) % 4)

    def accessor(view, ctype, kind, count, pos=None):
        acc = {"bufferView": view, "componentType": ctype, "type": kind, "count": count}
        if pos is not None:
            acc["min"] = [float(x) for x in np.min(pos, axis=0)]
            acc["max"] = [float(x) for x in np.max(pos, axis=0)]
        return acc

    header = {
        "asset": {"version": "2.0", "generator": "tests/cli/fuzz_cases.py"},
        "extensionsUsed": ["KHR_materials_emissive_strength"],
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2]}],
        "nodes": [{"name": "room", "mesh": 0}, {"name": "lamp", "mesh": 1},
                  {"name": "camera", "camera": 0, "translation": [0.0, 1.0, 3.5]}],
        "cameras": [{"type": "perspective",
                     "perspective": {"yfov": 0.9, "aspectRatio": 1.0, "znear": 0.01, "zfar": 100.0}}],
        "meshes": [{"name": "room", "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
                                                    "indices": 3, "material": 0, "mode": 4}]},
                   {"name": "lamp", "primitives": [{"attributes": {"POSITION": 4}, "indices": 5, "material": 1}]}],
        "materials": [
            {"name": "white", "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.8, 0.8, 1.0],
                                                       "metallicFactor": 0.0, "roughnessFactor": 1.0}},
            {"name": "lamp", "pbrMetallicRoughness": {"baseColorFactor": [0.0, 0.0, 0.0, 1.0]},
             "emissiveFactor": [1.0, 1.0, 1.0],
             "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 10.0}}},
        ],
        "accessors": [
            accessor(0, 5126, "VEC3", len(arrays[0]), arrays[0]), accessor(1, 5126, "VEC3", 8),
            accessor(2, 5126, "VEC2", 8), accessor(3, 5123, "SCALAR", len(arrays[3])),
            accessor(4, 5126, "VEC3", len(arrays[4]), arrays[4]), accessor(5, 5123, "SCALAR", len(arrays[5])),
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": len(blob)}],
    }
    if texture:
        header["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
        header["textures"] = [{"source": 0, "sampler": 0}]
        header["samplers"] = [{"magFilter": 9729, "minFilter": 9729, "wrapS": 10497, "wrapT": 10497}]
        header["images"] = ([{"bufferView": 8, "mimeType": "image/png"}] if image == "embedded"
                            else [{"uri": image}])
    if punctual:
        header["extensionsUsed"].append("KHR_lights_punctual")
        header["extensions"] = {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1.0, 1.0, 1.0], "intensity": 5.0, "name": "bulb"}]}}
        header["nodes"].append({"name": "bulb", "translation": [0.0, 1.5, 0.5],
                                "extensions": {"KHR_lights_punctual": {"light": 0}}})
        header["scenes"][0]["nodes"].append(3)
    if hidden is not None:
        while len(header["nodes"]) < 4:
            header["nodes"].append({"name": "spacer"})
        header["nodes"].append({"name": "hidden", "mesh": 0, **hidden})
        header["scenes"][0]["nodes"].append(len(header["nodes"]) - 1)
    return header, blob


def posed_gltf():
    """tiny_gltf with the static-pose features: the room skinned to two joints (nodes 3 and 4,
    inverse bind matrices, weights split between them), a morph target on the lamp (mesh weight
    0.5) and the lamp drawn again by EXT_mesh_gpu_instancing (node 5, two instances); the room's
    material specular-glossiness with diffuse transmission."""
    header, blob = tiny_gltf()

    def add(values, ctype, kind):
        nonlocal blob
        data = np.ascontiguousarray(values).tobytes()
        header["bufferViews"].append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob += data + b"\x00" * (-len(data) % 4)
        header["accessors"].append({"bufferView": len(header["bufferViews"]) - 1, "componentType": ctype,
                                    "type": kind, "count": len(values)})
        return len(header["accessors"]) - 1

    joints = np.array([[0, 1, 0, 0]] * 8, np.uint8)
    weights = np.array([[0.75, 0.25, 0, 0]] * 8, np.float32)
    inverse_bind = np.array([np.eye(4).T.ravel(), np.eye(4).T.ravel()], np.float32)
    room = header["meshes"][0]["primitives"][0]["attributes"]
    room["JOINTS_0"], room["WEIGHTS_0"] = add(joints, 5121, "VEC4"), add(weights, 5126, "VEC4")
    header["skins"] = [{"joints": [3, 4], "inverseBindMatrices": add(inverse_bind, 5126, "MAT4")}]
    header["nodes"][0]["skin"] = 0
    header["nodes"] += [{"name": "joint0", "translation": [0.0, 0.0, 0.1]},
                        {"name": "joint1", "rotation": [0.0, 0.05, 0.0, 0.99875]}]
    header["meshes"][1]["primitives"][0]["targets"] = [{"POSITION": add(np.full((4, 3), 0.01, np.float32), 5126, "VEC3")}]
    header["meshes"][1]["weights"] = [0.5]
    instances = add(np.array([[0.0, 0.0, 0.0], [0.0, -0.05, 0.0]], np.float32), 5126, "VEC3")
    header["nodes"].append({"name": "lamps", "mesh": 1,
                            "extensions": {"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": instances}}}})
    header["extensionsUsed"].append("EXT_mesh_gpu_instancing")
    header["scenes"][0]["nodes"] += [3, 4, 5]
    # the room's material as specular-glossiness with diffuse transmission (their mutants too)
    header["materials"][0]["extensions"] = {
        "KHR_materials_pbrSpecularGlossiness": {"diffuseFactor": [0.8, 0.8, 0.8, 1.0], "specularFactor": [0.1, 0.1, 0.1],
                                                "glossinessFactor": 0.4},
        "KHR_materials_diffuse_transmission": {"diffuseTransmissionFactor": 0.3,
                                               "diffuseTransmissionColorFactor": [1.0, 0.8, 0.6]}}
    header["buffers"][0]["byteLength"] = len(blob)
    return header, blob


def gltf_bytes(header, blob, uri=None) -> bytes:
    """A .gltf (JSON) with the buffer as a data: URI (or `uri`); NaN/Infinity literals allowed."""
    header = copy.deepcopy(header)
    if isinstance(header, dict) and isinstance(header.get("buffers"), list) and header["buffers"] \
            and isinstance(header["buffers"][0], dict) and "uri" not in header["buffers"][0]:
        header["buffers"][0]["uri"] = uri or "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    return json.dumps(header, indent=1).encode()


def glb_bytes(header, blob, json_text: bytes | None = None) -> bytes:
    text = json_text if json_text is not None else json.dumps(header).encode()
    text += b" " * (-len(text) % 4)
    blob = blob + b"\x00" * (-len(blob) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text
    if blob:
        chunks += struct.pack("<I4s", len(blob), b"BIN\x00") + blob
    return struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks


def split_glb(data: bytes):
    """(JSON dict, BIN bytes) of a GLB (None if it does not parse)."""
    try:
        length, kind = struct.unpack_from("<I4s", data, 12)
        header = json.loads(data[20:20 + length])
        blob = b""
        offset = 20 + length
        if offset + 8 <= len(data):
            blen, bkind = struct.unpack_from("<I4s", data, offset)
            if bkind == b"BIN\x00":
                blob = data[offset + 8: offset + 8 + blen]
        return header, blob
    except Exception:
        return None, None


def tiny_obj(texture=None, lamp=LAMP_POS, room=ROOM_POS, bom_obj=False, bom_mtl=False, mtl_extra="",
             lamp_extra="", obj_extra="", mtllib="scene.mtl", crlf=False):
    """{'scene.scene.obj': ..., 'scene.scene.mtl': ...} of the same room as tiny_gltf, lamp Ke 10; `texture`
    is a map_Kd argument for the floor material (with vt coordinates)."""
    lines = [f"mtllib {mtllib}"] if mtllib else []
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in list(room) + list(lamp)]
    lines += [f"vt {u} {v}" for u, v in ROOM_UV]
    lines += ["usemtl floor"]
    for a, b, c in zip(*[iter(ROOM_IDX)] * 3):
        lines.append(f"f {a + 1}/{a + 1} {b + 1}/{b + 1} {c + 1}/{c + 1}")
    lines += ["usemtl light"]
    for a, b, c in zip(*[iter(LAMP_IDX)] * 3):
        lines.append(f"f {a + 9} {b + 9} {c + 9}")
    if obj_extra:
        lines.append(obj_extra)
    mtl = ["newmtl light", "Kd 0 0 0", "Ke 10 10 10"] + ([lamp_extra] if lamp_extra else [])
    mtl += ["newmtl floor", "Kd 1 1 1"] + ([f"map_Kd {texture}"] if texture else [])
    if mtl_extra:
        mtl.append(mtl_extra)
    eol = "\r\n" if crlf else "\n"
    obj = (eol.join(lines) + eol).encode()
    mtl_b = (eol.join(mtl) + eol).encode()
    if bom_obj:
        obj = b"\xef\xbb\xbf" + obj
    if bom_mtl:
        mtl_b = b"\xef\xbb\xbf" + mtl_b
    return {"scene.obj": obj, "scene.mtl": mtl_b}


def exr_bytes(pixels: np.ndarray, compression="none") -> bytes:
    import OpenEXR
    comp = {"none": OpenEXR.NO_COMPRESSION, "zip": OpenEXR.ZIP_COMPRESSION}[compression]
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "e.exr")
        OpenEXR.File({"compression": comp, "type": OpenEXR.scanlineimage},
                     {"RGB": np.ascontiguousarray(pixels, dtype=np.float32)}).write(path)
        with open(path, "rb") as handle:
            return handle.read()


def patch_data_window(exr: bytes, box) -> bytes:
    key = b"dataWindow\x00box2i\x00"
    at = exr.find(key)
    if at < 0:
        return exr
    at += len(key) + 4
    return exr[:at] + struct.pack("<iiii", *box) + exr[at + 16:]


def _read(path):
    with open(path, "rb") as handle:
        return handle.read()


def shared(relative):
    path = os.path.join(SHARED_SCENES, relative)
    return path if os.path.isfile(path) else None


# ---------------------------------------------------------------------------------------------
# hand-made cases

def _gltf_case(klass, name, mutate=None, expect=(FILE,), fmt="gltf", build=None, cmd="render", extra=(), **kw):
    """A tiny glTF, `mutate(header)` applied to its JSON (may return a replacement), as .gltf or .glb."""
    header, blob = tiny_gltf(**(build or {}))
    if mutate is not None:
        replaced = mutate(header)
        if replaced is not None:
            header = replaced
    scene = f"scene.{fmt}"
    if fmt == "glb":
        data = glb_bytes(header, blob, json.dumps(header).encode())
    else:
        data = gltf_bytes(header, blob) if isinstance(header, dict) else json.dumps(header).encode()
    args = render_args(scene, *extra) if cmd == "render" else ["info", scene]
    return _case(klass, f"{name}[{fmt},{cmd}]", {scene: data}, args, expect, **kw)


def _set(path, value):
    """mutate(): header[path...] = value (path a tuple of keys/indices); value '__del__' deletes."""
    def mutate(header):
        node = header
        for key in path[:-1]:
            node = node[key]
        if value == "__del__":
            del node[path[-1]]
        else:
            node[path[-1]] = copy.deepcopy(value)
    return mutate


def _both(klass, name, mutate=None, expect=(FILE,), build=None, fmts=("gltf",), **kw):
    """The case for `render` and for `info` (which loads the scene and its emitter table, so it
    must refuse the same files), in each of the formats `fmts`."""
    out = []
    for fmt in fmts:
        out.append(_gltf_case(klass, name, mutate, expect, fmt, build, "render", **kw))
        out.append(_gltf_case(klass, name, mutate, expect, fmt, build, "info",
                              **{k: v for k, v in kw.items() if k != "extra"}))
    return out


def emitter_cases():
    cases = []
    big = [(x * 1e30, y, z * 1e30) for x, y, z in LAMP_POS]
    huge = [(3e38, 1.9, -0.3), (-3e38, 1.9, -0.3), (-3e38, 1.9, 3e38), (3e38, 1.9, 3e38)]
    for label, lamp in (("coords-1e30", big), ("coords-3e38", huge)):
        # the lamp's area (1e60) or edges (6e38) overflow float32, so its triangles are dropped as
        # beyond float32 with a warning (info reports that) and render finds no light left
        info_expect = (OK, FILE)
        cases.append(_gltf_case("emitter-overflow", f"gltf-lamp-{label}", None, (FILE,), "gltf",
                                {"lamp_pos": lamp}, "render"))
        cases.append(_gltf_case("emitter-overflow", f"gltf-lamp-{label}", None, info_expect, "gltf",
                                {"lamp_pos": lamp}, "info", warn_if_ok=True))
        files = tiny_obj(lamp=lamp)
        cases.append(_case("emitter-overflow", f"obj-lamp-{label}", files, render_args("scene.obj"), (FILE,)))
        cases.append(_case("emitter-overflow", f"obj-lamp-{label}-info", files, ["info", "scene.obj"], info_expect,
                           warn_if_ok=True))
    for label, ke, expect, warn in (("Ke-inf", "inf inf inf", (FILE,), False), ("Ke-1e39", "1e39 1e39 1e39", (FILE,), False),
                                    ("Ke-nan", "nan nan nan", (OK, FILE), True), ("Ke-negative", "-1 -1 -1", (OK, FILE), True),
                                    ("Ke-one-inf", "1 inf 1", (FILE,), False)):
        files = tiny_obj(lamp_extra=f"Ke {ke}")
        cases.append(_case("emitter-nonfinite", f"mtl-{label}", files, render_args("scene.obj"), expect, warn_if_ok=warn))
        cases.append(_case("emitter-nonfinite", f"mtl-{label}-info", files, ["info", "scene.obj"], expect, warn_if_ok=warn))
    lamp = ("materials", 1)
    for label, path, value, expect, warn in (
            ("emissiveStrength-1e39", lamp + ("extensions", "KHR_materials_emissive_strength", "emissiveStrength"), 1e39, (FILE,), False),
            ("emissiveStrength-inf", lamp + ("extensions", "KHR_materials_emissive_strength", "emissiveStrength"), math.inf, (FILE,), False),
            ("emissiveStrength-nan", lamp + ("extensions", "KHR_materials_emissive_strength", "emissiveStrength"), math.nan, (OK, FILE), True),
            ("emissiveStrength-negative", lamp + ("extensions", "KHR_materials_emissive_strength", "emissiveStrength"), -5.0, (OK, FILE), True),
            ("emissiveFactor-1e39", lamp + ("emissiveFactor",), [1e39, 1.0, 1.0], (OK, FILE), True),  # [0, 1]: clamp
            ("emissiveFactor-negative", lamp + ("emissiveFactor",), [-1.0, 1.0, 0.0], (OK, FILE), True),
            ("emissiveFactor-nan", lamp + ("emissiveFactor",), [math.nan, 1.0, 1.0], (OK, FILE), True)):
        cases += _both("emitter-nonfinite", label, _set(path, value), expect, warn_if_ok=warn)
    lights = ("extensions", "KHR_lights_punctual", "lights", 0)
    for label, key, value, expect, warn in (
            ("intensity-1e39", "intensity", 1e39, (FILE,), False),
            ("intensity-inf", "intensity", math.inf, (FILE,), False),
            ("color-1e39", "color", [1e39, 1.0, 1.0], (OK, FILE), True),  # a colour in [0, 1]: may be clamped
            ("intensity-negative", "intensity", -5.0, (OK, FILE), True),
            ("intensity-nan", "intensity", math.nan, (OK, FILE), True),
            ("color-negative", "color", [-1.0, 1.0, 1.0], (OK, FILE), True),
            ("color-nan", "color", [math.nan, 1.0, 1.0], (OK, FILE), True),
            ("range-negative", "range", -1.0, (OK, FILE), True),
            ("range-nan", "range", math.nan, (OK, FILE), True)):
        cases += _both("punctual-light-bad-value", label, _set(lights + (key,), value), expect,
                       build={"punctual": True}, warn_if_ok=warn)
    cases += _both("punctual-light-bad-value", "spot-cone-nan",
                   lambda h: h["extensions"]["KHR_lights_punctual"]["lights"][0].update(
                       type="spot", spot={"innerConeAngle": math.nan, "outerConeAngle": 0.5}),
                   (OK, FILE), build={"punctual": True}, warn_if_ok=True)
    # the lamp placed by a node far away or scaled so that its area overflows
    cases.append(_gltf_case("emitter-overflow", "lamp-node-scale-1e30", _set(("nodes", 1, "scale"), [1e30, 1.0, 1e30]),
                            (FILE,), cmd="render"))
    cases.append(_gltf_case("emitter-overflow", "lamp-node-scale-1e30", _set(("nodes", 1, "scale"), [1e30, 1.0, 1e30]),
                            (OK, FILE), cmd="info", warn_if_ok=True))
    # area within float32 but pi x area x Le beyond POWER_LIMIT: an error naming the emitter, info too
    cases += _both("emitter-overflow", "lamp-node-scale-1e10", _set(("nodes", 1, "scale"), [1e10, 1.0, 1e10]), (FILE,))
    cases += _both("emitter-overflow", "lamp-node-translation-1e39",
                   _set(("nodes", 1, "translation"), [1e39, 0.0, 0.0]), (FILE,))
    return cases


def shape_cases():
    """glTF JSON of the wrong shape or type."""
    cases = []
    top = [("top-array", []), ("top-string", "scene"), ("top-null", None), ("top-number", 42),
           ("top-true", True), ("top-empty-object", {})]
    for label, value in top:
        for fmt in ("gltf", "glb"):
            data = json.dumps(value).encode()
            scene = f"scene.{fmt}"
            if fmt == "glb":
                data = glb_bytes(None, b"", data)
            cases.append(_case("gltf-wrong-shape", f"{label}[{fmt}]", {scene: data}, render_args(scene), (FILE,)))
            cases.append(_case("gltf-wrong-shape", f"{label}[{fmt},info]", {scene: data}, ["info", scene], (FILE,)))
    wrong = [
        ("asset-string", ("asset",), "2.0"),
        ("asset-missing", ("asset",), "__del__"),
        ("asset-version-number", ("asset", "version"), 2.0),
        ("asset-version-1", ("asset", "version"), "1.0"),
        ("scenes-object", ("scenes",), {"nodes": [0]}),
        ("scene-index-99", ("scene",), 99),
        ("scene-index-string", ("scene",), "0"),
        ("scene-index-negative", ("scene",), -1),
        ("scene-nodes-out-of-range", ("scenes", 0, "nodes"), [0, 1, 99]),
        ("scene-nodes-string", ("scenes", 0, "nodes"), "0"),
        ("nodes-object", ("nodes",), {"0": {"mesh": 0}}),
        ("node-is-number", ("nodes", 0), 5),
        ("node-mesh-99", ("nodes", 0, "mesh"), 99),
        ("node-mesh-string", ("nodes", 0, "mesh"), "0"),
        ("node-mesh-negative", ("nodes", 0, "mesh"), -2),
        ("node-children-99", ("nodes", 0, "children"), [99]),
        ("node-children-self", ("nodes", 0, "children"), [0]),
        ("node-children-string", ("nodes", 0, "children"), "1"),
        ("node-camera-99", ("nodes", 2, "camera"), 99),
        ("node-camera-string", ("nodes", 2, "camera"), "0"),
        ("meshes-object", ("meshes",), {"room": {}}),
        ("primitives-string", ("meshes", 0, "primitives"), "x"),
        ("primitive-attributes-missing", ("meshes", 0, "primitives", 0, "attributes"), "__del__"),
        ("primitive-attributes-list", ("meshes", 0, "primitives", 0, "attributes"), [0]),
        ("POSITION-99", ("meshes", 0, "primitives", 0, "attributes", "POSITION"), 99),
        ("POSITION-string", ("meshes", 0, "primitives", 0, "attributes", "POSITION"), "0"),
        ("indices-accessor-99", ("meshes", 0, "primitives", 0, "indices"), 99),
        ("indices-accessor-float", ("meshes", 0, "primitives", 0, "indices"), 3.5),
        ("mode-string", ("meshes", 0, "primitives", 0, "mode"), "4"),
        ("materials-object", ("materials",), {"white": {}}),
        ("material-is-string", ("materials", 0), "white"),
        ("pbr-is-list", ("materials", 0, "pbrMetallicRoughness"), [1, 2]),
        ("baseColorFactor-2-items", ("materials", 0, "pbrMetallicRoughness", "baseColorFactor"), [1.0, 1.0]),
        ("baseColorFactor-string", ("materials", 0, "pbrMetallicRoughness", "baseColorFactor"), "white"),
        ("emissiveFactor-2-items", ("materials", 1, "emissiveFactor"), [1.0, 1.0]),
        ("emissiveFactor-strings", ("materials", 1, "emissiveFactor"), ["1", "1", "1"]),
        ("metallicFactor-null", ("materials", 0, "pbrMetallicRoughness", "metallicFactor"), None),
        ("metallicFactor-string", ("materials", 0, "pbrMetallicRoughness", "metallicFactor"), "0"),
        ("roughnessFactor-list", ("materials", 0, "pbrMetallicRoughness", "roughnessFactor"), [1.0]),
        ("emissiveStrength-string", ("materials", 1, "extensions", "KHR_materials_emissive_strength",
                                     "emissiveStrength"), "10"),
        ("extensions-list", ("materials", 1, "extensions"), ["KHR_materials_emissive_strength"]),
        ("alphaMode-number", ("materials", 0, "alphaMode"), 1),
        ("alphaCutoff-string", ("materials", 0, "alphaCutoff"), "half"),
        ("ior-string", ("materials", 0, "extensions"), {"KHR_materials_ior": {"ior": "1.5"}}),
        ("transmission-string", ("materials", 0, "extensions"),
         {"KHR_materials_transmission": {"transmissionFactor": "1"}}),
        ("material-index-string", ("meshes", 0, "primitives", 0, "material"), "0"),
        ("camera-yfov-missing", ("cameras", 0, "perspective", "yfov"), "__del__"),
        ("camera-yfov-string", ("cameras", 0, "perspective", "yfov"), "0.9"),
        ("camera-yfov-zero", ("cameras", 0, "perspective", "yfov"), 0.0),
        ("camera-yfov-negative", ("cameras", 0, "perspective", "yfov"), -0.9),
        ("camera-yfov-nan", ("cameras", 0, "perspective", "yfov"), math.nan),
        ("camera-yfov-inf", ("cameras", 0, "perspective", "yfov"), math.inf),
        ("camera-perspective-missing", ("cameras", 0, "perspective"), "__del__"),
        ("camera-perspective-string", ("cameras", 0, "perspective"), "wide"),
        ("camera-is-number", ("cameras", 0), 7),
        ("cameras-object", ("cameras",), {"a": {}}),
        ("camera-ortho-ymag-string", ("cameras", 0),
         {"type": "orthographic", "orthographic": {"xmag": 1.0, "ymag": "1", "znear": 0.01, "zfar": 100.0}}),
        ("camera-ortho-xmag-nan", ("cameras", 0),
         {"type": "orthographic", "orthographic": {"xmag": math.nan, "ymag": 1.0, "znear": 0.01, "zfar": 100.0}}),
        ("camera-ortho-missing", ("cameras", 0), {"type": "orthographic"}),
        ("accessors-object", ("accessors",), {"0": {}}),
        ("accessor-componentType-9999", ("accessors", 0, "componentType"), 9999),
        ("accessor-type-VEC9", ("accessors", 0, "type"), "VEC9"),
        ("accessor-count-string", ("accessors", 0, "count"), "8"),
        ("accessor-count-huge", ("accessors", 0, "count"), 10 ** 9),
        ("accessor-byteOffset-negative", ("accessors", 0, "byteOffset"), -4),
        ("accessor-byteOffset-huge", ("accessors", 0, "byteOffset"), 10 ** 6),
        ("bufferViews-object", ("bufferViews",), {"0": {}}),
        ("bufferView-buffer-99", ("bufferViews", 0, "buffer"), 99),
        ("bufferView-byteLength-negative", ("bufferViews", 0, "byteLength"), -1),
        ("bufferView-byteLength-huge", ("bufferViews", 0, "byteLength"), 10 ** 9),
        ("bufferView-byteOffset-huge", ("bufferViews", 0, "byteOffset"), 10 ** 9),
        ("bufferView-byteStride-1", ("bufferViews", 0, "byteStride"), 1),
        ("bufferView-byteStride-string", ("bufferViews", 0, "byteStride"), "12"),
        ("buffers-object", ("buffers",), {"0": {}}),
        ("buffer-byteLength-string", ("buffers", 0, "byteLength"), "x"),
        ("buffer-uri-number", ("buffers", 0, "uri"), 5),
        ("buffer-uri-missing-file", ("buffers", 0, "uri"), "missing.bin"),
        ("buffer-uri-bad-base64", ("buffers", 0, "uri"), "data:application/octet-stream;base64,@@@!"),
        ("buffer-uri-no-comma", ("buffers", 0, "uri"), "data:application/octet-stream;base64"),
        ("buffers-missing", ("buffers",), "__del__"),
        ("extensions-lights-string", ("extensions",), {"KHR_lights_punctual": {"lights": "bulb"}}),
        ("node-light-99", ("nodes", 2, "extensions"), {"KHR_lights_punctual": {"light": 99}}),
        ("node-light-string", ("nodes", 2, "extensions"), {"KHR_lights_punctual": {"light": "0"}}),
        ("light-intensity-string", ("extensions",), {"KHR_lights_punctual": {"lights": [
            {"type": "point", "intensity": "10"}]}}),
        ("light-color-2-items", ("extensions",), {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1.0, 1.0]}]}}),
    ]
    for label, path, value in wrong:
        mutate = _set(path, value)
        if label.startswith(("light-", "extensions-lights")):
            def mutate(h, base=mutate):  # and a node that uses light 0
                base(h)
                h["nodes"][2]["extensions"] = {"KHR_lights_punctual": {"light": 0}}
        cases += _both("gltf-wrong-type", label, mutate, (FILE,))
    cases += _both("gltf-wrong-type", "buffers-missing", _set(("buffers",), "__del__"), (FILE,), fmts=("glb",))
    # a GLB with the BIN chunk but without the 'buffers' array (the issue's case)
    return cases


def texture_cases():
    cases = []
    tex = {"texture": True}
    pbr = ("materials", 0, "pbrMetallicRoughness", "baseColorTexture")
    invalid = [
        ("texture-index-99", pbr + ("index",), 99),
        ("texture-index-negative", pbr + ("index",), -1),
        ("textures-source-99", ("textures", 0, "source"), 99),
        ("textures-sampler-99", ("textures", 0, "sampler"), 99),
        ("image-bufferView-99", ("images", 0, "bufferView"), 99),
        ("image-empty-object", ("images", 0), {}),
        ("texCoord-5", pbr + ("texCoord",), 5),
        ("sampler-wrapS-12345", ("samplers", 0, "wrapS"), 12345),
        ("texture-transform-rotation-nan", pbr + ("extensions",),
         {"KHR_texture_transform": {"rotation": math.nan}}),
        ("texture-transform-offset-nan", pbr + ("extensions",),
         {"KHR_texture_transform": {"offset": [math.nan, 0.0]}}),
    ]
    for label, path, value in invalid:
        # a broken texture reference: an error, or the texture skipped with a warning
        cases += _both("gltf-index-out-of-range" if "99" in label or "negative" in label else "gltf-texture-bad",
                       label, _set(path, value), (OK, FILE), build=tex, warn_if_ok=True, fmts=("gltf", "glb"))
    wrong = [
        ("texture-index-string", pbr + ("index",), "0"),
        ("texCoord-string", pbr + ("texCoord",), "0"),
        ("textures-source-string", ("textures", 0, "source"), "0"),
        ("sampler-string", ("textures", 0, "sampler"), "0"),
        ("texture-transform-offset-3", pbr + ("extensions",), {"KHR_texture_transform": {"offset": [0.0, 0.0, 0.0]}}),
        ("texture-transform-scale-string", pbr + ("extensions",), {"KHR_texture_transform": {"scale": "2"}}),
        ("texture-transform-scale-1", pbr + ("extensions",), {"KHR_texture_transform": {"scale": [2.0]}}),
        ("image-uri-number", ("images", 0), {"uri": 5}),
        ("textures-object", ("textures",), {"0": {"source": 0}}),
        ("samplers-object", ("samplers",), {"0": {}}),
        ("images-object", ("images",), {"0": {}}),
    ]
    for label, path, value in wrong:
        cases += _both("gltf-wrong-type", label, _set(path, value), (FILE,), build=tex, fmts=("gltf", "glb"))
    # image bytes that are not an image / a truncated PNG / a decompression bomb
    for label, data in (("garbage", b"not an image at all"), ("truncated-png", WHITE_PNG[:40]),
                        ("bomb-header-100000", bomb_header_png())):
        header, blob = tiny_gltf(texture=True, image="data:image/png;base64," + base64.b64encode(data).decode())
        files = {"scene.gltf": gltf_bytes(header, blob)}
        cases.append(_case("image-bad-content", f"{label}", files, render_args("scene.gltf"), (OK, FILE), warn_if_ok=True))
    header, blob = tiny_gltf(texture=True, image="big.png")
    cases.append(_case("image-too-many-pixels", "gltf-12000x12000-png", {"scene.gltf": gltf_bytes(header, blob),
                                                                          "big.png": huge_png()},
                       render_args("scene.gltf"), (OK, FILE), warn_if_ok=True))
    cases.append(_case("image-too-many-pixels", "obj-12000x12000-png", {**tiny_obj(texture="big.png"), "big.png": huge_png()},
                       render_args("scene.obj"), (OK, FILE), warn_if_ok=True))
    # UV accessor (read by the project, not trimesh) with a negative count or of type SCALAR
    uv = ("accessors", 2)
    for label, key, value in (("uv-count-negative", "count", -1), ("uv-type-SCALAR", "type", "SCALAR"),
                              ("uv-count-huge", "count", 10 ** 9), ("uv-componentType-bad", "componentType", 1),
                              ("uv-bufferView-99", "bufferView", 99), ("uv-byteOffset-huge", "byteOffset", 10 ** 7)):
        cases += _both("gltf-uv-accessor-bad", label, _set(uv + (key,), value), (FILE,), build=tex, fmts=("gltf", "glb"))
    cases += _both("gltf-uv-accessor-bad", "uv-count-4-of-8", _set(uv + ("count",), 4), (OK, FILE), build=tex,
                   warn_if_ok=True)
    # sparse accessors: on the UV accessor (project) and on POSITION (trimesh)
    good = {"count": 2, "indices": {"bufferView": 6, "componentType": 5123},
            "values": {"bufferView": 7}}
    sparse_bad = [
        ("indices-bufferView-99", {**good, "indices": {"bufferView": 99, "componentType": 5123}}),
        ("values-bufferView-99", {**good, "values": {"bufferView": 99}}),
        ("indices-out-of-range", {**good, "count": 3}),            # the third index is 999
        ("count-negative", {**good, "count": -1}),
        ("count-huge", {**good, "count": 10 ** 8}),
        ("indices-componentType-float", {**good, "indices": {"bufferView": 6, "componentType": 5126}}),
        ("indices-missing", {"count": 2, "values": {"bufferView": 7}}),
        ("sparse-string", "sparse"),
        ("values-byteOffset-huge", {**good, "values": {"bufferView": 7, "byteOffset": 10 ** 6}}),
    ]
    for label, sparse in sparse_bad:
        cases += _both("gltf-sparse-bad", f"uv-{label}", _set(uv + ("sparse",), sparse), (FILE,), build=tex)
        cases += _both("gltf-sparse-bad", f"position-{label}", _set(("accessors", 0, "sparse"), sparse), (FILE,))
    cases += _both("gltf-sparse-valid", "uv-sparse-ok", _set(uv + ("sparse",), good), (OK,), build=tex)
    return cases


def index_cases():
    cases = []
    for label, build in (("index-999", {"room_idx": ROOM_IDX[:-1] + [999]}),
                         ("index-65535", {"room_idx": [65535] + ROOM_IDX[1:]}),
                         ("lamp-index-999", {"lamp_idx": LAMP_IDX[:-1] + [999]})):
        cases += _both("gltf-index-out-of-range", label, None, (FILE,), build=build, fmts=("gltf", "glb"))
    cases += _both("gltf-index-out-of-range", "POSITION-count-negative", _set(("accessors", 0, "count"), -5), (FILE,),
                   fmts=("gltf", "glb"))
    cases += _both("gltf-index-out-of-range", "POSITION-count-3-of-8", _set(("accessors", 0, "count"), 3), (FILE,))
    cases += _both("gltf-index-out-of-range", "indices-count-negative", _set(("accessors", 3, "count"), -3), (FILE,))
    cases += _both("gltf-index-out-of-range", "material-99", _set(("meshes", 0, "primitives", 0, "material"), 99),
                   (OK, FILE), warn_if_ok=True)
    cases += _both("gltf-index-out-of-range", "mode-99", _set(("meshes", 0, "primitives", 0, "mode"), 99),
                   (OK, FILE), warn_if_ok=True)
    # OBJ faces
    for label, line, expect in (("face-index-0", "f 0 1 2", (FILE,)), ("face-index-999", "f 1 2 999", (FILE,)),
                                ("face-index-minus-999", "f 1 2 -999", (FILE,)),
                                ("face-index-2pow70", f"f 1 2 {2 ** 70}", (FILE,)),
                                ("face-index-text", "f a b c", (FILE,)),
                                ("face-two-vertices", "f 1 2", (OK, FILE)),
                                ("face-uv-index-999", "f 1/999 2/999 3/999", (OK, FILE))):
        files = tiny_obj(obj_extra=line)
        cases.append(_case("obj-index-out-of-range", label, files, render_args("scene.obj"), expect))
    return cases


def transform_cases():
    """Zero scale and zero matrices are valid glTF (a hidden part); nothing remaining is an error."""
    cases = []
    zero_m = [0.0] * 16
    for label, hidden in (("scale-000", {"scale": [0.0, 0.0, 0.0]}), ("scale-110", {"scale": [1.0, 1.0, 0.0]}),
                          ("matrix-all-zero", {"matrix": zero_m}), ("scale-mirrored", {"scale": [-1.0, 1.0, 1.0]})):
        cases += _both("node-zero-scale-valid", f"hidden-{label}", None, (OK,), build={"hidden": hidden},
                       fmts=("gltf", "glb"))

    def all_zero(h):
        h["nodes"][0]["scale"] = [0.0, 0.0, 0.0]
        h["nodes"][1]["matrix"] = [0.0] * 16
    cases += _both("node-zero-scale-empty", "everything-scaled-to-zero", all_zero, (FILE,))
    cases.append(_gltf_case("node-zero-scale-empty", "lamp-scaled-to-zero", _set(("nodes", 1, "scale"), [0.0, 0.0, 0.0]),
                            (OK,)))  # no emitter left: lit by the default light (render/default_light.py)
    cases.append(_gltf_case("node-zero-scale-empty", "lamp-scaled-to-zero-no-default", _set(("nodes", 1, "scale"),
                                                                                           [0.0, 0.0, 0.0]),
                            (FILE,), extra=("--no-default-light",)))  # the usual 'no light' error
    cases.append(_gltf_case("node-zero-scale-valid", "lamp-zero-with-background",
                            _set(("nodes", 1, "scale"), [0.0, 0.0, 0.0]), (OK,), extra=("--background", "1,1,1")))
    for label, key, value, expect, warn in (
            ("matrix-nan", "matrix", [math.nan] + [0.0] * 15, (OK, FILE), True),
            ("matrix-15-items", "matrix", [1.0] * 15, (FILE,), False),
            ("matrix-string", "matrix", "identity", (FILE,), False),
            ("rotation-zero-quaternion", "rotation", [0.0, 0.0, 0.0, 0.0], (OK, FILE), True),
            ("rotation-nan", "rotation", [math.nan, 0.0, 0.0, 1.0], (OK, FILE), True),
            ("translation-2-items", "translation", [1.0, 2.0], (FILE,), False),
            ("translation-string", "translation", "0 0 0", (FILE,), False),
            ("scale-inf", "scale", [math.inf, 1.0, 1.0], (OK, FILE), True)):
        cases += _both("node-transform-bad", label, _set(("nodes", 4, key), value), expect,
                       build={"hidden": {}}, warn_if_ok=warn)
    return cases


def mtl_obj_cases():
    cases = []
    for label, line in (("illum-nan", "illum nan"), ("illum-1e999", "illum 1e999"), ("illum-inf", "illum inf"),
                        ("illum-text", "illum bright"), ("illum-2.5", "illum 2.5"),
                        ("Kd-nan", "Kd nan nan nan"), ("Kd-negative", "Kd -1 0.5 0.5"), ("Kd-1e39", "Kd 1e39 1 1"),
                        ("Ns-nan", "Ns nan"), ("Ns-1e39", "Ns 1e39"), ("Ni-nan", "Ni nan"), ("d-nan", "d nan"),
                        ("Tr-nan", "Tr nan"), ("Ks-nan", "Ks nan nan nan"), ("Kd-text", "Kd red green blue"),
                        ("map_Kd-no-file", "map_Kd"), ("map_Kd-scale-nan", "map_Kd -s nan nan 1 tex.png"),
                        ("map_Kd-offset-1e39", "map_Kd -o 1e39 0 0 tex.png")):
        files = {**tiny_obj(mtl_extra=line), "tex.png": WHITE_PNG}
        cases.append(_case("mtl-bad-value", label, files, render_args("scene.obj"), (OK, FILE),
                           warn_if_ok=label != "Ns-1e39"))  # a huge exponent is a mirror, not an error
        if label.startswith("illum"):
            cases.append(_case("mtl-bad-value", label + "-info", files, ["info", "scene.obj"], (OK, FILE), warn_if_ok=True))
    room_bad = list(ROOM_POS)
    for label, vertex, expect in (("v-nan", (math.nan, 0, 0), (OK, FILE)), ("v-inf", (math.inf, 0, 0), (OK, FILE)),
                                  ("v-1e39", (1e39, 0, 0), (OK, FILE)), ("v-3e38", (3e38, 0, 0), (OK, FILE))):
        room = [vertex] + room_bad[1:]
        files = tiny_obj(room=room)
        cases.append(_case("obj-bad-vertex", label, files, render_args("scene.obj"), expect, warn_if_ok="3e38" not in label))
    for label, extra in (("vt-nan", "vt nan nan"), ("vn-nan", "vn nan nan nan"), ("v-two-coords", "v 1 2"),
                         ("nul-bytes", "\x00\x00\x00"), ("mtllib-no-name", "mtllib"), ("usemtl-no-name", "usemtl"),
                         ("continuation-at-eof", "v 1 2 \\")):
        cases.append(_case("obj-bad-line", label, tiny_obj(obj_extra=extra), render_args("scene.obj"), (OK, FILE)))
    # UTF-8 byte-order marks and CRLF: valid files, must render
    for label, kw in (("bom-obj", {"bom_obj": True}), ("bom-mtl", {"bom_mtl": True}),
                      ("bom-both", {"bom_obj": True, "bom_mtl": True}), ("bom-crlf", {"bom_obj": True, "bom_mtl": True,
                                                                                     "crlf": True}),
                      ("crlf", {"crlf": True})):
        cases.append(_case("utf8-bom-valid", label, tiny_obj(**kw), render_args("scene.obj"), (OK,)))
    header, blob = tiny_gltf()
    # glTF writers must not add a BOM, readers may ignore one (glTF 2.0, "JSON encoding"): read it
    cases.append(_case("utf8-bom-valid", "bom-gltf", {"scene.gltf": b"\xef\xbb\xbf" + gltf_bytes(header, blob)},
                       render_args("scene.gltf"), (OK,)))
    # not scenes at all
    for label, name, data in (("empty-obj", "scene.obj", b""), ("empty-gltf", "scene.gltf", b""),
                              ("empty-glb", "scene.glb", b""), ("binary-obj", "scene.obj", bytes(range(256)) * 8),
                              ("png-as-gltf", "scene.gltf", WHITE_PNG), ("glb-magic-only", "scene.glb", b"glTF"),
                              ("latin1-obj", "scene.obj", tiny_obj()["scene.obj"] + b"# caf\xe9\n")):
        files = {**tiny_obj(), name: data} if name == "scene.obj" else {name: data}
        cases.append(_case("not-a-scene", label, files, render_args(name), (FILE,) if "latin1" not in label else (OK,)))
    return cases


def glb_container_cases():
    cases = []
    header, blob = tiny_gltf()
    good = glb_bytes(header, blob)
    for label, data in (("version-1", good[:4] + struct.pack("<I", 1) + good[8:]),
                        ("json-chunk-length-huge", good[:12] + struct.pack("<I", 2 ** 31 - 1) + good[16:]),
                        ("json-chunk-type-wrong", good[:16] + b"BIN\x00" + good[20:]),
                        ("bin-chunk-truncated", good[:-40]),
                        ("no-bin-chunk", glb_bytes(header, b"")),
                        ("bin-chunk-length-huge", _patch_bin_length(good, 2 ** 31))):
        cases.append(_case("glb-container-bad", label, {"scene.glb": data}, render_args("scene.glb"), (FILE,)))
        cases.append(_case("glb-container-bad", label + "-info", {"scene.glb": data}, ["info", "scene.glb"], (FILE,)))
    # the header's total length disagrees with the file: harmless, a loader may ignore it
    data = good[:8] + struct.pack("<I", 2 ** 31) + good[12:]
    cases.append(_case("glb-container-odd", "length-huge", {"scene.glb": data}, render_args("scene.glb"), (OK, FILE)))
    return cases


def _patch_bin_length(glb: bytes, length: int) -> bytes:
    jlen = struct.unpack_from("<I", glb, 12)[0]
    at = 20 + jlen
    return glb[:at] + struct.pack("<I", length) + glb[at + 4:]


def option_cases():
    """Bad command lines on a scene that renders: exit 2 and one error line."""
    files = tiny_obj()
    bad = [
        ["--width", "0"], ["--width", "-1"], ["--width", "nan"], ["--width", "inf"], ["--width", "abc"],
        ["--width", "1.5"], ["--height", "0"], ["--height", "-16"], ["--height", "nan"],
        ["--spp", "0"], ["--spp", "-1"], ["--spp", "nan"], ["--spp", "inf"],
        ["--time-limit", "0"], ["--time-limit", "-1"], ["--time-limit", "nan"], ["--time-limit", "inf"],
        ["--target-error", "0"], ["--target-error", "-0.1"], ["--target-error", "nan"], ["--target-error", "inf"],
        ["--fov", "0"], ["--fov", "-10"], ["--fov", "180"], ["--fov", "nan"], ["--fov", "inf"], ["--fov", "1e39"],
        ["--threads", "0"], ["--threads", "-1"], ["--threads", "nan"],
        ["--seed", "abc"], ["--seed", "1.5"],
        ["--max-depth", "0"], ["--max-depth", "-2"],
        ["--background", "nan,0,0"], ["--background", "inf,1,1"], ["--background", "1,2"],
        ["--look-from", "nan,0,0", "--look-at", "0,0,0"], ["--look-from", "1,1,1"], ["--look-at", "0,0,0"],
        ["--up", "0,0,0", "--look-from", "0,1,3", "--look-at", "0,1,0"],
        ["--look-from", "0,1,3", "--look-at", "0,1,3"],
        ["--bogus-option"], ["--sampler", "halton"], ["--aov", "depthx"], ["--pdf-convention", "area"],
        ["--parallel", "gpu"], ["--camera", "x"],
        ["--environment", "env.exr", "--background", "1,1,1"],
    ]
    cases = []
    for extra in bad:
        label = " ".join(extra)
        case_files = dict(files)
        if "env.exr" in extra:
            case_files["env.exr"] = exr_bytes(np.ones((4, 8, 3)))
        cases.append(_case("bad-option-value", label, case_files, render_args("scene.obj", *extra), (USAGE,)))
    # a seed outside the generator's range: refused (2), or mapped into it (0)
    for seed in ("-1", str(2 ** 64), str(-(2 ** 70))):
        cases.append(_case("bad-option-seed", f"--seed {seed}", files, render_args("scene.obj", "--seed", seed),
                           (OK, USAGE)))
    for label, args in (("missing-value-width", ["render", "scene.obj", "-o", "out.exr", "--width"]),
                        ("missing-value-o", ["render", "scene.obj", "--quiet", "-o"]),
                        ("missing-scene", ["render"]), ("two-scenes", ["render", "scene.obj", "scene.obj", "-o", "out.exr"]),
                        ("unknown-command", ["renderx", "scene.obj"]), ("no-command", []),
                        ("info-unknown-option", ["info", "--bogus", "scene.obj"]), ("info-missing-scene", ["info"]),
                        ("bench-unknown", ["bench", "nothing"])):
        cases.append(_case("bad-command-line", label, files, args, (USAGE,)))
    # camera indices depend on the scene: a bad one is a bad option (2) or a scene mismatch (1)
    for value in ("-1", "99"):
        cases.append(_case("bad-option-camera", f"--camera {value}", files,
                           render_args("scene.obj", "--camera", value), (FILE, USAGE)))
    cases.append(_case("bad-option-size", "width-height-1e9", files,
                       ["render", "scene.obj", "-o", "out.exr", "--width", "1000000000", "--height", "1000000000",
                        "--spp", "1", "--quiet"], (FILE, USAGE)))
    cases.append(_case("bad-option-output", "output-not-exr", files, render_args("scene.obj", out="out.png"),
                       (FILE, USAGE)))
    return cases


def environment_cases():
    files = tiny_obj()
    ok = exr_bytes(np.full((8, 16, 3), 0.5))
    window = [("window-negative-size", (0, 0, -5, -5)), ("window-huge", (0, 0, 2 ** 30, 2 ** 30)),
              ("window-offset", (100, 100, 107, 115)), ("window-min-int", (-2 ** 31, -2 ** 31, 2 ** 31 - 1, 2 ** 31 - 1))]
    cases = []
    for label, data in ([("garbage", b"this is not an EXR file"), ("truncated", ok[: len(ok) // 2]),
                         ("header-only", ok[:64]), ("empty", b"")]
                        + [(lbl, patch_data_window(ok, box)) for lbl, box in window]):
        cases.append(_case("environment-bad-exr", label, {**files, "env.exr": data},
                           render_args("scene.obj", "--environment", "env.exr"), (FILE,)))
    for label, value, expect, warn in (("values-3e38", 3e38, (OK, FILE), False), ("values-inf", math.inf, (OK, FILE), True),
                                       ("values-nan", math.nan, (OK, FILE), True), ("values-negative", -1.0, (OK, FILE), True)):
        pixels = np.full((8, 16, 3), 0.5)
        pixels[2:4, 3:9] = value
        if value == 3e38:  # everywhere: escaping paths see it
            pixels[:] = value
        cases.append(_case("environment-bad-values", label, {**files, "env.exr": exr_bytes(pixels)},
                           render_args("scene.obj", "--environment", "env.exr"), expect, warn_if_ok=warn))
    cases.append(_case("environment-valid", "tiny-1x1", {**files, "env.exr": exr_bytes(np.ones((1, 1, 3)))},
                       render_args("scene.obj", "--environment", "env.exr"), (OK, FILE)))
    for label, special in (("fifo", ("fifo", "env.exr", None)), ("dev-zero", ("symlink", "env.exr", "/dev/zero")),
                           ("directory", ("dir", "env.exr", None))):
        cases.append(_case("environment-not-regular", label, files, render_args("scene.obj", "--environment", "env.exr"),
                           (FILE,) if label != "directory" else (FILE, USAGE), special=[special],
                           keep=["env.exr"]))
    return cases


def nonregular_cases():
    """Scene files, map_Kd, mtllib, glTF buffers and images that are FIFOs, /dev/zero or directories."""
    cases = []
    kinds = [("fifo", lambda rel: ("fifo", rel, None)), ("dev-zero", lambda rel: ("symlink", rel, "/dev/zero")),
             ("directory", lambda rel: ("dir", rel, None))]
    for kind, make in kinds:
        for scene in ("scene.obj", "scene.gltf", "scene.glb"):
            cases.append(_case("scene-not-regular", f"{kind}-{scene}", {}, render_args(scene), (FILE,),
                               special=[make(scene)], keep=[scene]))
            cases.append(_case("scene-not-regular", f"{kind}-{scene}-info", {}, ["info", scene], (FILE,),
                               special=[make(scene)], keep=[scene]))
        files = tiny_obj(texture="tex.png")
        cases.append(_case("map_Kd-not-regular", kind, files, render_args("scene.obj"), (OK, FILE), warn_if_ok=True,
                           special=[make("tex.png")], keep=["tex.png"]))
        files = tiny_obj()
        cases.append(_case("mtllib-not-regular", kind, {"scene.obj": files["scene.obj"]}, render_args("scene.obj"),
                           (FILE,), special=[make("scene.mtl")], keep=["scene.mtl"]))
        header, blob = tiny_gltf(texture=True, image="tex.png")
        cases.append(_case("gltf-image-not-regular", kind, {"scene.gltf": gltf_bytes(header, blob)},
                           render_args("scene.gltf"), (FILE,), special=[make("tex.png")], keep=["tex.png"]))
        cases.append(_case("gltf-image-not-regular", kind + "-info", {"scene.gltf": gltf_bytes(header, blob)},
                           ["info", "scene.gltf"], (FILE,), special=[make("tex.png")], keep=["tex.png"]))
        header, blob = tiny_gltf()
        cases.append(_case("gltf-buffer-not-regular", kind, {"scene.gltf": gltf_bytes(header, blob, uri="scene.bin")},
                           render_args("scene.gltf"), (FILE,), special=[make("scene.bin")], keep=["scene.bin"]))
    cases.append(_case("scene-missing", "missing.obj", {}, render_args("missing.obj"), (FILE,)))
    cases.append(_case("scene-missing", "unknown-extension", {"scene.txt": b"hello"}, render_args("scene.txt"), (FILE,)))
    cases.append(_case("scene-valid-symlink", "symlink-to-scene", {"real/scene.obj": tiny_obj()["scene.obj"],
                                                                   "real/scene.mtl": tiny_obj()["scene.mtl"]},
                       render_args("scene.obj"), (OK, FILE), special=[("symlink", "scene.obj", "real/scene.obj")]))
    return cases


ESCAPING = ["../secret.png", "%2e%2e/secret.png", "%2E%2E%2Fsecret.png", "/etc/hostname", "../../../etc/passwd",
            "file:///etc/hostname", "sub/../../secret.png", "..%2fsecret.png", "link.png"]


def outside_cases():
    """URIs and paths that leave the scene folder, with a red secret.png beside (outside) it."""
    cases = []
    secret = {"secret.png": SECRET_PNG, "secret.bin": b"\x00" * 4096,
              "secret.mtl": b"newmtl floor\nKd 1 0 0\nKe 5 0 0\nnewmtl light\nKe 50 0 0\n"}
    link = [("symlink", f"{SCENE_DIR}/link.png", "../secret.png"), ("dir", f"{SCENE_DIR}/sub", None)]
    for uri in ESCAPING:
        header, blob = tiny_gltf(texture=True, image=uri)
        files = {**secret, f"{SCENE_DIR}/scene.gltf": gltf_bytes(header, blob)}
        for cmd in ("render", "info"):
            args = render_args("scene.gltf") if cmd == "render" else ["info", "scene.gltf"]
            cases.append(_case("gltf-image-outside-folder", f"{uri}[{cmd}]", files, args, (FILE,), cwd=SCENE_DIR,
                               special=link, secret=True))
        files = {**secret, **{f"{SCENE_DIR}/{k}": v for k, v in tiny_obj(texture=uri.replace("%2e", ".")).items()}}
        cases.append(_case("map_Kd-outside-folder", uri, files, render_args("scene.obj"), (OK, FILE), cwd=SCENE_DIR,
                           special=link, secret=True, warn_if_ok=True))
    # buffers: trimesh refuses to leave the folder already; keep them covered
    for uri in ("../secret.bin", "/etc/hostname", "%2e%2e/secret.bin"):
        header, blob = tiny_gltf()
        files = {**secret, f"{SCENE_DIR}/scene.gltf": gltf_bytes(header, blob, uri=uri)}
        cases.append(_case("gltf-buffer-outside-folder", uri, files, render_args("scene.gltf"), (FILE,), cwd=SCENE_DIR))
    for lib in ("../secret.mtl", "/etc/passwd"):
        obj = tiny_obj(mtllib=lib)["scene.obj"]
        cases.append(_case("mtllib-outside-folder", lib, {**secret, f"{SCENE_DIR}/scene.obj": obj},
                           render_args("scene.obj"), (OK, FILE), cwd=SCENE_DIR, secret=True, warn_if_ok=True))
    return cases


def output_cases():
    files = tiny_obj()
    target = {"target.exr": b"keep me"}
    sized = ["--width", "16", "--height", "16", "--spp", "1", "--quiet"]
    cases = [
        _case("output-not-regular", "o-directory", files, ["render", "scene.obj", "-o", "outdir.exr", *sized], (FILE,),
              special=[("dir", "outdir.exr", None)], keep=["outdir.exr"]),
        _case("output-not-regular", "o-fifo", files, ["render", "scene.obj", "-o", "pipe.exr", *sized], (FILE,),
              special=[("fifo", "pipe.exr", None)], keep=["pipe.exr"]),
        _case("output-not-regular", "o-symlink", {**files, **target}, ["render", "scene.obj", "-o", "link.exr", *sized],
              (FILE,), special=[("symlink", "link.exr", "target.exr")], keep=["link.exr", "target.exr"]),
        _case("output-not-regular", "o-dangling-symlink", files, ["render", "scene.obj", "-o", "link.exr", *sized],
              (FILE,), special=[("symlink", "link.exr", "nowhere.exr")], keep=["link.exr"]),
        _case("output-not-regular", "o-symlink-to-dev-null", files, ["render", "scene.obj", "-o", "null.exr", *sized],
              (FILE,), special=[("symlink", "null.exr", "/dev/null")], keep=["null.exr", "/dev/null"]),
        _case("output-not-regular", "o-char-device", files, ["render", "scene.obj", "-o", "null.exr", *sized], (FILE,),
              special=[("null-device", "null.exr", None)], keep=["null.exr"]),
        _case("output-not-regular", "o-dev-null", files, ["render", "scene.obj", "-o", "/dev/null", *sized],
              (FILE, USAGE), keep=["/dev/null"], temp_dirs=["/dev"]),
        _case("output-not-regular", "preview-char-device", files,
              ["render", "scene.obj", "-o", "out.exr", "--preview", "null.png", *sized], (FILE,),
              special=[("null-device", "null.png", None)], keep=["null.png"]),
        _case("output-not-regular", "preview-fifo", files,
              ["render", "scene.obj", "-o", "out.exr", "--preview", "pipe.png", *sized], (FILE,),
              special=[("fifo", "pipe.png", None)], keep=["pipe.png"]),
        _case("output-not-regular", "preview-directory", files,
              ["render", "scene.obj", "-o", "out.exr", "--preview", "shots.png", *sized], (FILE,),
              special=[("dir", "shots.png", None)], keep=["shots.png"]),
        _case("output-not-regular", "preview-symlink", {**files, "target.png": b"keep me"},
              ["render", "scene.obj", "-o", "out.exr", "--preview", "link.png", *sized], (FILE,),
              special=[("symlink", "link.png", "target.png")], keep=["link.png", "target.png"]),
        _case("output-conflict", "preview-equals-o", files,
              ["render", "scene.obj", "-o", "out.exr", "--preview", "out.exr", *sized], (FILE, USAGE)),
        _case("output-conflict", "preview-equals-o-via-dot", files,
              ["render", "scene.obj", "-o", "out.exr", "--preview", "./out.exr", *sized], (FILE, USAGE)),
        _case("output-missing-dir", "o-in-missing-dir", files, ["render", "scene.obj", "-o", "nodir/out.exr", *sized],
              (FILE,)),
        _case("output-preserved", "old-output-kept-on-bad-scene", {"scene.obj": b"# no faces\n", "out.exr": b"old"},
              ["render", "scene.obj", "-o", "out.exr", *sized], (FILE,), keep=["out.exr"]),
        _case("output-preserved", "old-output-kept-on-bad-option", {**files, "out.exr": b"old"},
              ["render", "scene.obj", "-o", "out.exr", *sized, "--fov", "nan"], (USAGE,), keep=["out.exr"]),
    ]
    return cases


def control_cases():
    """Valid scenes that must render (and be listed): if these fail, every other verdict is suspect."""
    cases = []
    for base in mutant_bases():
        cases.append(_case("valid-control", f"{base.label}[render]", base.files, render_args(base.scene, *base.extra), (OK,)))
        cases.append(_case("valid-control", f"{base.label}[info]", base.files, ["info", base.scene], (OK,)))
    return cases


def hand_made_cases() -> list:
    return (control_cases() + emitter_cases() + shape_cases() + texture_cases() + index_cases() + transform_cases() + mtl_obj_cases()
            + glb_container_cases() + option_cases() + environment_cases() + nonregular_cases() + outside_cases()
            + output_cases())


# ---------------------------------------------------------------------------------------------
# seeded mutants

INTERESTING = [b"-1", b"1e999", b"nan", b"NaN", b"-0", b"999999999999", b"\xff\xff\xff\x7f", b"\x00\x00\x80\x7f",
               b"\x00\x00\xc0\x7f", b"\xff\xff\xff\xff", b"\x00", b"\"", b"{", b"]", b",", b"\n", b"\\", b"\xef\xbb\xbf"]


def mutate_bytes(data: bytes, rng: random.Random):
    """(operation name, mutated bytes)."""
    data = bytearray(data)
    op = rng.choice(["bitflip", "bitflip", "truncate", "insert", "insert-token", "overwrite", "duplicate", "delete"])
    n = len(data)
    if n == 0:
        return "insert", bytes(rng.randbytes(rng.randint(1, 16)))
    if op == "bitflip":
        for _ in range(rng.choice([1, 1, 2, 3, 6, 16])):
            i = rng.randrange(n)
            data[i] ^= 1 << rng.randrange(8)
    elif op == "truncate":
        data = data[: rng.randrange(n)]
    elif op == "insert":
        i = rng.randrange(n + 1)
        data[i:i] = rng.randbytes(rng.randint(1, 16))
    elif op == "insert-token":
        i = rng.randrange(n + 1)
        data[i:i] = rng.choice(INTERESTING)
    elif op == "overwrite":
        i = rng.randrange(n)
        k = rng.randint(1, 8)
        data[i:i + k] = bytes([rng.choice([0x00, 0xFF, 0x7F, 0x80])]) * k
    elif op == "duplicate":
        i = rng.randrange(n)
        k = rng.randint(1, 64)
        j = rng.randrange(n + 1)
        data[j:j] = data[i:i + k]
    else:
        i = rng.randrange(n)
        del data[i:i + rng.randint(1, 32)]
    return op, bytes(data)


def mutate_text_lines(data: bytes, rng: random.Random):
    """OBJ/MTL line-level mutants: delete/duplicate a line, a number replaced by a hostile one."""
    lines = data.decode("utf-8", "replace").splitlines()
    if not lines:
        return "empty", data
    op = rng.choice(["delete-line", "duplicate-line", "number", "number", "number", "swap-keyword"])
    i = rng.randrange(len(lines))
    if op == "delete-line":
        del lines[i]
    elif op == "duplicate-line":
        lines.insert(rng.randrange(len(lines) + 1), lines[i])
    elif op == "number":
        tokens = lines[i].split()
        numeric = [k for k, t in enumerate(tokens) if _is_number(t.split("/")[0])]
        if numeric:
            k = rng.choice(numeric)
            tokens[k] = rng.choice(["nan", "inf", "-inf", "1e39", "-1e39", "1e999", "3e38", "0", "-1", "-0",
                                    "999999", str(2 ** 70), "1e-45", "abc", ""])
            lines[i] = " ".join(tokens)
    else:
        tokens = lines[i].split()
        if tokens:
            tokens[0] = rng.choice(["v", "f", "vt", "vn", "usemtl", "mtllib", "newmtl", "Ke", "Kd", "illum", "map_Kd",
                                    "Ns", "Ni", "d"])
            lines[i] = " ".join(tokens)
    return op, ("\n".join(lines) + "\n").encode()


def _is_number(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def _json_paths(value, path=()):
    yield path, value
    if isinstance(value, dict):
        for k, v in value.items():
            yield from _json_paths(v, path + (k,))
    elif isinstance(value, list):
        for k, v in enumerate(value):
            yield from _json_paths(v, path + (k,))


def _path_text(path):
    return "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path) or "<root>"


def mutate_json(header, rng: random.Random):
    """(operation description, mutated copy) of a glTF JSON document."""
    header = copy.deepcopy(header)
    paths = [(p, v) for p, v in _json_paths(header) if p]
    numbers = [(p, v) for p, v in paths if isinstance(v, (int, float)) and not isinstance(v, bool)]
    ints = [(p, v) for p, v in numbers if isinstance(v, int)]
    op = rng.choice(["delete", "retype", "retype", "out-of-range", "out-of-range", "huge", "negative", "nan"])
    if op in ("huge", "negative", "nan") and numbers:
        path, value = rng.choice(numbers)
    elif op == "out-of-range" and ints:
        path, value = rng.choice(ints)
    else:
        op = op if op in ("delete", "retype") else "retype"
        path, value = rng.choice(paths)
    if op == "delete":
        new = "__del__"
    elif op == "retype":
        choices = ["x", "", None, [], {}, True, 0, -1, 1.5, [0, 0], {"a": 1}, "0"]
        new = rng.choice([c for c in choices if type(c) is not type(value)])
    elif op == "out-of-range":
        new = rng.choice([value + 1, value + 1000, 999999, 2 ** 31, 2 ** 32 + 1, 2 ** 64, -1, -(2 ** 31)])
    elif op == "huge":
        new = rng.choice([1e39, 1e308, 3.4e38, -1e39, 1e300 * 1e10])
    elif op == "negative":
        new = -abs(value) - rng.choice([0, 1, 1e6]) if value != 0 else -1
    else:
        new = rng.choice([math.nan, math.inf, -math.inf])
    _set(path, new)(header)
    return f"{op}@{_path_text(path)}={new if new != '__del__' else ''!r}"[:120], header


@dataclass
class Base:
    """A scene to mutate: its files, the file to mutate, the scene given on the command line."""
    label: str
    files: dict
    scene: str
    targets: list           # files that may be mutated
    extra: tuple = ()


def mutant_bases() -> list:
    bases = []
    cornell = os.path.join(CORNELL_DIR, "cornell-box")
    if os.path.isfile(cornell + ".gltf"):
        bases.append(Base("cornell-box.gltf", {"cornell-box.gltf": _read(cornell + ".gltf")}, "cornell-box.gltf",
                          ["cornell-box.gltf"]))
    if os.path.isfile(cornell + ".obj"):
        bases.append(Base("cornell-box.obj", {"cornell-box.obj": _read(cornell + ".obj"),
                                              "cornell-box.mtl": _read(cornell + ".mtl")},
                          "cornell-box.obj", ["cornell-box.obj", "cornell-box.mtl"]))
    header, blob = tiny_gltf(texture=True, punctual=True)
    bases.append(Base("tiny.gltf", {"scene.gltf": gltf_bytes(header, blob)}, "scene.gltf", ["scene.gltf"]))
    bases.append(Base("tiny.glb", {"scene.glb": glb_bytes(header, blob)}, "scene.glb", ["scene.glb"]))
    header, blob = tiny_gltf(texture=True, image="tex.png")
    bases.append(Base("tiny-external.gltf", {"scene.gltf": gltf_bytes(header, blob, uri="scene.bin"),
                                             "scene.bin": blob, "tex.png": WHITE_PNG},
                      "scene.gltf", ["scene.gltf", "scene.bin", "tex.png"]))
    bases.append(Base("tiny.obj", {**tiny_obj(texture="tex.png"), "tex.png": WHITE_PNG}, "scene.obj",
                      ["scene.obj", "scene.mtl", "tex.png"]))
    header, blob = posed_gltf()
    bases.append(Base("tiny-posed.gltf", {"scene.gltf": gltf_bytes(header, blob)}, "scene.gltf", ["scene.gltf"]))
    for rel, extra in (("Box/Box.glb", ("--background", "1,1,1")), ("BoxTextured/BoxTextured.glb", ("--background", "1,1,1")),
                       ("EmissiveStrengthTest/EmissiveStrengthTest.glb", ())):
        path = shared(rel)
        if path:
            name = os.path.basename(path)
            bases.append(Base(name, {name: _read(path)}, name, [name], extra))
    cams = shared("Cameras/glTF/Cameras.gltf")
    if cams and shared("Cameras/glTF/simpleSquare.bin"):
        bases.append(Base("Cameras.gltf", {"Cameras.gltf": _read(cams), "simpleSquare.bin":
                                           _read(shared("Cameras/glTF/simpleSquare.bin"))},
                          "Cameras.gltf", ["Cameras.gltf", "simpleSquare.bin"], ("--background", "1,1,1")))
    return bases


def mutants(count: int, seed: int) -> list:
    rng = random.Random(seed)
    bases = mutant_bases()
    cases = []
    for i in range(count):
        base = rng.choice(bases)
        target = rng.choice(base.targets)
        data = base.files[target]
        kind = rng.random()
        is_json = target.endswith((".gltf", ".glb"))
        if is_json and kind < 0.5:
            if target.endswith(".glb"):
                header, blob = split_glb(data)
                op, header = mutate_json(header, rng)
                mutated = glb_bytes(None, blob, json.dumps(header).encode())
            else:
                op, header = mutate_json(json.loads(data), rng)
                mutated = json.dumps(header).encode()
            klass = "mutant-json"
        elif target.endswith((".obj", ".mtl")) and kind < 0.5:
            op, mutated = mutate_text_lines(data, rng)
            klass = "mutant-text"
        else:
            op, mutated = mutate_bytes(data, rng)
            klass = "mutant-bytes"
        files = {**base.files, target: mutated}
        cmd = "info" if rng.random() < 0.3 else "render"
        args = render_args(base.scene, *base.extra) if cmd == "render" else ["info", base.scene]
        cases.append(Case(klass, f"{klass}/{base.label}:{target}:{op}#{seed}.{i}[{cmd}]", files, args,
                          frozenset({OK, FILE})))
    return cases


def generate(n_mutants: int, seed: int) -> list:
    return hand_made_cases() + mutants(n_mutants, seed)
