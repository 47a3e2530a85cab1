"""Row sums of a fixed sparse matrix times dense columns, as one drjit kernel: y = M x.

The sweeps of hierarchical radiosity apply the same sparse linear map (the gather: what every
node receives over its links, :mod:`hradio.hierarchy.gather`) to a new radiosity vector in
every sweep; with the final gather that map has tens of millions of entries. ``SparseRows``
holds it in compressed sparse row form (Saad 2003, "Iterative Methods for Sparse Linear
Systems", 2nd ed., section 3.4: row pointers ``starts``, column indices, values) and computes
y_i = sum_k M_ik x_k for all C columns of x at once (x and y in the caller's units; the weights
are dimensionless).

The kernel (:meth:`SparseRows.apply`) runs on the drjit backend of the current variant
(:func:`hradio.backend.ensure_variant`: LLVM on the CPU, CUDA on a GPU): each row is cut into
chunks of at most ``CHUNK`` entries, one lane per chunk sums its entries in order in a
``dr.while_loop`` (float64, weights read in their stored dtype and widened), and the chunks of a
row are then added in order. No atomics and a fixed chunking: the result is the same bit for
bit from run to run and does not depend on the number of threads. :meth:`SparseRows.apply_reference`
is the plain numpy version (``np.add.reduceat`` per column), the oracle of the tests; the two
differ by float64 round-off (the order of the additions).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .device_arrays import flat_upload
from .segments import run_starts, segment_arange

#: Entries one kernel lane sums: long rows (a leaf of the final gather gathers thousands of
#: pairs) are cut so that the lanes of a vector (and of a GPU warp) run about as long.
CHUNK = 128


@dataclasses.dataclass(eq=False)
class SparseRows:
    """A sparse (n_rows, n_columns) matrix in compressed rows.

    rows : (n_rows,) int or None
        Which output row (e.g. node id) each stored row is; rows with no entry may be left out.
        None: stored row i is row i (``len(starts)`` rows).
    starts : (n_rows,) int
        Offset of each row's first entry in ``columns`` / ``weights`` (non-decreasing; a row
        ends where the next one starts, the last at the end).
    columns : (n_entries,) int32 or uint32
        Column of every entry, < ``n_columns``.
    weights : (n_entries,) float32 or float64
        Value of every entry.
    """

    rows: np.ndarray | None
    starts: np.ndarray
    columns: np.ndarray
    weights: np.ndarray
    n_columns: int

    def __post_init__(self):
        if self.columns.shape != self.weights.shape or (self.rows is not None and self.starts.shape != self.rows.shape):
            raise ValueError(f"SparseRows: {self.columns.shape} columns for {self.weights.shape} weights, "
                             f"{self.starts.shape} starts for {getattr(self.rows, 'shape', None)} rows")
        if self.columns.size >= 2**32:
            raise ValueError(f"SparseRows: {self.columns.size} entries, the kernel indexes at most 2^32 - 1")
        self._device = None

    @classmethod
    def from_entries(cls, row, column, weight, n_columns: int) -> "SparseRows":
        """The matrix of entries (row_e, column_e, weight_e), duplicates summed: entries stably
        sorted by row, so each row adds its entries in the order given."""
        row = np.asarray(row)
        order = np.argsort(row, kind="stable")
        r = row[order]
        starts = run_starts(r)
        return cls(r[starts], starts, np.asarray(column)[order], np.asarray(weight)[order], int(n_columns))

    @property
    def n_rows(self) -> int:
        return int(self.starts.shape[0])

    @property
    def n_entries(self) -> int:
        return int(self.columns.shape[0])

    @property
    def row_lengths(self) -> np.ndarray:
        """(n_rows,) the number of entries of every stored row."""
        return np.diff(np.r_[self.starts, self.n_entries])

    def apply_reference(self, x: np.ndarray) -> np.ndarray:
        """(n_rows, C) float64 y = M x for ``x`` (n_columns, C), in numpy (the oracle)."""
        y = np.zeros((self.n_rows, x.shape[1]))
        if not self.n_entries:
            return y
        some = self.row_lengths > 0
        for c in range(x.shape[1]):
            g = x[:, c][self.columns] * self.weights
            y[some, c] = np.add.reduceat(g, self.starts[some])
        return y

    def apply_transpose(self, u: np.ndarray) -> np.ndarray:
        """(n_columns,) float64 M^T u for ``u`` (n_rows,), in numpy: what a unit of each column
        is worth when row i is worth u_i (the adjoint, e.g. of a gather)."""
        # float64 even with no entries (np.bincount of empty weights returns int64 zeros)
        return np.bincount(self.columns, weights=self.weights * np.repeat(u, self.row_lengths),
                           minlength=self.n_columns).astype(np.float64, copy=False)

    def apply(self, x: np.ndarray, *, scale: np.ndarray | None = None) -> np.ndarray:
        """(n_rows, C) float64 y = M x for ``x`` (n_columns, C) float64, one drjit kernel;
        ``scale`` (n_rows,) float64 (default none): every row's sums times its factor, in the
        same kernel where no row is cut into chunks (the same products as ``y * scale[:, None]``
        after it, which is what it does otherwise). Keep ``scale`` one array while its values
        hold: it is uploaded once (:func:`hradio.device_arrays.flat_upload`)."""
        import drjit as dr
        import mitsuba as mi

        from .backend import ensure_variant

        ensure_variant()
        n_rows, C = self.n_rows, x.shape[1]
        if x.shape[0] != self.n_columns:
            raise ValueError(f"SparseRows.apply: x has {x.shape[0]} rows, the matrix {self.n_columns} columns")
        if scale is not None and np.shape(scale) != (n_rows,):
            raise ValueError(f"SparseRows.apply: scale of shape {np.shape(scale)} for {n_rows} rows")
        if not self.n_entries or not n_rows:
            return np.zeros((n_rows, C))
        chunk_starts, columns, weights, chunk_of_row = self._on_device()
        flat = mi.Float64(np.ascontiguousarray(x, dtype=np.float64).ravel())
        lane = dr.arange(mi.UInt32, len(chunk_starts) - 1)
        i = dr.gather(mi.UInt32, chunk_starts, lane)
        end = dr.gather(mi.UInt32, chunk_starts, lane + 1)

        def cond(i, end, *acc):
            return i < end

        def body(i, end, *acc):
            col = dr.gather(mi.UInt32, columns, i) * C
            w = mi.Float64(dr.gather(type(weights), weights, i))
            return (i + 1, end) + tuple(a + w * dr.gather(mi.Float64, flat, col + c) for c, a in enumerate(acc))

        n_lanes = dr.width(lane)
        acc = tuple(dr.zeros(mi.Float64, n_lanes) for _ in range(C))
        acc = dr.while_loop((i, end) + acc, cond, body, label="sparse_rows")[2:]
        if scale is not None and n_lanes == n_rows:  # a lane a row: scale the sums in the kernel
            factor = dr.gather(mi.Float64, flat_upload(scale, mi.Float64, np.float64), lane)
            acc = tuple(a * factor for a in acc)
        out = dr.zeros(mi.Float64, n_lanes * C)  # (lanes, C) row-major, written by the same kernel
        for c, a in enumerate(acc):
            dr.scatter(out, a, lane * C + c)
        dr.eval(out)
        partial = out.numpy().reshape(n_lanes, C)  # a writable view of the kernel's output
        if n_lanes == n_rows:
            return partial
        y = np.add.reduceat(partial, chunk_of_row, axis=0)
        if scale is not None:
            y *= scale[:, None]
        return y

    def _on_device(self):
        """(chunk starts with the end appended, columns, weights, first chunk of every row) as
        drjit arrays (numpy for the last), made once: every row cut into ceil(len / CHUNK) chunks
        (a row without entries keeps one empty chunk)."""
        if self._device is None:
            import mitsuba as mi

            ends = np.r_[self.starts[1:], self.n_entries]
            per = np.maximum((self.row_lengths + CHUNK - 1) // CHUNK, 1)
            chunk_starts = np.minimum(np.repeat(self.starts, per) + segment_arange(per) * CHUNK,
                                      np.repeat(ends, per))
            chunk_of_row = np.cumsum(per) - per
            columns = self.columns.view(np.uint32) if self.columns.dtype == np.int32 else self.columns.astype(np.uint32)
            weight_type = mi.Float if self.weights.dtype == np.float32 else mi.Float64
            weights = self.weights if self.weights.dtype == np.float32 else self.weights.astype(np.float64, copy=False)
            self._device = (mi.UInt32(np.r_[chunk_starts, self.n_entries].astype(np.uint32)), mi.UInt32(columns),
                            weight_type(weights), chunk_of_row)
        return self._device
