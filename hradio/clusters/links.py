"""Cluster links: receiver <- source links with a cluster at one end or both, and their visibility.

Smits, Arvo & Greenberg (1994) and Sillion (1995): links may join clusters
(:mod:`hradio.clusters.octree`) as well as elements. In link arrays a cluster c appears as the
negative node id -(c + 1) (:func:`cluster_index` inverts it), so one int64 array holds element
and cluster ends alike (int32, as the element links' ids). A link's visibility H_RS is the kernel-weighted unoccluded fraction of
shadow rays between random points of the two ends (as for element links). At the receiver end
the points lie on patches drawn in proportion to their exposed area A e (:mod:`hradio.exposure`):
irradiance is a mean over area. At the source end they are drawn in proportion to the power the
patches send out, A e (Bx + b), Bx the exposed radiosity when the link is made and b a floor
(``SOURCE_FLOOR`` of the patch's own leaf cluster's mean) that keeps every patch possible: the transfer is
sum_p B_p integral K V over the source's patches, and the cluster carries it as one visibility
times its patches' summed intensity, so the visibility must be the one its *light* sees. Drawn by
area, a cluster that straddles a wall or an opening (the lit side of a wall and the dim room
beyond it, the bright jambs of a slit and the wall around it) lent its bright patches the
visibility of its dim ones: light through the wall (tests/test_clustering.py; benchmarks/RESULTS.md).
With leaves given (:meth:`ClusterSampling.weigh_sources`, ``LEAF_SOURCES`` in
:mod:`hradio.hierarchy.refinement`) the source points are drawn on the element trees' leaves, each
by its own power, since a patch's radiosity varies across it too (a jamb lit at one end).

A link's ``tested`` visibility is the one the cluster oracle decides from, its ``visibility`` the
one it transports: the same rays unless the link was kept and drew fresh ones
(``UNBIASED_VISIBILITY`` in :mod:`hradio.clusters.refinement`).
"""

from __future__ import annotations

import dataclasses
import weakref

import numpy as np

from ..hierarchy.links import node_ids
from ..segments import segment_arange
from .sample_pairs import EndSamples, clamped_cosines, sample_pairs


#: Sample points computed per chunk of this many (a memory-traffic choice; no effect on values).
SAMPLE_CHUNK = 1 << 15
#: The floor b of the source end's sampling weight A e (Bx + b), as a fraction of the exposed
#: radiosity (max over channels) of the node's own leaf cluster, its area mean (where that
#: cluster is dark throughout, of its nearest ancestor that is not): a patch that is still dark
#: keeps a chance in proportion to its area, at most about this share of a cluster's points, and
#: a cluster dark throughout is sampled by area. Relative to the cluster, not to the scene's
#: brightest node: a floor of the lamp's radiosity (1e-3 of it, then 1e-5) was more than the whole
#: radiosity of a room lit through a door gap, or of any room far enough from the light, whose
#: clusters were then drawn by area, so a cluster straddling a wall lent its dim side's
#: visibility to its lit side (benchmarks/RESULTS.md, "doorgap2" and "doorgap3").
SOURCE_FLOOR = 1e-5
#: Clusters of at most this many patches have their ends' mean cosine (the kernel factor's
#: denominator, :meth:`ClusterSampling.evaluate`) summed patch by patch; larger ones take the
#: octree's projected-area estimate (as the transfer's kappa does).
KERNEL_EXACT_PATCHES = 64
#: Cluster links evaluated per batch (bounds the temporaries, a few hundred bytes a sample point;
#: the random numbers are drawn for all links first, in the order of one whole batch, so the
#: batch size has no effect on values).
CLUSTER_LINK_BATCH = 1 << 16


def cluster_index(node):
    return -np.asarray(node) - 1


