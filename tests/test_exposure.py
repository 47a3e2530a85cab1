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


def _elements_of(scene, triangles, copies):
    """Elements on ``triangles`` (rows of scene.vertices), each ``copies`` times."""
    from hradio.mesh import make_elements, patches_of

    idx = np.repeat(np.asarray(triangles), copies)
    return make_elements(scene, patches_of(scene), idx, np.zeros(len(idx), np.int64), np.zeros((len(idx), 3), np.int64))


def _enclosure_of(scene, triangles, copies):
    """Mean enclosed fraction of ``triangles`` (rows of scene.vertices), each sampled ``copies``
    times with independent streams (node ids)."""
    el = _elements_of(scene, triangles, copies)
    sampler = Exposure(scene, Visibility(scene))
    return sampler.enclosure(el.vertices, el.normals, np.arange(el.n_elements))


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


#: The window room (:func:`_window_room`): its window in the wall x = 0 and its emitter outside.
WINDOW = (1.0, 2.5, 1.0, 3.0)  # y0, y1, z0, z1 [m]
EMITTER = (-1.0, 0.75, 2.75, 1.0, 3.0)  # x, y0, y1, z0, z1 [m]; faces +x
EMITTER_EXITANCE = 10.0 * np.pi  # W/m^2


def _cells(quad, size):
    """The quad (4, 3) cut into cells of about ``size`` [m]: (n, 4, 3), wound as the quad."""
    q = np.asarray(quad, dtype=float)
    n_u, n_v = (max(1, int(round(np.linalg.norm(q[k] - q[0]) / size))) for k in (1, 3))
    u, v = (q[1] - q[0]) / n_u, (q[3] - q[0]) / n_v
    p0 = (q[0] + u * np.arange(n_u)[:, None, None] + v * np.arange(n_v)[None, :, None]).reshape(-1, 1, 3)
    return p0 + np.array([0 * u, u, u + v, v])[None]


def _window_room(reflectance):
    """The box [0, 4] x [0, 3] x [0, 4] m (inward faces, 0.5 m cells) with a 1.5 x 2 m opening
    (``WINDOW``) in its wall x = 0, a one-sided 1 x 0.6 x 1 m box standing on the floor at
    x 2.5-3.5, z 0.5-1.5 (outward faces, no bottom), and a 2 x 2 m emitter (``EMITTER``, 0.5 m
    cells) 1 m outside the window, facing it; the room's sides have ``reflectance``, shape 0; the
    emitter is shape 1 (the last 32 triangles)."""
    y0, y1, z0, z1 = WINDOW
    quads = np.concatenate([_cells(q, 0.5) for q in box_quads((4.0, 3.0, 4.0)).values()])
    c = quads.mean(axis=1)
    quads = quads[~((np.abs(c[:, 0]) < 1e-9) & (y0 < c[:, 1]) & (c[:, 1] < y1) & (z0 < c[:, 2]) & (c[:, 2] < z1))]
    box = [(q + np.array([2.5, 0.0, 0.5]))[::-1] for name, q in box_quads((1.0, 0.6, 1.0)).items() if name != "floor"]
    x, ey0, ey1, ez0, ez1 = EMITTER
    emitter = _cells([[x, ey0, ez0], [x, ey1, ez0], [x, ey1, ez1], [x, ey0, ez1]], 0.5)
    tris = [t for q in [*quads, *box, *emitter] for t in quad_triangles(q)]
    n, n_e = len(tris), 2 * len(emitter)
    refl = np.zeros((n, 3))
    refl[:-n_e] = reflectance
    emission = np.zeros((n, 3))
    emission[-n_e:] = EMITTER_EXITANCE
    return array_scene(tris, refl, emission, shape_index=np.r_[np.zeros(n - n_e, int), np.ones(n_e, int)])


