"""Wavefront MTL: libraries parsed as the exact floats of the file, and each material mapped to a
row of the material table as exporters and classic scenes write it (mtl_material): the classic
illumination models, map_d cut-outs, bump / norm / map_Ks / map_Ns / map_Ke maps (io/mtl_maps.py
decodes them), and the PBR extension (Pr, Pm, Ps, Pc, Pcr, aniso, anisor, map_Pr, map_Pm,
map_Ps) as the glTF metallic-roughness kinds. Also the tokenising that OBJ text shares.
"""
from __future__ import annotations

import math
import os
import warnings

import numpy as np

from pathtracer.core.errors import NoMeaningHere, SceneError
from pathtracer.io.files import SceneFiles
from pathtracer.io.mtl_maps import MAPS, missing_map
from pathtracer.materials.registry import (
    KIND_DIELECTRIC,
    KIND_DIFFUSE,
    KIND_GLTF,
    KIND_GLTF_LAYERED,
    KIND_GLTF_TRANSMISSION,
    KIND_MIRROR,
    KIND_PHONG,
)
from pathtracer.scene.materials import ALPHA_BLEND, ALPHA_MASK, DEFAULT_ALBEDO

# MTL keywords read (parse_mtl; mtl_material maps them); others are reported once.
COLOUR_KEYS = ("Kd", "Ks", "Ke", "Tf", "Ps")  # 1 (grey) or 3 numbers
SCALAR_KEYS = ("Ns", "Ni", "d", "Tr", "illum", "Pr", "Pm", "Pc", "Pcr", "aniso", "anisor")
# map statement -> its name in the fields (mtl_maps.MAPS: the slot it fills, how its image is read)
MAP_KEYWORDS = {"map_Kd": "map_Kd", "map_Ks": "map_Ks", "map_Ke": "map_Ke", "map_Ns": "map_Ns", "map_d": "map_d",
                "bump": "bump", "map_bump": "bump", "map_Bump": "bump", "norm": "norm", "map_Kn": "norm",
                "map_Pr": "map_Pr", "map_Pm": "map_Pm", "map_Ps": "map_Ps"}
# read and left out without a warning: they do not change a path-traced image (Scene.notes lists them)
NO_MEANING = {"Ka": "Ka (an ambient colour)", "map_Ka": "map_Ka (an ambient texture)"}
PBR_KEYS = ("Pr", "Pm", "Ps", "Pc", "Pcr", "aniso", "anisor", "map_Pr", "map_Pm", "map_Ps")  # -> _pbr_material
MIRROR_NS = 1000.0     # illum 3/5 with Ns at least this: a perfect mirror tinted by Ks
DEFAULT_GLASS_IOR = 1.5
CUTOUT_ALPHA = 0.5     # map_d: coverage below this is cut away (mtl_material says why MASK)
# Pc -> clearcoat (KHR_materials_clearcoat's layer weight): Blender writes Pc = 4 x its Coat Weight and
# reads Coat Weight = Pc / 4, the factor 0.25 that the Disney clearcoat lobe (whose weight the PBR
# extension's Pc is) carries built in; Blender's glTF exporter writes Coat Weight as clearcoatFactor
CLEARCOAT_PER_PC = 0.25
MTL_SHEEN_ROUGHNESS = 0.5  # Ps has no roughness: Blender's default Sheen Roughness (its exporter writes none)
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
    """The materials of an MTL file as {name: fields}: keyword -> its numbers (1 or 3 for colours),
    map statements (under their MAP_KEYWORDS name) -> _map_file options; mtl_material makes rows.

    The numeric rule (docs/usage.md, "Bad input"): every number must be finite; colours and fractions bounded to
    [0, 1] (Kd, Ks, Tf, d, Tr, Pr, Pm, ...) are clamped with a warning (by mtl_material); Ke and Ns
    must be non-negative. Fields not read are listed once in a warning."""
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
        elif key in COLOUR_KEYS:
            if values and values[0] in ("spectral", "xyz"):
                ignored.add(f"{key} {values[0]}")
                continue
            current[key] = _colour(key, values, path, number)
        elif key in MAP_KEYWORDS:
            spec = _map_file(values, path, number)
            if spec["imfchan"] not in (None, "r", "g", "b", "m", "l"):
                ignored.add(f"-imfchan {spec['imfchan']}")
                spec["imfchan"] = None
            current[MAP_KEYWORDS[key]] = spec
        elif key in SCALAR_KEYS:
            current[key] = _scalar(key, values, path, number)
        else:
            ignored.add(key)
    for f in fields.values():  # the classic fields a metallic-roughness material does not read
        if _is_pbr(f):
            unused = ("Ks", "map_Ks", "map_Ns") + (("Ns",) if "Pr" in f or "map_Pr" in f else ())
            ignored.update(f"{k} (with Pr/Pm)" for k in unused if k in f)
    meaningless = sorted(ignored & NO_MEANING.keys())
    ignored.difference_update(meaningless)
    if meaningless:  # Scene.notes, not a warning (core/errors.py NoMeaningHere)
        warnings.warn(NoMeaningHere(f"{path}: {', '.join(NO_MEANING[k] for k in meaningless)}: no meaning in a "
                                    "path tracer, which computes the light an ambient term stands in for"))
    if ignored:
        warnings.warn(f"{path}: ignored MTL field(s): {', '.join(sorted(ignored))}", stacklevel=2)
    return fields


