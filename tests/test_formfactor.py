"""Tests of hradio.formfactor: closed forms, quadrature, drjit kernels, Monte Carlo, occlusion.

Reference values: J. R. Howell, "A Catalog of Radiation Heat Transfer Configuration Factors"
(3rd ed., http://www.thermalradiation.net), cases B-3 (differential area to a parallel
rectangle, corner point), C-11 (parallel opposed unit squares at distance 1: 0.199824896) and
C-14 (perpendicular unit squares sharing an edge: 0.200043776).
"""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from hradio.formfactor.polygon import clip_polygon, newell_normal
from hradio.formfactor.quadrature import analytic_form_factor
from hradio.formfactor.rules import DUNAVANT_5, duffy_gauss_legendre, subdivided
from hradio.formfactor import (
    FORM_FACTOR_METHODS,
    classify_pairs,
    form_factor,
    form_factor_with_error,
    point_to_polygon,
    point_to_triangle,
    triangle_form_factors,
    triangle_form_factors_with_error,
    validate_method,
)

#: Howell C-11: parallel opposed unit squares, distance 1.
PARALLEL_SQUARES = 0.199824896
#: Howell C-14: perpendicular unit squares with a common edge.
PERPENDICULAR_SQUARES = 0.200043776

FLOOR = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], float)  # normal +z
CEILING = np.array([(0, 0, 1), (0, 1, 1), (1, 1, 1), (1, 0, 1)], float)  # normal -z
WALL_Y0 = np.array([(0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)], float)  # normal +y


def split_square(square):
    """The two triangles of a quadrilateral (fan from corner 0)."""
    return np.array([square[[0, 1, 2]], square[[0, 2, 3]]])


def triangle_area(tri):
    return 0.5 * np.linalg.norm(np.cross(tri[..., 1, :] - tri[..., 0, :], tri[..., 2, :] - tri[..., 0, :]), axis=-1)


def square_by_triangles(receiver, source):
    """F between two quadrilaterals from triangle_form_factors: 4 pairs, receiver-area weighted."""
    r, s = split_square(receiver), split_square(source)
    rv = np.repeat(r, 2, axis=0)
    sv = np.tile(s, (2, 1, 1))
    f = triangle_form_factors(rv, sv)
    return float(np.sum(triangle_area(rv) * f) / triangle_area(r).sum())


def howell_b3(a, b, c):
    """Howell B-3: differential area to a parallel a x b rectangle at distance c, normal through a corner."""
    A, B = a / c, b / c
    return (
        A / np.sqrt(1 + A**2) * np.arctan(B / np.sqrt(1 + A**2))
        + B / np.sqrt(1 + B**2) * np.arctan(A / np.sqrt(1 + B**2))
    ) / (2 * np.pi)


def box_faces(lx, ly, lz, n):
    """Inward-facing triangles of an lx x ly x lz box, each face an n x n grid of squares split in two."""
    faces = []
    corner_axes = [  # (origin, u, v) with u x v pointing into the box
        ((0, 0, 0), (lx, 0, 0), (0, ly, 0)),  # z = 0, normal +z
        ((0, 0, lz), (0, ly, 0), (lx, 0, 0)),  # z = lz, normal -z
        ((0, 0, 0), (0, ly, 0), (0, 0, lz)),  # x = 0, normal +x
        ((lx, 0, 0), (0, 0, lz), (0, ly, 0)),  # x = lx, normal -x
        ((0, 0, 0), (0, 0, lz), (lx, 0, 0)),  # y = 0, normal +y
        ((0, ly, 0), (lx, 0, 0), (0, 0, lz)),  # y = ly, normal -y
    ]
    for o, u, v in corner_axes:
        o, u, v = (np.array(w, float) for w in (o, u, v))
        for i in range(n):
            for j in range(n):
                p = o + u * i / n + v * j / n
                q = np.array([p, p + u / n, p + u / n + v / n, p + v / n])
                faces.extend(split_square(q))
    tri = np.array(faces)
    centre = np.array([lx, ly, lz]) / 2
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert np.all(np.einsum("ij,ij->i", normal, centre - tri.mean(axis=1)) > 0)
    return tri


