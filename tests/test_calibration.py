"""Calibration (hradio.hierarchy.calibration): cosine rays read the finished solution, and the
cluster links' light is scaled region by region to what they find."""

from __future__ import annotations

import numpy as np
import pytest

import hradio
from hradio.errors import OptionError
from hradio.hierarchy.calibration import MIN_REGION_RAYS, Z, Calibration

from builders import array_scene, quad_triangles
from test_clustering import _subdivided_box


def _light_over_a_floor_edge(n=12, low=0.05, high=0.15, m=4, width=0.3):
    """A 1 x 1 m floor (y = 0, facing +y) of n x n quads, reflectance 0.5, and above its edge
    z = 0 a 0.3 m wide light standing upright between heights 0.05 and 0.15 m, facing +z
    (E = 1, black, m quads): it lights the floor at grazing angles and touches nothing."""
    tris = []
    for i in range(n):
        for j in range(n):
            x0, x1, z0, z1 = i / n, (i + 1) / n, j / n, (j + 1) / n
            tris += list(quad_triangles(np.array([(x0, 0, z0), (x0, 0, z1), (x1, 0, z1), (x1, 0, z0)], float)))
    floor = len(tris)
    a = 0.5 - width / 2
    for i in range(m):
        x0, x1 = a + width * i / m, a + width * (i + 1) / m
        tris += list(quad_triangles(np.array([(x0, low, 0), (x1, low, 0), (x1, high, 0), (x0, high, 0)], float)))
    tris = np.asarray(tris)
    reflectance = np.zeros((len(tris), 3))
    reflectance[:floor] = 0.5
    emission = np.zeros((len(tris), 3))
    emission[floor:] = 1.0
    return array_scene(tris, reflectance, emission), tris, floor


def test_calibration_brings_budget_limited_cluster_links_to_the_form_factor():
    """The light over the floor's edge above, clustered with a link budget of 40 (cluster links
    only, whose far field at grazing angles delivers about 0.6 of the light:
    benchmarks/RESULTS.md, "Lead (branch near ...)"), no closure and no final gather: the
    floor's mean irradiance is its form factor to the light, 0.012631 (the double contour
    integral of hradio.formfactor.contour over every floor x light triangle pair; exact to its
    error estimate, 5e-6). With 256 calibration rays per leaf (288 leaves: 73,728 rays, about
    930 of them hitting the light) measured 1.074-1.113 of it over seeds 0-3, against
    0.575-0.638 without: the regions far from the light, where a handful of rays hit it, are
    left as the links have them (MIN_EFFECTIVE_RAYS), and there the links deliver too much.
    Limits: every seed within 15 %, and the error of the four seeds' mean at most a third of
    the uncalibrated one's."""
    from hradio.formfactor.contour import contour_form_factors

    scene, tris, floor = _light_over_a_floor_edge()
    r = np.repeat(np.arange(floor), len(tris) - floor)
    s = np.tile(np.arange(floor, len(tris)), floor)
    F, _ = contour_form_factors(tris[r], tris[s])
    area = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
    expected = float((area[r] * F).sum() / area[:floor].sum())
    assert expected == pytest.approx(0.012631, rel=1e-3)
    ratios = {0: [], 256: []}
    for seed in range(4):
        for rays in ratios:
            sol = hradio.solve(scene, clustering=True, closure=False, final_gather=False, link_budget=40, seed=seed,
                               calibration=rays)
            assert sol.stats["n_element_links"] == 0 and sol.stats["calibration_rays"] == rays * sol.n_elements
            up = sol.elements.normals[:, 1] > 0.5
            A = sol.element_areas[up]
            ratios[rays].append(float((A * sol.radiosity[up, 0]).sum() / A.sum()) / 0.5 / expected)
    assert max(abs(x - 1) for x in ratios[256]) < 0.15, ratios
    assert abs(np.mean(ratios[256]) - 1) < abs(np.mean(ratios[0]) - 1) / 3, ratios


def _clustered_closed_box(n=4):
    """test_clustering.py's closed 1 m box of n x n quads a face, with E = 1 and rho = 0.5 on
    every face: B = E / (1 - rho) = 2 everywhere (the furnace)."""
    return array_scene(np.asarray(_subdivided_box(n).vertices), 0.5, 1.0)


