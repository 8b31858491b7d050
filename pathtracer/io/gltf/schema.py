"""The glTF 2.0 JSON as the loader reads it: one validation pass before anything else looks at it.

``validate(doc, path, limits)`` checks the parts of the glTF 2.0 schema that the loader reads, with
the extensions it implements (IMPLEMENTED_EXTENSIONS: KHR_lights_punctual, KHR_texture_transform,
KHR_mesh_quantization, EXT_texture_webp, EXT_mesh_gpu_instancing, KHR_materials_emissive_strength, _ior, _transmission,
_volume, _specular, _clearcoat, _sheen, _anisotropy, _unlit, _diffuse_transmission, _pbrSpecularGlossiness;
EXT_texture_avif when
Pillow decodes AVIF; and COMPRESSION_EXTENSIONS,
EXT_meshopt_compression and KHR_draco_mesh_compression, when their decoders are installed), and
returns a copy in which every optional field the loader reads holds its value or the
specification's default. The loader then reads that copy without fallbacks: every field has the
type and array length the schema gives it, every index names an existing element of its target
array, the node hierarchy is a set of trees, every accessor fits in its buffer view and every
buffer view in its buffer's byteLength, what the accessors decode to is bounded by the input
limits, and every primitive attribute the loader reads has the type and component type its
semantics needs (COLOR_0 included; other COLOR_n sets are not read), and so do morph targets
(weights one per target) and skins (JOINTS_n / WEIGHTS_n pairs, enough inverse bind matrices).
Keys the loader does not read
(extras, doubleSided, znear, minVersion, occlusion textures, other extensions...) are not in the
tables: they are kept as they are, unchecked but for the finiteness of their numbers, and never
refuse a file. A file whose extensionsRequired names an
extension not implemented here is refused (its data cannot be read without it); extensions only
listed in extensionsUsed are ignored.

The schema is declarative: a table of rules per glTF object (``Object`` of fields, ``Array``,
``Number``, ``Integer``, ``Index``, ``String``, ``Boolean``, ``Quaternion``), each field with its
default, or REQUIRED, or ABSENT (optional, and left out: its absence means something, e.g. no
texture). What relates several objects (index ranges, the hierarchy, accessor layout and sizes,
attribute formats, required extensions) is checked after the tables, by one function each.

Numeric rule (the project's, for every scene file):
- a non-finite number (NaN, Infinity or 1e999, which Python's json reads as numbers) is an error
  anywhere in the document, read by the loader or not;
- colours and factors that the specification bounds to [0, 1] (baseColorFactor, metallicFactor,
  roughnessFactor, emissiveFactor, transmissionFactor, specularFactor, attenuationColor,
  clearcoatFactor, clearcoatRoughnessFactor, sheenColorFactor, sheenRoughnessFactor,
  anisotropyStrength, diffuseTransmissionFactor, diffuseTransmissionColorFactor, light color) are clamped to [0, 1], with one warning naming the fields;
- every other number the loader reads is stored as float32 by the renderer, so it must fit in
  float32 (|v| <= 3.4028235e38, the Number rule), and lie in its specified range, else an error:
  unbounded non-negative quantities (emissiveStrength, light intensity, specularColorFactor,
  thicknessFactor, alphaCutoff) must be >= 0; attenuationDistance, light range, xmag/ymag,
  aspectRatio and yfov must be > 0 in float32 too (a range of 1e-300 is 0 in float32), yfov < pi;
  ior >= 1 or exactly 0 (KHR_materials_ior); spot cone angles in [0, pi/2] with inner <= outer.
- what the renderer never reads cannot refuse a file, and what it can repair is repaired with a
  warning: a node rotation whose length is not 1 (beyond exporters' rounding, 1e-3) is normalised
  (a zero quaternion becomes the identity); a node with both matrix and TRS uses the matrix.
A boolean is never a number (JSON true where a number belongs is an error, though Python's bool
is an int). Errors are one line: ``FILE: what is wrong (at materials[0].pbrMetallicRoughness)``.
"""
from __future__ import annotations

import copy
import math
import re
import warnings

import numpy as np

from pathtracer.core.errors import SceneError
from pathtracer.core.limits import InputLimits

REQUIRED = object()  # the field must be present
ABSENT = object()    # optional, and left out of the result when absent

# componentType -> (name in messages, little-endian numpy type): the one table of component types
COMPONENTS = {5120: ("byte", np.int8), 5121: ("unsigned byte", np.uint8), 5122: ("short", np.int16),
              5123: ("unsigned short", np.uint16), 5125: ("unsigned int", np.uint32), 5126: ("float", np.float32)}
COMPONENT = {code: np.dtype(kind).newbyteorder("<") for code, (_, kind) in COMPONENTS.items()}
COMPONENT_BYTES = {code: dtype.itemsize for code, dtype in COMPONENT.items()}
BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT, UNSIGNED_INT, FLOAT = COMPONENTS
TYPE_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
POINTS, LINES, LINE_LOOP, LINE_STRIP, TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = range(7)  # primitive modes
WRAP_MODES = (33071, 33648, 10497)  # CLAMP_TO_EDGE, MIRRORED_REPEAT, REPEAT
MAX_UV_SET = 127  # the renderer numbers uv sets with int8
FLOAT32_MAX = float(np.finfo(np.float32).max)
QUATERNION_TOLERANCE = 1e-3  # exporters round: a rotation this close to unit length is used as written


def invalid(path: str, message: str, at: str) -> SceneError:
    """The loader's one error form: 'FILE: what is wrong (at json.path)', on one line (control
    characters in JSON keys are escaped)."""
    text = re.sub(r"[\x00-\x1f\x7f]", lambda m: repr(m.group())[1:-1], f"{message} (at {at or 'the top level'})")
    return SceneError(f"{path}: {text}")


class _Invalid(Exception):
    """Raised inside the pass with (JSON path, message); validate() adds the file name."""


def _child(at: str, key) -> str:
    return f"{at}[{key}]" if isinstance(key, int) else (f"{at}.{key}" if at else key)


def _short(value) -> str:
    """repr(value), cut to 40 characters (a JSON integer may have thousands of digits)."""
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _describe(value) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {_short(value)}"
    if isinstance(value, str):
        return f"the string {_short(value)}"
    if isinstance(value, list):
        return f"an array of {len(value)} items"
    return "an object"