def _colour(key: str, values: list, path: str, number: int) -> list:
    """A colour statement's 1 (grey) or 3 numbers as 3."""
    rgb = _floats(values, path, number, 3)
    if len(rgb) == 1:
        rgb = rgb * 3
    if len(rgb) != 3:
        raise SceneError(f"{path}:{number}: {key} needs 1 or 3 numbers")
    if key == "Ke" and min(rgb) < 0:
        raise SceneError(f"{path}:{number}: Ke (emitted radiance) must not be negative")
    return rgb


def _scalar(key: str, values: list, path: str, number: int) -> float:
    if not values:
        raise SceneError(f"{path}:{number}: {key} needs a number")
    value = _floats(values, path, number, 1)[0]
    if key == "illum" and value not in range(11):
        raise SceneError(f"{path}:{number}: illum {values[0]} is not an illumination model (0 to 10)")
    if key == "Ns" and value < 0:
        raise SceneError(f"{path}:{number}: Ns (specular exponent) must not be negative")
    return value


MAP_TAKES = {"-o": 3, "-s": 3, "-t": 3, "-mm": 2, "-bm": 1, "-boost": 1, "-texres": 1, "-blendu": 1,
             "-blendv": 1, "-clamp": 1, "-cc": 1, "-imfchan": 1, "-type": 1}
WORD_OPTIONS = ("-blendu", "-blendv", "-clamp", "-cc", "-imfchan", "-type")  # take on/off or a letter


def _map_file(values: list, path: str, number: int) -> dict:
    """A map statement: its options (-o u v w offset, -s u v w scale, -bm multiplier, -imfchan
    channel, -clamp on|off; others skipped) and the file."""
    options = {"offset": (0.0, 0.0), "scale": (1.0, 1.0), "bm": 1.0, "imfchan": None, "clamp": False}
    k = 0
    while k < len(values) and values[k] in MAP_TAKES:
        name, count = values[k], MAP_TAKES[values[k]]
        if name in WORD_OPTIONS:
            word = values[k + 1] if k + 1 < len(values) else ""
            if name == "-imfchan":
                options["imfchan"] = word
            elif name == "-clamp":
                options["clamp"] = word == "on"
            k += 2
            continue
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
        if name == "-bm" and numbers:
            options["bm"] = numbers[0]
        k += 1 + len(numbers) if name in ("-o", "-s", "-t", "-mm") else 1 + count
    if k >= len(values):
        raise SceneError(f"{path}:{number}: map statement without a file name")
    options["file"] = " ".join(values[k:]).replace("\\", "/")  # relative to the MTL file's folder
    options["base"] = os.path.dirname(os.path.abspath(path))
    return options


def _clamp01(rgb, what: str, path: str):
    """The rule for bounded colours and fractions (docs/usage.md, "Bad input"): clamped to [0, 1], with a warning."""
    if min(rgb) < 0 or max(rgb) > 1:
        warnings.warn(f"{path}: {what} {list(rgb)} clamped to [0, 1]", stacklevel=3)
    return tuple(min(max(c, 0.0), 1.0) for c in rgb)


def _fraction(f: dict, key: str, default: float, name: str, path: str) -> float:
    """A [0, 1] scalar of the material (clamped with a warning), or `default`."""
    return _clamp01((f.get(key, default),), f"{name}: {key}", path)[0]


def _is_pbr(f: dict) -> bool:
    return any(key in f for key in PBR_KEYS)


