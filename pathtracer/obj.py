"""Wavefront OBJ + MTL reader, tolerant of files as they are found in the wild.

trimesh's OBJ loader (checked with trimesh 5.2) raises on a ``#`` comment after
values or on tabs inside a ``v`` line, keeps ``Kd`` only as 8-bit colour and
loses material names when the ``.mtl`` is missing, so OBJ text is tokenised
here: any whitespace between tokens, trailing comments, ``\\`` line
continuations, negative indices resolved against the vertex count at that
line, polygons fan-triangulated, ``usemtl`` switching anywhere. MTL values are
kept as the exact floats of the file.
"""
from __future__ import annotations

import os
import warnings

import numpy as np

from .errors import SceneError
from .files import SceneFiles, read_regular
from .scene import DEFAULT_ALBEDO, CornerData, KIND_DIELECTRIC, KIND_DIFFUSE, KIND_MIRROR, KIND_PHONG, Materials, build_scene, \
    default_material_row

# MTL keywords read: Kd Ks Ke Ns Ni d Tr Tf illum (mtl_material maps them); others are reported once.
MIRROR_NS = 1000.0     # illum 3/5 with Ns at least this: a perfect mirror tinted by Ks
DEFAULT_GLASS_IOR = 1.5
FLOAT32_MAX = float(np.finfo(np.float32).max)  # numbers are stored as float32: larger ones are errors


def _logical_lines(text: str):
    """Yield (line_number, tokens) with comments stripped and continuations joined."""
    pending, start = "", 0
    for number, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0]
        if not pending:
            start = number
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        tokens = (pending + line).split()
        pending = ""
        if tokens:
            yield start, tokens
    if pending.split():
        yield start, pending.split()


def _floats(values: list, path: str, number: int, count: int, finite: bool = True) -> list:
    """The first `count` values as floats (the file's exact values), finite in float32 unless not
    asked (vertex positions: build_scene drops triangles with a non-finite corner, with a count)."""
    try:
        out = [float(x) for x in values[:count]]
    except ValueError:
        raise SceneError(f"{path}:{number}: expected numbers, got {' '.join(values)!r}") from None
    if finite and not all(abs(x) <= FLOAT32_MAX for x in out):  # NaN fails too
        raise SceneError(f"{path}:{number}: {' '.join(values[:count])!r}: numbers must be finite (in float32)")
    return out


def _text(data: bytes) -> str:
    """OBJ/MTL text: UTF-8 (a byte-order mark dropped), undecodable bytes replaced."""
    return data.decode("utf-8-sig", errors="replace")


def parse_mtl(path: str, files: SceneFiles | None = None) -> dict:
    """Materials of an MTL file: {name: material row}, values as the exact floats of the file.

    The README's numeric rule: every number must be finite; colours and fractions bounded to
    [0, 1] (Kd, Ks, Tf, d, Tr) are clamped with a warning; Ke and Ns must be non-negative."""
    files = files or SceneFiles(path)
    text = _text(files.read(os.path.abspath(path), "material library"))
    fields: dict = {}
    current = None
    ignored = set()
    for number, tokens in _logical_lines(text):
        key, values = tokens[0], tokens[1:]
        if key == "newmtl":
            current = {}
            fields[" ".join(values)] = current
        elif current is None:
            continue
        elif key in ("Kd", "Ks", "Ke", "Tf"):
            if values and values[0] in ("spectral", "xyz"):
                ignored.add(f"{key} {values[0]}")
                continue
            rgb = _floats(values, path, number, 3)
            if len(rgb) == 1:
                rgb = rgb * 3
            if len(rgb) != 3:
                raise SceneError(f"{path}:{number}: {key} needs 1 or 3 numbers")
            if key == "Ke" and min(rgb) < 0:
                raise SceneError(f"{path}:{number}: Ke (emitted radiance) must not be negative")
            current[key] = rgb
        elif key == "map_Kd":
            current[key] = _map_file(values, path, number)
        elif key in ("Ns", "Ni", "d", "Tr", "illum"):
            if not values:
                raise SceneError(f"{path}:{number}: {key} needs a number")
            value = _floats(values, path, number, 1)[0]
            if key == "illum" and value not in range(11):
                raise SceneError(f"{path}:{number}: illum {values[0]} is not an illumination model (0 to 10)")
            if key == "Ns" and value < 0:
                raise SceneError(f"{path}:{number}: Ns (specular exponent) must not be negative")
            current[key] = value
        else:
            ignored.add(key)
    if ignored:
        warnings.warn(f"{path}: ignored MTL field(s): {', '.join(sorted(ignored))}", stacklevel=2)
    return {name: mtl_material(name, f, path) for name, f in fields.items()}