def _emitter_to_window_factor(grid=200):
    """F from the emitter to the window: the form factor from a point to a parallel rectangle
    whose corner lies on the point's normal (Howell's catalogue, B-3: with a, b the rectangle's
    sides over the distance, F = (A atan(B / A) + B' atan(A / B')) / (2 pi), A = a / sqrt(1 + a^2),
    B' = b / sqrt(1 + b^2)), odd in a and b, so that four corners with signs give any rectangle,
    averaged over a grid x grid midpoint rule on the emitter."""
    x, ey0, ey1, ez0, ez1 = EMITTER
    y0, y1, z0, z1 = WINDOW

    def corner(a, b):
        a, b = a / -x, b / -x
        sa, sb = np.sqrt(1 + a * a), np.sqrt(1 + b * b)
        return (a / sa * np.arctan(b / sa) + b / sb * np.arctan(a / sb)) / (2 * np.pi)

    t = (np.arange(grid) + 0.5) / grid
    y, z = np.meshgrid(ey0 + (ey1 - ey0) * t, ez0 + (ez1 - ez0) * t)
    F = corner(y1 - y, z1 - z) - corner(y0 - y, z1 - z) - corner(y1 - y, z0 - z) + corner(y0 - y, z0 - z)
    return float(F.mean())


def test_an_emitter_outside_a_window_is_exposed_and_encloses_the_window():
    """An emitter 1 m outside a room's window sees the backs of the room's one-sided wall around
    the window over about half of its hemisphere, but it is not inside a solid: the rest of its
    hemisphere escapes or looks into the room. Its exposure must be 1 (it was 0.62: counting
    every ray that hit a back as buried; a false burial now needs all 16 rays of a point to hit
    backs, (1 - f)^16 <= 2.4e-5 with its points' open fraction f >= 0.486, Howell B-3 for the
    wall's back minus the window, so the mean is within 1e-3 of 1). Its enclosed fraction must
    be the form factor to the window, 0.3324 (Howell B-3 integrated over the emitter,
    :func:`_emitter_to_window_factor`): every ray through the window lands on a patch (a closed
    room behind it), every other ray escapes or hits a black back. It was 0.53 (the rays to the
    backs left out of the count); measured 0.3343; 8 copies of each of its 32 triangles, 64 +
    256 rays each: binomial sigma 0.0018, limit 0.01. The floor under the box stays buried:
    exposure 0 exactly on its four cells (the box's backs close every direction), 1 on the rest."""
    scene = _window_room(0.5)
    F = _emitter_to_window_factor()
    assert abs(F - 0.3324) < 1e-4, F
    emitter = _elements_of(scene, np.nonzero(scene.shape_index == 1)[0], 8)
    sampler = Exposure(scene, Visibility(scene))
    e = sampler(emitter.vertices, emitter.normals, np.arange(emitter.n_elements))
    assert e.mean() > 0.999, e.mean()
    q = sampler.enclosure(emitter.vertices, emitter.normals, np.arange(emitter.n_elements))
    assert abs(q.mean() - F) < 0.01, (q.mean(), F)
    c = scene.vertices.mean(axis=1)
    floor = np.nonzero(np.abs(scene.vertices[:, :, 1]).max(axis=1) < 1e-9)[0]
    el = _elements_of(scene, floor, 1)
    e_floor = sampler(el.vertices, el.normals, np.arange(el.n_elements))
    under = (c[floor, 0] > 2.5) & (c[floor, 0] < 3.5) & (c[floor, 2] > 0.5) & (c[floor, 2] < 1.5)
    assert under.sum() == 8  # four 0.5 m cells, two triangles each
    assert (e_floor[under] == 0.0).all() and (e_floor[~under] == 1.0).all()


def test_a_room_lit_through_a_window_receives_what_passes_the_window():
    """The window room (reflectance 0.01, so that the room's irradiance is almost all direct),
    clustered with a link budget of 5000 (most of the emitter's light on cluster links, the
    closure's source scale on them): the power the room's surfaces receive, sum A H = sum A B /
    rho, must be what leaves the emitter through the window, M A F = 10 pi * 4 * 0.3324 =
    41.77 W, plus the interreflections, at most rho / (1 - rho) = 1.01% more. It was 1.60x
    that (the emitter's exposure 0.62 put its enclosed fraction at 0.53, and the closure's
    source scale made its cluster links send twice what they should; benchmarks/RESULTS.md,
    "exposure"). Measured 1.007. Limit 5%."""
    rho = 0.01
    scene = _window_room(rho)
    sol = hradio.solve(scene, method="hierarchical", clustering=True, link_budget=5000)
    assert sol.stats["n_cluster_links"] > sol.stats["n_element_links"]
    room = sol.element_shape == 0
    received = float((sol.element_areas[room] * sol.radiosity[room, 1]).sum() / rho)
    through_window = EMITTER_EXITANCE * 4.0 * _emitter_to_window_factor()
    assert abs(received / through_window - 1.0) < 0.05, (received, through_window)
