"""The cluster links' sample points and visibility (hradio.clusters.links, refinement): source
points drawn on the leaves by their power, and kept links that transport rays independent of
the ones their refinement decided from."""

from __future__ import annotations

import numpy as np

import hradio
import hradio.clusters.refinement as cluster_refinement
import hradio.solvers.hierarchical as hierarchical
from hradio.clusters import Clustering, build_clusters
from hradio.clusters.links import SOURCE_FLOOR, ClusterLinks, cluster_index
from hradio.hierarchy import Hierarchy

from builders import array_scene, box_quads, quad_triangles


def _box_hierarchy():
    """A closed unit box, every face two triangles (12 patches), its first patch split once."""
    quads = box_quads((1.0, 1.0, 1.0)).values()
    tris = np.array([t for q in quads for t in quad_triangles(q)])
    scene = array_scene(tris, np.full((len(tris), 3), 0.5), np.zeros((len(tris), 3)))
    h = Hierarchy(scene)
    h.split(np.array([0]))
    return h


def test_source_points_are_drawn_on_the_leaves_by_their_power():
    """One leaf of patch 0 shines (Bx = 1), every other leaf is dark: a source cluster's points
    land on that leaf in proportion to its power A (Bx + b) against the others' A b, b the
    floor SOURCE_FLOOR times the brightest leaf's radiosity (the sampling rule of
    ClusterSampling.weigh_sources; exact share computed from the areas), not on its patch as a
    whole: drawn by patches, the bright patch's four leaves would share its points by area."""
    h = _box_hierarchy()
    n_patches = h.patches.n_patches
    roots = np.arange(n_patches)
    cl = Clustering(build_clusters(h.nodes.vertices[roots], h.nodes.areas[roots], h.nodes.normals[roots]),
                    n_patches, visibility=None, n_rays=4, seed=3)
    leaves = h.tree.leaves()
    bright = h.tree.first_child[0]  # slot 0: the corner child at the patch's first vertex
    Bx = np.zeros((h.tree.n_nodes, 3))
    Bx[bright] = 1.0
    cl.weigh_sources(h.nodes, Bx, leaves, h.nodes.areas[leaves])
    k = 20_000
    ends = np.array([-1])  # the root cluster: every patch
    corners = np.ascontiguousarray(h.nodes.vertices.reshape(-1, 9).T)
    points, _ = cl._sample_points(ends, h.nodes, corners, k, cl._draws(ends, k), 0, cl._source_cdf)
    # the points inside the bright leaf: barycentric coordinates in patch 0's own triangle
    v = h.nodes.vertices[0]
    on_plane = np.abs((points - v[0]) @ h.nodes.normals[0]) < 1e-9
    uv = np.linalg.lstsq(np.stack([v[1] - v[0], v[2] - v[0]], axis=1), (points[on_plane] - v[0]).T, rcond=None)[0]
    inside = (uv >= -1e-9).all(axis=0) & (uv.sum(axis=0) <= 0.5 + 1e-9)
    A = h.nodes.areas
    weights = A[leaves] * (np.where(leaves == bright, 1.0, 0.0) + SOURCE_FLOOR)
    share = weights[leaves == bright].sum() / weights.sum()  # 0.9868 here
    sigma = np.sqrt(share * (1 - share) / k)
    assert abs(inside.sum() / k - share) < 4 * sigma, (inside.sum() / k, share)


def test_kept_cluster_links_carry_their_monte_carlo_transfer_through_a_slit(monkeypatch):
    """Two unit rooms joined by a 5 cm slit (tests/two_rooms.py, 700 triangles, clustered), with
    UNBIASED_VISIBILITY on: the power that the kept cluster links from sources wholly on room
    A's side deliver to room B's elements, against a 256-pair Monte Carlo estimate of the same
    links (source points by power, receiver points by area, sum B K V / pi: the transfer the
    far-field model approximates). Measured 1.003 (512 pairs); on the rays the refinement
    decided from, 0.83: a link whose rays all missed the slit is kept dark and one that saw
    through is opened (the selection bias the transport rays remove). Limit 5 %: the model's
    own far-field error on these links (1.0 for the same links fully visible, measured)."""
    from two_rooms import two_rooms

    monkeypatch.setattr(cluster_refinement, "UNBIASED_VISIBILITY", True)
    kept = {}
    solution_of = hierarchical._solution

    def keep(scene, options, refinement, *args, **kwargs):
        kept["refinement"], kept["links"] = refinement, refinement.clustering.links
        return solution_of(scene, options, refinement, *args, **kwargs)

    monkeypatch.setattr(hierarchical, "_solution", keep)
    scene = two_rooms(gap=0.05, cells=5)
    hradio.solve(scene, clustering=True)
    h, cl = kept["refinement"].h, kept["refinement"].clustering
    links = ClusterLinks.concatenate([kept["links"], cl.hidden_links()])  # hidden ones carry 0
    nodes = h.nodes
    shape = scene.shape_index[h.patches.triangle[h.tree.patch]]
    side_a = (nodes.vertices.mean(axis=1)[:, 0] < 1 - 1e-9) | ((shape == 2) & (nodes.normals[:, 0] < 0))
    source_on_a = np.zeros(links.n_links, dtype=bool)
    element = links.source >= 0
    source_on_a[element] = side_a[links.source[element]]
    ci = cluster_index(links.source[~element])
    dark = np.concatenate([[0], np.cumsum(~side_a[: cl.n_patches][cl.ct.order])])
    source_on_a[~element] = dark[cl.ct.stop[ci]] == dark[cl.ct.start[ci]]
    receiver = np.maximum(links.receiver, 0)
    chosen = source_on_a & (links.receiver >= 0) & (shape[receiver] == 1)
    links = links.select(chosen)
    assert links.n_links > 1000 and (links.visibility > 0).sum() > 100
    cl.links, cl._geo = links, None
    phi, _, _, receiver_is_cluster, *_ = cl._transfer(links, nodes, h.B, h.Bx, exact=True)
    model = (phi[:, 0] * cl._geometry(links, nodes)["cos_r"] * nodes.areas[links.receiver]).sum()

    cl.rng = np.random.default_rng(5)
    cl.weigh_sources(nodes, h.Bx)
    k = 256
    corners = np.ascontiguousarray(nodes.vertices.reshape(-1, 9).T)
    draws = cl._draws(links.receiver, k), cl._draws(links.source, k)
    p, n_p = cl._sample_points(links.receiver, nodes, corners, k, draws[0], 0)
    q, n_q = cl._sample_points(links.source, nodes, corners, k, draws[1], 0, cl._source_cdf)
    d = q - p
    r2 = np.einsum("ij,ij->i", d, d)
    kernel = np.maximum(np.einsum("ij,ij->i", n_p, d), 0) * np.maximum(-np.einsum("ij,ij->i", n_q, d), 0) / r2**2
    seen = (kernel * cl.visibility.visible(p, n_p, q, n_q)).reshape(-1, k).mean(axis=1)
    power = cl._source_power(links.source, nodes, h.B, h.Bx)
    monte_carlo = (power * seen / np.pi * nodes.areas[links.receiver]).sum()
    assert not receiver_is_cluster.any()
    assert abs(model / monte_carlo - 1) < 0.05, (model, monte_carlo)


