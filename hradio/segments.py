"""Whole-array helpers for ragged (segmented) index arrays.

Many steps expand "k items per row" into one flat array: all pairs of a row block, the children
of a set of clusters, the corners that share a vertex. ``segment_arange(counts)`` gives every
flat item its position inside its segment, without a Python loop over the segments.
"""

from __future__ import annotations

import numpy as np


def segment_arange(counts) -> np.ndarray:
    """Concatenation of arange(c) for every c in ``counts``: [0..c0-1, 0..c1-1, ...] (int64)."""
    counts = np.asarray(counts, dtype=np.int64)
    total = int(counts.sum())
    return np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(counts) - counts, counts)