def mtl_material(name: str, f: dict, path: str = "", textured: bool = True) -> dict:
    """One MTL material (parse_mtl's fields) as a renderer material row (docs/scene-formats.md's MTL table):
    the PBR extension's metallic-roughness material when it has any of PBR_KEYS (_pbr_material),
    else the classic kinds (_classic_material); Ke is the emitted radiance in every case.

    map_d makes the material a cut-out: alpha_mode MASK, coverage d x the map's one channel, cutoff
    0.5. MTL names no alpha mode, and cut-out masks (Crytek Sponza's *_mask textures) are binary,
    so a threshold draws them as drawn; BLEND would make the filtered edge texels half-transparent
    and cost a random decision per hit. The row's "maps" (map name -> _map_file options) are the
    maps that exist (a missing file: a warning, and the material as without that statement) and
    that its kind reads, none when the OBJ has no texture coordinates (textured False)."""
    f = _usable_maps(name, f, path) if textured else {k: v for k, v in f.items() if k not in MAPS}
    row = _pbr_material(name, f, path) if _is_pbr(f) else _classic_material(name, f, path)
    if "map_d" in f:
        row.update(alpha=_dissolve(f, name, path), alpha_mode=ALPHA_MASK, alpha_cutoff=CUTOUT_ALPHA)
    reads = {"map_Ks": (KIND_PHONG, KIND_MIRROR), "map_Ns": (KIND_PHONG,)}  # the kinds these two apply to
    maps = {k: f[k] for k in MAPS if k in f and row["kind"] in reads.get(k, (row["kind"],))}
    if maps:
        row["maps"] = maps
    return row


def _usable_maps(name: str, f: dict, path: str) -> dict:
    """The fields without the map statements whose file does not exist (with a warning each)."""
    out = dict(f)
    for key in MAPS:
        spec = f.get(key)
        if spec is not None and not os.path.lexists(os.path.join(spec["base"], spec["file"])):
            missing_map(os.path.join(spec["base"], spec["file"]), name, key, path)
            del out[key]
    return out


def _dissolve(f: dict, name: str, path: str) -> float:
    """d, else 1 - Tr, clamped to [0, 1]."""
    return _clamp01((f.get("d", 1.0 - f.get("Tr", 0.0)),), f"{name}: d (or 1 - Tr)", path)[0]


def _albedo(f: dict, name: str, path: str) -> tuple:
    """Kd; 1 with map_Kd alone (the MTL specification multiplies them: the texture is the colour),
    the default grey 0.5 without either (docs/scene-formats.md)."""
    return _clamp01(f.get("Kd", (1.0, 1.0, 1.0) if "map_Kd" in f else DEFAULT_ALBEDO), f"{name}: Kd", path)


def _emission(f: dict) -> tuple:
    """Ke; 1 with map_Ke alone (the texture is the radiance)."""
    return tuple(f.get("Ke", (1.0, 1.0, 1.0) if "map_Ke" in f else (0.0, 0.0, 0.0)))


def _classic_material(name: str, f: dict, path: str) -> dict:
    """The classic illumination models:

    glass  : illum 4, 6, 7 or 9, or d < 1 (or Tr > 0) without map_d -> smooth dielectric, index Ni
             (1.5 if absent), tinted by Tf. Tf alone is only the filter of what d and illum let
             through: 3ds Max and Crytek Sponza write "Tf 1 1 1" on every opaque material.
    mirror : illum 3 or 5 with Ns >= 1000 -> perfect mirror tinted by Ks
    phong  : Ks > 0 (illum 2, 3, 5 or none) -> Kd/pi + normalised Phong lobe Ks, exponent Ns
    diffuse: otherwise (and illum 0, 1) -> Kd
    A map multiplies its factor; without the factor the map is the value (map_Kd: Kd 1, map_Ks: Ks 1).
    """
    kd = _albedo(f, name, path)
    ks = _clamp01(f.get("Ks", (1.0, 1.0, 1.0) if "map_Ks" in f else (0.0, 0.0, 0.0)), f"{name}: Ks", path)
    row = {"name": name, "kind": KIND_DIFFUSE, "albedo": kd, "emission": _emission(f)}
    illum = int(f.get("illum", 2))
    if illum in (4, 6, 7, 9) or (_dissolve(f, name, path) < 1.0 and "map_d" not in f):
        ior = f.get("Ni", DEFAULT_GLASS_IOR)
        if ior <= 0:
            raise SceneError(f"{path}: {name}: Ni {ior} is not a refractive index")
        row.update(kind=KIND_DIELECTRIC, ior=ior, specular=_clamp01(f.get("Tf", (1.0, 1.0, 1.0)), f"{name}: Tf", path))
    elif illum in (3, 5) and f.get("Ns", 0.0) >= MIRROR_NS:
        row.update(kind=KIND_MIRROR, specular=ks)
    elif illum >= 2 and max(ks) > 0:
        total = max(a + b for a, b in zip(kd, ks))
        if total > 1:  # Kd + Ks <= 1 keeps the lobe energy-conserving (for any map values in [0, 1] too)
            warnings.warn(f"{path}: {name}: Kd + Ks exceeds 1; both scaled by {1 / total:.4g}", stacklevel=2)
            kd, ks = tuple(c / total for c in kd), tuple(c / total for c in ks)
        row.update(kind=KIND_PHONG, albedo=kd, specular=ks, exponent=max(f.get("Ns", 0.0), 0.0))
    return row