def random_facing_pairs(rng, n, separation):
    """n random triangle pairs facing each other, bounding-sphere gap >= separation x larger diameter."""
    r = rng.normal(size=(n, 3, 3))
    s = rng.normal(size=(n, 3, 3)) * rng.uniform(0.3, 2.0, size=(n, 1, 1))
    r -= r.mean(axis=1, keepdims=True)
    s -= s.mean(axis=1, keepdims=True)
    rad_r = np.linalg.norm(r, axis=-1).max(axis=1)
    rad_s = np.linalg.norm(s, axis=-1).max(axis=1)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    s += d[:, None] * (rad_r + rad_s + separation * 2 * np.maximum(rad_r, rad_s))[:, None, None]
    flip = np.einsum("ij,ij->i", np.cross(r[:, 1] - r[:, 0], r[:, 2] - r[:, 0]), d) < 0
    r[flip] = r[flip][:, [0, 2, 1]]
    flip = np.einsum("ij,ij->i", np.cross(s[:, 1] - s[:, 0], s[:, 2] - s[:, 0]), d) > 0
    s[flip] = s[flip][:, [0, 2, 1]]
    return r, s


# ---------------------------------------------------------------- quadrature rules
@pytest.mark.parametrize(
    "rule, degree",
    [(DUNAVANT_5, 5), (duffy_gauss_legendre(3), 4), (duffy_gauss_legendre(5), 8), (subdivided(DUNAVANT_5, 2), 5)],
)
def test_triangle_rules_integrate_monomials_exactly(rule, degree):
    # Over the triangle (0,0), (1,0), (0,1): int x^a y^b = a! b! / (a + b + 2)! (area 1/2).
    from math import factorial

    corners = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    points = rule.points(corners)
    for a in range(degree + 1):
        for b in range(degree + 1 - a):
            exact = factorial(a) * factorial(b) / factorial(a + b + 2)
            approx = 0.5 * np.sum(rule.weights * points[:, 0] ** a * points[:, 1] ** b)
            assert approx == pytest.approx(exact, rel=1e-12, abs=1e-15), (a, b)
    if rule is DUNAVANT_5:  # the embedded rule is exact to degree 2 only
        low = lambda a, b: 0.5 * np.sum(rule.low_weights * points[:, 0] ** a * points[:, 1] ** b)
        assert low(2, 0) == pytest.approx(1 / 12, rel=1e-12)
        assert low(1, 1) == pytest.approx(1 / 24, rel=1e-12)
        assert low(3, 0) != pytest.approx(1 / 20, rel=1e-6)


def test_reference_quadrature_rule_independence():
    # The adaptive reference converges to the same value with a different receiver rule.
    f = analytic_form_factor(FLOOR, WALL_Y0, rule=duffy_gauss_legendre(4))[0]
    assert f == pytest.approx(PERPENDICULAR_SQUARES, rel=1e-6)  # Howell C-14


# ---------------------------------------------------------------- closed form, point to polygon
@pytest.mark.parametrize("a, b, c", [(1.0, 1.0, 1.0), (1.3, 0.7, 0.9), (5.0, 0.2, 0.3), (0.01, 0.02, 2.0)])
def test_point_to_parallel_rectangle_matches_howell_b3(a, b, c):
    rectangle = np.array([(0, 0, c), (0, b, c), (a, b, c), (a, 0, c)], float)  # faces -z
    expected = howell_b3(a, b, c)  # Howell B-3
    assert point_to_polygon([0, 0, 0], [0, 0, 1], rectangle) == pytest.approx(expected, rel=1e-12)
    # drjit kernel, rectangle as two triangles
    tris = split_square(rectangle)
    f = point_to_triangle(np.zeros((2, 3)), np.tile([0.0, 0, 1], (2, 1)), tris)
    assert f.sum() == pytest.approx(expected, rel=1e-12)


def test_point_to_polygon_hemisphere_clipping_against_monte_carlo():
    # A rectangle in the plane z = 0.9 seen from a tilted receiver: its tangent plane cuts the
    # rectangle, so only part of it counts. Reference: brute-force integral of
    # max(cos_r, 0) cos_s / (pi r^2) over the rectangle with 4e6 seeded uniform points.
    a, b, c = 1.3, 0.7, 0.9
    rectangle = np.array([(0, 0, c), (0, b, c), (a, b, c), (a, 0, c)], float)
    x = np.array([0.8, 0.3, 0.0])
    n = np.array([-0.9, 0.1, 0.3]) / np.linalg.norm([-0.9, 0.1, 0.3])
    rng = np.random.default_rng(1)
    u = rng.random((4_000_000, 2))
    y = np.stack([u[:, 0] * a, u[:, 1] * b, np.full(len(u), c)], axis=1)
    r = y - x
    d2 = np.einsum("ij,ij->i", r, r)
    kernel = np.maximum(r @ n, 0) * c / (np.pi * d2**2) * a * b
    expected, sigma = kernel.mean(), kernel.std() / np.sqrt(len(kernel))
    below = y @ n < x @ n
    assert 0.1 < below.mean() < 0.9  # the rectangle really straddles the tangent plane
    f = point_to_polygon(x, n, rectangle)
    assert abs(f - expected) < 4 * sigma  # sigma ~ 1e-5
    assert f < point_to_polygon(x, [0, 0, 1], rectangle)  # less than the untilted view
    f_dr = point_to_triangle(np.tile(x, (2, 1)), np.tile(n, (2, 1)), split_square(rectangle)).sum()
    assert f_dr == pytest.approx(f, rel=1e-12)


