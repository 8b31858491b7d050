"""KHR_materials_unlit (materials/unlit.py), the kind the contributor recipe was followed for
(docs/contributing.md, "Adding a material"): registered with what it declares, a delta lobe of
weight 0 that ends paths in every convention, emission = base colour (times the vertex colour,
which multiplies no other kind's emission), and rendered as that emission alone."""
from __future__ import annotations

import numpy as np

import pathtracer
from pathtracer.core.measures import Convention
from pathtracer.materials.base import sample_in
from pathtracer.materials.registry import KIND_DIFFUSE, KIND_UNLIT, KINDS, LOBES
from pathtracer.materials.unlit import Unlit
from pathtracer.scene.materials import Materials
from pathtracer.scene.scene import CornerData, build_scene
from pathtracer.materials.params import Parameters

from tests.conftest import box_triangles, make_scene


def test_registered_with_its_capabilities():
    assert LOBES[KIND_UNLIT] is Unlit and KINDS[KIND_UNLIT].name == "unlit"
    assert not Unlit.smooth and not Unlit.needs_wo and not Unlit.transmits and Unlit.columns == ("albedo",)
    assert Unlit.emission_times_vertex_colour
    assert not any(kind.lobe.emission_times_vertex_colour for kind in KINDS if kind.lobe is not Unlit)


def test_sampling_ends_paths_in_every_convention():
    m = 7
    P = Parameters(albedo=np.full((3, m), 0.4, np.float32))
    u = np.random.default_rng(1).random((3, m), dtype=np.float32)
    for convention in Convention.measures():
        wi, weight, density, delta = sample_in(Unlit, P, None, u, convention)
        assert delta.all() and (weight == 0).all() and (density == 1).all()
    assert (Unlit.eval(P, None, wi) == 0).all() and Unlit.albedo(P) is P.albedo
    assert (Unlit.density(P, None, wi).proj == 0).all()


def test_a_box_shows_its_emission_and_nothing_else():
    """Under a white background, an unlit box's pixels are its emission (edge pixels: a blend of it
    and the background, the same blend in every channel)."""
    emission = np.array([0.2, 0.4, 0.6])
    scene = make_scene([(box_triangles((-1, -1, -1), (1, 1, 1), inward=False),
                         {"kind": KIND_UNLIT, "albedo": tuple(emission), "emission": tuple(emission)})])
    from tests.integrator.test_analytic import _camera
    image = pathtracer.render(scene, 32, 32, spp=4, max_depth=2, background=(1, 1, 1), seed=3,
                              camera=_camera((2.5, 2.0, 4.0), (0, 0, 0))).image
    covered = (1 - image) / (1 - emission)  # a pixel is covered x emission + (1 - covered) x background
    np.testing.assert_allclose(covered[..., 0], covered[..., 2], atol=1e-5)
    np.testing.assert_allclose(covered[..., 1], covered[..., 2], atol=1e-5)
    assert (covered[..., 2] > 1 - 1e-5).mean() > 0.2


def test_the_vertex_colour_multiplies_its_emission_only():
    """Two quads facing the camera with a red vertex colour: the unlit one shows emission x red,
    an emissive diffuse one its emission untinted (glTF: COLOR_0 multiplies the base colour, which
    is the unlit material's emission)."""
    def quad_at(x):
        return [[(x, -1, 0), (x + 1.5, -1, 0), (x + 1.5, 1, 0)], [(x, -1, 0), (x + 1.5, 1, 0), (x, 1, 0)]]
    corners = np.array(quad_at(-2) + quad_at(0.5), dtype=np.float64)
    materials = Materials.from_rows([{"name": "unlit", "kind": KIND_UNLIT, "albedo": (1, 1, 1), "emission": (1, 1, 1)},
                                     {"name": "lamp", "kind": KIND_DIFFUSE, "albedo": (0, 0, 0), "emission": (1, 1, 1)}])
    colors = np.tile(np.array([1.0, 0.0, 0.0, 1.0]), (4, 3, 1))
    scene = build_scene(corners, [0, 0, 1, 1], materials, corner_data=CornerData(colors=colors))
    from pathtracer.integrator.lights import emission
    prim = np.arange(4)
    le = emission(scene, scene.material[prim], prim, np.full(4, 0.2, np.float32), np.full(4, 0.2, np.float32))
    np.testing.assert_array_equal(le[:, :2], [[1, 1], [0, 0], [0, 0]])
    np.testing.assert_array_equal(le[:, 2:], np.ones((3, 2)))
