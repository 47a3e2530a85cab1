"""Device copies of the hierarchy's node arrays for the drjit kernels, made once per array.

Link evaluation runs in batches (:func:`hradio.hierarchy.links.evaluate_links`, the cluster
links' :mod:`hradio.clusters.sample_pairs`), and the kernels of every batch gather the corners
(m, 3, 3) and normals (m, 3) [scene units] of their links' nodes from one flat upload of the
whole node arrays: converted to the kernel's dtype and copied to a 128-byte aligned buffer
(:func:`aligned`: drjit writes a buffer's alignment into the kernel).
The hierarchy replaces those arrays when nodes split and never writes into them
(:class:`hradio.hierarchy.nodes.Hierarchy`), so one upload serves every batch until the array is
replaced. :func:`flat_upload` keeps the last upload of each kind (drjit type, dtype, trailing
shape), keyed by the numpy array object through a weak reference, so that a replaced array's
upload is never taken for a new array at the same address.
"""

from __future__ import annotations

import weakref

import numpy as np

#: Byte alignment of the numpy buffers handed to drjit. drjit aliases numpy memory and writes
#: the pointer's alignment into the kernel's IR: unaligned buffers would make every call a new
#: kernel (a fresh LLVM compile, 0.2-1 s), so inputs are copied to 128-byte aligned buffers.
ALIGN = 128
#: (drjit type, dtype, trailing shape) -> (weak reference to the numpy array, its upload)
_kept: dict = {}


def aligned(a, dtype=np.float64) -> np.ndarray:
    """``a`` as a contiguous ``dtype`` array whose data pointer is ``ALIGN``-byte aligned: ``a``
    itself when it already is, else a copy."""
    a = np.asarray(a, dtype=dtype)
    if a.flags.c_contiguous and a.ctypes.data % ALIGN == 0:
        return a
    size = a.dtype.itemsize
    buf = np.empty(a.size + ALIGN // size, dtype=dtype)
    start = (-buf.ctypes.data % ALIGN) // size
    out = buf[start : start + a.size].reshape(a.shape)
    out[...] = a
    return out


def flat_upload(a, array_type, dtype, *, check=None):
    """``array_type`` (e.g. ``mi.Float``) of ``a`` converted to ``dtype`` and flattened, the same
    values as ``array_type(_aligned(np.asarray(a, dtype).reshape(-1), dtype))``, made once while
    ``a`` is the last array of its kind uploaded. ``a`` must not be written into once uploaded.
    ``check(a)`` (default none) runs before the upload only, so it validates an array once (it
    raises on bad input). An ``a`` that cannot be weakly referenced (a list) is uploaded anew."""
    key = (array_type, np.dtype(dtype), np.shape(a)[1:])
    kept = _kept.get(key)
    if kept is not None and kept[0]() is a:
        return kept[1]
    if check is not None:
        check(a)
    upload = array_type(aligned(np.asarray(a, dtype=dtype).reshape(-1), dtype))
    try:
        _kept[key] = (weakref.ref(a), upload)
    except TypeError:  # not weakly referenceable: no reuse
        _kept.pop(key, None)
    return upload