@dataclasses.dataclass(eq=False)
class ClusterLinks:
    """Cluster links as arrays: their ends, the visibility they transport (``visibility``) and,
    once a kept link has drawn its transport rays afresh (:data:`hradio.clusters.refinement.
    UNBIASED_VISIBILITY`), the visibility the oracle decides from (``tested``; None while every
    link's two are the same rays, which costs no memory) and which links have (``redrawn``)."""

    receiver: np.ndarray  # int32 node ids (negative: clusters; hradio.hierarchy.links.node_ids)
    source: np.ndarray
    visibility: np.ndarray
    #: the sampled kernel's mean over the far-field kernel's (:meth:`ClusterSampling.evaluate`),
    #: the factor the transfer multiplies the visibility by; where ``uniform``, the sampled
    #: kernel's mean itself [1/m^2]; None: 1 (as the root link is made)
    kernel: np.ndarray | None = None
    #: links whose far-field model carries nothing (overlapping ends, no facing direction) but
    #: whose sample pairs see each other: the transfer spreads them evenly over the receiver
    uniform: np.ndarray | None = None
    tested: np.ndarray | None = None
    redrawn: np.ndarray | None = None

    #: the arrays every link has (``tested`` and ``redrawn`` exist only once a link is redrawn)
    FIELDS = ("receiver", "source", "visibility", "kernel", "uniform")

    def __post_init__(self):
        if self.kernel is None:
            self.kernel = np.ones(len(self.receiver), dtype=np.float32)
        if self.uniform is None:
            self.uniform = np.zeros(len(self.receiver), dtype=bool)

    @property
    def n_links(self) -> int:
        return int(self.receiver.shape[0])

    @property
    def decision_visibility(self) -> np.ndarray:
        """The visibility the oracle decides from: the first rays a link drew."""
        return self.visibility if self.tested is None else self.tested

    def redraw(self, idx, fresh: "ClusterLinks") -> None:
        """Links ``idx`` transport the visibility and the kernel factor of ``fresh`` (the same
        links evaluated again, on new sample pairs) from now on; they decide on their first rays."""
        if self.tested is None:
            self.tested = self.visibility.copy()
            self.redrawn = np.zeros(self.n_links, dtype=bool)
        self.visibility[idx] = fresh.visibility
        self.kernel[idx] = fresh.kernel
        self.uniform[idx] = fresh.uniform
        self.redrawn[idx] = True

    @property
    def was_redrawn(self) -> np.ndarray:
        return np.zeros(self.n_links, dtype=bool) if self.redrawn is None else self.redrawn

    def select(self, m) -> "ClusterLinks":
        tested = None if self.tested is None else self.tested[m]
        redrawn = None if self.redrawn is None else self.redrawn[m]
        return ClusterLinks(*(getattr(self, f)[m] for f in self.FIELDS), tested=tested, redrawn=redrawn)

    @staticmethod
    def empty() -> "ClusterLinks":
        return ClusterLinks(np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0))

    @property
    def nbytes(self) -> int:
        """Bytes the links' arrays hold."""
        extra = 0 if self.tested is None else self.tested.nbytes + self.redrawn.nbytes
        return sum(getattr(self, f).nbytes for f in self.FIELDS) + extra

    @staticmethod
    def concatenate(parts) -> "ClusterLinks":
        parts = list(parts)
        cat = [np.concatenate([getattr(p, f) for p in parts]) for f in ClusterLinks.FIELDS]
        if all(p.tested is None for p in parts):
            return ClusterLinks(*cat)
        return ClusterLinks(*cat, tested=np.concatenate([p.decision_visibility for p in parts]),
                            redrawn=np.concatenate([p.was_redrawn for p in parts]))


@dataclasses.dataclass(eq=False)
class SamplePopulation:
    """What a cluster end's points are drawn on: nodes in the clusters' patch order (``node``),
    their cumulative weights (``cdf``, one more entry), and where the patch at each position of
    the cluster order starts among them (``first``; None: one node per patch)."""

    cdf: np.ndarray
    first: np.ndarray | None
    node: np.ndarray

    def range(self, lo, hi):
        """The nodes of the clusters whose patches are positions [lo, hi) of the cluster order."""
        return (lo, hi) if self.first is None else (self.first[lo], self.first[hi])

    def patch_weight(self, pos):
        """The weight of the patches at positions ``pos`` of the cluster order (their nodes')."""
        lo, hi = self.range(pos, pos + 1)
        return self.cdf[hi] - self.cdf[lo]