class _Context:
    """What one pass collects: index references to check once every array is known, clamped
    fields, and notes (what was repaired or ignored, warned once per kind at the end)."""

    def __init__(self) -> None:
        self.references: list = []  # (at, target name, index)
        self.clamped: list = []     # JSON paths of the fields with values clamped into [0, 1]
        self.notes: dict = {}       # what happened -> JSON paths where it did

    def note(self, what: str, at: str) -> None:
        self.notes.setdefault(what, []).append(at)

    def clamp(self, at: str) -> None:
        field = re.sub(r"\[[0-9]+\]$", "", at)  # baseColorFactor[0] -> baseColorFactor
        if field not in self.clamped:
            self.clamped.append(field)


# --- Rules: check(value, at, ctx) returns the value validated, defaults filled -------------------

class _Rule:
    def __init__(self, default=ABSENT) -> None:
        self.default = default

    def filled(self, at: str, ctx: _Context):
        """The value of an absent field: a copy of the default (objects get their own defaults)."""
        return copy.deepcopy(self.default)


class Number(_Rule):
    """A finite JSON number that fits in float32 (the renderer stores what it reads as float32),
    never a boolean, returned as float. minimum/maximum are inclusive; above/below are exclusive,
    and `above` holds for the float32 value too (range 1e-300 > 0 is 0 in float32: a division by
    zero later); or_zero also admits exactly 0 (KHR_materials_ior); unit: clamped into [0, 1]
    (noted for the warning) instead of an error."""

    def __init__(self, default=ABSENT, *, minimum=None, maximum=None, above=None, below=None, or_zero=False,
                 unit=False) -> None:
        super().__init__(default)
        self.minimum, self.maximum, self.above, self.below = minimum, maximum, above, below
        self.or_zero, self.unit = or_zero, unit

    def check(self, value, at, ctx):
        if not isinstance(value, (int, float)) or isinstance(value, bool):
            raise _Invalid(at, f"expected a number, got {_describe(value)}")
        try:
            value = float(value)
        except OverflowError:  # a JSON integer of more than 308 digits
            raise _Invalid(at, "the number is too large to be finite") from None
        if self.unit:
            if not 0.0 <= value <= 1.0:
                ctx.clamp(at)
            return min(max(value, 0.0), 1.0)
        if abs(value) > FLOAT32_MAX:
            raise _Invalid(at, f"{_short(value)} does not fit in float32 (|value| <= {FLOAT32_MAX:.8g})")
        too_low = (self.minimum is not None and value < self.minimum) or (self.above is not None and value <= self.above)
        too_high = (self.maximum is not None and value > self.maximum) or (self.below is not None and value >= self.below)
        if (too_low or too_high) and not (self.or_zero and value == 0.0):
            raise _Invalid(at, f"{_short(value)} is out of range: it must be {self._range()}")
        if self.above is not None and not float(np.float32(value)) > self.above:
            raise _Invalid(at, f"{_short(value)} is {float(np.float32(value)):g} in float32: it must be {self._range()} "
                               "in float32 too")
        return value

    def _range(self) -> str:
        parts = [f"{words} {bound:g}" for words, bound in ((">=", self.minimum), (">", self.above),
                                                           ("<=", self.maximum), ("<", self.below)) if bound is not None]
        return " and ".join(parts) + (" or exactly 0" if self.or_zero else "")


class Integer(_Rule):
    """A JSON integer (1.0 counts, as in JSON Schema; true does not), in [minimum, maximum] or one of enum."""

    def __init__(self, default=ABSENT, *, minimum=0, maximum=None, enum=None) -> None:
        super().__init__(default)
        self.minimum, self.maximum, self.enum = minimum, maximum, enum

    def check(self, value, at, ctx):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise _Invalid(at, f"expected an integer, got {_describe(value)}")
        if self.enum is not None and value not in self.enum:
            raise _Invalid(at, f"{_short(value)} is not one of {', '.join(map(str, self.enum))}")
        if value < self.minimum or (self.maximum is not None and value > self.maximum):
            upper = f" and <= {self.maximum}" if self.maximum is not None else ""
            raise _Invalid(at, f"{_short(value)} is out of range: it must be >= {self.minimum}{upper}")
        return value


class Index(Integer):
    """An index into a top-level array (TARGETS), range-checked once the whole document is read."""

    def __init__(self, target: str, default=ABSENT) -> None:
        super().__init__(default)
        self.target = target

    def check(self, value, at, ctx):
        value = super().check(value, at, ctx)
        ctx.references.append((at, self.target, value))
        return value


class String(_Rule):
    def __init__(self, default=ABSENT, *, enum=None) -> None:
        super().__init__(default)
        self.enum = enum

    def check(self, value, at, ctx):
        if not isinstance(value, str):
            raise _Invalid(at, f"expected a string, got {_describe(value)}")
        if self.enum is not None and value not in self.enum:
            raise _Invalid(at, f"{_short(value)} is not one of {', '.join(self.enum)}")
        return value


class Boolean(_Rule):
    def check(self, value, at, ctx):
        if not isinstance(value, bool):
            raise _Invalid(at, f"expected true or false, got {_describe(value)}")
        return value


class Array(_Rule):
    """A JSON array of `items`, of exactly `length` items when given; unique: no repeated item."""

    def __init__(self, items: _Rule, length: int | None = None, default=ABSENT, unique: bool = False) -> None:
        super().__init__(default)
        self.items, self.length, self.unique = items, length, unique

    def check(self, value, at, ctx):
        if not isinstance(value, list):
            raise _Invalid(at, f"expected an array, got {_describe(value)}")
        if self.length is not None and len(value) != self.length:
            raise _Invalid(at, f"expected an array of {self.length} items, got {len(value)}")
        out = [self.items.check(item, _child(at, i), ctx) for i, item in enumerate(value)]
        if self.unique and len(set(out)) != len(out):
            raise _Invalid(at, "an item is repeated (the items must be unique)")
        return out