def _pbr_material(name: str, f: dict, path: str) -> dict:
    """The MTL PBR extension (exocortex's proposal, as tinyobjloader reads it and Blender writes it)
    as a glTF metallic-roughness row: albedo Kd (x map_Kd), roughness Pr (x map_Pr), metallic Pm
    (x map_Pm), ior Ni (1.5 when absent or below 1, as for glTF), emission Ke.

    Defaults: a map alone is the value (Blender omits Pr, Pm, Ps when it writes their map);
    without Pr and map_Pr, roughness is Blender's reading of Ns, 1 - sqrt(Ns / 1000) (the inverse
    of its exporter's Ns = 1000 (1 - roughness)^2), else 1, glTF's default (tinyobjloader's 0
    would make every such material a mirror); metallic 0. Transparency: Tf is the transmission
    (its mean; Blender writes its Transmission Weight there) through the same microfacets,
    refracting with index ior (thin 0); d < 1 without map_d is coverage (alpha BLEND: Blender
    writes its Alpha there); illum is not read (Blender derives it from the values above).
    Layers (kind GLTF_LAYERED when one is non-zero): clearcoat Pc / 4, clearcoat_roughness Pcr,
    sheen_color Ps (x map_Ps, grey or RGB) with sheen_roughness 0.5, anisotropy aniso, rotation
    anisor turns x 2 pi."""
    kd = _albedo(f, name, path)
    ns_roughness = 1.0 - math.sqrt(min(f["Ns"], 1000.0) / 1000.0) if "Ns" in f else 1.0
    row = {"name": name, "kind": KIND_GLTF, "albedo": kd, "emission": _emission(f),
           "roughness": _fraction(f, "Pr", 1.0 if "map_Pr" in f else ns_roughness, name, path),
           "metallic": _fraction(f, "Pm", 1.0 if "map_Pm" in f else 0.0, name, path),
           "ior": f["Ni"] if f.get("Ni", 0.0) >= 1.0 else DEFAULT_GLASS_IOR}
    dissolve = _dissolve(f, name, path)
    if dissolve < 1.0 and "map_d" not in f:
        row.update(alpha=dissolve, alpha_mode=ALPHA_BLEND)
    transmission = float(np.mean(_clamp01(f.get("Tf", (0.0, 0.0, 0.0)), f"{name}: Tf", path)))
    if transmission > 0:
        row.update(kind=KIND_GLTF_TRANSMISSION, transmission=transmission, thin=0.0)
    sheen = _clamp01(f.get("Ps", (1.0, 1.0, 1.0) if "map_Ps" in f else (0.0, 0.0, 0.0)), f"{name}: Ps", path)
    layers = {"clearcoat": _clamp01((f.get("Pc", 0.0) * CLEARCOAT_PER_PC,), f"{name}: Pc / 4", path)[0],
              "clearcoat_roughness": _fraction(f, "Pcr", 0.0, name, path),
              "sheen_color": sheen, "sheen_roughness": MTL_SHEEN_ROUGHNESS,
              "anisotropy": _fraction(f, "aniso", 0.0, name, path),
              "anisotropy_rotation": 2.0 * math.pi * math.fmod(f.get("anisor", 0.0), 1.0)}
    if layers["clearcoat"] > 0 or max(sheen) > 0 or layers["anisotropy"] > 0:
        row.update(layers, kind=KIND_GLTF_LAYERED)
    return row