def test_point_kernel_matches_numpy_twin_on_random_configurations():
    # Random points, normals and triangles (front and back facing, straddling the tangent plane):
    # the drjit kernel and the numpy closed form agree to rounding (both float64).
    rng = np.random.default_rng(7)
    x = rng.normal(size=(400, 3))
    n = rng.normal(size=(400, 3))
    tri = rng.normal(size=(400, 3, 3))
    expected = np.array([point_to_polygon(x[i], n[i], tri[i]) for i in range(400)])
    f = point_to_triangle(x, n, tri)
    assert np.count_nonzero(expected) > 100
    np.testing.assert_allclose(f, expected, rtol=1e-10, atol=1e-14)


def test_point_behind_source_sees_nothing():
    # The source's front (counter-clockwise normal, -z here) faces away from a point above it.
    rectangle = np.array([(0, 0, 1), (0, 1, 1), (1, 1, 1), (1, 0, 1)], float)
    assert point_to_polygon([0.5, 0.5, 2.0], [0, 0, -1], rectangle) == 0.0
    assert point_to_triangle([[0.5, 0.5, 2.0]], [[0, 0, -1]], rectangle[None, :3])[0] == 0.0


# ---------------------------------------------------------------- polygon to polygon, analytic
def test_parallel_squares_analytic_matches_howell_c11():
    f = form_factor(FLOOR, CEILING, method="analytic")
    assert f == pytest.approx(PARALLEL_SQUARES, rel=1e-6)  # Howell C-11


def test_perpendicular_squares_analytic_matches_howell_c14():
    f, err = form_factor_with_error(FLOOR, WALL_Y0, method="analytic")
    assert f == pytest.approx(PERPENDICULAR_SQUARES, rel=1e-6)  # Howell C-14
    assert err < 1e-7


def test_unit_cube_one_element_per_face():
    # Floor of the unit cube to the ceiling (Howell C-11) and to each of the four walls
    # (Howell C-14); closure: the six faces see everything, sum = 1.
    walls = [
        WALL_Y0,
        np.array([(0, 1, 0), (1, 1, 0), (1, 1, 1), (0, 1, 1)], float),  # y = 1, normal -y
        np.array([(0, 0, 0), (0, 1, 0), (0, 1, 1), (0, 0, 1)], float),  # x = 0, normal +x
        np.array([(1, 0, 0), (1, 0, 1), (1, 1, 1), (1, 1, 0)], float),  # x = 1, normal -x
    ]
    to_ceiling = form_factor(FLOOR, CEILING)
    to_walls = [form_factor(FLOOR, w) for w in walls]
    assert to_ceiling == pytest.approx(PARALLEL_SQUARES, rel=1e-6)  # Howell C-11
    for f in to_walls:
        assert f == pytest.approx(PERPENDICULAR_SQUARES, rel=1e-6)  # Howell C-14
    assert form_factor(FLOOR, FLOOR) == 0.0  # a plane does not see itself
    assert to_ceiling + sum(to_walls) == pytest.approx(1.0, abs=1e-6)  # closure


def test_reciprocity_of_polygons():
    # A_r F_rs = A_s F_sr for a unit square and a tilted triangle partly below its horizon.
    tri = np.array([(0.2, -0.5, 0.3), (1.5, 0.4, 1.6), (-0.4, 0.9, 1.1)])
    if np.cross(tri[1] - tri[0], tri[2] - tri[0]) @ (FLOOR.mean(0) - tri.mean(0)) < 0:
        tri = tri[::-1]
    a_tri = triangle_area(tri)
    forward = form_factor(FLOOR, tri)
    backward = form_factor(tri, FLOOR)
    assert forward > 0.01
    assert 1.0 * forward == pytest.approx(a_tri * backward, rel=1e-7)