class Object(_Rule):
    """A JSON object: `fields` maps keys to rules; `values` checks every other key's value (a map
    such as a primitive's attributes); `rules` are checks across fields, each (given, checked) ->
    message or None, given the object as written and as checked; `notes` are the same for what is
    only warned about (once per message, naming every place). Other keys are kept as they are."""

    def __init__(self, fields: dict | None = None, default=ABSENT, values: _Rule | None = None,
                 rules: tuple = (), notes: tuple = ()) -> None:
        super().__init__(default)
        self.fields, self.values, self.rules, self.notes = fields or {}, values, rules, notes

    def filled(self, at, ctx):
        return self.check(copy.deepcopy(self.default), at, ctx)

    def check(self, value, at, ctx):
        if not isinstance(value, dict):
            raise _Invalid(at, f"expected an object, got {_describe(value)}")
        out = dict(value)
        for key, rule in self.fields.items():
            if key in value:
                out[key] = rule.check(value[key], _child(at, key), ctx)
            elif rule.default is REQUIRED:
                raise _Invalid(at, f"the required field {key!r} is missing")
            elif rule.default is not ABSENT:
                out[key] = rule.filled(_child(at, key), ctx)
        if self.values is not None:
            for key in [k for k in value if k not in self.fields]:
                out[key] = self.values.check(value[key], _child(at, key), ctx)
        for rule in self.rules:
            message = rule(value, out)
            if message:
                raise _Invalid(at, message)
        for rule in self.notes:
            message = rule(value, out)
            if message:
                ctx.note(message, at)
        return out


class Quaternion(Array):
    """A node rotation (x, y, z, w), a unit quaternion: within QUATERNION_TOLERANCE of unit length
    it is used as written; a longer or shorter one is normalised, and one of length <= 1e-6 (no
    direction to keep) replaced by the identity, each noted for a warning."""

    def __init__(self) -> None:
        super().__init__(Number(), 4, default=[0.0, 0.0, 0.0, 1.0])

    def check(self, value, at, ctx):
        q = super().check(value, at, ctx)
        length = math.sqrt(sum(c * c for c in q))  # components fit in float32: no overflow
        if abs(length - 1.0) <= QUATERNION_TOLERANCE:
            return q
        if length > 1e-6:
            ctx.note("rotations that are not unit quaternions, normalised", at)
            return [c / length for c in q]
        ctx.note("zero rotation quaternions, replaced by the identity", at)
        return [0.0, 0.0, 0.0, 1.0]


# --- Checks across the fields of one object ---------------------------------------------------

def one_of(*keys):
    return lambda given, checked: None if sum(k in given for k in keys) == 1 else \
        f"exactly one of {' and '.join(keys)} must be given"


def overrides(key, *others):
    """A note: `key` given with some of `others`, which are then ignored."""
    return lambda given, checked: f"{key} given with {'/'.join(others)} (the {key} is used, as by most viewers)" \
        if key in given and any(o in given for o in others) else None


def tagged(tag, **required_by_value):
    """The field named by the tag's value must be present (a camera of type 'perspective' needs 'perspective')."""
    def rule(given, checked):
        key = required_by_value.get(checked[tag])
        return f"{tag} {checked[tag]!r} needs the field {key!r}" if key and key not in given else None
    return rule


def ordered(low, high):
    return lambda given, checked: f"{low} {checked[low]!r} is greater than {high} {checked[high]!r}" \
        if checked[low] > checked[high] else None


# --- The schema tables: the fields the loader reads ---------------------------------------------

def _unit(default=ABSENT):
    return Number(default, unit=True)


def _texture_info(**more) -> Object:
    """textureInfo (and normalTextureInfo with `more` fields), with KHR_texture_transform filled in
    (identity by default): uv' = T(offset) R(rotation) S(scale) uv."""
    transform = Object({"offset": Array(Number(), 2, default=[0.0, 0.0]), "rotation": Number(0.0),
                        "scale": Array(Number(), 2, default=[1.0, 1.0]),
                        "texCoord": Integer(maximum=MAX_UV_SET)}, default={})
    return Object({"index": Index("textures", REQUIRED), "texCoord": Integer(0, maximum=MAX_UV_SET),
                   "extensions": Object({"KHR_texture_transform": transform}, default={}), **more})


_RIGHT_ANGLE = math.pi / 2

ASSET = Object({"version": String(REQUIRED)}, default=REQUIRED)

SCENE = Object({"nodes": Array(Index("nodes"), default=[], unique=True)})

NODE = Object({
    "name": String(),  # trimesh names its scene-graph frames after nodes and meshes
    "children": Array(Index("nodes"), default=[], unique=True),
    "mesh": Index("meshes"),
    "skin": Index("skins"),
    "weights": Array(Number()),  # morph target weights of this instance (else the mesh's)
    "camera": Index("cameras"),
    "matrix": Array(Number(), 16),  # column-major; when given, the TRS fields below are not used
    "translation": Array(Number(), 3, default=[0.0, 0.0, 0.0]),
    "rotation": Quaternion(),  # x, y, z, w
    "scale": Array(Number(), 3, default=[1.0, 1.0, 1.0]),
    "extensions": Object({"KHR_lights_punctual": Object({"light": Index("lights", REQUIRED)}),
                          # per-instance TRANSLATION / ROTATION / SCALE accessors (_check_instancing)
                          "EXT_mesh_gpu_instancing": Object({"attributes": Object(values=Index("accessors"),
                                                                                  default=REQUIRED)})},
                         default={}),
}, notes=(overrides("matrix", "translation", "rotation", "scale"),))

PRIMITIVE = Object({
    "attributes": Object(values=Index("accessors"), default=REQUIRED),  # semantic -> accessor
    "indices": Index("accessors"),
    "material": Index("materials"),
    "mode": Integer(TRIANGLES, maximum=TRIANGLE_FAN),
    "targets": Array(Object(values=Index("accessors")), default=[]),  # morph targets: semantic -> accessor
    # KHR_draco_mesh_compression: attribute semantic -> Draco attribute id, decoded by gltf_compressed
    "extensions": Object({"KHR_draco_mesh_compression": Object({
        "bufferView": Index("bufferViews", REQUIRED),
        "attributes": Object(values=Integer(minimum=0), default=REQUIRED)})}, default={}),
})

MESH = Object({"name": String(), "primitives": Array(PRIMITIVE, default=REQUIRED),
               "weights": Array(Number())})  # default morph target weights

# a skin: joint nodes, and MAT4 accessor inverseBindMatrices (default: identities)
SKIN = Object({"joints": Array(Index("nodes"), default=REQUIRED, unique=True),
               "inverseBindMatrices": Index("accessors")},
              rules=(lambda given, out: None if out["joints"] else "a skin needs at least one joint",))

