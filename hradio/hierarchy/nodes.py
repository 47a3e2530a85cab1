"""The node arrays of hierarchical radiosity: one element tree per patch, with the geometry,
radiosity and exposure of every node, grown by refinement.

Hanrahan, Salzman & Aupperle (1991): every patch is the root of a tree of four-way splits
(:mod:`hradio.hierarchy.tree`); each node carries its triangle, area, normal, emission
(W/m^2) and reflectance (:func:`hradio.mesh.make_elements`), its area-mean radiosity ``B`` and
its *exposed* radiosity ``Bx`` (W/m^2, the mean over the part outside solids,
:mod:`hradio.exposure`). :class:`Hierarchy` holds these as flat arrays indexed by node id and
grows them when nodes split; the transport over it lives beside it: the gather
(:mod:`~hradio.hierarchy.gather`), push and pull (:mod:`~hradio.hierarchy.pushpull`), the
sweep (:mod:`~hradio.hierarchy.sweep`), the closure (:mod:`~hradio.hierarchy.closure`) and the
final gather (:mod:`~hradio.hierarchy.final_gather`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..direct_light import ACCURACY_FLOOR
from ..mesh import Elements, make_elements, patches_of
from ..scene import Scene
from .tree import ElementTree


def splittable(areas, min_area: float | None) -> np.ndarray:
    """Whether nodes of ``areas`` [m^2] may be split: their children (a quarter of the area
    each) are no smaller than ``min_area`` (to rounding; None: no bound). The one rule for the
    element oracle and the cluster oracle's element ends."""
    return np.asarray(areas) / 4.0 >= (0.0 if min_area is None else min_area) * (1 - 1e-9)


def _concat_elements(a: Elements, b: Elements) -> Elements:
    return Elements(*(np.concatenate([getattr(a, f.name), getattr(b, f.name)]) for f in dataclasses.fields(Elements)))