def test_non_convex_polygons_are_additive():
    # An L-shaped receiver is the union of two rectangles: A_L F_L->s = sum A_i F_i->s; and
    # F_r->L = sum F_r->i (additivity of the source integral).
    ell = np.array([(0, 0, 0), (2, 0, 0), (2, 1, 0), (1, 1, 0), (1, 2, 0), (0, 2, 0)], float)
    part_a = np.array([(0, 0, 0), (2, 0, 0), (2, 1, 0), (0, 1, 0)], float)
    part_b = np.array([(0, 1, 0), (1, 1, 0), (1, 2, 0), (0, 2, 0)], float)
    source = np.array([(0.5, 0.5, 1.5), (0.5, 2.5, 1.5), (2.5, 2.5, 1.5), (2.5, 0.5, 1.5)], float)
    f_ell = form_factor(ell, source)
    assert 3.0 * f_ell == pytest.approx(2.0 * form_factor(part_a, source) + form_factor(part_b, source), rel=1e-7)
    ell_down = ell[::-1] + [0, 0, 1.5]  # the L as a source above the square, facing down
    square = np.array([(0.5, 0.5, 0), (2.5, 0.5, 0), (2.5, 2.5, 0), (0.5, 2.5, 0)], float)
    f_sum = form_factor(square, part_a[::-1] + [0, 0, 1.5]) + form_factor(square, part_b[::-1] + [0, 0, 1.5])
    assert form_factor(square, ell_down) == pytest.approx(f_sum, rel=1e-7)


def test_source_straddling_receiver_plane_analytic_against_monte_carlo():
    # A square standing across the floor's plane (half below z = 0): only its upper half counts
    # (hemisphere clipping); the Monte Carlo estimator clips by max(cos, 0) independently.
    straddling = np.array([(0.3, 1.2, -0.5), (0.3, 1.2, 0.5), (1.3, 1.2, 0.5), (1.3, 1.2, -0.5)], float)[::-1]
    upper_half = np.array([(0.3, 1.2, 0.0), (0.3, 1.2, 0.5), (1.3, 1.2, 0.5), (1.3, 1.2, 0.0)], float)[::-1]
    f = form_factor(FLOOR, straddling)
    assert f > 0.05
    assert f == pytest.approx(form_factor(FLOOR, upper_half), rel=1e-7)  # clipped-polygon reference
    mc, sigma = form_factor_with_error(FLOOR, straddling, method="monte_carlo", samples=1 << 18, seed=3)
    assert abs(f - mc) < 4 * sigma
    # the triangle kernel on the same geometry
    assert square_by_triangles(FLOOR, straddling) == pytest.approx(f, rel=1e-5)


# ---------------------------------------------------------------- Monte Carlo
def test_monte_carlo_agrees_with_analytic_and_is_seeded():
    f, sigma = form_factor_with_error(FLOOR, CEILING, method="monte_carlo", samples=1 << 16, seed=11)
    assert 0 < sigma < 1e-3
    assert abs(f - PARALLEL_SQUARES) < 4 * sigma  # Howell C-11
    again = form_factor_with_error(FLOOR, CEILING, method="monte_carlo", samples=1 << 16, seed=11)
    assert again == (f, sigma)
    other = form_factor(FLOOR, CEILING, method="monte_carlo", samples=1 << 16, seed=12)
    assert other != f


# ---------------------------------------------------------------- triangle kernels
def test_triangle_kernel_parallel_squares_howell_c11():
    assert square_by_triangles(FLOOR, CEILING) == pytest.approx(PARALLEL_SQUARES, rel=1e-6)  # Howell C-11


def test_triangle_kernel_perpendicular_squares_howell_c14():
    assert square_by_triangles(FLOOR, WALL_Y0) == pytest.approx(PERPENDICULAR_SQUARES, rel=1e-5)  # Howell C-14


def test_triangle_kernel_matches_reference_on_random_pairs_of_every_class():
    # Far (gap >= 3 diameters), mid (1-3) and near (< 1) random facing pairs, plus pairs sharing
    # an edge: kernel against the adaptive numpy reference (rtol 1e-9).
    rng = np.random.default_rng(3)
    groups = {sep: random_facing_pairs(rng, 40, sep) for sep in (4.0, 1.5, 0.2)}
    r_edge = rng.normal(size=(40, 3, 3))
    s_edge = np.stack([r_edge[:, 1], r_edge[:, 0], rng.normal(size=(40, 3))], axis=1)  # shares edge 0-1
    groups["edge"] = (r_edge, s_edge)
    for key, (r, s) in groups.items():
        f, err = triangle_form_factors_with_error(r, s)
        expected = np.array([form_factor(r[i], s[i]) for i in range(len(r))])
        nonzero = expected > 1e-8
        assert nonzero.sum() >= 15, key
        rel = np.abs(f - expected)[nonzero] / expected[nonzero]
        tolerance = 1e-4 if key == "edge" else 1e-5  # the dense solver's accuracy targets
        assert rel.max() < tolerance, (key, rel.max())
        assert np.all(f[~nonzero] < 1e-7)
        if key == 4.0:  # far pairs: the embedded-rule estimate bounds the error
            assert np.all(err >= np.abs(f - expected))
    classes = classify_pairs(*groups[4.0])
    assert classes.far.size == 40