_VIEW_PART = {"bufferView": Index("bufferViews", REQUIRED), "byteOffset": Integer(0)}
ACCESSOR = Object({
    "bufferView": Index("bufferViews"),  # absent: zeros (or an extension's data), plus sparse values
    "byteOffset": Integer(0),            # read only with a bufferView
    "componentType": Integer(REQUIRED, enum=tuple(COMPONENTS)),
    "normalized": Boolean(False),
    "count": Integer(REQUIRED, minimum=1),
    "type": String(REQUIRED, enum=tuple(TYPE_WIDTH)),
    "sparse": Object({
        "count": Integer(REQUIRED, minimum=1),
        "indices": Object({**_VIEW_PART, "componentType": Integer(REQUIRED, enum=(UNSIGNED_BYTE, UNSIGNED_SHORT,
                                                                                   UNSIGNED_INT))}, default=REQUIRED),
        "values": Object(dict(_VIEW_PART), default=REQUIRED),
    }),
})

# EXT_meshopt_compression: the view's bytes are `count` elements of `byteStride` bytes, encoded in
# bytes [byteOffset, byteOffset + byteLength) of `buffer` (gltf_compressed decodes them)
MESHOPT_VIEW = Object({"buffer": Index("buffers", REQUIRED), "byteOffset": Integer(0),
                       "byteLength": Integer(REQUIRED, minimum=1),
                       "byteStride": Integer(REQUIRED, minimum=1, maximum=256),
                       "count": Integer(REQUIRED, minimum=1),
                       "mode": String(REQUIRED, enum=("ATTRIBUTES", "TRIANGLES", "INDICES")),
                       "filter": String("NONE", enum=("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR"))})

BUFFER_VIEW = Object({"buffer": Index("buffers", REQUIRED), "byteOffset": Integer(0),
                      "byteLength": Integer(REQUIRED, minimum=1), "byteStride": Integer(minimum=4, maximum=252),
                      "extensions": Object({"EXT_meshopt_compression": MESHOPT_VIEW}, default={})})

# a buffer marked fallback by EXT_meshopt_compression may have no uri: its views are all decoded
BUFFER = Object({"uri": String(), "byteLength": Integer(REQUIRED, minimum=1),
                 "extensions": Object({"EXT_meshopt_compression": Object({"fallback": Boolean(False)}, default={})},
                                      default={})})

# The material extensions the loader reads (any other is reported as not rendered).
MATERIAL_EXTENSIONS = {
    "KHR_materials_emissive_strength": Object({"emissiveStrength": Number(1.0, minimum=0.0)}, default={}),
    "KHR_materials_ior": Object({"ior": Number(1.5, minimum=1.0, or_zero=True)}, default={}),
    "KHR_materials_transmission": Object({"transmissionFactor": _unit(0.0),
                                          "transmissionTexture": _texture_info()}, default={}),
    "KHR_materials_volume": Object({"thicknessFactor": Number(0.0, minimum=0.0),  # > 0: a volume, not thin
                                    "attenuationDistance": Number(math.inf, above=0.0),  # default: none
                                    "attenuationColor": Array(_unit(), 3, default=[1.0, 1.0, 1.0])},
                                   default={}),
    "KHR_materials_specular": Object({"specularFactor": _unit(1.0), "specularTexture": _texture_info(),
                                      "specularColorFactor": Array(Number(minimum=0.0), 3, default=[1.0, 1.0, 1.0]),
                                      "specularColorTexture": _texture_info()}, default={}),
    "KHR_materials_clearcoat": Object({"clearcoatFactor": _unit(0.0), "clearcoatTexture": _texture_info(),
                                       "clearcoatRoughnessFactor": _unit(0.0),
                                       "clearcoatRoughnessTexture": _texture_info(),
                                       "clearcoatNormalTexture": _texture_info(scale=Number(1.0))}, default={}),
    "KHR_materials_sheen": Object({"sheenColorFactor": Array(_unit(), 3, default=[0.0, 0.0, 0.0]),
                                   "sheenColorTexture": _texture_info(), "sheenRoughnessFactor": _unit(0.0),
                                   "sheenRoughnessTexture": _texture_info()}, default={}),
    "KHR_materials_anisotropy": Object({"anisotropyStrength": _unit(0.0),
                                        "anisotropyRotation": Number(0.0),  # radians, counter-clockwise, signed
                                        "anisotropyTexture": _texture_info()}, default={}),
    "KHR_materials_unlit": Object(),  # no fields; absent unless the material has it (its presence is the switch)
    # archived, superseded by KHR_materials_specular, and still in files: no default (its presence is the switch)
    "KHR_materials_pbrSpecularGlossiness": Object({
        "diffuseFactor": Array(_unit(), 4, default=[1.0, 1.0, 1.0, 1.0]), "diffuseTexture": _texture_info(),
        "specularFactor": Array(_unit(), 3, default=[1.0, 1.0, 1.0]), "glossinessFactor": _unit(1.0),
        "specularGlossinessTexture": _texture_info()}),
    "KHR_materials_diffuse_transmission": Object({
        "diffuseTransmissionFactor": _unit(0.0), "diffuseTransmissionTexture": _texture_info(),
        "diffuseTransmissionColorFactor": Array(_unit(), 3, default=[1.0, 1.0, 1.0]),
        "diffuseTransmissionColorTexture": _texture_info()}, default={}),
}

MATERIAL = Object({
    "name": String(),
    "pbrMetallicRoughness": Object({
        "baseColorFactor": Array(_unit(), 4, default=[1.0, 1.0, 1.0, 1.0]),
        "baseColorTexture": _texture_info(),
        "metallicFactor": _unit(1.0),
        "roughnessFactor": _unit(1.0),
        "metallicRoughnessTexture": _texture_info(),
    }, default={}),
    "normalTexture": _texture_info(scale=Number(1.0)),
    "emissiveTexture": _texture_info(),
    "emissiveFactor": Array(_unit(), 3, default=[0.0, 0.0, 0.0]),
    "alphaMode": String("OPAQUE", enum=("OPAQUE", "MASK", "BLEND")),
    "alphaCutoff": Number(0.5, minimum=0.0),
    "extensions": Object(MATERIAL_EXTENSIONS, default={}),
})