def _map_file(values: list, path: str, number: int) -> dict:
    """A map_* statement: options (-o u v w offset, -s u v w scale; others skipped) and the file."""
    options, k = {"offset": (0.0, 0.0), "scale": (1.0, 1.0)}, 0
    takes = {"-o": 3, "-s": 3, "-t": 3, "-mm": 2, "-bm": 1, "-boost": 1, "-texres": 1, "-blendu": 1,
             "-blendv": 1, "-clamp": 1, "-cc": 1, "-imfchan": 1, "-type": 1}
    while k < len(values) and values[k] in takes:
        name, count = values[k], takes[values[k]]
        numbers = []
        for v in values[k + 1:k + 1 + count]:
            try:
                numbers.append(float(v))
            except ValueError:
                break
        if not all(abs(x) <= FLOAT32_MAX for x in numbers):  # NaN fails too
            raise SceneError(f"{path}:{number}: {name} {' '.join(values[k + 1:k + 1 + len(numbers)])}: "
                             "numbers must be finite (in float32)")
        if name == "-o" and numbers:
            options["offset"] = (numbers[0], numbers[1] if len(numbers) > 1 else 0.0)
        if name == "-s" and numbers:
            options["scale"] = (numbers[0], numbers[1] if len(numbers) > 1 else numbers[0])
        k += 1 + len(numbers) if name in ("-o", "-s", "-t", "-mm") else 1 + count
    if k >= len(values):
        raise SceneError(f"{path}:{number}: map statement without a file name")
    options["file"] = " ".join(values[k:]).replace("\\", "/")  # relative to the MTL file's folder
    options["base"] = os.path.dirname(os.path.abspath(path))
    return options


def _clamp01(rgb, what: str, path: str):
    """The README's rule for bounded colours and fractions: clamped to [0, 1], with a warning."""
    if min(rgb) < 0 or max(rgb) > 1:
        warnings.warn(f"{path}: {what} {list(rgb)} clamped to [0, 1]", stacklevel=3)
    return tuple(min(max(c, 0.0), 1.0) for c in rgb)


def mtl_material(name: str, f: dict, path: str = "") -> dict:
    """One MTL material as a renderer material row (the README's MTL table).

    glass  : illum 4, 6, 7 or 9, or d < 1, or Tr > 0, or Tf given -> smooth dielectric, index Ni
             (1.5 if absent), tinted by Tf
    mirror : illum 3 or 5 with Ns >= 1000 -> perfect mirror tinted by Ks
    phong  : Ks > 0 (illum 2, 3, 5 or none) -> Kd/pi + normalised Phong lobe Ks, exponent Ns
    diffuse: otherwise (and illum 0, 1) -> Kd
    Ke is the emitted radiance in every case.
    """
    # map_Kd is multiplied by Kd (the MTL specification); without Kd the texture is the colour
    kd = _clamp01(f.get("Kd", (1.0, 1.0, 1.0) if "map_Kd" in f else DEFAULT_ALBEDO), f"{name}: Kd", path)
    ks = _clamp01(f.get("Ks", (0.0, 0.0, 0.0)), f"{name}: Ks", path)
    row = {"name": name, "kind": KIND_DIFFUSE, "albedo": kd,
           "emission": tuple(f.get("Ke", (0.0, 0.0, 0.0)))}
    if "map_Kd" in f:
        row["map_Kd"] = f["map_Kd"]
    illum = int(f.get("illum", 2))
    dissolve = _clamp01((f.get("d", 1.0 - f.get("Tr", 0.0)),), f"{name}: d (or 1 - Tr)", path)[0]
    if illum in (4, 6, 7, 9) or dissolve < 1.0 or "Tf" in f:
        ior = f.get("Ni", DEFAULT_GLASS_IOR)
        if ior <= 0:
            raise SceneError(f"{path}: {name}: Ni {ior} is not a refractive index")
        row.update(kind=KIND_DIELECTRIC, ior=ior, specular=_clamp01(f.get("Tf", (1.0, 1.0, 1.0)), f"{name}: Tf", path))
    elif illum in (3, 5) and f.get("Ns", 0.0) >= MIRROR_NS:
        row.update(kind=KIND_MIRROR, specular=ks)
    elif illum >= 2 and max(ks) > 0:
        total = max(a + b for a, b in zip(kd, ks))
        if total > 1:  # Kd + Ks <= 1 keeps the lobe energy-conserving
            warnings.warn(f"{path}: {name}: Kd + Ks exceeds 1; both scaled by {1 / total:.4g}", stacklevel=2)
            kd, ks = tuple(c / total for c in kd), tuple(c / total for c in ks)
        row.update(kind=KIND_PHONG, albedo=kd, specular=ks, exponent=max(f.get("Ns", 0.0), 0.0))
    return row