def test_small_receivers_within_a_large_sources_sphere_classify_by_the_distance_to_it():
    """A small receiver inside a large source's bounding sphere, away from the source itself:
    the receiver's distance to the source triangle sets how smooth F_dA->s is over the receiver,
    so the pair is far or mid (the bounding-sphere gap, used before, made every such pair near).
    Random receivers (diameter 0.05-0.4) over and beyond a 10-wide source triangle, up to 1.5
    above and 0.5 below its plane, tilted at random: kernel against the adaptive numpy reference
    (rtol 1e-9); measured worst relative error 1.5e-8 (far, 181 pairs) and 7.0e-9 (mid, 27)
    (measured); limit the dense solver's far/mid target 1e-5."""
    rng = np.random.default_rng(11)
    source = np.array([[-5.0, 0.0, -5.0], [0.0, 0.0, 5.0], [5.0, 0.0, -5.0]])  # faces +y
    n = 300
    centre = np.stack([rng.uniform(-6, 6, n), rng.uniform(-0.5, 1.5, n), rng.uniform(-6, 6, n)], axis=1)
    r = centre[:, None] + 0.05 * rng.normal(size=(n, 3, 3))
    # wind each receiver to face the source's centre
    normal = np.cross(r[:, 1] - r[:, 0], r[:, 2] - r[:, 0])
    flip = np.einsum("ij,ij->i", normal, source.mean(axis=0) - centre) < 0
    r[flip] = r[flip][:, [0, 2, 1]]
    s = np.broadcast_to(source, (n, 3, 3)).copy()
    centres, radius = r.mean(axis=1), np.sqrt(((r - r.mean(axis=1)[:, None]) ** 2).sum(-1).max(1))
    source_radius = np.sqrt(((source - source.mean(axis=0)) ** 2).sum(axis=1)).max()
    sphere_gap = np.linalg.norm(centres - source.mean(axis=0), axis=1) - radius - source_radius
    classes = classify_pairs(r, s)
    moved = np.concatenate([classes.far, classes.mid])
    assert moved.size >= 150
    assert np.count_nonzero(sphere_gap[moved] < 0) >= 100  # near by the bounding spheres
    f = triangle_form_factors(r[moved], s[moved])
    expected = np.array([form_factor(r[i], source) for i in moved])
    nonzero = expected > 1e-8
    assert nonzero.sum() >= 150
    rel = np.abs(f - expected)[nonzero] / expected[nonzero]
    assert rel.max() < 1e-5, rel.max()


def test_triangle_kernel_reciprocity_on_separated_pairs():
    rng = np.random.default_rng(5)
    r, s = random_facing_pairs(rng, 500, 5.0)
    forward = triangle_form_factors(r, s)
    backward = triangle_form_factors(s, r)
    assert np.all(forward > 0)
    np.testing.assert_allclose(triangle_area(r) * forward, triangle_area(s) * backward, rtol=1e-6)


@pytest.mark.parametrize("size, n", [((1.0, 1.0, 1.0), 3), ((1.0, 2.0, 3.0), 3)])
def test_triangle_kernel_closure_of_a_closed_box(size, n):
    # Every triangle of a closed box sees only the box: sum_j F_ij = 1 (enclosure rule).
    tri = box_faces(*size, n)
    m = len(tri)
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    f = triangle_form_factors(tri[i.ravel()], tri[j.ravel()]).reshape(m, m)
    np.testing.assert_allclose(f.sum(axis=1), 1.0, atol=1e-4)
    assert np.all(np.diag(f) == 0.0)  # a triangle does not see itself


def test_triangle_kernel_edge_cases():
    t = np.array([(0, 0, 0), (1, 0, 0), (0, 1, 0)], float)
    coplanar = np.array([(2, 0, 0), (3, 0, 0), (2, 1, 0)], float)
    above_facing = np.array([(0, 0, 1), (0, 1, 1), (1, 0, 1)], float)  # faces -z
    above_back = above_facing[[0, 2, 1]]  # faces +z: its back is towards t
    straddling = np.array([(0.2, 1.5, -0.5), (0.2, 1.5, 0.7), (0.9, 1.5, 0.7)], float)[[0, 2, 1]]
    sliver = np.array([(0, 0, 1), (0, 1, 1), (1e-6, 0.5, 1)], float)  # faces -z, area 5e-7
    rv = np.array([t, t, t, t, t])
    sv = np.array([coplanar, t, above_back, straddling, sliver])
    f = triangle_form_factors(rv, sv)
    assert f[0] == 0.0  # coplanar
    assert f[1] == 0.0  # identical (same plane)
    assert f[2] == 0.0  # back-facing
    assert f[3] == pytest.approx(form_factor(t, straddling), rel=1e-5)  # partly below the horizon
    assert f[4] == pytest.approx(form_factor(t, sliver), rel=1e-5)  # degenerate sliver, finite
    # a sliver receiver: F is the mean of F_dA over it, finite
    receiver_sliver = np.array([(0, 0, 0), (1e-6, 0.5, 0), (0, 1, 0)], float)  # faces +z
    f_r = triangle_form_factors(receiver_sliver[None], above_facing[None])[0]
    assert f_r == pytest.approx(form_factor(receiver_sliver, above_facing), rel=1e-5)
    assert 0 < f_r < 1