# no source: an extension's image; EXT_texture_webp's source, when given, is the one read (Pillow decodes WebP),
# else EXT_texture_avif's where Pillow decodes AVIF (avif_supported)
TEXTURE = Object({"sampler": Index("samplers"), "source": Index("images"),
                  "extensions": Object({"EXT_texture_webp": Object({"source": Index("images", REQUIRED)}),
                                        "EXT_texture_avif": Object({"source": Index("images", REQUIRED)})},
                                       default={})})

IMAGE = Object({"uri": String(), "bufferView": Index("bufferViews")}, rules=(one_of("uri", "bufferView"),))

# magFilter: NEAREST (9728) reconstructs the texture piecewise constant, anything else bilinearly
# (LINEAR, or absent: the choice is the renderer's); minFilter is not read (point samples, no mipmaps)
SAMPLER = Object({"wrapS": Integer(10497, enum=WRAP_MODES), "wrapT": Integer(10497, enum=WRAP_MODES),
                  "magFilter": Integer()})
NEAREST = 9728

CAMERA = Object({
    "type": String(REQUIRED, enum=("perspective", "orthographic")),
    "name": String(),
    "perspective": Object({"yfov": Number(REQUIRED, above=0.0, below=math.pi), "aspectRatio": Number(above=0.0)}),
    "orthographic": Object({"xmag": Number(REQUIRED, above=0.0), "ymag": Number(REQUIRED, above=0.0)}),
}, rules=(tagged("type", perspective="perspective", orthographic="orthographic"),))

LIGHT = Object({
    "type": String(REQUIRED, enum=("directional", "point", "spot")),
    "name": String(),
    "color": Array(_unit(), 3, default=[1.0, 1.0, 1.0]),
    "intensity": Number(1.0, minimum=0.0),  # candela (point, spot) or lux (directional)
    "range": Number(above=0.0),             # absent: infinite
    "spot": Object({"innerConeAngle": Number(0.0, minimum=0.0, maximum=_RIGHT_ANGLE),
                    "outerConeAngle": Number(math.pi / 4, above=0.0, maximum=_RIGHT_ANGLE)},
                   default={}, rules=(ordered("innerConeAngle", "outerConeAngle"),)),
})

GLTF = Object({
    "asset": ASSET,
    "extensionsUsed": Array(String(), default=[]),
    "extensionsRequired": Array(String(), default=[]),
    "scene": Index("scenes"),
    "scenes": Array(SCENE, default=[]),
    "nodes": Array(NODE, default=[]),
    "meshes": Array(MESH, default=[]),
    "skins": Array(SKIN, default=[]),
    "accessors": Array(ACCESSOR, default=[]),
    "bufferViews": Array(BUFFER_VIEW, default=[]),
    "buffers": Array(BUFFER, default=[]),
    "materials": Array(MATERIAL, default=[]),
    "textures": Array(TEXTURE, default=[]),
    "images": Array(IMAGE, default=[]),
    "samplers": Array(SAMPLER, default=[]),
    "cameras": Array(CAMERA, default=[]),
    "extensions": Object({"KHR_lights_punctual": Object({"lights": Array(LIGHT, default=[])}, default={})},
                         default={}),
})

# A texture without a sampler samples with the specification's default sampler: SAMPLER's defaults.
DEFAULT_SAMPLER = SAMPLER.check({}, "", _Context())

IMPLEMENTED_EXTENSIONS = ("KHR_lights_punctual", "KHR_texture_transform", "KHR_mesh_quantization", "EXT_texture_webp",
                          "EXT_mesh_gpu_instancing", *MATERIAL_EXTENSIONS)
# Compressed geometry: extension -> (the Python module that decodes it, its PyPI name); read when
# that module is installed (the optional extra `compressed`), else a file requiring it is refused
COMPRESSION_EXTENSIONS = {"KHR_draco_mesh_compression": ("DracoPy", "DracoPy"),
                          "EXT_meshopt_compression": ("meshopt", "meshopt")}
COMPRESSED_EXTRA = "pip install 'pathtracer[compressed]'"

# Index targets: name -> (what one element is called, where the array is in the document).
TARGETS = {name: (name[:-1] if name != "meshes" else "mesh", (name,))
           for name in ("scenes", "nodes", "meshes", "skins", "accessors", "bufferViews", "buffers", "materials",
                        "textures", "images", "samplers", "cameras")}
TARGETS["lights"] = ("light", ("extensions", "KHR_lights_punctual", "lights"))

# Accessor formats of the attributes the loader reads, by semantics: (types, (componentType,
# normalized) pairs), in core glTF and with KHR_mesh_quantization (which adds integer positions,
# normalized integer normals and tangents, integer texture coordinates; a node's transform or the
# texture transform scales them back).
_FLOAT_ONLY = ((FLOAT, False),)
_SIGNED_NORMALIZED = ((BYTE, True), (SHORT, True))
_INTEGERS = tuple((c, n) for c in (BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT) for n in (False, True))
ATTRIBUTE_FORMATS = {
    "POSITION": (("VEC3",), _FLOAT_ONLY),
    "NORMAL": (("VEC3",), _FLOAT_ONLY),
    "TANGENT": (("VEC4",), _FLOAT_ONLY),
    "TEXCOORD": (("VEC2",), ((FLOAT, False), (UNSIGNED_BYTE, True), (UNSIGNED_SHORT, True))),
    "COLOR_0": (("VEC3", "VEC4"), ((FLOAT, False), (UNSIGNED_BYTE, True), (UNSIGNED_SHORT, True))),
    "indices": (("SCALAR",), ((UNSIGNED_BYTE, False), (UNSIGNED_SHORT, False), (UNSIGNED_INT, False))),
}
QUANTIZED_FORMATS = {
    **ATTRIBUTE_FORMATS,
    "POSITION": (("VEC3",), _FLOAT_ONLY + _INTEGERS),
    "NORMAL": (("VEC3",), _FLOAT_ONLY + _SIGNED_NORMALIZED),
    "TANGENT": (("VEC4",), _FLOAT_ONLY + _SIGNED_NORMALIZED),
    "TEXCOORD": (("VEC2",), _FLOAT_ONLY + _INTEGERS),
}


# --- Checks across objects ------------------------------------------------------------------

def decoder_installed(extension: str) -> bool:
    """Whether the module that decodes a COMPRESSION_EXTENSIONS extension can be imported."""
    import importlib.util
    return importlib.util.find_spec(COMPRESSION_EXTENSIONS[extension][0]) is not None


