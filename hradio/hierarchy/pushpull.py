"""Push and pull: moving irradiance down and radiosity up the element trees.

Hanrahan, Salzman & Aupperle (1991), procedure ``PushPullRad``: what a node gathers over its
links [irradiance H, W/m^2] holds for all of it, so every descendant adds its ancestors'
irradiance (the push, weighted by the exposure share ``push_weight``, :mod:`hradio.exposure`:
buried children get nothing, exposed ones share it); the radiosity of an inner node is the
area mean of its children's (the pull), and its exposed radiosity the exposed-area mean.
"""

from __future__ import annotations

import numpy as np

from .nodes import Hierarchy


def exposed_areas(h: Hierarchy) -> np.ndarray:
    """Per node (n_nodes,), the exposed area sum A e of its leaves [scene units^2] (a leaf's
    own A e), summed up the tree, the deepest parents first: the weights of the exposed mean
    (:func:`pull`) and of its transpose (:func:`pull_transpose`)."""
    h.levels()  # (re)builds h.families
    W = np.where(h.tree.first_child < 0, h.nodes.areas * h.exposure, 0.0)
    for up, kids in reversed(h.families):
        if up.size:
            W[up] = W[kids].sum(axis=1)
    return W


def push(h: Hierarchy, H):
    """Push in place: every node adds its share of what its ancestors gathered; returns H."""
    t = h.tree
    for idx in h.levels()[1:]:  # take along axis 0: the parents' rows without fancy indexing's cost a row
        H[idx] += h.push_weight[idx, None] * H.take(t.parent[idx], axis=0)
    return H


def pull(h: Hierarchy, B, Bx, *, spread=True):
    """Fill the inner nodes of (B, Bx) (n_nodes, 3), whose leaf rows are set, from their
    leaves: the area mean and the exposed mean; with ``spread`` also set each node's
    ``spread`` (max - min of its exposed leaves' Bx). Returns (B, Bx)."""
    seen = (h.tree.first_child < 0) & (h.exposure > 0)  # the spread of what a source shows: its exposed leaves
    lo = np.where(seen[:, None], Bx, np.inf)
    hi = np.where(seen[:, None], Bx, -np.inf)
    A = h.nodes.areas
    W = exposed_areas(h)
    for up, kids in reversed(h.families):  # pull: the deepest parents first
        if not up.size:
            continue
        Ak, Wk = A[kids][..., None], W[kids]
        # the children's rows by take along axis 0 (the same (m, 4, 3) arrays as X[kids], faster)
        B[up] = (Ak * B.take(kids, axis=0)).sum(axis=1) / np.where(A[up] > 0, A[up], 1.0)[:, None]
        Wu = W[up][:, None]
        Bx[up] = np.where(Wu > 0, (Wk[..., None] * Bx.take(kids, axis=0)).sum(axis=1) / np.where(Wu > 0, Wu, 1.0),
                          B.take(up, axis=0))
        lo[up] = lo.take(kids, axis=0).min(axis=1)
        hi[up] = hi.take(kids, axis=0).max(axis=1)
    if spread:
        h.spread = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    return B, Bx


def push_transpose(h: Hierarchy, U):
    """The transpose of :func:`push`, in place on U (n_nodes,): every node adds its children's
    U times their push weight, the deepest first, so that sum_n U_n push(H)_n equals
    sum_n push_transpose(U)_n H_n (U: what a unit of each node's irradiance is worth,
    e.g. A cc at the leaves for the power they absorb). Returns U."""
    t = h.tree
    for idx in reversed(h.levels()[1:]):
        U += np.bincount(t.parent[idx], weights=h.push_weight[idx] * U[idx], minlength=t.n_nodes)
    return U


def pull_transpose(h: Hierarchy, G):
    """The transpose of the pull of the exposed radiosity, in place on G (n_nodes,): every
    node's G passes down to its children in their share of its exposed area A e, the top
    first, so that a leaf's G is the derivative of sum_n G_n Bx_n by its own Bx (nodes with no
    exposed leaf pass nothing on). Returns G."""
    W = exposed_areas(h)
    for up, kids in h.families:  # down, the top first
        if up.size:
            Wu = W[up][:, None]
            G[kids] += G[up, None] * np.where(Wu > 0, W[kids] / np.where(Wu > 0, Wu, 1.0), 0.0)
    return G