def test_calibration_keeps_the_clustered_furnace_exact():
    """In a closed box with E = 1 and rho = 0.5 on every surface, B = 2 (Cohen & Wallace 1993,
    the furnace): every calibration ray reads the same radiosity, so the rays find exactly what
    the closed links deliver and calibration changes nothing. Clustered at eps 1e-2 (most light
    on cluster links), with calibration against without: every ratio 1 (to 1e-6: the rays read
    one radiosity to the sweeps' rtol), the same radiosity to the sweeps' rtol (1e-6), and
    B = 2 to the closure's own error (0.5 %)."""
    scene = _clustered_closed_box()
    with_ = hradio.solve(scene, eps=1e-2, clustering=True, calibration=64)
    without = hradio.solve(scene, eps=1e-2, clustering=True, calibration=0)
    assert with_.stats["n_cluster_links"] > 1000 and with_.stats["calibration_rays"] > MIN_REGION_RAYS
    assert abs(with_.stats["mean_ratio_emitted"] - 1) < 1e-6 and abs(with_.stats["mean_ratio_reflected"] - 1) < 1e-6
    assert np.abs(with_.radiosity - without.radiosity).max() < 2e-6
    assert np.abs(with_.radiosity / 2.0 - 1.0).max() < 5e-3


def _bare_calibration(region, full, n_rays=1024):
    cal = Calibration.__new__(Calibration)
    cal.region, cal.full, cal.n_regions, cal.n_rays = np.asarray(region), np.asarray(full, dtype=float), len(full), n_rays
    return cal


def test_a_difference_within_the_rays_noise_changes_nothing():
    """A region whose rays and links differ by less than Z standard errors keeps its links'
    light (ratio exactly 1); one that differs by 2 Z is given the whole difference, on the part
    of its light that the ratio scales; a region with too few rays for any estimate is never
    scaled."""
    cal = _bare_calibration([0, 0, 1, 1, 2], [1.0, 1.0, 0.0])
    A = np.ones(5)
    delivered = np.full((5, 3), 1.0)
    cluster = np.full((5, 3), 0.5)
    var = np.full((5, 3), 0.01)  # region se = sqrt(2 * 0.01) = 0.1414
    se = np.sqrt(2 * 0.01)
    found = delivered.copy()
    found[0:2] += 0.5 * Z * se / 2  # region 0: N - D = 0.5 Z se
    found[2:4] += 2.0 * Z * se / 2  # region 1: N - D = 2 Z se
    found[4] += 10.0  # region 2: too few rays
    r = cal._ratio([(found, var, found * found / 1024)] * 2, delivered, cluster, A)  # two halves that agree
    assert np.all(r[0:2] == 1.0)
    assert r[2:4] == pytest.approx(1.0 + 2 * Z * se / 1.0)  # C = 2 * 0.5 = 1
    assert np.all(r[4] == 1.0)


def test_calibration_is_off_by_default():
    """Off unless asked for (benchmarks/RESULTS.md, "calibration": on the white living room its
    rounds fed on their own correction): a clustered solve at the defaults casts no ray."""
    sol = hradio.solve(_clustered_closed_box(), eps=1e-2, clustering=True)
    assert sol.stats["n_cluster_links"] > 0 and sol.stats["calibration_rays"] == 0


def test_calibration_is_checked():
    scene = _clustered_closed_box(2)
    with pytest.raises(OptionError, match="square number"):
        hradio.solve(scene, calibration=5)
    with pytest.raises(OptionError, match="at least 4"):
        hradio.solve(scene, calibration=1)
    with pytest.raises(OptionError, match="calibration"):
        hradio.solve(scene, calibration=-1)
    with pytest.raises(TypeError, match="calibration"):
        hradio.solve(scene, calibration=1.5)


def test_an_unclustered_solve_is_not_calibrated():
    """Calibration scales cluster links only: a solve without them keeps its links' light (the
    element links are exact to their quadrature) and casts no calibration ray."""
    scene = _clustered_closed_box(2)
    sol = hradio.solve(scene, clustering=False, calibration=16)
    assert sol.stats["calibration_rays"] == 0 and sol.stats["calibration_regions"] == 0
