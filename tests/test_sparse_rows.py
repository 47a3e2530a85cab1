"""The sweeps' sparse row sums (hradio/sparse_rows.py, a drjit kernel) against their numpy
oracle and a dense matrix product, and the hierarchy's gather built on them
(hradio/hierarchy/gather.py) against its numpy version after a final gather."""

from __future__ import annotations

import numpy as np
import pytest

import hradio
from hradio.sparse_rows import CHUNK, SparseRows

from builders import SCENES


def _random_rows(rng, *, n_rows=60, n_columns=500, dtype=np.float64, integer=False):
    """A SparseRows of ``n_rows`` rows of 0 to 3 CHUNK entries (empty rows, rows of one
    chunk and rows cut into several) and the same matrix dense."""
    counts = rng.integers(0, 3 * CHUNK, n_rows)
    counts[:3] = (0, CHUNK, CHUNK + 1)  # an empty row and the chunk boundary
    columns = rng.integers(0, n_columns, counts.sum()).astype(np.int32)
    weights = (rng.integers(-4, 5, counts.sum()) if integer else rng.standard_normal(counts.sum())).astype(dtype)
    rows = rng.permutation(3 * n_rows)[:n_rows]  # output rows in any order, some never stored
    M = SparseRows(rows, np.cumsum(counts) - counts, columns, weights, n_columns)
    dense = np.zeros((n_rows, n_columns))
    np.add.at(dense, (np.repeat(np.arange(n_rows), counts), columns), weights.astype(np.float64))
    return M, dense


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("C", [1, 3, 4])
def test_row_sums_equal_the_dense_product(dtype, C):
    """y = M x from the kernel and from the numpy oracle equal the dense product M x to float64
    round-off (rtol 1e-12: sums of at most 384 terms of order 1, whose rounding is ~1e-14),
    for float32 and float64 weights and 1, 3 or 4 columns (colour channels and the probe's)."""
    rng = np.random.default_rng(1)
    M, dense = _random_rows(rng, dtype=dtype)
    x = rng.standard_normal((M.n_columns, C))
    expected = dense @ x
    np.testing.assert_allclose(M.apply(x), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(M.apply_reference(x), expected, rtol=1e-12, atol=1e-12)


def test_integer_row_sums_are_exact_and_repeat_bit_for_bit():
    """Small integers add exactly in any order, so kernel, oracle and dense product agree bit
    for bit; and the kernel's fixed chunking gives the same bits on every call (the checkpoints
    resume bit-identically only if every sweep does)."""
    rng = np.random.default_rng(2)
    M, dense = _random_rows(rng, dtype=np.float32, integer=True)
    x = rng.integers(-8, 9, (M.n_columns, 3)).astype(np.float64)
    y = M.apply(x)
    assert np.array_equal(y, dense @ x)
    assert np.array_equal(y, M.apply_reference(x))
    xr = rng.standard_normal((M.n_columns, 3))
    assert np.array_equal(M.apply(xr), M.apply(xr))


def test_transpose_and_duplicate_entries():
    """M^T u equals the dense transpose (rtol 1e-12), and from_entries sums duplicate (row,
    column) entries: rows 5 and 2 given out of order, row 5 twice at column 1 (1 + 2 = 3)."""
    rng = np.random.default_rng(3)
    M, dense = _random_rows(rng)
    u = rng.standard_normal(len(M.rows))
    np.testing.assert_allclose(M.apply_transpose(u), dense.T @ u, rtol=1e-12, atol=1e-12)
    E = SparseRows.from_entries(np.array([5, 2, 5]), np.array([1, 0, 1], dtype=np.int32),
                                np.array([1.0, 4.0, 2.0]), 2)
    assert E.rows.tolist() == [2, 5]
    assert np.array_equal(E.apply(np.array([[10.0], [100.0]])), [[40.0], [300.0]])


def test_a_column_count_mismatch_is_refused():
    M, _ = _random_rows(np.random.default_rng(4))
    with pytest.raises(ValueError, match="columns"):
        M.apply(np.zeros((M.n_columns + 1, 3)))


def test_gather_after_the_final_gather_equals_its_numpy_version(monkeypatch):
    """The Cornell box at eps 1e-3 with its final gather: the sweep's gather (drjit row sums)
    equals the numpy oracle over the same plan to float64 round-off (rtol 1e-12; measured
    about 1e-15 on the modern hall, benchmarks/RESULTS.md, speed3), the final gather keeps no
    pair of weight 0, and the transposed gather (the closure's outgoing sums) is the transpose
    of it with the pairs: sum_r w_r H_r(x) = sum_s x_s out_s(w) to rounding (rtol 1e-12)."""
    import hradio.solvers.hierarchical as hierarchical
    from hradio.hierarchy.gather import irradiance, irradiance_reference, outgoing
    from hradio.hierarchy.pushpull import pull

    seen = {}
    final_gather = hierarchical.final_gather

    def spy(h, links, **kwargs):
        n = final_gather(h, links, **kwargs)
        seen.update(h=h, links=links, pairs=dict(h.final_pairs), n=n)
        return n

    monkeypatch.setattr(hierarchical, "final_gather", spy)
    hradio.solve(hradio.load_scene(SCENES / "cornell-box.xml"), eps=1e-3)
    h, links, pairs = seen["h"], seen["links"], seen["pairs"]
    h.final_pairs, h.plan_key = pairs, None  # the solution dropped the solver's copies
    assert 0 < len(pairs["weight"]) <= seen["n"] and (pairs["weight"] != 0).all()
    rng = np.random.default_rng(5)
    leaf = h.tree.first_child < 0
    x = np.where(leaf[:, None], rng.random((h.tree.n_nodes, 3)), 0.0)
    _, Bx = pull(h, x * h.exposure[:, None], x.copy(), spread=False)
    H = irradiance(h, links, Bx)
    np.testing.assert_allclose(H, irradiance_reference(h, links, Bx), rtol=1e-12, atol=1e-12 * np.abs(H).max())
    w = np.where(leaf, rng.random(h.tree.n_nodes), 0.0)
    np.testing.assert_allclose((outgoing(h, links, w) * x[:, 0])[leaf].sum(), (w * H[:, 0])[leaf].sum(), rtol=1e-12)


@pytest.mark.parametrize("longest", [4, 3 * CHUNK])
def test_scaled_row_sums_are_the_row_sums_times_the_scale_bit_for_bit(longest):
    """apply(x, scale=s) is apply(x) * s[:, None] bit for bit: one IEEE product of the same
    row sum, made in the kernel when no row is cut into chunks (rows of at most 4 entries, as
    the gather's source map) and after the chunks' sums otherwise (rows up to 3 CHUNK)."""
    rng = np.random.default_rng(5)
    counts = rng.integers(0, longest + 1, 200)
    columns = rng.integers(0, 300, counts.sum()).astype(np.int32)
    M = SparseRows(None, np.cumsum(counts) - counts, columns, rng.random(counts.sum()).astype(np.float32), 300)
    x, scale = rng.standard_normal((300, 3)), rng.lognormal(size=200)
    assert np.array_equal(M.apply(x, scale=scale), M.apply(x) * scale[:, None])
    with pytest.raises(ValueError, match="scale of shape"):  # one factor a row, or a clear error
        M.apply(x, scale=scale[:-1])