def _find_mtl(obj_dir: str, values: list) -> list:
    """mtllib may name several files, or one file whose name has spaces."""
    joined = " ".join(values)
    if os.path.isfile(os.path.join(obj_dir, joined)):
        return [joined]
    return values


def parse_obj(path: str, files: SceneFiles | None = None):
    """Read an OBJ file.

    Returns (corners (n, 3, 3) float64, face_material (n,) int32, material rows list,
    vertex normals (n, 3, 3) float64 or None, texture coordinates (n, 3, 2) float64 or None;
    NaN rows where a face gives none).
    """
    files = files or SceneFiles(path)
    reader = _ObjReader(path, files)
    for number, tokens in _logical_lines(_text(read_regular(path, path, files.limits))):
        reader.statement(number, tokens)
    return reader.result()


class _ObjReader:
    """The statements of one OBJ file, accumulated: vertex data, fan-triangulated faces as flat
    index lists (3 per triangle; -1: no normal / texture coordinate), material slots by usemtl
    name, and the MTL libraries read (each once)."""

    def __init__(self, path: str, files: SceneFiles) -> None:
        self.path, self.files = path, files
        self.positions, self.vertex_normals, self.texcoords = [], [], []
        self.faces, self.face_normals, self.face_uvs, self.face_material = [], [], [], []
        self.slot_of_name: dict = {}  # usemtl name -> slot
        self.library: dict = {}
        self.mtl_files: list = []
        self.current_slot = -1  # -1: no usemtl seen yet
        self.bad_corners = 0    # corners naming a normal or uv that does not exist (shaded flat)

    def statement(self, number: int, tokens: list) -> None:
        key, path = tokens[0], self.path
        if key == "v":
            xyz = _floats(tokens[1:], path, number, 3, finite=False)
            if len(xyz) < 3:
                raise SceneError(f"{path}:{number}: a vertex needs 3 coordinates")
            self.positions.append(xyz)
        elif key == "vt":
            uv = _floats(tokens[1:], path, number, 2)
            self.texcoords.append(uv + [0.0] * (2 - len(uv)))
        elif key == "vn":
            xyz = _floats(tokens[1:], path, number, 3)
            if len(xyz) < 3:
                raise SceneError(f"{path}:{number}: a normal needs 3 coordinates")
            self.vertex_normals.append(xyz)
        elif key == "f":
            self._face(number, tokens[1:])
        elif key == "usemtl":
            self.current_slot = self.slot_of_name.setdefault(" ".join(tokens[1:]), len(self.slot_of_name))
        elif key == "mtllib":
            self._mtllib(tokens[1:])

    def _corner(self, text: str, count: int, what: str, number: int) -> int:
        """A normal or uv index of a face corner, -1 (and counted) if it names nothing."""
        if text == "":
            return -1
        try:
            return _resolve(text, count, what, self.path, number)
        except SceneError:
            self.bad_corners += 1  # tolerated: the face is shaded flat / untextured there
            return -1

    def _face(self, number: int, corners: list) -> None:
        ids, tids, nids = [], [], []
        for token in corners:
            parts = token.split("/") + ["", ""]
            ids.append(_resolve(parts[0], len(self.positions), "vertex", self.path, number))
            tids.append(self._corner(parts[1], len(self.texcoords), "texture coordinate", number))
            nids.append(self._corner(parts[2], len(self.vertex_normals), "normal", number))
        for k in range(1, len(ids) - 1):
            self.faces.extend((ids[0], ids[k], ids[k + 1]))
            self.face_normals.extend((nids[0], nids[k], nids[k + 1]))
            self.face_uvs.extend((tids[0], tids[k], tids[k + 1]))
            self.face_material.append(self.current_slot)

    def _mtllib(self, values: list) -> None:
        for name in _find_mtl(self.files.folder, values):
            mtl_path = self.files.resolve(name, "material library")  # under the scene's folder, or refused
            if mtl_path in self.mtl_files:  # each library is read once, however often it is named
                continue
            self.mtl_files.append(mtl_path)
            if os.path.lexists(mtl_path):
                self.library.update(parse_mtl(mtl_path, self.files))
            else:
                warnings.warn(f"{self.path}: material library {name!r} not found; using grey diffuse", stacklevel=4)

    def _rows(self) -> tuple:
        """(material rows in slot order, face_material (n,) int32); unknown names and faces before
        any usemtl get grey diffuse, with a warning."""
        rows, missing = [], []
        for name, slot in sorted(self.slot_of_name.items(), key=lambda item: item[1]):
            rows.append(dict(self.library[name]) if name in self.library else default_material_row(name))
            if name not in self.library:
                missing.append(name)
        if missing and any(os.path.isfile(p) for p in self.mtl_files):
            warnings.warn(f"{self.path}: material(s) {', '.join(missing)} not defined; using grey diffuse",
                          stacklevel=4)
        face_material = np.array(self.face_material, dtype=np.int32)
        if np.any(face_material < 0):
            face_material[face_material < 0] = len(rows)
            rows.append(default_material_row("default"))
            warnings.warn(f"{self.path}: faces without a usemtl material use grey diffuse", stacklevel=4)
        return rows, face_material

    def result(self) -> tuple:
        if not self.faces:
            raise SceneError(f"{self.path}: the OBJ file has no faces")
        if self.bad_corners:
            warnings.warn(f"{self.path}: {self.bad_corners} face corner(s) name a normal or texture coordinate "
                          "that does not exist; ignored there", stacklevel=3)
        rows, face_material = self._rows()
        corners = np.asarray(self.positions, dtype=np.float64)[np.asarray(self.faces, dtype=np.int64)].reshape(-1, 3, 3)
        return (corners, face_material, rows, _per_corner(self.vertex_normals, self.face_normals, 3),
                _per_corner(self.texcoords, self.face_uvs, 2))


