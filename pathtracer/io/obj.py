"""Wavefront OBJ geometry: vertices, faces, normals, uvs, vertex colours, groups of materials
(the MTL library is read by io/mtl.py).
"""
from __future__ import annotations

import os
import warnings

import numpy as np

from pathtracer.core.errors import SceneError
from pathtracer.io.files import SceneFiles, read_regular
from pathtracer.io.mtl import _floats, _logical_lines, _text, mtl_material, parse_mtl
from pathtracer.io.mtl_maps import MAPS, load_maps
from pathtracer.scene.materials import Materials, default_material_row
from pathtracer.scene.scene import CornerData, build_scene
from pathtracer.scene.textures import srgb_to_linear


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
    return _read_obj(path, files or SceneFiles(path)).result()


def _read_obj(path: str, files: SceneFiles) -> "_ObjReader":
    reader = _ObjReader(path, files)
    for number, tokens in _logical_lines(_text(read_regular(path, path, files.limits))):
        reader.statement(number, tokens)
    return reader


class _ObjReader:
    """The statements of one OBJ file, accumulated: vertex data, fan-triangulated faces as flat
    index lists (3 per triangle; -1: no normal / texture coordinate), vertex colours (the
    ``v x y z r g b`` extension), material slots by usemtl name, and the MTL libraries read (each
    once): their fields, made material rows once the OBJ's texture coordinates are known."""

    def __init__(self, path: str, files: SceneFiles) -> None:
        self.path, self.files = path, files
        self.positions, self.vertex_normals, self.texcoords = [], [], []
        self.faces, self.face_normals, self.face_uvs, self.face_material = [], [], [], []
        self.slot_of_name: dict = {}  # usemtl name -> slot
        self.library: dict = {}  # material name -> (parse_mtl fields, MTL path)
        self.color_vertex, self.color_rgb = [], []  # vertices with a colour, and their r g b
        self.mtl_files: list = []
        self.current_slot = -1  # -1: no usemtl seen yet
        self.bad_corners = 0    # corners naming a normal or uv that does not exist (shaded flat)

    def statement(self, number: int, tokens: list) -> None:
        key, path = tokens[0], self.path
        if key == "v":
            xyz = _floats(tokens[1:], path, number, 3, finite=False)
            if len(xyz) < 3:
                raise SceneError(f"{path}:{number}: a vertex needs 3 coordinates")
            self.positions.append(xyz[:3])
            if len(tokens) >= 7:  # v x y z r g b: the vertex-colour extension (MeshLab and others)
                self.color_vertex.append(len(self.positions) - 1)
                self.color_rgb.append(_floats(tokens[4:7], path, number, 3))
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
                self.library.update({k: (f, mtl_path) for k, f in parse_mtl(mtl_path, self.files).items()})
            else:
                warnings.warn(f"{self.path}: material library {name!r} not found; using grey diffuse", stacklevel=4)

    def _rows(self) -> tuple:
        """(material rows in slot order, face_material (n,) int32); unknown names and faces before
        any usemtl get grey diffuse, with a warning. Without texture coordinates (vt) no map is
        read, with a warning when a material has some."""
        rows, missing, untextured = [], [], []
        textured = bool(self.texcoords)
        for name, slot in sorted(self.slot_of_name.items(), key=lambda item: item[1]):
            if name in self.library:
                fields, mtl_path = self.library[name]
                rows.append(mtl_material(name, fields, mtl_path, textured))
                if not textured and any(key in MAPS for key in fields):
                    untextured.append(name)
            else:
                rows.append(default_material_row(name))
                missing.append(name)
        if untextured:
            warnings.warn(f"{self.path}: the OBJ has no texture coordinates (vt); the texture maps of "
                          f"{', '.join(untextured)} are ignored", stacklevel=4)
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

    def corner_colors(self):
        """(n, 3, 4) float64 linear RGBA corner colours (NaN rows: white), or None without colours.
        The extension writes display colours, 0 to 1 from 8-bit sRGB codes (MeshLab): they are
        sRGB-decoded, as glTF COLOR_0 is linear; files with values above 1 wrote the codes
        themselves (0 to 255) and are divided by 255, with a warning."""
        if not self.color_rgb:
            return None
        rgb = np.asarray(self.color_rgb, dtype=np.float64)
        if rgb.max() > 1.0:
            warnings.warn(f"{self.path}: vertex colours above 1 read as 0-255 codes", stacklevel=3)
            rgb = rgb / 255.0
        table = np.full((len(self.positions), 4), np.nan)
        table[self.color_vertex, :3] = srgb_to_linear(np.clip(rgb, 0.0, 1.0))
        table[self.color_vertex, 3] = 1.0
        return table[np.asarray(self.faces, dtype=np.int64)].reshape(-1, 3, 4)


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
    reader = _read_obj(path, files)
    corners, face_material, rows, normals, uvs = reader.result()
    textures = load_maps(rows, path, files)
    return build_scene(corners, face_material, Materials.from_rows(rows), source=path, textures=textures,
                       corner_data=CornerData(normals=normals, uvs={0: uvs} if uvs is not None else None,
                                              colors=reader.corner_colors()))
