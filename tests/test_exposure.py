"""Exposure (hradio.exposure): surfaces buried inside solids, and the hierarchical solver's
exposure-weighted push, checked against geometry and the furnace."""

from __future__ import annotations

import numpy as np

import hradio
from hradio.exposure import Exposure
from hradio.hierarchy import uniform_elements
from hradio.visibility import Visibility

from builders import SCENES, array_scene, box_quads, quad_triangles


def _shape_area(scene, name):
    k = [s.name for s in scene.shapes].index(name)
    v = scene.vertices[scene.shape_index == k]
    return 0.5 * np.linalg.norm(np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]), axis=1), v


def test_cornell_floor_exposure_is_the_area_outside_the_blocks():
    """The Cornell blocks are upright prisms standing on the floor (scenes/cornell-box.xml, from
    Cornell's published data): their footprints equal their top faces (the quads at the block
    heights 165 and 330 mm). The floor's exposed fraction is 1 - footprints / floor area
    = 0.8248; boundary elements are sampled with 16 points each, which leaves a few 1e-4 of
    noise (limit 3e-3). The walls see no back face at all: exposure exactly 1 there."""
    scene = hradio.load_scene(SCENES / "cornell-box.xml")
    el = uniform_elements(scene, max_edge=20.0)
    el = el[-1] if isinstance(el, tuple) else el
    e = Exposure(scene, Visibility(scene))(el.vertices, el.normals, np.arange(el.n_elements))
    floor_areas, _ = _shape_area(scene, "floor")
    footprint = 0.0
    for block in ("short_block", "tall_block"):
        a, v = _shape_area(scene, block)
        top = np.ptp(v[:, :, 1], axis=1) < 1e-6  # horizontal triangles: the top face
        footprint += a[top].sum()
    expected = 1.0 - footprint / floor_areas.sum()
    shape = scene.shape_index[el.triangle]
    names = [s.name for s in scene.shapes]
    floor = shape == names.index("floor")
    measured = np.sum(el.areas[floor] * e[floor]) / el.areas[floor].sum()
    assert abs(measured - expected) < 3e-3, (measured, expected)
    for wall in ("back_wall", "left_wall_red", "right_wall_green"):
        assert (e[shape == names.index(wall)] == 1.0).all()


def test_a_black_two_sided_sheet_buries_nothing():
    """scenes/occluder.xml: the blocker is a two-sided black square (reflectance 0 on both
    sides, nothing carried on either). Its back is not the inside of a solid, so every point of
    the floor, the light and the blocker is exposed: e = 1 exactly (counting a black
    back as a solid's inside made floor elements near the shadow show e down to 0.66,
    which shifted the push-down and the links' shadow rays)."""
    scene = hradio.load_scene(SCENES / "occluder.xml")
    assert [s.twosided for s in scene.shapes] == [False, False, True]
    el = uniform_elements(scene, max_edge=0.25)[-1]
    e = Exposure(scene, Visibility(scene))(el.vertices, el.normals, np.arange(el.n_elements))
    assert (e == 1.0).all()


def _furnace_with_block():
    """Closed 4 x 4 x 4 room (inward faces) with a one-sided 1 x 1 x 1 cube standing on the
    floor (outward faces, no bottom): every surface E = 1, rho = 0.5."""
    tris = [t for q in box_quads((4.0, 4.0, 4.0)).values() for t in quad_triangles(q)]
    cube = box_quads((1.0, 1.0, 1.0))
    for name, q in cube.items():
        if name != "floor":
            tris += quad_triangles((q + np.array([1.3, 0.0, 1.3]))[::-1])  # outward
    return array_scene(tris, 0.5, 1.0)