@pytest.mark.parametrize("tilt_z, height, kind", [(-0.05, 60.0, "far"), (-0.2, 16.0, "mid")])
def test_far_receiver_cut_by_the_source_plane(tilt_z, height, kind):
    # A source high above a receiver, tilted so that its plane cuts the receiver: only the
    # receiver's part in front of the source sees it (the kernel clips the receiver before its
    # far/mid rule). References: the adaptive numpy quadrature, and the clipped receiver polygon.
    receiver = np.array([(-3, -3, 0), (3, -3, 0), (0, 3, 0)], float)
    tilt = np.array([1.0, 0.0, tilt_z]) / np.hypot(1.0, tilt_z)  # source normal
    centre = np.array([-tilt_z * height, 0.0, height])  # its plane passes near x = 0 at z = 0
    u = np.cross(tilt, [0, 1.0, 0])
    v = np.cross(tilt, u)
    source = centre + 2.0 * np.array([u, v, -u - v])
    if np.cross(source[1] - source[0], source[2] - source[0]) @ tilt < 0:
        source = source[[0, 2, 1]]
    heights = (receiver - centre) @ tilt
    assert heights.min() < 0 < heights.max()  # the source's plane cuts the receiver
    classes = classify_pairs(receiver[None], source[None])
    assert classes.cut.tolist() == [0] and getattr(classes, kind).tolist() == [0]
    f = triangle_form_factors(receiver[None], source[None])[0]
    assert f > 1e-6
    assert f == pytest.approx(form_factor(receiver, source), rel=1e-5)
    front = clip_polygon(receiver, source[0], tilt)
    share = np.linalg.norm(newell_normal(front)) / triangle_area(receiver)
    assert 0.05 < share < 0.95
    assert f == pytest.approx(share * form_factor(front, source), rel=1e-5)


def test_triangle_kernels_compile_once():
    # Fresh inputs of a new size reuse every compiled kernel (no Python literals that change).
    dr = pytest.importorskip("drjit")
    rng = np.random.default_rng(9)
    triangle_form_factors(*random_facing_pairs(rng, 64, 4.0))
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.kernel_history()
        triangle_form_factors(*random_facing_pairs(rng, 1000, 4.0))
        history = [k for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT]
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert history and all(k["cache_hit"] for k in history)


# ---------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "polygon, words",
    [
        ([(0, 0, 0), (1, 0, 0)], "k >= 3"),
        ([(0, 0, 0), (1, 0, 0), (np.nan, 1, 0)], "non-finite"),
        ([(0, 0, 0), (1, 0, 0), (2, 0, 0)], "degenerate"),
        ([(0, 0, 0), (1, 0, 0), (1, 1, 0.1), (0, 1, 0)], "not planar"),
        ("square", "not an array of numbers"),
    ],
)
def test_bad_polygons_raise_errors_naming_the_polygon(polygon, words):
    with pytest.raises(ValueError, match="source polygon") as info:
        form_factor(FLOOR, polygon)
    assert words in str(info.value)
    with pytest.raises(ValueError, match="receiver polygon"):
        form_factor(polygon, FLOOR)


def test_unknown_method_lists_the_valid_ones():
    with pytest.raises(ValueError) as info:
        form_factor(FLOOR, CEILING, method="hemicube")
    message = str(info.value)
    assert "'hemicube'" in message
    for name in FORM_FACTOR_METHODS:
        assert repr(name) in message
    assert validate_method("monte_carlo") == "monte_carlo"
    assert set(FORM_FACTOR_METHODS) == {"analytic", "monte_carlo"}


def test_sampled_methods_reject_non_convex_polygons():
    ell = np.array([(0, 0, 1), (0, 2, 1), (1, 2, 1), (1, 1, 1), (2, 1, 1), (2, 0, 1)], float)  # faces -z
    assert form_factor(FLOOR, ell) > 0  # the analytic method takes it (signed fan)
    with pytest.raises(ValueError, match="source polygon is not convex.*split it into convex pieces"):
        form_factor(FLOOR, ell, method="monte_carlo")


