"""Meshing and the element tree: cells, four-way splits, point location, areas."""

from __future__ import annotations

import numpy as np
import pytest

from hradio.hierarchy import ElementTree, locate, uniform_tree
from hradio.mesh import (
    barycentric_to_world, cell_corners, cell_index, cell_of_point, cells, level_for_max_edge,
    max_edge_for_budget, patches_of,
)

from builders import array_scene


@pytest.mark.parametrize("level", [0, 1, 2, 3, 5])
def test_cells_tile_the_triangle(level):
    """4^L cells, indexed 0..4^L-1 by the closed form, all wound like the parent, each of area
    1/4^L of the parent (regular barycentric grid), and every cell's centroid maps back to it."""
    m = 1 << level
    c = cells(level)
    assert len(c) == 4**level
    assert (cell_index(c[:, 0], c[:, 1], c[:, 2], m) == np.arange(4**level)).all()
    cor = cell_corners(c[:, 0], c[:, 1], c[:, 2], m)
    e1, e2 = cor[:, 1] - cor[:, 0], cor[:, 2] - cor[:, 0]
    twice_area = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    np.testing.assert_allclose(twice_area, 1.0 / 4**level, rtol=1e-12)  # parent's is 1
    cen = cor.mean(axis=1)
    i, j, d, w = cell_of_point(cen[:, 0], cen[:, 1], m)
    assert (cell_index(i, j, d, m) == np.arange(4**level)).all()
    np.testing.assert_allclose((w[:, :, None] * cor).sum(axis=1), cen, atol=1e-12)


def test_split_children_are_the_next_level_cells():
    """Splitting every node of level L gives exactly the 4^(L+1) cells of level L+1, and each
    child lies inside its parent (its centroid locates to the parent's cell one level up)."""
    tree = uniform_tree(np.array([3]))
    for L in range(4):
        nodes = np.nonzero(tree.level == L)[0]
        idx = np.sort(cell_index(tree.cell[nodes, 0], tree.cell[nodes, 1], tree.cell[nodes, 2], 1 << L))
        assert (idx == np.arange(4**L)).all()
    child = np.nonzero(tree.level == 3)[0]
    cen = cell_corners(tree.cell[child, 0], tree.cell[child, 1], tree.cell[child, 2], 8).mean(axis=1)
    i, j, d, _ = cell_of_point(cen[:, 0], cen[:, 1], 4)
    par = tree.parent[child]
    assert (i == tree.cell[par, 0]).all() and (j == tree.cell[par, 1]).all() and (d == tree.cell[par, 2]).all()


def test_locate_finds_adaptive_leaves():
    """Random points in an adaptively split triangle descend to the leaf whose cell holds them."""
    tree = ElementTree.roots(2)
    kids = tree.split([1])
    tree.split(kids[:, 3])  # split the middle child again
    tree.split([kids[0, 0]])
    rng = np.random.default_rng(3)
    u = rng.random((5000, 2))
    fold = u.sum(axis=1) > 1
    u[fold] = 1 - u[fold]
    node = locate(tree, np.full(5000, 1), u[:, 0], u[:, 1])
    assert tree.is_leaf[node].all()
    L = tree.level[node]
    i, j, d, _ = cell_of_point(u[:, 0], u[:, 1], 1 << L)
    assert (i == tree.cell[node, 0]).all() and (j == tree.cell[node, 1]).all() and (d == tree.cell[node, 2]).all()


def test_level_for_max_edge_and_budget():
    """A right triangle with legs 1 has longest edge sqrt(2): max_edge 0.2 needs L = 3
    (sqrt(2)/8 = 0.177 <= 0.2 < sqrt(2)/4)."""
    scene = array_scene([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], 0.5, 1.0)
    tri = np.array([0])
    assert level_for_max_edge(scene, tri, 0.2)[0] == 3
    assert level_for_max_edge(scene, tri, None)[0] == 0
    assert level_for_max_edge(scene, tri, 10.0)[0] == 0
    with pytest.raises(ValueError, match="max_edge"):
        level_for_max_edge(scene, tri, -1.0)
    e = max_edge_for_budget(scene, 64)  # 64 = 4^3 elements
    assert level_for_max_edge(scene, tri, e)[0] == 3


def test_patches_follow_sidedness():
    """A one-sided reflector gives a front patch only; a two-sided one gives two; a black
    one-sided blocker gives none (it only blocks light)."""
    tris = [[[0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 3
    scene = array_scene(tris, [[0.5] * 3, [0.5] * 3, [0.0] * 3], 0.0, twosided=[False, True, False])
    p = patches_of(scene)
    assert sorted(zip(p.triangle.tolist(), p.side.tolist())) == [(0, 0), (1, 0), (1, 1)]


def test_barycentric_to_world():
    v = np.array([[[0, 0, 0], [2, 0, 0], [0, 4, 0]]], float)
    p = barycentric_to_world(v, np.array([[[0.5, 0.25]]]))
    np.testing.assert_allclose(p, [[[1.0, 1.0, 0.0]]])
