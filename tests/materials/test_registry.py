"""The one table of material kinds (materials/registry.py KINDS) and every table checked against it:
codes, names and lobes; the material table's columns (scene/materials.py COLUMNS and the Materials
fields); the columns each lobe reads; the texture factors (materials/params.py SLOT_FACTORS); the
default kind; the kinds the loaders write. Each check is a function of the tables, so that a
broken table is shown to be caught (test_a_broken_registry_is_caught)."""
from __future__ import annotations

import dataclasses
import pathlib

import numpy as np

import pathtracer
from pathtracer.core.measures import Convention
from pathtracer.materials.base import Lobe
from pathtracer.materials.params import SLOT_FACTORS
from pathtracer.materials.registry import CODES, KIND_NAMES, KINDS, LOBES, Kind
from pathtracer.scene.materials import COLUMNS, DEFAULT_KIND, TEXTURE_SLOTS, Materials

from tests.conftest import CORNELL_GLTF, CORNELL_OBJ, ROOT

SPHERES_OBJ = f"{ROOT}/scenes/cornell-spheres/cornell-spheres.obj"

PACKAGE = pathlib.Path(pathtracer.__file__).parent
# columns read by name outside the lobes, and the modules that read them
READ_ELSEWHERE = {
    "emission": "integrator/lights.py",        # Le at hits and light samples
    "alpha": "integrator/visibility.py",       # coverage (MASK cut-outs)
    "alpha_mode": "integrator/visibility.py",
    "alpha_cutoff": "integrator/visibility.py",
    "bump_scale": "materials/frames.py",
    "coat_normal_scale": "materials/frames.py",
    "anisotropy_rotation": "materials/frames.py",
    "sigma_a": "materials/base.py",            # Lobe.absorption
    "thin": "materials/gltf_base.py",          # GltfTransmission.refracts_into_volume
    "specgloss": "materials/params.py",        # KHR_materials_pbrSpecularGlossiness lanes
    "glossiness": "materials/params.py",
}


def registry_problems(kinds, columns=COLUMNS, slot_factors=SLOT_FACTORS) -> list:
    """What is wrong with a table of kinds against the material table: the empty list if nothing."""
    problems = []
    names = [kind.name for kind in kinds]
    if len(set(names)) != len(names):
        problems.append(f"kind names repeat: {names}")
    for code, kind in enumerate(kinds):
        lobe = kind.lobe
        if not (isinstance(lobe, type) and issubclass(lobe, Lobe)):
            problems.append(f"{kind.name}: its lobe {lobe!r} does not derive from materials.base.Lobe")
            continue
        read = list(lobe.columns) + [c for group in lobe.optional for c in group]
        for column in read:
            if column not in columns:
                problems.append(f"{kind.name}: {lobe.__name__} reads {column!r}, not a column of the material table")
        if len(set(lobe.columns)) != len(lobe.columns):
            problems.append(f"{kind.name}: {lobe.__name__}.columns repeats a column")
        if not isinstance(lobe.natural, Convention):
            problems.append(f"{kind.name}: {lobe.__name__}.natural is not a Convention")
        if lobe.transmits and lobe.eta_squared is Lobe.eta_squared:
            problems.append(f"{kind.name}: {lobe.__name__} transmits but states no eta_squared")
        for method in ("sample", "eval", "density", "albedo"):
            if getattr(lobe, method) is getattr(Lobe, method):
                problems.append(f"{kind.name}: {lobe.__name__} does not implement {method}")
    for column, slot, channels in slot_factors:
        if column not in columns or slot not in TEXTURE_SLOTS:
            problems.append(f"SLOT_FACTORS: {column!r} <- {slot!r} is not a column and a texture slot")
    return problems


def test_the_registry_and_the_tables_agree():
    assert registry_problems(KINDS) == []


def test_codes_names_and_lobes_derive_from_kinds():
    assert list(CODES.values()) == list(range(len(KINDS)))
    assert LOBES == {code: kind.lobe for code, kind in enumerate(KINDS)}
    assert KIND_NAMES == {code: kind.name for code, kind in enumerate(KINDS)}
    assert KINDS[DEFAULT_KIND].name == "diffuse"  # scene/materials.py's default, which cannot import the registry
    assert np.iinfo(np.int8).max >= len(KINDS)  # Materials.kind is int8


def test_the_materials_fields_are_the_columns():
    """Materials has one field per COLUMNS entry, and besides them only names, kind, normal_scale, slots."""
    fields = {f.name for f in dataclasses.fields(Materials)}
    assert fields - set(COLUMNS) == {"names", "kind", "normal_scale", "slots"}
    assert set(COLUMNS) <= fields


def test_every_column_has_a_reader():
    """A column no lobe reads is read by name where READ_ELSEWHERE says (or it is dead)."""
    read = {c for kind in KINDS for c in kind.lobe.columns + tuple(x for g in kind.lobe.optional for x in g)}
    for column in COLUMNS:
        if column in read:
            continue
        assert column in READ_ELSEWHERE, f"no lobe reads {column!r} and no other reader is known"
        assert f'"{column}"' in (PACKAGE / READ_ELSEWHERE[column]).read_text() or \
            f".{column}" in (PACKAGE / READ_ELSEWHERE[column]).read_text(), (column, READ_ELSEWHERE[column])


def test_the_loaders_write_registered_kinds():
    kinds = set()
    for path in (CORNELL_OBJ, CORNELL_GLTF, SPHERES_OBJ):
        kinds |= set(pathtracer.load_scene(path).materials.kind.tolist())
    assert kinds <= set(LOBES), kinds
    assert len(kinds) >= 3  # diffuse, phong or mirror, dielectric: more than the default


def test_a_broken_registry_is_caught():
    """The checks can fail: a lobe that reads an unknown column, one that is not a Lobe, a repeated
    name, a transmitting lobe without eta_squared and a lobe without sample are all reported."""

    class ReadsNothingKnown(Lobe):
        columns = ("albedo", "no_such_column")
        sample = eval = density = albedo = staticmethod(lambda *a: None)

    class TransmitsBlindly(ReadsNothingKnown):
        columns = ("albedo",)
        transmits = True

    class Unfinished(Lobe):
        columns = ("albedo",)

    broken = KINDS + (Kind("diffuse", ReadsNothingKnown, ""), Kind("x", object, ""), Kind("y", TransmitsBlindly, ""),
                      Kind("z", Unfinished, ""))
    problems = "\n".join(registry_problems(broken, slot_factors=SLOT_FACTORS + (("nope", "base_tex", (0,)),)))
    for expected in ("kind names repeat", "'no_such_column'", "does not derive", "states no eta_squared",
                     "does not implement sample", "SLOT_FACTORS: 'nope'"):
        assert expected in problems, expected


def test_the_parameters_record_has_a_field_per_column_and_no_other_names():
    """materials/params.py Parameters: every column a lobe may read is a field; a name that is not
    one is an error (a typo in a lobe fails instead of reading nothing)."""
    import pytest

    from pathtracer.materials.params import Parameters
    names = {f.name for f in dataclasses.fields(Parameters)}
    assert set(COLUMNS) <= names
    with pytest.raises(TypeError):
        Parameters(albeedo=np.zeros((3, 1), np.float32))
    P = Parameters(albedo=np.ones((3, 4), np.float32), roughness=np.arange(4, dtype=np.float32))
    with pytest.raises(AttributeError):
        P.albeedo = 1
    assert P.names() == ["albedo", "roughness"]
    taken = P.take(np.array([3, 1]))
    assert taken.names() == ["albedo", "roughness"] and taken.roughness.tolist() == [3.0, 1.0]