def test_bad_triangle_arrays_raise():
    t = split_square(FLOOR)
    with pytest.raises(ValueError, match="receiver_vertices must be an \\(n, 3, 3\\)"):
        triangle_form_factors(t[:, :2], t)
    with pytest.raises(ValueError, match="same shape"):
        triangle_form_factors(t, t[:1])
    bad = t.copy()
    bad[1, 2, 0] = np.inf
    with pytest.raises(ValueError, match="source_vertices has non-finite corners in triangle\\(s\\) \\[1\\]"):
        triangle_form_factors(t, bad)
    # an unknown near method names the valid ones (it used to fall back to the adaptive one)
    with pytest.raises(ValueError, match="near_method.*'simpson'.*'adaptive', 'contour', 'contour_or_adaptive'"):
        triangle_form_factors(t, t, near_method="simpson")


# ---------------------------------------------------------------- occlusion (scene branch)
def _scene_of(polygons):
    from hradio.scene import Scene

    tris = np.concatenate([split_square(p) for p in polygons])
    n = len(tris)
    return Scene(
        vertices=tris,
        uvs=np.zeros((n, 3, 2)),
        shape_index=np.zeros(n, np.int32),
        reflectance=np.zeros((n, 2, 3)),
        emission=np.zeros((n, 2, 3)),
        shapes=[],
        sensors=[],
    )


@pytest.mark.skipif(importlib.util.find_spec("hradio.visibility") is None, reason="hradio.visibility not written yet")
@pytest.mark.parametrize("method", ["analytic", "monte_carlo"])
def test_blockers_between_parallel_squares(method):
    # Floor and ceiling of the unit cube (Howell C-11 without occluders). A plate at z = 0.5
    # over x < 0.5 blocks a ray exactly when its midpoint has x < 0.5, which by the symmetry
    # x -> 1 - x of both squares is half of the transfer: F = C-11 / 2. A plate wider than the
    # squares blocks everything: F = 0.
    half = np.array([(0, 0, 0.5), (0.5, 0, 0.5), (0.5, 1, 0.5), (0, 1, 0.5)], float)
    full = np.array([(-1, -1, 0.5), (2, -1, 0.5), (2, 2, 0.5), (-1, 2, 0.5)], float)
    options = dict(method=method, samples=1 << 15, seed=1)
    clear, clear_err = form_factor_with_error(FLOOR, CEILING, scene=_scene_of([FLOOR, CEILING]), **options)
    partial, partial_err = form_factor_with_error(FLOOR, CEILING, scene=_scene_of([FLOOR, CEILING, half]), **options)
    blocked = form_factor(FLOOR, CEILING, scene=_scene_of([FLOOR, CEILING, full]), **options)
    assert abs(clear - PARALLEL_SQUARES) < max(4 * clear_err, 1e-5)  # Howell C-11, nothing in the way
    assert partial < clear  # obstructed <= unobstructed
    assert abs(partial - PARALLEL_SQUARES / 2) < 4 * partial_err  # half of Howell C-11
    assert blocked == pytest.approx(0.0, abs=1e-9)