class Hierarchy:
    """Tree + per-node geometry + radiosity, grown by refinement.

    Attributes (arrays of length ``tree.n_nodes`` unless said otherwise)
    ----------
    tree : ElementTree
        The element trees of all patches (node k < n_patches is the root of patch k).
    nodes : hradio.mesh.Elements
        Every node's triangle, area, normal, emission E [W/m^2] and reflectance rho.
    B, Bx : (n_nodes, 3)
        Area-mean radiosity and *exposed* radiosity [W/m^2]: the mean over the part outside
        solids (:mod:`hradio.exposure`), which is what links transport from a source.
    exposure : (n_nodes,)
        The node's exposed area fraction (1 where exposure is off).
    push_weight : (n_nodes,)
        The share w_c of its parent's gathered irradiance a node receives (1 for roots and
        where exposure is off).
    spread : (n_nodes, 3)
        max - min of the exposed radiosity over the node's exposed leaves (set by the pull).
    closure : (2, n_nodes), (3, n_nodes) or None
        Scale of each leaf's element and cluster irradiance (:func:`~hradio.hierarchy.closure.set_closure`)
        and with clustering of its radiosity as the cluster links send it (:func:`~hradio.hierarchy.closure.close`);
        None: none yet, or the tree has grown since.
    final_pairs : dict or None
        The final gather's (leaf, link, weight) pairs (:func:`~hradio.hierarchy.final_gather.final_gather`).
    direct, direct_error : (n_nodes, 3)
        Area-mean irradiance [W/m^2] of every node from the lights that are not area emitters
        (:mod:`hradio.direct_light`; zero without them) and its standard error; NaN for a node
        made by a split until :meth:`ensure_direct` (every sweep) estimates the leaves'.
    direct_spread : (n_nodes,)
        The largest difference of ``direct`` between the node's four quarters [W/m^2].
    """

    #: What a checkpoint keeps (:mod:`hradio.solvers.checkpoint`): everything later refinement,
    #: sweeps and the final gather read. The rest is a cache rebuilt on demand (``plan`` and
    #: ``plan_key`` by :func:`~hradio.hierarchy.gather.gather_plan`, ``_levels_*`` and
    #: ``families`` by :meth:`levels`), the samplers (rebuilt from the scene and the seed) or
    #: ``final_pairs`` (made only after the last round).
    STATE = ("tree", "nodes", "exposure", "push_weight", "B", "Bx", "spread", "enclosed", "closure",
             "n_final_rays", "closure_stats", "direct", "direct_error", "direct_spread")

    def __init__(self, scene: Scene, exposure=None, enclosure=None, patches=None):
        self.scene = scene
        #: sampler of the nodes' enclosed fraction (``Exposure``; None: closure only capped)
        self.enclosure_sampler = enclosure
        self.patches = patches_of(scene) if patches is None else patches
        self.tree = ElementTree.roots(self.patches.n_patches)
        self.nodes = make_elements(scene, self.patches, self.tree.patch, self.tree.level, self.tree.cell)
        self.exposure_sampler = exposure
        self.exposure = self._exposure(np.arange(self.tree.n_nodes))
        self.push_weight = np.ones(self.tree.n_nodes)
        self.B = self.nodes.emission.copy()
        self.Bx = self.B.copy()
        self.spread = np.zeros_like(self.B)
        self.enclosed = np.full(self.tree.n_nodes, np.nan)  # measured lazily, for leaves
        #: (2, n_nodes) scale of each leaf's element and cluster irradiance (set_closure), with
        #: clustering (3, n_nodes), its source scale the third row (close); None: none yet, or
        #: the tree has grown since
        self.closure = None
        #: the ratios the finished solve measured with rays (:class:`hradio.hierarchy.calibration.Calibration`);
        #: None: none (the sweeps then give the links' irradiance as it is)
        self.calibration = None
        #: shadow rays of the final gather's partly visible pairs (final_gather)
        self.n_final_rays = 0
        self.final_pairs = None
        #: the gather's cached index arrays and their key (:func:`hradio.hierarchy.gather.gather_plan`)
        self.plan_key = None
        self.plan = None
        #: the last furnace probe's figures (:func:`hradio.hierarchy.closure.set_closure`)
        self.closure_stats = {}
        #: the estimator of the lights' direct irradiance (:class:`hradio.direct_light.DirectLight`)
        self.direct_light = None
        self.direct = np.zeros_like(self.B)
        self.direct_error = np.zeros_like(self.B)
        self.direct_spread = np.zeros(self.tree.n_nodes)

    def set_direct_light(self, estimator) -> None:
        """Estimate every node's direct light from ``estimator`` (a DirectLight with lights);
        nodes made by later splits get theirs as they are made."""
        self.direct_light = estimator
        self.direct, self.direct_error, self.direct_spread = self._direct(np.arange(self.tree.n_nodes))
        # later nodes are sampled to the accuracy floor of the whole scene, not of their batch
        leaf = self.tree.first_child < 0
        A = self.nodes.areas[leaf]
        estimator.floor = ACCURACY_FLOOR * float((self.direct[leaf].max(axis=1) * A).sum() / max(A.sum(), 1e-300))

    def ensure_direct(self) -> None:
        """Estimate the direct light of the leaves that lack it (made by splits since)."""
        if self.direct_light is None:
            return
        todo = np.nonzero((self.tree.first_child < 0) & np.isnan(self.direct[:, 0]))[0]
        if todo.size:
            self.direct[todo], self.direct_error[todo], self.direct_spread[todo] = self._direct(todo)

    def _direct(self, ids):
        if self.direct_light is None:
            return np.zeros((len(ids), 3)), np.zeros((len(ids), 3)), np.zeros(len(ids))
        d = self.direct_light.over_elements(self.nodes.vertices[ids], self.nodes.normals[ids], ids)
        return d.irradiance, d.error, d.spread

    def state(self) -> dict:
        """The node arrays a checkpoint keeps (``STATE``), plain numpy."""
        return {name: getattr(self, name) for name in self.STATE}

    @classmethod
    def restore(cls, scene: Scene, state: dict, exposure=None, enclosure=None, patches=None) -> "Hierarchy":
        """The hierarchy of :meth:`state` over ``scene``, with the samplers as in ``__init__``
        and empty caches (nothing is traced or recomputed)."""
        h = cls.__new__(cls)
        h.scene, h.enclosure_sampler, h.exposure_sampler = scene, enclosure, exposure
        h.patches = patches_of(scene) if patches is None else patches
        h.final_pairs = h.plan_key = h.plan = h.calibration = None
        h.direct_light = None  # the caller sets the estimator back (nothing is recomputed)
        for name in cls.STATE:  # (checkpoints of an older layout are refused by their version)
            setattr(h, name, state[name])
        return h

    @property
    def lit(self) -> bool:
        """Whether a light other than the area emitters shines on the nodes."""
        return self.direct_light is not None

    def split_to(self, levels: np.ndarray) -> None:
        """Split every patch k uniformly down to ``levels[k]`` (the base mesh; one split per
        level, whole-array)."""
        levels = np.asarray(levels, dtype=np.int64)
        while True:
            t = self.tree
            todo = np.nonzero((t.first_child < 0) & (t.level < levels[t.patch]))[0]
            if not todo.size:
                return
            self.split(todo)

    def _exposure(self, ids):
        if self.exposure_sampler is None:
            return np.ones(len(ids))
        return self.exposure_sampler(self.nodes.vertices[ids], self.nodes.normals[ids], ids)

    def split(self, nodes: np.ndarray) -> None:
        """Split those of ``nodes`` that are still leaves (their children are then
        ``tree.first_child[node] + 0..3``)."""
        nodes = np.unique(nodes)
        fresh = nodes[self.tree.first_child[nodes] < 0]
        if fresh.size:
            start = self.tree.n_nodes
            self.tree.split(fresh)
            t = self.tree
            new = np.arange(start, t.n_nodes)
            geo = make_elements(self.scene, self.patches, t.patch[new], t.level[new], t.cell[new])
            self.nodes = _concat_elements(self.nodes, geo)
            e = self._exposure(new)
            # w_c = e_c A_p / sum_k A_k e_k over the four equal-area siblings (1 if all buried)
            total = np.bincount(t.parent[new], weights=e, minlength=t.n_nodes)[t.parent[new]]
            w = np.where(total > 0, 4.0 * e / np.where(total > 0, total, 1.0), 1.0)
            self.exposure = np.concatenate([self.exposure, e])
            self.push_weight = np.concatenate([self.push_weight, w])
            self.B = np.concatenate([self.B, self.B[t.parent[new]]])
            self.Bx = np.concatenate([self.Bx, self.Bx[t.parent[new]]])
            self.spread = np.concatenate([self.spread, np.zeros((len(new), 3))])
            self.enclosed = np.concatenate([self.enclosed, np.full(len(new), np.nan)])
            # the new nodes' direct light is estimated when a sweep first needs it (ensure_direct):
            # nodes split again within the same refinement round are never estimated
            unknown = np.nan if self.direct_light is not None else 0.0
            self.direct = np.concatenate([self.direct, np.full((len(new), 3), unknown)])
            self.direct_error = np.concatenate([self.direct_error, np.full((len(new), 3), unknown)])
            self.direct_spread = np.concatenate([self.direct_spread, np.full(len(new), unknown)])

    def slots(self, nodes, weights):
        """Per-link child columns (vertex order of the node's corners) -> tree slot order: a
        back-side node's corners 1 and 2 are swapped (:func:`hradio.mesh.make_elements`)."""
        w = weights.astype(np.float64)
        back = self.nodes.side[nodes] == 1
        w[back] = w[back][:, [0, 2, 1, 3]]
        return w

    def levels(self):
        """Nodes of each level, root level first (cached until the tree grows)."""
        t = self.tree
        if getattr(self, "_levels_key", None) != t.n_nodes:
            self._levels_key = t.n_nodes
            self._levels_cache = [np.nonzero(t.level == L)[0] for L in range(t.max_level + 1)]
            # per level, its nodes that have children and those children (m, 4): a node's four
            # children are the consecutive first_child + 0..3
            parents = [idx[t.first_child[idx] >= 0] for idx in self._levels_cache]
            self.families = [(p, t.first_child[p, None] + np.arange(4)) for p in parents]
        return self._levels_cache
