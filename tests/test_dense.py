"""The dense (classic) solver: closed-form cases, conservation, reciprocity, options."""

from __future__ import annotations

import numpy as np
import pytest

import hradio
from hradio.errors import MemoryBudgetError
from hradio.hierarchy import uniform_elements
from hradio.solvers.dense import form_factor_matrix, jacobi
from hradio.visibility import Visibility

from builders import SCENES, array_scene, box_quads, quad_triangles


def test_furnace_uniform_solution(furnace_scene):
    """Closed box, rho = 0.5, E = 1: B = E / (1 - rho) = 2 on every element (furnace test),
    for a coarse and a refined mesh, to 1e-5 relative."""
    for max_edge in (None, 0.3):
        sol = hradio.solve(furnace_scene, method="dense", max_edge=max_edge, rtol=1e-9)
        assert sol.status == "converged", sol.message
        np.testing.assert_allclose(sol.radiosity, 2.0, rtol=1e-5)


def test_cube_emitting_floor_two_triangles_per_face():
    """scenes/cube-emitting-floor.xml (Mitsuba's cube triangulation, two triangles per face, exact
    form factors): B = 1.0945954 (floor), 0.1780596 (ceiling), 0.1818363 (side average); values
    from the issue, computed with exact triangle form factors."""
    scene = hradio.load_scene(SCENES / "cube-emitting-floor.xml")
    sol = hradio.solve(scene, method="dense", rtol=1e-10)
    names = sol.shape_names
    shape = sol.element_shape
    A = sol.element_areas

    def mean(name):
        k = shape == names.index(name)
        return float((sol.radiosity[k, 0] * A[k]).sum() / A[k].sum())

    assert mean("floor") == pytest.approx(1.0945954, abs=2e-6)
    assert mean("ceiling") == pytest.approx(0.1780596, abs=2e-6)
    assert mean("walls") == pytest.approx(0.1818363, abs=2e-6)
    np.testing.assert_allclose(sol.radiosity[:, 0], sol.radiosity[:, 2])  # grey scene


def test_cube_one_square_per_face_with_exact_form_factors():
    """With one square element per face and exact square form factors (Howell C-11: 0.199824896
    opposite, C-14: 0.200043776 adjacent), the 6 x 6 system gives B = 1.0909091 (floor),
    0.1817458 (ceiling), 0.1818363 (each side) -- the issue's values; the dense Jacobi sweep
    reproduces them from hradio.form_factor's squares."""
    faces = box_quads()
    order = ["floor", "ceiling", "wall_x0", "wall_x1", "wall_z0", "wall_z1"]
    F = np.array([[0.0 if a == b else hradio.form_factor(faces[a], faces[b]) for b in order] for a in order])
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=1e-6)
    E = np.zeros((6, 3))
    E[0] = 1.0
    B, it, res, status = jacobi(F.astype(np.float32), E, np.full((6, 3), 0.5), rtol=1e-12, max_iterations=500)
    assert status == "converged"
    np.testing.assert_allclose(B[:, 0], [1.0909091, 0.1817458] + [0.1818363] * 4, atol=2e-6)


def test_matrix_reciprocity_closure_and_obstruction(furnace_scene):
    """A_i F_ij = A_j F_ji (reciprocity); sum_j F_ij = 1 in the closed box (closure, 1e-4)."""
    _, _, _, el = uniform_elements(furnace_scene, max_edge=0.5)
    F, counts, _ = form_factor_matrix(el, Visibility(furnace_scene), n_rays=4, scale=furnace_scene.scale)
    AF = el.areas[:, None] * F.astype(np.float64)
    np.testing.assert_allclose(AF, AF.T, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(F.sum(axis=1), 1.0, atol=1e-4)
    assert counts["pairs"] == el.n_elements * (el.n_elements - 1) // 2


def _two_squares(blocker: bool):
    """Unit squares at z=0 (facing +z) and z=1 (facing -z), optional black plate at z=0.5
    covering x < 0.5 (so about half of the rays are blocked)."""
    lo = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]
    hi = [[0, 0, 1], [0, 1, 1], [1, 1, 1], [1, 0, 1]]
    tris = quad_triangles(lo) + quad_triangles(hi)
    refl = [[0.5] * 3] * 4
    emis = [[1.0] * 3] * 2 + [[0.0] * 3] * 2
    if blocker:
        tris += quad_triangles([[-1, -1, 0.5], [0.5, -1, 0.5], [0.5, 2, 0.5], [-1, 2, 0.5]])
        refl += [[0.0] * 3] * 2
        emis += [[0.0] * 3] * 2
    return array_scene(tris, np.array(refl), np.array(emis))