def test_rule_kernel_lanes_and_unrolled_agree(monkeypatch):
    """The two layouts of the receiver-rule kernel (one lane per (pair, point) for small batches,
    the rule unrolled in one lane per pair for large ones) give the same F and error: they are one
    sum in a different order (float64, relative 1e-12)."""
    import hradio.formfactor.kernels as k

    rng = np.random.default_rng(7)
    n = 3000
    rv = rng.random((n, 3, 3))
    sv = (rng.random((n, 3, 3)) + np.array([0.0, 0.0, 2.0]))[:, ::-1]  # roughly facing
    monkeypatch.setattr(k, "RULE_LANES_MAX_PAIRS", 10**9)
    f_lanes, e_lanes = k.triangle_form_factors_with_error(rv, sv)
    monkeypatch.setattr(k, "RULE_LANES_MAX_PAIRS", 1)
    f_unrolled, e_unrolled = k.triangle_form_factors_with_error(rv, sv)
    assert (f_lanes > 0).sum() > n // 5  # about a third of these random pairs face each other
    np.testing.assert_allclose(f_unrolled, f_lanes, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(e_unrolled, e_lanes, rtol=1e-9, atol=1e-15)


def test_node_indexed_form_factors_equal_the_pair_arrays():
    """node_form_factors_with_error gathers the corners inside the kernels from one array of node
    triangles; it must give triangle_form_factors_with_error's values bit for bit (far, mid, cut
    and near pairs all occur among random triangles), and refuse indices outside the array."""
    from hradio.formfactor import node_form_factors_with_error, triangle_form_factors_with_error

    rng = np.random.default_rng(1)
    V = rng.normal(size=(300, 3, 3))
    r, s = rng.integers(0, 300, 20000), rng.integers(0, 300, 20000)
    fa, ea = triangle_form_factors_with_error(V[r], V[s])
    fn, en = node_form_factors_with_error(V, r, s)
    assert 0.3 < (fa > 0).mean() < 0.9
    assert np.array_equal(fa, fn) and np.array_equal(ea, en)
    with pytest.raises(ValueError, match="source indices"):
        node_form_factors_with_error(V, r[:3], np.array([0, 1, 300]))


def test_node_child_form_factors_match_the_point_kernel():
    """The links' one-level-down point form factors (hradio.hierarchy.links), gathered inside one kernel
    from the node arrays, equal point_to_triangle at the receiver's child centroids
    (hradio.hierarchy.links.child_centroids) and from its centroid to the source's midpoint children
    (hradio.hierarchy.links.child_triangles), to rounding (measured 1.6e-14)."""
    from hradio.formfactor import point_to_triangle
    from hradio.formfactor.kernels import node_child_form_factors
    from hradio.hierarchy.links import child_centroids, child_triangles

    rng = np.random.default_rng(2)
    V = rng.normal(size=(200, 3, 3))
    N = np.cross(V[:, 1] - V[:, 0], V[:, 2] - V[:, 0])
    N /= np.linalg.norm(N, axis=1)[:, None]
    r, s = rng.integers(0, 200, 5000), rng.integers(0, 200, 5000)
    at, to = node_child_form_factors(V, N, r, s)
    nr = np.repeat(N[r], 4, axis=0)
    pf = point_to_triangle(child_centroids(V[r]).reshape(-1, 3), nr, np.repeat(V[s], 4, axis=0)).reshape(-1, 4)
    ps = point_to_triangle(np.repeat(V[r].mean(axis=1), 4, axis=0), nr, child_triangles(V[s]).reshape(-1, 3, 3))
    assert 0.2 < (pf > 0).mean() < 0.8
    np.testing.assert_allclose(at, pf, rtol=0, atol=1e-12)
    np.testing.assert_allclose(to, ps.reshape(-1, 4), rtol=0, atol=1e-12)


def test_no_pairs_give_empty_form_factors():
    """Zero pairs are a valid batch (a refinement pass that made no link): both entry points
    return empty float arrays instead of launching a kernel on empty arrays (drjit raised
    'incompatible sizes' there)."""
    from hradio.formfactor.kernels import node_form_factors_with_error, triangle_form_factors_with_error

    for F, err in (triangle_form_factors_with_error(np.zeros((0, 3, 3)), np.zeros((0, 3, 3))),
                   node_form_factors_with_error(np.eye(3)[None].repeat(2, axis=0), np.zeros(0, int), np.zeros(0, int))):
        assert F.shape == (0,) and err.shape == (0,) and F.dtype == np.float64


def test_irradiance_vector_is_the_point_form_factor_for_every_facing_normal():
    """Lambert's irradiance vector Phi of a triangle (hradio.formfactor.pointpolygon.
    irradiance_vector) gives F_dA->T = n . Phi for every normal n whose hemisphere holds the
    whole triangle (Arvo 1994): against the clipped closed form point_to_polygon on random
    points in front of the triangle and random such normals (to 1e-12); far away it tends to
    the point source A cos_s / (pi d^2) along the direction to the centroid (relative 1e-3 at
    d = 100 triangle sizes), and it is 0 behind the triangle's plane."""
    from hradio.formfactor.pointpolygon import irradiance_vector, point_to_polygon

    rng = np.random.default_rng(7)
    tri = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.2, 0.9, 0.0]])  # front +z
    checked = 0
    for _ in range(200):
        x = rng.uniform(-1, 2, 3) * [1, 1, 0] + [0, 0, rng.uniform(0.05, 2)]
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        if not np.all((tri - x) @ n > 1e-9):  # only normals that see the whole triangle
            continue
        phi = irradiance_vector(x[None], tri[None])[0]
        assert phi @ n == pytest.approx(point_to_polygon(x[None], n[None], tri)[0], abs=1e-12)
        checked += 1
    assert checked > 20
    far = np.array([30.0, 40.0, 80.0])
    c = tri.mean(axis=0)
    d = np.linalg.norm(c - far)
    w = (c - far) / d
    area = 0.5 * np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0]))
    point = area * (-w[2]) / (np.pi * d * d) * w  # cos_s = n_s . (far - c) / d
    np.testing.assert_allclose(irradiance_vector(far[None], tri[None])[0], point, rtol=1e-3)
    assert np.all(irradiance_vector(np.array([[0.3, 0.3, -1.0]]), tri[None]) == 0.0)
