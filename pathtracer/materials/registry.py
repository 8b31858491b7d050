"""The material kinds, declared once. A kind's code is its row in KINDS (the int8 value of the
material table's `kind` column, scene/materials.py), and every other table of kinds derives
from KINDS: LOBES, KIND_NAMES and the KIND_* codes that the loaders write. What the integrator
must know of a kind (smooth or delta, transmission, media, the columns and frames its
parameters need) its lobe declares (materials/base.py, Lobe); tests/materials/test_registry.py
checks the rest against this table.

Adding a material: one module in materials/ with its Lobe, one row here, the loader mappings
that write its code (io/mtl.py, io/gltf/materials.py), and one test file (docs/contributing.md).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from pathtracer.materials.diffuse import Diffuse
from pathtracer.materials.gltf_base import GltfPBR, GltfTransmission
from pathtracer.materials.gltf_layered import GltfLayered
from pathtracer.materials.phong import Phong
from pathtracer.materials.specular import Dielectric, Mirror
from pathtracer.materials.unlit import Unlit


class Kind(NamedTuple):
    name: str     # as `pathtracer info` prints it
    lobe: type    # its Lobe (materials/base.py)
    summary: str  # what it renders


# The integrator dispatches on these codes, visiting only the kinds a scene uses. The order is the
# codes': append new kinds at the end.
KINDS = (
    Kind("diffuse", Diffuse, "Lambertian: albedo"),
    Kind("mirror", Mirror, "perfect specular reflection tinted by `specular` (delta)"),
    Kind("dielectric", Dielectric, "smooth dielectric interface of index `ior`, tinted by `specular` (delta)"),
    Kind("gltf-pbr", GltfPBR, "glTF 2.0 metallic-roughness: albedo = baseColor, metallic, roughness, ior"),
    Kind("phong", Phong, "MTL Kd + Ks with normalised modified Phong exponent Ns"),
    Kind("gltf-transmission", GltfTransmission, "glTF metallic-roughness + KHR_materials_transmission (thin or volume)"),
    Kind("unlit", Unlit, "KHR_materials_unlit: emits its base colour (its `emission`), reflects nothing"),
    Kind("gltf-layered", GltfLayered, "glTF metallic-roughness (+ transmission) with clearcoat, sheen or anisotropy"),
)
CODES = {kind.name: code for code, kind in enumerate(KINDS)}  # name -> code
LOBES: dict = {code: kind.lobe for code, kind in enumerate(KINDS)}  # code -> Lobe
KIND_NAMES = {code: kind.name for code, kind in enumerate(KINDS)}  # code -> name
# code -> whether the vertex colour multiplies the kind's emission (Lobe.emission_times_vertex_colour)
EMISSION_TIMES_VERTEX_COLOUR = np.array([kind.lobe.emission_times_vertex_colour for kind in KINDS], dtype=bool)

KIND_DIFFUSE = CODES["diffuse"]
KIND_MIRROR = CODES["mirror"]
KIND_DIELECTRIC = CODES["dielectric"]
KIND_GLTF = CODES["gltf-pbr"]
KIND_PHONG = CODES["phong"]
KIND_GLTF_TRANSMISSION = CODES["gltf-transmission"]
KIND_UNLIT = CODES["unlit"]
KIND_GLTF_LAYERED = CODES["gltf-layered"]
