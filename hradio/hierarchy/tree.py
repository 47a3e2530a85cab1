"""The element hierarchy: each patch is the root of a tree of four-way triangle splits.

Hanrahan, Salzman & Aupperle (1991), "A rapid hierarchical radiosity algorithm": an element is
split into four children at its edge midpoints, three corner children and a middle one of the
opposite orientation. Node addresses are cells of the regular barycentric grid of the patch
(see :mod:`hradio.mesh`): a node at level L has m = 2^L cells per edge and cell (i, j, down).

The tree is stored as flat arrays (structure of arrays), never as Python objects. The four
children of a node are stored contiguously from ``first_child`` in *slot* order:

- up parent (i, j):   slots 0, 1, 2 = up (2i, 2j), up (2i+1, 2j), up (2i, 2j+1); slot 3 = down (2i, 2j)
- down parent (i, j): slots 0, 1, 2 = down (2i+1, 2j), down (2i+1, 2j+1), down (2i, 2j+1);
  slot 3 = up (2i+1, 2j+1)

so the child holding a point follows from the point's cell one level down (:func:`child_slot`).
Areas halve in each dimension: a child has a quarter of its parent's area.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Offsets (di, dj, down) of the children of an up parent (row 0) and a down parent (row 1),
#: relative to (2i, 2j), by slot.
_CHILD_OFFSETS = np.array(
    [
        [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
        [[1, 0, 1], [1, 1, 1], [0, 1, 1], [1, 1, 0]],
    ],
    dtype=np.int64,
)


@dataclasses.dataclass(eq=False)
class ElementTree:
    """Flat arrays of tree nodes (length n_nodes)."""

    patch: np.ndarray  # (n,) int64
    level: np.ndarray  # (n,) int64
    cell: np.ndarray  # (n, 3) int64 (i, j, down)
    parent: np.ndarray  # (n,) int64, -1 for roots
    first_child: np.ndarray  # (n,) int64, -1 for leaves

    @property
    def n_nodes(self) -> int:
        return int(self.patch.shape[0])

    @property
    def is_leaf(self) -> np.ndarray:
        return self.first_child < 0

    @property
    def max_level(self) -> int:
        return int(self.level.max()) if self.n_nodes else 0

    @classmethod
    def roots(cls, n_patches: int) -> "ElementTree":
        """One level-0 node per patch; node k is the root of patch k."""
        return cls(
            patch=np.arange(n_patches, dtype=np.int64),
            level=np.zeros(n_patches, dtype=np.int64),
            cell=np.zeros((n_patches, 3), dtype=np.int64),
            parent=np.full(n_patches, -1, dtype=np.int64),
            first_child=np.full(n_patches, -1, dtype=np.int64),
        )

    def split(self, nodes: np.ndarray) -> np.ndarray:
        """Append the four children of each leaf in ``nodes`` (whole-array); returns the new node
        ids, shape (len(nodes), 4) in slot order."""
        nodes = np.unique(np.asarray(nodes, dtype=np.int64))
        nodes = nodes[self.first_child[nodes] < 0]
        k = len(nodes)
        start = self.n_nodes
        new = start + np.arange(4 * k, dtype=np.int64).reshape(k, 4)
        pc = self.cell[nodes]
        off = _CHILD_OFFSETS[pc[:, 2]]  # (k, 4, 3)
        child_cell = np.empty((k, 4, 3), dtype=np.int64)
        child_cell[:, :, 0] = 2 * pc[:, None, 0] + off[:, :, 0]
        child_cell[:, :, 1] = 2 * pc[:, None, 1] + off[:, :, 1]
        child_cell[:, :, 2] = off[:, :, 2]
        self.patch = np.concatenate([self.patch, np.repeat(self.patch[nodes], 4)])
        self.level = np.concatenate([self.level, np.repeat(self.level[nodes] + 1, 4)])
        self.cell = np.concatenate([self.cell, child_cell.reshape(-1, 3)])
        self.parent = np.concatenate([self.parent, np.repeat(nodes, 4)])
        self.first_child = np.concatenate([self.first_child, np.full(4 * k, -1, dtype=np.int64)])
        self.first_child[nodes] = new[:, 0]
        return new

    def leaves(self) -> np.ndarray:
        return np.nonzero(self.first_child < 0)[0]

    def copy(self) -> "ElementTree":
        return ElementTree(*(np.copy(getattr(self, f.name)) for f in dataclasses.fields(self)))


def uniform_tree(levels: np.ndarray) -> ElementTree:
    """Tree whose patch k is split uniformly down to ``levels[k]`` (a loop over levels only)."""
    levels = np.asarray(levels, dtype=np.int64)
    tree = ElementTree.roots(len(levels))
    frontier = np.arange(len(levels), dtype=np.int64)
    L = 0
    while frontier.size:
        frontier = frontier[levels[tree.patch[frontier]] > L]
        if not frontier.size:
            break
        frontier = tree.split(frontier).ravel()
        L += 1
    return tree


def child_slot(parent_cell: np.ndarray, b1, b2, child_level) -> np.ndarray:
    """Slot (0..3) of the child of ``parent_cell`` (n, 3) that holds barycentric point (b1, b2),
    the children being at ``child_level``."""
    from ..mesh import cell_of_point

    m = np.left_shift(np.int64(1), np.asarray(child_level, dtype=np.int64))
    i, j, down, _ = cell_of_point(b1, b2, m)
    pi, pj, pd = parent_cell[:, 0], parent_cell[:, 1], parent_cell[:, 2]
    di = np.clip(i - 2 * pi, 0, 1)
    dj = np.clip(j - 2 * pj, 0, 1)
    middle = down != pd
    corner = np.where(pd == 0, di + 2 * dj, dj + (1 - di))
    return np.where(middle, 3, np.clip(corner, 0, 2))


def locate(tree: ElementTree, patch: np.ndarray, b1, b2) -> np.ndarray:
    """Leaf node holding each point (patch, b1, b2): descend from the roots, one level a step."""
    node = np.asarray(patch, dtype=np.int64).copy()  # roots are nodes 0..n_patches-1
    b1 = np.asarray(b1, dtype=np.float64)
    b2 = np.asarray(b2, dtype=np.float64)
    for L in range(tree.max_level):
        fc = tree.first_child[node]
        inner = fc >= 0
        if not inner.any():
            break
        slot = child_slot(tree.cell[node[inner]], b1[inner], b2[inner], L + 1)
        node[inner] = fc[inner] + slot
    return node


def uniform_elements(scene, *, max_edge: float | None = None):
    """Every patch of ``scene`` split uniformly into 4^L elements no longer than ``max_edge``.

    Returns ``(patches, tree, leaves, elements)``: the elements are the tree's leaves, in the
    order of ``leaves`` (node ids).
    """
    from ..mesh import level_for_max_edge, make_elements, patches_of

    patches = patches_of(scene)
    tree = uniform_tree(level_for_max_edge(scene, patches.triangle, max_edge))
    leaves = tree.leaves()
    elements = make_elements(scene, patches, tree.patch[leaves], tree.level[leaves], tree.cell[leaves])
    return patches, tree, leaves, elements