def avif_supported() -> bool:
    """Whether the installed Pillow decodes AVIF (EXT_texture_avif; Pillow 11.3 and later wheels)."""
    from PIL import features
    return bool(features.check("avif"))


def _check_extensions(doc: dict) -> None:
    """Every extension the file requires is implemented here (the others are only used: ignored);
    a compression extension is implemented when its decoder is installed, and the error for one
    that is not says what installs it; EXT_texture_avif when Pillow decodes AVIF."""
    missing = [name for name in doc["extensionsRequired"] if name not in IMPLEMENTED_EXTENSIONS and not
               (name in COMPRESSION_EXTENSIONS and decoder_installed(name)) and not
               (name == "EXT_texture_avif" and avif_supported())]
    if missing:
        names = ", ".join(repr(name) for name in missing)
        message = f"the file requires the extension{'s' if len(missing) > 1 else ''} {names}, which this loader " \
                  "does not implement"
        decoders = [f"{n} needs {COMPRESSION_EXTENSIONS[n][1]}" for n in missing if n in COMPRESSION_EXTENSIONS]
        if decoders:  # the old message kept whole after the hint: what it says is still true without the decoder
            them = "them" if len(decoders) > 1 else "it"
            message = f"{' and '.join(decoders)}, not installed ({COMPRESSED_EXTRA} adds {them}): {message}"
        raise _Invalid("extensionsRequired", message)


def _check_references(doc: dict, ctx: _Context) -> None:
    """Every index names an existing element of its target array."""
    for at, target, index in ctx.references:
        label, where = TARGETS[target]
        array = doc
        for key in where:
            array = array[key]
        if index >= len(array):
            have = f"only {len(array)}" if array else "none"
            raise _Invalid(at, f"{label} {index} does not exist (the file has {have})")


def _check_hierarchy(doc: dict) -> None:
    """The nodes form disjoint trees (each node has at most one parent, no cycle) and a scene
    lists only roots: a traversal then visits every node of a scene once."""
    parent: dict = {}
    for index, node in enumerate(doc["nodes"]):
        for child in node["children"]:
            if child in parent or child == index:
                other = "itself" if child == index else f"node {parent[child]}"
                raise _Invalid(f"nodes[{index}].children", f"node {child} is already a child of {other} "
                                                           "(the nodes must form trees)")
            parent[child] = index
    done: set = set()
    for start in range(len(doc["nodes"])):
        path, node = set(), start
        while node in parent and node not in done:
            if node in path:
                raise _Invalid(f"nodes[{node}].children", "the node hierarchy has a cycle")
            path.add(node)
            node = parent[node]
        done |= path
    for s, scene in enumerate(doc["scenes"]):
        for root in scene["nodes"]:
            if root in parent:
                raise _Invalid(f"scenes[{s}].nodes", f"node {root} is a child of node {parent[root]}, not a root")


def element_bytes(accessor: dict) -> int:
    """Bytes of one element of an accessor: component bytes x components."""
    return COMPONENT_BYTES[accessor["componentType"]] * TYPE_WIDTH[accessor["type"]]


def _check_layout(doc: dict) -> None:
    """Every accessor (and its sparse parts) lies inside its buffer view, every buffer view inside
    its buffer's byteLength (GltfData checks that the buffers hold that many bytes). An element is
    componentBytes x width bytes; consecutive elements are byteStride (default: that size) apart."""
    views = doc["bufferViews"]
    for v, view in enumerate(views):
        end = view["byteOffset"] + view["byteLength"]
        length = doc["buffers"][view["buffer"]]["byteLength"]
        if end > length:
            raise _Invalid(f"bufferViews[{v}]", f"bytes {view['byteOffset']} to {end} lie past the end of "
                                                f"buffers[{view['buffer']}] (byteLength {length})")
    for a, accessor in enumerate(doc["accessors"]):
        size, count = element_bytes(accessor), accessor["count"]
        if "bufferView" in accessor:
            view = views[accessor["bufferView"]]
            stride = view.get("byteStride", size)  # byteStride is optional: tightly packed
            if stride < size:
                raise _Invalid(f"accessors[{a}]", f"elements of {size} bytes do not fit the byteStride {stride} "
                                                  f"of bufferViews[{accessor['bufferView']}]")
            _check_fits(f"accessors[{a}]", accessor["byteOffset"], stride * (count - 1) + size, count, view,
                        accessor["bufferView"])
        if "sparse" in accessor:
            sparse = accessor["sparse"]
            at = f"accessors[{a}].sparse"
            if sparse["count"] > count:
                raise _Invalid(at, f"count {sparse['count']} is larger than the accessor's count {count}")
            for part, item in (("indices", COMPONENT_BYTES[sparse["indices"]["componentType"]]),
                               ("values", size)):
                info = sparse[part]
                _check_fits(f"{at}.{part}", info["byteOffset"], item * sparse["count"], sparse["count"],
                            views[info["bufferView"]], info["bufferView"])


def _check_fits(at: str, offset: int, length: int, count: int, view: dict, view_index: int) -> None:
    if offset + length > view["byteLength"]:
        raise _Invalid(at, f"{count} elements from byteOffset {offset} need {offset + length} bytes; "
                           f"bufferViews[{view_index}] has {view['byteLength']}")


def _check_sizes(doc: dict, limit: int) -> None:
    """What the loader (and trimesh) decode is bounded by the limit on file bytes, as if it were
    stored: each accessor's count x element size (with or without a buffer view: one without is
    zero-filled, so a 4 KB file may declare gigabytes; its sparse parts included), all accessors
    together, and all buffer views together (trimesh copies each view)."""
    total = 0
    for a, accessor in enumerate(doc["accessors"]):
        size, count = element_bytes(accessor), accessor["count"]
        nbytes = size * count
        if "sparse" in accessor:
            sparse = accessor["sparse"]
            nbytes += sparse["count"] * (COMPONENT_BYTES[sparse["indices"]["componentType"]] + size)
        if nbytes > limit:
            raise _Invalid(f"accessors[{a}]", f"{count:,} elements of {size} bytes decode to {nbytes:,} bytes, more "
                                              f"than the limit of {limit:,} (--max-file-bytes)")
        total += nbytes
    if total > limit:
        raise _Invalid("accessors", f"the accessors decode to {total:,} bytes in all, more than the limit of "
                                    f"{limit:,} (--max-file-bytes)")
    spanned = sum(view["byteLength"] for view in doc["bufferViews"])
    if spanned > limit:
        raise _Invalid("bufferViews", f"the buffer views span {spanned:,} bytes in all, more than the limit of "
                                      f"{limit:,} (--max-file-bytes)")


