"""The triangle kernels (the dense solver's form factors) on nearly folded pairs.

Pairs that touch along a crease, or nearly, and face each other across it at a small opening
angle (normals 110 to 180 degrees apart): where the adaptive receiver quadrature alone was off
by up to 5% (its estimate fooled by features as thin as the opening angle at the shared corners,
as thin at every subdivision level). References: the double contour integral in 20-digit
arithmetic (tests/folded_pairs.py, itself checked here against J. R. Howell, "A Catalog of
Radiation Heat Transfer Configuration Factors", 3rd ed., C-14 and C-16), reciprocity
(A_r F_rs = A_s F_sr) and closure (sum_j F_ij = 1 in a closed enclosure: Cohen and Wallace,
"Radiosity and Realistic Image Synthesis", 1993, eqs. 2.32 and 2.33).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from folded_pairs import contour_reference, folded_pairs, random_rotations
from hradio.errors import HradioWarning
from hradio.formfactor import triangle_form_factors
from hradio.formfactor.kernels import NEAR_RTOL

#: Opening angles of the reference pairs [degrees]: nearly closed folds to 20 (normals 160 apart).
ANGLES = (0.002, 0.03, 0.4, 20.0)
#: Absolute floor of the comparisons: the contour's logarithms cancel to F, so a tiny F (the
#: vertex kind reaches 1e-12) keeps their absolute rounding; far below any radiosity's concern.
ABSOLUTE = 1e-9


def _areas(t):
    return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)


def test_the_reference_reproduces_howell_c14_and_c16():
    floor = np.array([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)], float)
    wall = np.array([(0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 0, 0)], float)
    c, s = np.cos(np.radians(120.0)), np.sin(np.radians(120.0))
    tilted = np.array([(0, 0, 0), (0, c, s), (1, c, s), (1, 0, 0)])
    assert contour_reference(floor, wall) == pytest.approx(0.200043776, rel=1e-8)  # Howell C-14
    assert contour_reference(floor, tilted) == pytest.approx(0.086615, abs=1e-6)  # Howell C-16, 120 deg, A = B = 1


@pytest.mark.parametrize("kind", ["edge", "partial", "vertex", "gap"])
def test_folded_pairs_match_the_extended_precision_reference(kind):
    """The default near method (contour_or_adaptive) meets NEAR_RTOL on folded pairs, silently;
    near_method="adaptive" warns, and its receiver split under the source's edges keeps it
    within 1e-3 of the reference (measured on these 16 pairs: at most 3.4e-4 relative; 2.7e-2
    before the split, tests/folded_pairs.py's reference, benchmarks/RESULTS.md "cleanup")."""
    rng = np.random.default_rng(["edge", "partial", "vertex", "gap"].index(kind) + 20)
    receivers, sources = folded_pairs(rng, len(ANGLES), kind, ANGLES)
    with warnings.catch_warnings():
        warnings.simplefilter("error", HradioWarning)  # the default does not warn
        f = triangle_form_factors(receivers, sources)
    expected = np.array([contour_reference(r, s) for r, s in zip(receivers, sources)])  # 20-digit contour integral
    # the near pairs' target (NEAR_RTOL, 1e-5 relative): before the fix, off by 1e-3 to 5e-2
    assert np.all(np.abs(f - expected) <= NEAR_RTOL * expected + ABSOLUTE), (f, expected)
    with pytest.warns(HradioWarning, match="near_method='adaptive'.*contour_or_adaptive"):
        adaptive = triangle_form_factors(receivers, sources, near_method="adaptive")
    assert np.all(np.abs(adaptive - expected) <= 1e-3 * expected), (adaptive, expected)


def test_reciprocity_of_folded_pairs():
    rng = np.random.default_rng(7)
    angles = 10.0 ** rng.uniform(-3, np.log10(70.0), 40)
    pairs = [folded_pairs(rng, 40, kind, angles) for kind in ("edge", "partial", "vertex", "gap")]
    receivers = np.concatenate([p[0] for p in pairs])
    sources = np.concatenate([p[1] for p in pairs])
    forward = _areas(receivers) * triangle_form_factors(receivers, sources)
    backward = _areas(sources) * triangle_form_factors(sources, receivers)
    # A_r F_rs = A_s F_sr (Cohen & Wallace eq. 2.32) within the two values' tolerances
    scale = np.maximum(forward, backward)
    assert np.all(np.abs(forward - backward) <= 2 * NEAR_RTOL * scale + ABSOLUTE * _areas(receivers))


def _turned(triangles):
    """``triangles`` turned by a fixed random rotation (so that no coordinate is exact)."""
    return triangles @ random_rotations(np.random.default_rng(3), 1)[0].T + 0.3


def _closure(triangles):
    """sum_j F_ij (i != j) of every triangle of a closed surface, fronts inward."""
    n = len(triangles)
    i, j = np.nonzero(~np.eye(n, dtype=bool))
    f = triangle_form_factors(triangles[i], triangles[j])
    return np.bincount(i, f, minlength=n)


def test_closure_of_a_flat_tetrahedron():
    # base in z = 0, apex 3e-4 above it: the sides meet the base at 0.04 to 0.07 degrees
    v = np.array([(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.4, 0.9, 0.0), (0.45, 0.3, 3e-4)])
    faces = v[[(0, 1, 2), (0, 3, 1), (1, 3, 2), (2, 3, 0)]]  # wound inward
    centre = v.mean(axis=0)
    normals = np.cross(faces[:, 1] - faces[:, 0], faces[:, 2] - faces[:, 0])
    assert np.all(np.einsum("ij,ij->i", normals, centre - faces[:, 0]) > 0)
    # closed convex enclosure: every face sees exactly the other three (C&W eq. 2.33), to the
    # near pairs' 1e-5 (before the fix: off by 4e-4)
    np.testing.assert_allclose(_closure(_turned(faces)), 1.0, rtol=0, atol=NEAR_RTOL)


def test_closure_of_a_thin_wedge_enclosure():
    # two 1 x 1 plates meeting at the x axis at 0.05 degrees, closed by the back strip and the
    # two triangular ends; rectangles split into two triangles each (coplanar halves see nothing)
    a = np.radians(0.05)
    back = (np.cos(a), np.sin(a))
    o0, o1 = (0.0, 0.0, 0.0), (1.0, 0.0, 0.0)
    p0, p1 = (0.0, 1.0, 0.0), (1.0, 1.0, 0.0)
    q0, q1 = (0.0, *back), (1.0, *back)
    quads = [(o0, o1, p1, p0), (o0, q0, q1, o1), (p0, p1, q1, q0)]  # floor, roof, back
    triangles = [np.array(q)[[0, 1, 2]] for q in quads] + [np.array(q)[[0, 2, 3]] for q in quads]
    triangles += [np.array([o0, p0, q0]), np.array([o1, q1, p1])]  # the two ends
    triangles = np.array(triangles, dtype=float)
    centre = triangles.reshape(-1, 3).mean(axis=0)
    normals = np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
    outward = np.einsum("ij,ij->i", normals, centre - triangles[:, 0]) < 0
    triangles[outward] = triangles[outward][:, ::-1]  # fronts inward
    # C&W eq. 2.33, to the near pairs' 1e-5 (before the fix: off by 2.8e-4)
    np.testing.assert_allclose(_closure(_turned(triangles)), 1.0, rtol=0, atol=NEAR_RTOL)


def test_split_under_edges_keeps_the_area_and_no_piece_straddles_a_cut():
    """hradio.formfactor.polygon.split_under_edges cuts each receiver by the three planes
    through its source's edges that contain the receiver's normal: the pieces of a receiver
    cover its area exactly (to rounding, 1e-12 relative) with the same winding, and no piece
    has corners on both sides of any of the planes (each lies on one side, to 1e-12)."""
    from hradio.formfactor.polygon import split_under_edges

    rng = np.random.default_rng(5)
    receivers, sources = folded_pairs(rng, 30, "vertex", 10.0 ** rng.uniform(-3, 1.5, 30))
    normals = np.cross(receivers[:, 1] - receivers[:, 0], receivers[:, 2] - receivers[:, 0])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    pieces, owner = split_under_edges(receivers, np.arange(30), normals, sources)
    assert len(pieces) > 3 * 30  # the source's projected edges cross these receivers
    signed = 0.5 * np.einsum("pk,pk->p", np.cross(pieces[:, 1] - pieces[:, 0], pieces[:, 2] - pieces[:, 0]),
                             normals[owner])
    assert (signed > 0).all()
    np.testing.assert_allclose(np.bincount(owner, signed, minlength=30), _areas(receivers), rtol=1e-12)
    scale = np.abs(receivers).max()
    for k in range(3):
        start, along = sources[owner, k], sources[owner, (k + 1) % 3] - sources[owner, k]
        side = np.einsum("pik,pk->pi", pieces - start[:, None], np.cross(normals[owner], along))
        assert np.all((side.min(axis=1) >= -1e-12 * scale ** 2) | (side.max(axis=1) <= 1e-12 * scale ** 2))