def _per_corner(values: list, index: list, width: int):
    """(n, 3, width) float64 per-corner data, NaN rows for triangles with a corner missing (-1), or
    None when the file gives no such data."""
    if not values:
        return None
    ids = np.asarray(index, dtype=np.int64).reshape(-1, 3)
    table = np.vstack([np.asarray(values, dtype=np.float64), np.full((1, width), np.nan)])
    return table[np.where(np.all(ids >= 0, axis=1)[:, None], ids, -1)]


def _resolve(text: str, count: int, what: str, path: str, number: int) -> int:
    """A 1-based (or negative, relative) OBJ index -> 0-based, checked against the count so far."""
    try:
        index = int(text)
    except ValueError:
        raise SceneError(f"{path}:{number}: bad face index {text!r}") from None
    resolved = count + index if index < 0 else index - 1
    if index == 0 or not 0 <= resolved < count:
        raise SceneError(f"{path}:{number}: face index {index} refers to no {what} "
                         f"({count} defined so far)")
    return resolved


def load_obj(path: str, files: SceneFiles | None = None):
    """An OBJ file as a Scene (OBJ has no cameras); files: what it may read (files.SceneFiles)."""
    files = files or SceneFiles(path)
    corners, face_material, rows, normals, uvs = parse_obj(path, files)
    textures = _load_maps(rows, path, files) if uvs is not None else []
    return build_scene(corners, face_material, Materials.from_rows(rows), source=path, textures=textures,
                       corner_data=CornerData(normals=normals, uvs={0: uvs} if uvs is not None else None))


def _load_maps(rows: list, path: str, files: SceneFiles) -> list:
    """Decode map_Kd images (sRGB) into textures; rows get base_tex slots. OBJ texture
    coordinates have v up from the bottom-left: the slot's transform flips them to image rows,
    with the map's -s scale and -o offset: (u, v) -> (s_u u + o_u, 1 - (s_v v + o_v))."""
    from .textures import REPEAT, Texture, decode_image
    textures, cache = [], {}
    for row in rows:
        spec = row.pop("map_Kd", None)
        if spec is None:
            continue
        file = os.path.join(spec["base"], spec["file"])
        if file not in cache:
            if not os.path.lexists(file):
                warnings.warn(f"{path}: texture {file} not found; {row['name']} uses its Kd", stacklevel=3)
                cache[file] = None
                continue
            data = files.read(spec["file"], f"texture of {row['name']}", base=spec["base"])
            rgba = decode_image(data, file, files.limits.max_image_pixels)
            cache[file] = len(textures)
            textures.append(Texture(rgba, REPEAT, REPEAT, name=os.path.basename(file), srgb=True))
        if cache[file] is None:
            continue
        (su, sv), (ou, ov) = spec["scale"], spec["offset"]
        row["base_tex"] = (cache[file], 0, (su, 0.0, ou, 0.0, -sv, 1.0 - ov))
    return textures