def _semantic(attribute: str) -> str:
    """The ATTRIBUTE_FORMATS key of an attribute name: TEXCOORD_0, TEXCOORD_1, ... are TEXCOORD."""
    return "TEXCOORD" if re.fullmatch(r"TEXCOORD_[0-9]+", attribute) else attribute


def _check_primitives(doc: dict) -> None:
    """Each primitive has POSITION; the attributes the loader reads and the indices have the
    formats their semantics need (ATTRIBUTE_FORMATS, or QUANTIZED_FORMATS when the file uses
    KHR_mesh_quantization) and those attributes POSITION's count; triangle lists have a multiple
    of 3 vertices, strips and fans at least 3."""
    accessors = doc["accessors"]
    quantized = "KHR_mesh_quantization" in doc["extensionsUsed"] + doc["extensionsRequired"]
    formats = QUANTIZED_FORMATS if quantized else ATTRIBUTE_FORMATS
    for m, mesh in enumerate(doc["meshes"]):
        for p, primitive in enumerate(mesh["primitives"]):
            at = f"meshes[{m}].primitives[{p}]"
            attributes = primitive["attributes"]
            if "POSITION" not in attributes:
                raise _Invalid(f"{at}.attributes", "the POSITION attribute is missing")
            vertices = accessors[attributes["POSITION"]]["count"]
            for semantic, index in attributes.items():
                if _semantic(semantic) not in formats:
                    continue  # COLOR_1..., custom attributes: not read; JOINTS_n, WEIGHTS_n: _check_skins
                _check_format(f"{at}.attributes.{semantic}", _semantic(semantic), accessors[index], index, formats)
                if accessors[index]["count"] != vertices:
                    raise _Invalid(f"{at}.attributes.{semantic}", f"accessor {index} has {accessors[index]['count']} "
                                                                   f"items, POSITION has {vertices}")
            count = vertices
            if "indices" in primitive:
                _check_format(f"{at}.indices", "indices", accessors[primitive["indices"]], primitive["indices"], formats)
                count = accessors[primitive["indices"]]["count"]
            mode = primitive["mode"]
            where = f"{at}.indices" if "indices" in primitive else f"{at}.attributes.POSITION"
            if mode == TRIANGLES and count % 3:
                raise _Invalid(where, f"{count} vertices do not make whole triangles (not a multiple of 3)")
            if mode in (TRIANGLE_STRIP, TRIANGLE_FAN) and count < 3:
                raise _Invalid(where, f"a triangle strip or fan of {count} vertices (at least 3 are needed)")


# Morph target displacements (POSITION, NORMAL, TANGENT xyz) and skinning attributes: (types,
# (componentType, normalized) pairs); KHR_mesh_quantization adds integer displacements.
DEFORMATION_FORMATS = {
    "morph target": (("VEC3",), _FLOAT_ONLY),
    "JOINTS": (("VEC4",), ((UNSIGNED_BYTE, False), (UNSIGNED_SHORT, False))),
    "WEIGHTS": (("VEC4",), ((FLOAT, False), (UNSIGNED_BYTE, True), (UNSIGNED_SHORT, True))),
    "inverseBindMatrices": (("MAT4",), _FLOAT_ONLY),
}
QUANTIZED_DEFORMATION = {**DEFORMATION_FORMATS, "morph target": (("VEC3",), _FLOAT_ONLY + _INTEGERS)}
TARGET_ATTRIBUTES = ("POSITION", "NORMAL", "TANGENT")  # the morph displacements the loader reads


def _check_morphs(doc: dict, formats: dict) -> None:
    """Morph targets: every primitive of a mesh has as many (the specification's rule), mesh and
    node weights one per target, and each POSITION / NORMAL / TANGENT displacement the format
    DEFORMATION_FORMATS gives and POSITION's count."""
    accessors = doc["accessors"]
    targets_of = []
    for m, mesh in enumerate(doc["meshes"]):
        counts = {len(p["targets"]) for p in mesh["primitives"]}
        if len(counts) > 1:
            raise _Invalid(f"meshes[{m}].primitives", "the primitives have different numbers of morph targets")
        n = counts.pop() if counts else 0
        targets_of.append(n)
        if "weights" in mesh and len(mesh["weights"]) != n:
            raise _Invalid(f"meshes[{m}].weights", f"{len(mesh['weights'])} weights for {n} morph targets")
        for p, primitive in enumerate(mesh["primitives"]):
            vertices = accessors[primitive["attributes"]["POSITION"]]["count"]
            for t, target in enumerate(primitive["targets"]):
                for semantic in TARGET_ATTRIBUTES:
                    if semantic in target:
                        at = f"meshes[{m}].primitives[{p}].targets[{t}].{semantic}"
                        _check_deformation(at, "morph target", target[semantic], accessors, formats, vertices)
    for i, node in enumerate(doc["nodes"]):
        if "weights" in node:
            n = targets_of[node["mesh"]] if "mesh" in node else 0
            if len(node["weights"]) != n:
                raise _Invalid(f"nodes[{i}].weights", f"{len(node['weights'])} weights for {n} morph targets")


def _check_skins(doc: dict) -> None:
    """inverseBindMatrices: MAT4 float, at least one per joint; the meshes of skinned nodes have
    JOINTS_n (unsigned byte or short VEC4) and WEIGHTS_n (float or normalized unsigned VEC4) in
    pairs, each with POSITION's count."""
    accessors = doc["accessors"]
    for s, skin in enumerate(doc["skins"]):
        if "inverseBindMatrices" in skin:
            index = skin["inverseBindMatrices"]
            _check_deformation(f"skins[{s}].inverseBindMatrices", "inverseBindMatrices", index, accessors,
                               DEFORMATION_FORMATS, None)
            if accessors[index]["count"] < len(skin["joints"]):
                raise _Invalid(f"skins[{s}].inverseBindMatrices", f"accessor {index} has "
                               f"{accessors[index]['count']} matrices for {len(skin['joints'])} joints")
    for m in sorted({node["mesh"] for node in doc["nodes"] if "skin" in node and "mesh" in node}):
        for p, primitive in enumerate(doc["meshes"][m]["primitives"]):
            attributes = primitive["attributes"]
            vertices = accessors[attributes["POSITION"]]["count"]
            for name, index in attributes.items():
                kind, _, k = name.partition("_")
                if kind in ("JOINTS", "WEIGHTS") and k.isdigit():
                    at = f"meshes[{m}].primitives[{p}].attributes.{name}"
                    _check_deformation(at, kind, index, accessors, DEFORMATION_FORMATS, vertices)
                    other = f"{'WEIGHTS' if kind == 'JOINTS' else 'JOINTS'}_{k}"
                    if other not in attributes:
                        raise _Invalid(f"meshes[{m}].primitives[{p}].attributes", f"{name} without {other}")