class ClusterSampling:
    """Geometry and visibility of link ends (part of :class:`hradio.clusters.Clustering`:
    needs ``ct``, ``rng``, ``n_rays``, ``visibility``, ``patch_cluster`` and ``_sampling_cdf``; the source end's
    ``_source_cdf`` is set by :meth:`weigh_sources`)."""

    def weigh_sources(self, nodes, B, leaves=None, leaf_weight=None, exposure=None) -> None:
        """Draw the source ends' sample points in proportion to A e (B + b) from now on
        (module docstring): ``B`` (n_nodes, C) the exposed radiosity of every node. With
        ``leaves`` (node ids of the element trees' leaves) and ``leaf_weight`` (their A e), the
        points are drawn on the leaves, each by its own power (a patch's radiosity varies
        across it: a jamb lit at one end sends its light from that end); else on the patch
        roots, by theirs. ``exposure`` (n_nodes,): every node's exposed fraction, kept for the
        receivers' leaf shares (:mod:`hradio.clusters.receiver_visibility`; None: 1)."""
        self._exposure = exposure
        if leaves is None:
            area = np.diff(self._sampling_cdf)  # A e per patch, in cluster order
            node, first = self.ct.order, None
        else:  # the leaves in the clusters' patch order, each cluster's a contiguous range
            position = np.empty(self.n_patches, dtype=np.int64)
            position[self.ct.order] = np.arange(self.n_patches)
            where = position[nodes.patch[leaves]]
            order = np.argsort(where, kind="stable")
            node, area = np.asarray(leaves)[order], np.asarray(leaf_weight, dtype=np.float64)[order]
            first = np.searchsorted(where[order], np.arange(self.n_patches + 1), side="left")
        Bp = np.maximum(np.asarray(B)[node].max(axis=1), 0.0)
        weight = area * (Bp + SOURCE_FLOOR * self._floor_scale(Bp, area, first))
        self._source_cdf = SamplePopulation(np.concatenate([[0.0], np.cumsum(weight)]), first, node)
        from . import receiver_visibility

        if receiver_visibility.RECEIVER_VISIBILITY:  # the receivers' leaf shares follow these leaves
            self._geo = None

    def _floor_scale(self, radiosity, area, first) -> np.ndarray:
        """Per sampled node (in cluster order, ``first`` as in :class:`SamplePopulation`; ``area``
        its A e): the area-weighted mean ``radiosity`` of its leaf cluster, or where that is 0 of
        the nearest ancestor cluster whose mean is not; 1 where the whole scene is dark (then
        every weight is the area's). A loop over the tree's levels, not its clusters."""
        ct = self.ct
        lo, hi = (ct.start, ct.stop) if first is None else (first[ct.start], first[ct.stop])
        power = np.concatenate([[0.0], np.cumsum(area * radiosity)])
        summed = np.concatenate([[0.0], np.cumsum(area)])
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(summed[hi] > summed[lo], (power[hi] - power[lo]) / (summed[hi] - summed[lo]), 0.0)
        scale = np.where(mean > 0, mean, 0.0)
        if scale[0] <= 0:
            scale[0] = 1.0
        for level in range(1, int(ct.level.max()) + 1):  # top-down, a loop over tree levels
            idx = np.nonzero(ct.level == level)[0]
            scale[idx] = np.where(mean[idx] > 0, mean[idx], scale[ct.parent[idx]])
        owner = self.patch_cluster[ct.order]  # the leaf cluster at each position of the cluster order
        if first is None:
            return scale[owner]
        return scale[np.repeat(owner, np.diff(first))]

    def _population(self, population):
        """``population``, or the patches by exposed area (``_sampling_cdf``) where it is None."""
        return SamplePopulation(self._sampling_cdf, None, self.ct.order) if population is None else population

    def _ends(self, ids, nodes):
        ids = np.asarray(ids)
        c = ids < 0
        ci = cluster_index(ids[c])
        center = np.empty((len(ids), 3))
        radius = np.empty(len(ids))
        area = np.empty(len(ids))
        e = ids[~c]
        center[c] = self.ct.center[ci]
        radius[c] = self.ct.radius[ci]
        area[c] = self.ct.area[ci]
        if e.size:  # per node once (far fewer nodes than link ends), then per end
            cen, rad = self._node_spheres(nodes)
            center[~c] = cen[e]
            radius[~c] = rad[e]
        area[~c] = nodes.areas[e]
        return c, center, radius, area

    def _node_spheres(self, nodes):
        """(centre (m, 3), bounding radius (m,)) [m] of every node's triangle: its corners' mean
        and largest distance from it. Cached for the node array ``nodes.vertices`` (the hierarchy
        replaces it when nodes split and never writes into it); the modern hall's solve made
        them 250 times over, 5 of its 7 s of link ends."""
        cached = getattr(self, "_spheres", None)
        if cached is not None and cached[0]() is nodes.vertices:
            return cached[1], cached[2]
        v = nodes.vertices
        # v.mean(axis=1) and the corners' largest np.linalg.norm, spelt out corner by corner
        # and coordinate by coordinate (the same values; numpy's reductions over axes of
        # three are slow)
        cen = (v[:, 0] + v[:, 1] + v[:, 2]) / 3
        offset = v - cen[:, None]
        offset *= offset
        dist = np.sqrt((offset[..., 0] + offset[..., 1]) + offset[..., 2])
        rad = np.maximum(np.maximum(dist[:, 0], dist[:, 1]), dist[:, 2])
        self._spheres = (weakref.ref(v), cen, rad)
        return cen, rad

    def _draws(self, ids, k, rng=None):
        """The random numbers of :meth:`_sample_points` for all of ``ids`` (k points each), in the
        generator's order (``rng``, default the clustering's): (one per point on a cluster,
        running count of those per end, (n k, 2) barycentric draws). 24 bytes a point, so that
        the points themselves can be made in batches."""
        rng = self.rng if rng is None else rng
        cluster_end = np.asarray(ids) < 0
        per_end = np.where(cluster_end, k, 0)
        pick = rng.random(int(per_end.sum()))
        return pick, np.concatenate([[0], np.cumsum(per_end)]), rng.random((len(ids) * k, 2))

    def _end_samples(self, ids, k, draws, start: int = 0, population=None) -> EndSamples:
        """What :func:`~hradio.clusters.sample_pairs.sample_pairs` needs of the ends ``ids``,
        the ends ``start`` onwards of those ``draws`` (:meth:`_draws`) were drawn for, drawn from
        ``population`` (default the patches by ``_sampling_cdf``) as :meth:`_sample_points` draws."""
        pick_draw, first, u_all = draws
        ids = np.asarray(ids)
        c = ids < 0
        population = self._population(population)
        lo, hi = np.zeros(len(ids), dtype=np.int64), np.zeros(len(ids), dtype=np.int64)
        ci = cluster_index(ids[c])
        lo[c], hi[c] = population.range(self.ct.start[ci], self.ct.stop[ci])
        stop = start + len(ids)
        return EndSamples(ids, lo, hi, population.cdf, population.node, pick_draw[first[start]:first[stop]],
                          first[start:stop] - first[start], u_all[start * k: stop * k])

    def _sample_points(self, ids, nodes, corners_of, k, draws, start: int = 0, cum=None):
        """The numpy reference of the sample points :func:`~hradio.clusters.sample_pairs.
        sample_pairs` makes (bit for bit the same; tests/test_cluster_sampling.py):
        k random surface points (and the normals of their patches) per end of ``ids``, the
        ends ``start`` onwards of those ``draws`` (:meth:`_draws`) were drawn for; ``corners_of``:
        the nodes' corners coordinate-major, (9, n_nodes); ``cum``: the :class:`SamplePopulation`
        drawn from (default the patches by ``_sampling_cdf``, their exposed area)."""
        pick_draw, first, u_all = draws
        ids = np.repeat(np.asarray(ids), k)
        c = ids < 0
        tri_node = ids.copy()
        ci = cluster_index(ids[c])
        lo, hi = self.ct.start[ci], self.ct.stop[ci]
        # a patch of the cluster, with probability in proportion to its weight: its exposed
        # area A e (points on buried parts would only carry the burial into the link's
        # visibility), at a source end its power
        population = self._population(cum)
        lo, hi = population.range(lo, hi)
        cum = population.cdf
        stop = start + len(ids) // max(k, 1)
        target = cum[lo] + pick_draw[first[start]:first[stop]] * (cum[hi] - cum[lo])
        pick = np.searchsorted(cum, target, side="right") - 1
        tri_node[c] = population.node[np.clip(pick, lo, hi - 1)]  # a patch root (or leaf) of the cluster
        u = u_all[start * k: stop * k]
        su = np.sqrt(u[:, 0])
        w0, w1, w2 = 1 - su, u[:, 1] * su, su * (1 - u[:, 1])
        # barycentric (1 - su, u1 su, su (1 - u1)), summed corner by corner (the same values as
        # an einsum over (n, 3, 3) corners, without that copy: it was a third of the hall's
        # cluster-link evaluation), on coordinate-major (9, m) corners (the (n, 3) form ran
        # numpy's inner loops three elements long), SAMPLE_CHUNK points at a time so that the
        # temporaries stay in cache
        p = np.empty((len(ids), 3))
        for s in range(0, len(ids), SAMPLE_CHUNK):  # chunks of points, not points
            e = min(len(ids), s + SAMPLE_CHUNK)
            corners = np.take(corners_of, tri_node[s:e], axis=1)
            pc = corners[0:3] * w0[s:e]
            pc += np.multiply(corners[3:6], w1[s:e], out=corners[3:6])  # in place: no temporaries
            pc += np.multiply(corners[6:9], w2[s:e], out=corners[6:9])
            p[s:e] = pc.T
        return p, nodes.normals[tri_node]

    def evaluate(self, rcv, src, nodes) -> ClusterLinks:
        """Visibility of new cluster links: the kernel-weighted unoccluded fraction
        sum K V / sum K of n_rays random point pairs, K = max(cos_r, 0) max(cos_s, 0) / r^2
        (as for element links, :mod:`hradio.visibility`), the source points drawn by power
        (module docstring); where no sample pair faces, the plain
        fraction of the pairs' rays that are unblocked. (It used to be 1 there, as for element
        links, whose closed-form form factor is then ~0 anyway; but a cluster's far-field
        transfer does not vanish there, a cluster of floor and wall radiating in every direction
        (:mod:`hradio.clusters.transfer`), and on the door-gap scene links from room A's clusters
        to room B's, through a solid wall, lit room B; tests/test_clustering.py.)

        And, for a link the point approximation is not meant for (centres no farther apart
        than ADMISSIBILITY (r_R + r_S), :mod:`hradio.clusters.refinement`: a link the link
        budget left unopened), its *kernel* factor mean(K) / K_c, the pairs' mean kernel over
        the one the far-field transfer assumes (:mod:`hradio.clusters.transfer`),
        K_c = c_R c_S / d^2: c_R and c_S the ends' mean clamped cosines towards each other's
        centre, weighted as the points are drawn (exposed area at the receiver, power at the
        source; summed patch by patch up to KERNEL_EXACT_PATCHES patches, the octree's
        projected-area estimate above), d the centres' distance floored at r_R + r_S. The
        transfer multiplies its point approximation by it, so that such a link carries the
        sampled mean of the true kernel, a Monte Carlo form factor, not the kernel at the
        centres: near its ends' size the centres' 1/d^2 is far below the mean of 1/r^2 (two
        unit squares 0.5 m apart, face to face: the far field gave 0.159 for F = 0.415). In
        the bathroom, whose link budget leaves half of the cluster links near, they delivered
        a quarter of what rays from the same radiosity found (benchmarks/transport.py;
        benchmarks/RESULTS.md, "indirect"). (A ratio of two sample means, over the same pairs,
        divides by a noisy denominator: it made those links deliver five times too much.)
        Each pair's K is bounded by pi / max(A_R, A_S) (the one-sample estimate of a point's
        form factor to the other end at most 1), which keeps near-coincident pairs from
        dominating; H weighs its pairs by the same bounded K. Where K_c = 0 (a self-link,
        coinciding centres) but the pairs see each other, the far field carries nothing; such
        a link is marked ``uniform`` and carries the pairs' mean kernel itself, spread evenly
        over its receiver (:meth:`hradio.clusters.transfer.ClusterTransfer.gather`). Admissible
        links keep the far field as it was (kernel 1): there it holds, and the factor's noise
        cost a closed room 1% of its energy (tests/test_clustering.py)."""
        n = len(rcv)
        if n == 0:
            return ClusterLinks.empty()
        k = self.n_rays
        rcv, src = np.asarray(rcv), np.asarray(src)
        draws = self._draws(rcv, k), self._draws(src, k)  # in the generator's order of one batch
        ends = self._ends(rcv, nodes)[1:], self._ends(src, nodes)[1:]  # (centre, radius, area) each
        H, kernel, uniform = np.empty(n), np.empty(n, dtype=np.float32), np.empty(n, dtype=bool)
        for s in range(0, n, CLUSTER_LINK_BATCH):  # batches of links, each whole-array
            e = min(n, s + CLUSTER_LINK_BATCH)
            geometry = [tuple(a[s:e] for a in end) for end in ends]
            H[s:e], kernel[s:e], uniform[s:e] = self._visible_fraction(rcv[s:e], src[s:e], nodes, k, draws, s,
                                                                        geometry)
        return ClusterLinks(node_ids(rcv), node_ids(src), H, kernel, uniform)

    def _mean_cosine(self, ends, direction, nodes, population):
        """(n,) each end's mean of max(n_p . direction, 0) over its patches, weighted as its
        points are drawn (``population``: the :class:`SamplePopulation` drawn from; None: the
        patches by exposed area): an element's own cosine, a cluster of at most
        KERNEL_EXACT_PATCHES patches summed patch by patch (a patch's leaves share its normal),
        a larger one the octree's projected-area estimate over its area."""
        ends = np.asarray(ends)
        population = self._population(population)
        out = np.empty(len(ends))
        el = ends >= 0
        out[el] = np.maximum(np.einsum("ij,ij->i", nodes.normals[ends[el]], direction[el]), 0.0)
        c = np.nonzero(~el)[0]
        ci = cluster_index(ends[c])
        start, size = self.ct.start[ci], self.ct.stop[ci] - self.ct.start[ci]
        small = size <= KERNEL_EXACT_PATCHES
        big = c[~small]
        out[big] = self.ct.projected_area(ci[~small], direction[big]) / np.maximum(self.ct.area[ci[~small]], 1e-300)
        c, start, size = c[small], start[small], size[small]
        row = np.repeat(np.arange(len(c)), size)  # (link, patch) entries: at most 64 a link
        pos = np.repeat(start, size) + segment_arange(size)
        weight = population.patch_weight(pos)
        cos = clamped_cosines(nodes.normals, self.ct.order[pos], direction[c], row)
        total = np.bincount(row, weights=weight, minlength=len(c))
        out[c] = np.bincount(row, weights=weight * cos, minlength=len(c)) / np.where(total > 0, total, 1.0)
        return out

    def _visible_fraction(self, rcv, src, nodes, k, draws, start, geometry):
        """(H, kernel factor, uniform) of the links rcv <- src, links ``start`` onwards of those
        ``draws`` were drawn for; ``geometry``: (centre, radius, area) of the receiver and the
        source ends (:meth:`evaluate`). The pairs' points, kernels and rays in drjit
        (:mod:`hradio.clusters.sample_pairs`), the per-link sums here."""
        n = len(rcv)
        (c_R, r_R, a_R), (c_S, r_S, a_S) = geometry
        pairs = sample_pairs(self._end_samples(rcv, k, draws[0], start),
                             self._end_samples(src, k, draws[1], start, self._source_cdf), k,
                             np.pi / np.maximum(np.maximum(a_R, a_S), 1e-300), nodes.vertices, nodes.normals)
        K = pairs.K
        from .refinement import ADMISSIBILITY

        w = c_S - c_R
        dist = np.linalg.norm(w, axis=1)
        near = dist <= ADMISSIBILITY * (r_R + r_S)  # where the point approximation is not meant to hold
        K_c = np.zeros(n)  # the far field's kernel, needed on the near links alone
        if near.any():
            wn = w[near] / np.maximum(dist[near], 1e-300)[:, None]
            K_c[near] = (self._mean_cosine(rcv[near], wn, nodes, None)
                         * self._mean_cosine(src[near], -wn, nodes, self._source_cdf)
                         / np.maximum(dist[near], r_R[near] + r_S[near]) ** 2)
        total = K.reshape(n, k).sum(axis=1)
        uniform = near & (total > 0) & (K_c <= 0)  # the model carries nothing: the sampled mean kernel
        kernel = np.where(near & (K_c > 0), total / k / np.where(K_c > 0, K_c, 1.0), np.where(uniform, total / k, 1.0))
        # a link none of whose pairs face has all of them traced
        traced = (K > 0) | np.repeat(total == 0, k)
        vis = pairs.transmitted(self.visibility, traced)  # 0/1, or glass transmittance; 0 where not traced
        seen = (K * vis).reshape(n, k).sum(axis=1)
        plain = vis.reshape(n, k).mean(axis=1)
        return np.where(total > 0, seen / np.where(total > 0, total, 1.0), plain), kernel, uniform