def test_furnace_with_a_block_on_the_floor():
    """Every exposed point of a closed furnace sees only exposed surfaces of uniform B, so
    B = E / (1 - rho) = 2 there exactly; the floor under the cube sees only the cube's black
    backs, so it gets no light: B = E = 1. The exposure-weighted push gives both (area-weighted
    means within 1%, the hierarchy's averaging error on the furnace, measured 0.6% in
    test_hierarchical); the plain push (exposure=False) spreads the coarse links' light over
    the buried floor too, which lifts it far above 1 (asserted, so the test can tell them apart)."""
    scene = _furnace_with_block()
    on = hradio.solve(scene, method="hierarchical", eps=1e-4, rtol=1e-9)
    off = hradio.solve(scene, method="hierarchical", eps=1e-4, rtol=1e-9, exposure=False)
    c = on.element_vertices.mean(axis=1)
    under = (on.element_shape == 0) & (np.abs(c[:, 0] - 1.8) < 0.5) & (np.abs(c[:, 2] - 1.8) < 0.5) & (c[:, 1] < 1e-9)
    A = on.element_areas
    assert under.any()
    assert on.exposure is not None and off.exposure is None
    exposed = on.exposure == 1.0
    B = on.radiosity[:, 0]
    assert abs(np.sum(A[exposed] * B[exposed]) / A[exposed].sum() - 2.0) < 2e-2
    buried = under & (on.exposure == 0.0)
    assert buried.any()
    assert abs(np.sum(A[buried] * B[buried]) / A[buried].sum() - 1.0) < 1e-2
    c_off = off.element_vertices.mean(axis=1)
    under_off = ((off.element_shape == 0) & (np.abs(c_off[:, 0] - 1.8) < 0.45) & (np.abs(c_off[:, 2] - 1.8) < 0.45)
                 & (c_off[:, 1] < 1e-9))
    assert off.radiosity[under_off, 0].max() > 1.2
    # the camera sees the exposed part, E + (B - E) / e. On the partly buried elements, which
    # lie in the floor-block contact strip, its exposure-weighted mean is within 10% of 2
    # (measured +4.5%: the children's weights there come from centroids that may be buried;
    # fully exposed neighbours are +0..2.5%) and no element shows less than 80% of 2 (measured
    # 1.72, on a sliver with e = 3/64), whereas the buried region under the plain push sits
    # at 1.37 on average
    part = (on.exposure > 0) & (on.exposure < 1)
    assert part.sum() >= 8
    shown = on.exposed_radiosity[part, 0]
    w = A[part] * on.exposure[part]
    assert abs(np.sum(w * shown) / w.sum() - 2.0) < 0.2
    assert shown.min() > 1.6


def _enclosure_of(scene, triangles, copies):
    """Mean enclosed fraction of ``triangles`` (rows of scene.vertices), each sampled ``copies``
    times with independent streams (node ids)."""
    from hradio.mesh import make_elements, patches_of

    patches = patches_of(scene)
    idx = np.repeat(np.asarray(triangles), copies)
    el = make_elements(scene, patches, idx, np.zeros(len(idx), np.int64), np.zeros((len(idx), 3), np.int64))
    sampler = Exposure(scene, Visibility(scene))
    return sampler.enclosure(el.vertices, el.normals, np.arange(len(idx)))


def test_enclosed_fraction_is_the_form_factor_to_the_patches():
    """Exposure.enclosure estimates sum_j F_ij over the patches, which the closure of the
    hierarchical solver uses (hradio.solvers.hierarchical, closure). Two parallel unit squares one
    unit apart, facing each other: F = 0.19982 (Howell's catalogue, parallel equal squares, X = Y = 1;
    measured 0.1992); 2 x 256
    element samples of 64 rays, binomial sigma 0.0022, limit 0.01. Inside a closed box every ray
    hits a patch: exactly 1. With the top square black (no patch) nothing is hit: exactly 0."""
    floor = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]], float)[::-1]  # faces +y
    top = np.array([[0, 1, 0], [1, 1, 0], [1, 1, 1], [0, 1, 1]], float)  # faces -y
    tris = quad_triangles(floor) + quad_triangles(top)
    plates = array_scene(tris, 0.5, 0.0)
    assert np.allclose(np.cross(plates.vertices[0, 1] - plates.vertices[0, 0],
                                plates.vertices[0, 2] - plates.vertices[0, 0])[1], 1.0)  # floor faces +y
    f = _enclosure_of(plates, [0, 1], 256)
    assert abs(f.mean() - 0.19982) < 0.01, f.mean()
    black_top = array_scene(tris, np.array([[0.5] * 3] * 2 + [[0.0] * 3] * 2), 0.0)
    assert (_enclosure_of(black_top, [0, 1], 4) == 0.0).all()
    box = array_scene([t for q in box_quads((1.0, 2.0, 3.0)).values() for t in quad_triangles(q)], 0.5, 0.0)
    assert (_enclosure_of(box, np.arange(12), 4) == 1.0).all()
