"""Anderson acceleration of the sweeps (hradio.solvers.acceleration): converges where Jacobi
crawls, to the same fixed point."""

from __future__ import annotations

import numpy as np
import pytest

import hradio
from hradio.solvers.acceleration import Anderson

from builders import array_scene, box_quads, quad_triangles


def test_anderson_solves_a_slow_linear_fixed_point():
    """x = M x + b with M nonnegative, row sums 0.995 (a bright enclosure: Jacobi's error shrinks
    by at most 0.995 a sweep, 2,760 sweeps for 1e-6). Anderson mixing reaches the exact solution
    (numpy.linalg.solve) to 1e-8 in under 50 sweeps (measured 8)."""
    rng = np.random.default_rng(1)
    n = 300
    M = rng.random((n, n))
    M *= 0.995 / M.sum(axis=1, keepdims=True)
    b = rng.random(n)
    exact = np.linalg.solve(np.eye(n) - M, b)
    mixer = Anderson(lower=np.zeros(n))
    x = b.copy()
    for k in range(1, 201):
        gx = M @ x + b
        if np.abs(gx - x).max() <= 1e-10 * np.abs(gx).max():
            break
        x = mixer.step(x, gx)
    assert k < 50, k
    np.testing.assert_allclose(x, exact, rtol=1e-8)
    # plain Jacobi after as many sweeps is still far off
    y = b.copy()
    for _ in range(k):
        y = M @ y + b
    assert np.abs(y - exact).max() / exact.max() > 0.1


def test_bright_furnace_converges_with_anderson_only():
    """Closed 1 x 1 x 1 box, every face E = 1 and rho = 0.99: B = E / (1 - rho) = 100 exactly.
    Jacobi sweeps shrink the error by 0.99 a sweep (1,375 sweeps to rtol 1e-6), so 300 sweeps
    stop at "max_iterations" (measured: still 47% off); with Anderson mixing the solve converges
    in under 100 (measured 40, over its 14 refinement passes). Every element is then within 1e-3
    of 100 (measured 1.9e-4: the links' closure error, about 2e-6, amplified by
    rho / (1 - rho) = 99 in so bright a box)."""
    tris = [t for q in box_quads((1.0, 1.0, 1.0)).values() for t in quad_triangles(q)]
    scene = array_scene(tris, 0.99, 1.0)
    kw = dict(method="hierarchical", eps=1e-3, max_iterations=300, clustering=False)
    slow = hradio.solve(scene, acceleration=None, **kw)
    fast = hradio.solve(scene, **kw)
    assert slow.status == "max_iterations"
    assert fast.status == "converged" and fast.stats["iterations"] < 100, fast.message
    np.testing.assert_allclose(fast.radiosity, 100.0, rtol=1e-3)


def test_acceleration_option_is_checked():
    tris = [t for q in box_quads((1.0, 1.0, 1.0)).values() for t in quad_triangles(q)]
    with pytest.raises(ValueError, match="acceleration"):
        hradio.solve(array_scene(tris, 0.5, 1.0), method="hierarchical", acceleration="chebyshev")


def test_mixed_steps_are_the_least_squares_steps_of_the_stacked_history():
    """Walker & Ni (2011) Algorithm AA: x_{k+1} = g(x_k) - dG gamma, gamma = argmin ||f_k - dF gamma||.
    The mixer hands the least-squares solver its history column-major (LAPACK copies the matrix
    into column-major order whatever its layout, so the solution is the same); its iterates are
    those of the formula with numpy's lstsq on np.stack(history, axis=1), bit for bit, on a
    linear fixed point that never restarts (residuals fall every sweep: checked)."""
    from hradio.solvers.acceleration import RCOND

    rng = np.random.default_rng(2)
    n, depth = 400, 3
    M = rng.random((n, n))
    M *= 0.99 / M.sum(axis=1, keepdims=True)
    b = rng.random(n)
    mixer = Anderson(depth=depth)
    x, fs, gs, norms = b.copy(), [], [], []
    for _ in range(12):
        gx = M @ x + b
        fs.append(gx - x)
        gs.append(gx)
        norms.append(np.linalg.norm(fs[-1]))
        mixed = mixer.step(x, gx)
        expected = gx  # the first step: no history yet
        if len(fs) > 1:
            last = range(max(0, len(fs) - 1 - depth), len(fs) - 1)  # the last depth differences
            dF = np.stack([fs[j + 1] - fs[j] for j in last], axis=1)
            dG = np.stack([gs[j + 1] - gs[j] for j in last], axis=1)
            expected = gx - dG @ np.linalg.lstsq(dF, fs[-1], rcond=RCOND)[0]
        assert np.array_equal(mixed, expected)
        x = mixed
    assert mixer.restarts == 0 and all(b < a for a, b in zip(norms, norms[1:]))