def test_obstructed_is_at_most_unobstructed():
    """A blocker between two squares can only lower the transfer: every F entry with the plate is
    <= the unobstructed one, and the total drops to about half (the plate covers half the pairs of
    points: midpoints with x < 0.5), 0.199825 -> ~0.1 (Howell C-11 halved)."""
    free = _two_squares(False)
    blocked = _two_squares(True)
    sf = hradio.solve(free, method="dense", n_rays=64, rtol=1e-9)
    sb = hradio.solve(blocked, method="dense", n_rays=64, rtol=1e-9)
    top_f = sf.radiosity[2:4, 0]
    top_b = sb.radiosity[2:4, 0]
    assert (top_b <= top_f + 1e-12).all()
    # unblocked: B_t = rho f B_b, B_b = E + rho f B_t  =>  B_t = rho f E / (1 - rho^2 f^2),
    # f = 0.199824896 (Howell C-11); the two triangles per square make it exact to ~1e-4
    f = 0.199824896
    assert top_f.mean() == pytest.approx(0.5 * f / (1 - 0.25 * f**2), rel=1e-3)
    assert top_b.mean() == pytest.approx(0.5 * top_f.mean(), rel=0.15)


def test_memory_refusal_names_the_size(furnace_scene):
    with pytest.raises(MemoryBudgetError, match=r"GiB .* elements"):
        hradio.solve(furnace_scene, method="dense", max_edge=0.01, memory_limit=1 << 20)


def test_status_max_iterations_and_callback(furnace_scene):
    """maxiter=1 reports non-convergence (SciPy's convention); a callback can stop the solve."""
    sol = hradio.solve(furnace_scene, method="dense", max_iterations=1)
    assert sol.status == "max_iterations" and not sol.success
    assert sol.stats["iterations"] == 1 and len(sol.stats["residuals"]) == 1
    seen = []
    sol = hradio.solve(furnace_scene, method="dense", callback=lambda s: seen.append(s.iteration) or s.iteration >= 3)
    assert sol.status == "stopped" and seen == [1, 2, 3]


def test_deterministic_and_inputs_untouched():
    """Same seed, same radiosity bit for bit; the scene arrays are not mutated."""
    scene = _two_squares(True)
    before = scene.reflectance.copy(), scene.emission.copy(), scene.vertices.copy()
    a = hradio.solve(scene, method="dense", n_rays=8, seed=7)
    b = hradio.solve(scene, method="dense", n_rays=8, seed=7)
    assert np.array_equal(a.radiosity, b.radiosity)
    for x, y in zip(before, (scene.reflectance, scene.emission, scene.vertices)):
        assert np.array_equal(x, y)


def test_energy_balance_in_open_scene():
    """Emitted power = absorbed + escaped, and in the closed furnace box nothing escapes:
    sum (1 - rho) H A = sum E A (to 1e-5)."""
    faces = box_quads()
    tris = [t for q in faces.values() for t in quad_triangles(q)]
    scene = array_scene(tris, 0.5, 1.0)
    p = hradio.solve(scene, method="dense", max_edge=0.5, rtol=1e-10).power()
    np.testing.assert_allclose(p["absorbed"], p["emitted"], rtol=1e-5)


def test_unknown_method():
    with pytest.raises(ValueError, match="choose one of"):
        hradio.solve(_two_squares(False), method="nope")