# EXT_mesh_gpu_instancing: the instance attributes read, and their formats (the extension allows
# normalized integer rotations; KHR_mesh_quantization's integer translations and scales too)
INSTANCE_FORMATS = {
    "TRANSLATION": (("VEC3",), _FLOAT_ONLY),
    "ROTATION": (("VEC4",), _FLOAT_ONLY + _SIGNED_NORMALIZED),
    "SCALE": (("VEC3",), _FLOAT_ONLY),
}
QUANTIZED_INSTANCES = {**INSTANCE_FORMATS, "TRANSLATION": (("VEC3",), _FLOAT_ONLY + _INTEGERS),
                       "SCALE": (("VEC3",), _FLOAT_ONLY + _INTEGERS)}


def _check_instancing(doc: dict, formats: dict) -> None:
    """EXT_mesh_gpu_instancing: on a node with a mesh, TRANSLATION, ROTATION and SCALE (those
    present; other attributes, e.g. _ID, are not read) have their formats and one count."""
    accessors = doc["accessors"]
    for i, node in enumerate(doc["nodes"]):
        if "EXT_mesh_gpu_instancing" not in node["extensions"]:
            continue
        at = f"nodes[{i}].extensions.EXT_mesh_gpu_instancing.attributes"
        counts = set()
        for name, index in node["extensions"]["EXT_mesh_gpu_instancing"]["attributes"].items():
            if name in formats:
                _check_format(f"{at}.{name}", name, accessors[index], index, formats)
                counts.add(accessors[index]["count"])
        if len(counts) > 1:
            raise _Invalid(at, f"the instance attributes have different counts ({', '.join(map(str, sorted(counts)))})")


def _check_deformation(at: str, semantic: str, index: int, accessors: list, formats: dict, count) -> None:
    """The accessor `index` has the format `semantic` needs (formats) and, unless None, `count` items."""
    _check_format(at, semantic, accessors[index], index, formats)
    if count is not None and accessors[index]["count"] != count:
        raise _Invalid(at, f"accessor {index} has {accessors[index]['count']} items, POSITION has {count}")


def _check_format(at: str, semantic: str, accessor: dict, index: int, formats: dict) -> None:
    types, components = formats[semantic]
    if accessor["type"] not in types or (accessor["componentType"], accessor["normalized"]) not in components:
        def name(component, normalized):
            return ("normalized " if normalized else "") + COMPONENTS[component][0]
        wanted = " or ".join(name(c, n) for c, n in components)
        hint = ""
        if formats is ATTRIBUTE_FORMATS and accessor["type"] in types and \
                (accessor["componentType"], accessor["normalized"]) in QUANTIZED_FORMATS[semantic][1]:
            hint = " (integer formats need KHR_mesh_quantization in extensionsUsed)"
        raise _Invalid(at, f"accessor {index} is {accessor['type']} {name(accessor['componentType'], accessor['normalized'])}"
                           f"; {semantic} needs {'/'.join(types)} {wanted}{hint}")


def _check_finite(doc) -> None:
    """No NaN or infinity anywhere (an explicit stack: the document may nest deeply)."""
    stack = [(doc, "")]
    while stack:
        value, at = stack.pop()
        items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
        for key, item in items:
            if isinstance(item, float):
                if not math.isfinite(item):
                    raise _Invalid(_child(at, key), f"the number {item!r} is not finite (NaN, Infinity and 1e999 "
                                                    "are not valid glTF numbers)")
            elif isinstance(item, (dict, list)):
                stack.append((item, _child(at, key)))


def _listed(paths: list) -> str:
    return ", ".join(paths[:4]) + (f" and {len(paths) - 4} more" if len(paths) > 4 else "")


def validate(doc, path: str, limits: InputLimits | None = None) -> dict:
    """The glTF JSON `doc` checked against the schema above, defaults filled in (a new dict; the
    loader reads only that); `limits` (limits.InputLimits, default the default limits) bound what
    the accessors decode to. Raises SceneError naming the JSON path of the first problem; warns
    once if values were clamped into [0, 1], and once per kind of repair (rotations normalised,
    matrix given with TRS)."""
    limits = limits or InputLimits()
    ctx = _Context()
    try:
        if isinstance(doc, (dict, list)):
            _check_finite(doc)
        checked = GLTF.check(doc, "", ctx)
        version = checked["asset"]["version"]
        if not re.fullmatch(r"2(\.[0-9]+)*", version):
            raise _Invalid("asset.version", f"glTF version {_short(version)} is not supported (2.0 only)")
        _check_extensions(checked)
        _check_references(checked, ctx)
        _check_hierarchy(checked)
        _check_layout(checked)
        _check_sizes(checked, limits.max_file_bytes)
        _check_primitives(checked)
        quantized = "KHR_mesh_quantization" in checked["extensionsUsed"] + checked["extensionsRequired"]
        _check_morphs(checked, QUANTIZED_DEFORMATION if quantized else DEFORMATION_FORMATS)
        _check_skins(checked)
        _check_instancing(checked, QUANTIZED_INSTANCES if quantized else INSTANCE_FORMATS)
    except _Invalid as exc:
        raise invalid(path, exc.args[1], exc.args[0]) from None
    if ctx.clamped:
        warnings.warn(f"{path}: clamped to [0, 1], the range the glTF specification gives them: "
                      f"{_listed(ctx.clamped)}", stacklevel=3)
    for what, where in ctx.notes.items():
        warnings.warn(f"{path}: {what} (at {_listed(where)})", stacklevel=3)
    return checked
