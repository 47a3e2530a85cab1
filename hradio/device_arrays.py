"""Device copies of the hierarchy's node arrays for the drjit kernels, made once per array.

Link evaluation runs in batches (:func:`hradio.hierarchy.links.evaluate_links`, the cluster
links' :mod:`hradio.clusters.sample_pairs`), and the kernels of every batch gather the corners
(m, 3, 3) and normals (m, 3) [scene units] of their links' nodes from one flat upload of the
whole node arrays: converted to the kernel's dtype and copied to a 128-byte aligned buffer
(:func:`hradio.formfactor.kernels._aligned`: drjit writes a buffer's alignment into the kernel).
The hierarchy replaces those arrays when nodes split and never writes into them
(:class:`hradio.hierarchy.nodes.Hierarchy`), so one upload serves every batch until the array is
replaced. :func:`flat_upload` keeps the last upload of each kind (drjit type, dtype, trailing
shape), keyed by the numpy array object through a weak reference, so that a replaced array's
upload is never taken for a new array at the same address.
"""

from __future__ import annotations

import weakref

import numpy as np

#: (drjit type, dtype, trailing shape) -> (weak reference to the numpy array, its upload)
_kept: dict = {}


def flat_upload(a, array_type, dtype, *, check=None):
    """``array_type`` (e.g. ``mi.Float``) of ``a`` converted to ``dtype`` and flattened, the same
    values as ``array_type(_aligned(np.asarray(a, dtype).reshape(-1), dtype))``, made once while
    ``a`` is the last array of its kind uploaded. ``a`` must not be written into once uploaded.
    ``check(a)`` (default none) runs before the upload only, so it validates an array once (it
    raises on bad input). An ``a`` that cannot be weakly referenced (a list) is uploaded anew."""
    from .formfactor.kernels import _aligned

    key = (array_type, np.dtype(dtype), np.shape(a)[1:])
    kept = _kept.get(key)
    if kept is not None and kept[0]() is a:
        return kept[1]
    if check is not None:
        check(a)
    upload = array_type(_aligned(np.asarray(a, dtype=dtype).reshape(-1), dtype))
    try:
        _kept[key] = (weakref.ref(a), upload)
    except TypeError:  # not weakly referenceable: no reuse
        _kept.pop(key, None)
    return upload
