"""Device copies of node arrays made once per array (hradio.device_arrays): the same values as
a fresh upload, reused for the same array, never for a replaced one."""

from __future__ import annotations

import numpy as np

from hradio.backend import ensure_variant
from hradio.device_arrays import flat_upload
from hradio.formfactor.kernels import node_form_factors_with_error, triangle_form_factors_with_error


def _types():
    import mitsuba as mi

    ensure_variant()
    return mi


def test_an_upload_is_made_once_and_holds_the_arrays_values():
    """The upload is the array flattened, bit for bit in float64 and as numpy rounds it to
    float32; a second call with the same array returns the same device array without checking
    it again; a new array (what the hierarchy makes when nodes split) gets its own values."""
    mi = _types()
    rng = np.random.default_rng(0)
    a = rng.random((50, 3, 3))
    checked = []
    up = flat_upload(a, mi.Float64, np.float64, check=checked.append)
    assert np.array_equal(up.numpy(), a.reshape(-1))
    assert flat_upload(a, mi.Float64, np.float64, check=checked.append) is up
    assert len(checked) == 1  # checked once, at the upload
    assert np.array_equal(flat_upload(a, mi.Float, np.float32).numpy(), a.astype(np.float32).reshape(-1))
    b = a.copy()
    b[0] += 1.0
    assert np.array_equal(flat_upload(b, mi.Float64, np.float64, check=checked.append).numpy(), b.reshape(-1))
    assert len(checked) == 2


def test_form_factors_follow_a_replaced_node_array():
    """node_form_factors_with_error of node arrays is triangle_form_factors_with_error of the
    gathered corners bit for bit (its documented contract); after the node array is replaced by
    one with moved corners, the form factors are the new array's, not the cached upload's."""
    rng = np.random.default_rng(1)
    base = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    V = np.stack([base + [0.0, 0.0, 2.0 * k] for k in range(6)])  # six triangles 2 m apart along z
    V[1::2] = V[1::2][:, ::-1]  # the odd ones face down, towards the even ones below them
    r, s = np.array([0, 2, 4, 0]), np.array([1, 3, 5, 3])
    for _ in range(2):
        F, err = node_form_factors_with_error(V, r, s)
        F_ref, err_ref = triangle_form_factors_with_error(V[r], V[s])
        assert np.array_equal(F, F_ref) and np.array_equal(err, err_ref)
        assert (F > 0).all()
        V = V + rng.uniform(-0.1, 0.1, V.shape) * [1.0, 1.0, 0.0]  # a new array: moved corners
