"""Cluster links for hierarchical radiosity: light exchanged between whole groups of patches.

Smits, Arvo & Greenberg (1994) and Sillion (1995): links may join clusters (:mod:`hradio.clusters`)
as well as elements, so a large scene starts from ONE link, the root cluster to itself, and
refinement opens clusters only where the oracle asks. Links whose two ends are elements are
ordinary element links (:mod:`hradio.links`); this module handles the links with a cluster end.

Transfer over a cluster link R <- S (centres c_R, c_S, distance d, unit direction w from R to S):

- source intensity [W/sr] towards R: a cluster's patches radiate sum_i A_i B_i max(n_i . v, 0) / pi
  in direction v; hradio splits its power P_S = sum A_i B_i into a flat part of power |M_S|,
  M_S = sum A_i B_i n_i, radiating as one Lambertian patch of normal M_S / |M_S|, and an
  isotropic rest: I(v) = (P_S - |M_S|) / (4 pi) + max(M_S . v, 0) / pi. It is exact for a flat
  cluster (a wall: |M| = P) and for a closed convex one seen from afar on average (|M| = 0, the
  isotropic clusters of Sillion 1995), and it conserves P_S over the sphere of directions. An
  element radiates as a Lambertian surface, I = B_s A_s max(n_s . (-w), 0) / pi;
  A source cluster of at most EXACT_PATCHES patches sums its patches' intensities exactly in the
  sweeps (the oracle uses the model above);
- flux density at R [W/m^2 across w]: Phi = H_RS I / d^2, H_RS the kernel-weighted unoccluded
  fraction of shadow rays between random points of the two ends (as for element links), the
  points on patches drawn in proportion to their exposed area A e (:mod:`hradio.exposure`);
- an element receiver gets irradiance Phi max(n_R . w, 0); a cluster receiver passes it down to
  the patches below it as kappa Phi g(n_i . w), g the clamped cosine max(x, 0) expanded to second
  order in Legendre polynomials, g(x) = 1/4 + x/2 + 5/16 P2(x) (the irradiance kernel of
  Ramamoorthi & Hanrahan 2001; its mean over orientations is exact, its error at most 0.094
  of the flux, at grazing angles), accumulated over links as c0 + c1 . n + n^T C2 n per cluster,
  with kappa = min(1, pi r_R^2 / A_proj,R(w)); a receiver cluster of at most EXACT_PATCHES
  patches gives each patch its own kappa Phi max(n_i . w, 0) instead, with kappa from its true
  projected area sum A_i max(n_i . w, 0). A patch's share is scaled by its exposure e.

**Bound** (Smits et al. 1994 bound cluster transfers by their bounding volumes): the power a
cluster receiver takes from one link is at most Phi pi r_R^2, the flux through the cross-section
of its bounding sphere (kappa enforces it), and a source sends P_S over the sphere of directions,
so the links of one source deliver about P_S in all. The far-field model is not a pointwise
bound, and its error falls as eps opens the links: measured in closed generated rooms (all light
absorbed, exact absorbed/emitted = 1), 0.94 at eps 1e-3 and 0.98 at 1e-4 (1009 triangles), 0.90
at 1e-2 and 0.97 at 1e-3 (15997 triangles); without clustering 1.000. The earlier isotropic
source with a first-order receiver fit was a strict bound but lost 25% of the light (0.75 at eps
1e-3, 1009 triangles). On top of it the solver applies *closure* per leaf
(:meth:`hradio.solve.hierarchical._Hierarchy.set_closure`): a leaf's cluster irradiance is scaled
so that, in a uniform environment, it gathers no more than all the light around it, and exactly
that where it is enclosed (measured, generated rooms against Mitsuba path-traced images at eps
1e-3: CIEDE2000 2.11 instead of 2.97 with 1009 triangles, 2.64 instead of 2.59 with 15997, relMSE
0.017 / 0.023 and 0.022 / 0.024; absorbed/emitted 0.974 and 0.930, since closure fixes each
receiver's sum of form factors, not each source's).

A link the refinement could not open because the link budget ran out is evaluated with the
distance floored at r_R + r_S (a self-link at 2 r), which keeps it finite and bounded.

Admissibility: the point approximation is used only when d > ADMISSIBILITY * (r_R + r_S) (so a
receiver inside a source cluster's bounding sphere can never receive its own light); closer
links, and a cluster's self-link, are opened, unless they are *negligible*: both ends are no
larger than NEGLIGIBLE_AREA times the solve's minimum element area (finer than any element the
solve may make), and the power the receiver could take from the source, rho_R min(P_S,
A_R Bmax_S) (all the source emits, or the brightest of its radiosity over the receiver's whole
hemisphere), is below NEGLIGIBLE_SHARE * eps * P. Such a link is left unopened and carries
nothing (it loses at most that bound, and never creates light); it waits with the hidden links
and is tested again with each new radiosity (at first only the lights emit, so nothing is
dropped for good). This keeps a finely tessellated object (the modern hall's lamp holders:
10,368 patches of 6e-6 m^2 each) from being linked patch by patch with its own neighbours. The
area condition matters: without it (only the power bound), whole groups of ordinary patches
lost their near field, and a generated 16k-triangle room absorbed 75% of the emitted light at
eps 1e-3 instead of 97%. Otherwise the link's error is estimated as
rho_R Phi A_proj,R ((r_R + r_S) / d + u), u the visibility uncertainty (1 for partial, 1/(n+2)
for unanimous rays), and refined when it exceeds eps * P like element links. The end with the
larger bounding radius is opened; element ends are left to the element oracle.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..clusters import ClusterTree, reduce_ranges
from ..segments import segment_arange

#: A cluster link is kept only if the centres are farther apart than this times r_R + r_S.
ADMISSIBILITY = 1.5
#: A non-admissible link is not opened when the power its receiver could take from its source
#: (times the receiver's reflectance) is below this fraction of eps times the scene's power ...
#: (0 turns the rule off). It was off until 16 December 2026: with it the modern hall no longer
#: stopped at the link budget and its sweeps diverged in its lamp holders (reflectance 0.999);
#: the closure of the cluster links (:meth:`hradio.solve.hierarchical._Hierarchy.set_closure`)
#: and Anderson-accelerated sweeps made it converge (eps 1e-5: 57 sweeps, CIEDE2000 1.68).
NEGLIGIBLE_SHARE = 1.0
#: ... and both its ends are at most this many times the solve's minimum element area (10 was
#: tried on the hall: more of its lamp holders' near field dropped, 3.87M links instead of 5.03M
#: at eps 1e-4, but CIEDE2000 2.35 instead of 2.23: the holders' inner bounces carry the light
#: of the spots inside them out into the hall).
NEGLIGIBLE_AREA = 1.0
#: Cluster ends with at most this many patches are evaluated patch by patch in the sweeps
#: (exact cosines at both ends; larger ones use the flat + isotropic source and the
#: second-order receiver), within EXACT_ENTRIES (link, patch) entries per end in all, smallest
#: first (8M: about 270 MB each for sources and receivers).
EXACT_PATCHES = 64
EXACT_ENTRIES = 1 << 23


def cluster_index(node):
    return -np.asarray(node) - 1


@dataclasses.dataclass(eq=False)
class ClusterLinks:
    receiver: np.ndarray  # node ids (negative: clusters)
    source: np.ndarray
    visibility: np.ndarray

    @property
    def n_links(self) -> int:
        return int(self.receiver.shape[0])

    def select(self, m) -> "ClusterLinks":
        return ClusterLinks(self.receiver[m], self.source[m], self.visibility[m])

    @staticmethod
    def empty() -> "ClusterLinks":
        return ClusterLinks(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))

    @staticmethod
    def concatenate(parts) -> "ClusterLinks":
        return ClusterLinks(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("receiver", "source", "visibility")))


class Clustering:
    """Cluster tree + cluster links of one solve (see the module docstring)."""

    def __init__(self, ct: ClusterTree, n_patches: int, visibility, n_rays: int, seed: int, *,
                 patch_weight: np.ndarray | None = None):
        """``patch_weight``: (n_patches,) sampling weight of each patch for the links' shadow
        rays, its exposed area A e (default 1 each)."""
        self.ct = ct
        wgt = np.ones(n_patches) if patch_weight is None else np.asarray(patch_weight, dtype=np.float64)
        wgt = np.where(wgt > 0, wgt, 1e-300)  # a wholly buried patch is still a valid sample
        self._sampling_cdf = np.concatenate([[0.0], np.cumsum(wgt[ct.order])])
        self.n_patches = n_patches
        self.visibility = visibility
        self.n_rays = int(n_rays)
        self.rng = np.random.default_rng(seed)
        root = np.array([-1])
        self.links = ClusterLinks(root, root, np.ones(1))
        #: Links the oracle kept whose shadow rays were all blocked: they carry nothing, so they
        #: wait outside ``links`` (and the sweeps) until :meth:`wake_hidden` (new radiosity);
        #: one part per refinement pass, joined only when they wake.
        self._hidden: list = []
        #: True when the last refine pass left links unopened for lack of link budget.
        self.budget_limited = False
        #: Non-admissible links left unopened as negligible (``NEGLIGIBLE_SHARE``): they carry
        #: nothing and wait with the hidden links (one part per refinement pass).
        self._negligible: list = []
        #: Set by :meth:`wake_hidden`: the next refine pass tests the hidden and negligible links
        #: again (they join ``links`` only there, so a round that stops before refining leaves
        #: them out of the sweeps).
        self._wake = False
        self.n_initial = 1
        # the leaf cluster of each patch
        owner, kid = ct.children(np.arange(ct.n_clusters))
        is_patch = kid >= 0
        self.patch_cluster = np.empty(n_patches, dtype=np.int64)
        self.patch_cluster[kid[is_patch]] = owner[is_patch]

    # ---------------------------------------------------------------- geometry of link ends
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
        v = nodes.vertices[e]
        cen = v.mean(axis=1)
        center[~c] = cen
        radius[~c] = np.linalg.norm(v - cen[:, None], axis=2).max(axis=1)
        area[~c] = nodes.areas[e]
        return c, center, radius, area

    def _sample_points(self, ids, nodes, k):
        """k random surface points (and the normals of their patches) per end."""
        ids = np.repeat(np.asarray(ids), k)
        c = ids < 0
        tri_node = ids.copy()
        ci = cluster_index(ids[c])
        lo, hi = self.ct.start[ci], self.ct.stop[ci]
        # a patch of the cluster, with probability in proportion to its exposed area A e
        # (points on buried parts would only carry the burial into the link's visibility)
        cum = self._sampling_cdf
        target = cum[lo] + self.rng.random(len(ci)) * (cum[hi] - cum[lo])
        pick = np.searchsorted(cum, target, side="right") - 1
        tri_node[c] = self.ct.order[np.clip(pick, lo, hi - 1)]  # a patch root of the cluster
        u = self.rng.random((len(ids), 2))
        su = np.sqrt(u[:, 0])
        # barycentric (1 - su, u1 su, su (1 - u1)), summed corner by corner (the same values as
        # an einsum over (n, 3, 3) corners, without that copy: it was a third of the hall's
        # cluster-link evaluation)
        V = nodes.vertices
        p = V[tri_node, 0] * (1 - su)[:, None]
        p += V[tri_node, 1] * (u[:, 1] * su)[:, None]
        p += V[tri_node, 2] * (su * (1 - u[:, 1]))[:, None]
        return p, nodes.normals[tri_node]

    def evaluate(self, rcv, src, nodes) -> ClusterLinks:
        """Visibility of new cluster links: the kernel-weighted unoccluded fraction
        sum K V / sum K of n_rays random point pairs, K = max(cos_r, 0) max(cos_s, 0) / r^2
        (as for element links, :mod:`hradio.visibility`); 1 where no sample pair faces."""
        n = len(rcv)
        if n == 0:
            return ClusterLinks(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
        k = self.n_rays
        p, n_p = self._sample_points(rcv, nodes, k)
        q, n_q = self._sample_points(src, nodes, k)
        d = q - p
        r2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
        K = np.maximum(np.einsum("ij,ij->i", n_p, d), 0.0) * np.maximum(-np.einsum("ij,ij->i", n_q, d), 0.0) / (r2 * r2)
        facing = K > 0
        vis = np.zeros(n * k, dtype=bool)
        if facing.any():
            vis[facing] = self.visibility.visible(p[facing], n_p[facing], q[facing], n_q[facing])
        seen = (K * vis).reshape(n, k).sum(axis=1)
        total = K.reshape(n, k).sum(axis=1)
        H = np.where(total > 0, seen / np.where(total > 0, total, 1.0), 1.0)
        return ClusterLinks(np.asarray(rcv, np.int64), np.asarray(src, np.int64), H)

    # ---------------------------------------------------------------- power and transfer
    def _cluster_sums(self, values):
        """Sums of per-patch ``values`` (n_patches, ...) over every cluster's patch range."""
        v = values[self.ct.order]
        cs = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(v, axis=0)])
        return cs[self.ct.stop] - cs[self.ct.start]

    def powers(self, nodes, B):
        """Exitant power [W] (n_clusters, 3) of every cluster: sum over its patches of A B."""
        return self._cluster_sums(B[: self.n_patches] * nodes.areas[: self.n_patches, None])

    def moments(self, nodes, B):
        """(n_clusters, 3 channels, 3) sum over a cluster's patches of A B n."""
        a = nodes.areas[: self.n_patches, None, None]
        return self._cluster_sums(a * B[: self.n_patches, :, None] * nodes.normals[: self.n_patches, None, :])

    def _geometry(self, links: ClusterLinks, nodes) -> dict:
        """Everything about links that does not depend on the radiosity (cached for the current
        ``self.links``, which the sweeps reuse until the next refinement pass)."""
        cached = getattr(self, "_geo", None)
        if links is self.links and cached is not None and cached["links"] is links:
            return cached
        cr, c_R, r_R, a_R = self._ends(links.receiver, nodes)
        cs_, c_S, r_S, a_S = self._ends(links.source, nodes)
        dv = c_S - c_R
        dist = np.linalg.norm(dv, axis=1)
        w = dv / np.maximum(dist, 1e-300)[:, None]
        # links the oracle could not open (the link budget ran out) may be non-admissible, even
        # self-links (d = 0): the point approximation then uses d >= r_R + r_S, which keeps the
        # transfer finite and, with kappa, within the cross-section bound
        d = np.maximum(dist, r_R + r_S)
        es = links.source[~cs_]
        cos_s = np.maximum(-np.einsum("ij,ij->i", nodes.normals[es], w[~cs_]), 0.0)
        er = links.receiver[~cr]
        cos_r = np.maximum(np.einsum("ij,ij->i", nodes.normals[er], w[~cr]), 0.0)
        geo = {"links": links, "cr": cr, "cs": cs_, "r_R": r_R, "a_R": a_R, "r_S": r_S, "w": w, "d": d,
               "src_cluster": cluster_index(links.source[cs_]), "src_element": es,
               "src_factor": nodes.areas[es] * cos_s / np.pi, "rcv_element": er, "cos_r": cos_r,
               "inv_d2": links.visibility / (d * d)}
        geo["exact_src"] = geo["exact_rcv"] = None
        if links is self.links:
            src = self._exact_entries(links.source, -w, nodes)
            if src is not None:  # Lambertian intensity factor A_p cos_p / pi per source patch
                link, patch, cos, which = src
                geo["exact_src"] = (link, patch, cos * nodes.areas[patch] / np.pi, which)
            rcv = self._exact_entries(links.receiver, w, nodes)
            if rcv is not None:  # kappa cos_p per receiver patch, kappa from the true A_proj
                link, patch, cos, which = rcv
                aproj = np.bincount(link, weights=cos * nodes.areas[patch], minlength=links.n_links)
                kappa = np.minimum(1.0, np.pi * r_R**2 / np.maximum(aproj, 1e-300))
                geo["exact_rcv"] = (link, patch, cos * kappa[link], which)
            self._geo = geo
        geo["sh2"] = cr.copy()  # cluster receivers served by the second-order expansion
        if geo["exact_rcv"] is not None:
            geo["sh2"][geo["exact_rcv"][3]] = False
        return geo

    def _kappa(self, links, nodes):
        """Per link min(1, pi r_R^2 / A_proj,R(w)): the bounding-sphere cross-section bound of a
        cluster receiver (1 for element receivers); cached with the geometry."""
        g = self._geometry(links, nodes)
        if "kappa" not in g:
            aproj = self._aproj(links, g["w"], g["cr"], nodes)
            g["kappa"] = np.where(g["cr"], np.minimum(1.0, np.pi * g["r_R"] ** 2 / np.maximum(aproj, 1e-300)), 1.0)
        return g["kappa"]

    def _exact_entries(self, ends, direction, nodes):
        """(link, patch, cos, which) for the links whose ``ends`` are clusters of at most
        EXACT_PATCHES patches: every patch p of the cluster with max(n_p . direction, 0).
        ``which``: bool mask of the links covered. None when there are none."""
        c = np.nonzero(ends < 0)[0]
        if c.size == 0:
            return None
        ci = cluster_index(ends[c])
        size = self.ct.stop[ci] - self.ct.start[ci]
        ok = size <= EXACT_PATCHES
        c, ci, size = c[ok], ci[ok], size[ok]
        order = np.argsort(size, kind="stable")
        order = order[np.cumsum(size[order]) <= EXACT_ENTRIES]
        c, ci, size = c[order], ci[order], size[order]
        if c.size == 0:
            return None
        link = np.repeat(c, size)
        patch = self.ct.order[np.repeat(self.ct.start[ci], size) + segment_arange(size)]
        cos = np.maximum(np.einsum("ij,ij->i", nodes.normals[patch], direction[link]), 0.0)
        which = np.zeros(len(ends), dtype=bool)
        which[c] = True
        return link, patch, cos, which

    def _transfer(self, links: ClusterLinks, nodes, B, Bx=None, exact=False):
        """Flux density Phi (n, 3), direction w (n, 3), receiver flags and geometry. A cluster
        source radiates I(v) = (P - |M|) / (4 pi) + max(M . v, 0) / pi towards v (from its power
        P, from the area-mean ``B``, and moment M = sum A B n), an element source its exposed
        radiosity ``Bx`` (default ``B``; see :mod:`hradio.exposure`) as a Lambertian surface.
        ``exact``: source clusters of at most EXACT_PATCHES patches sum their patches'
        sum A_i B_i max(n_i . v, 0) / pi instead (the sweeps; the oracle uses the model)."""
        g = self._geometry(links, nodes)
        cs_, w = g["cs"], g["w"]
        I = np.empty((links.n_links, 3))
        if cs_.any():
            ci = g["src_cluster"]
            P = self.powers(nodes, B)[ci]
            M = self.moments(nodes, B)[ci]  # (m, 3 channels, 3)
            Mn = np.sqrt(np.einsum("mcj,mcj->mc", M, M))
            towards = np.maximum(-np.einsum("mcj,mj->mc", M, w[cs_]), 0.0)  # M . (-w)
            I[cs_] = np.maximum(P - Mn, 0.0) / (4 * np.pi) + towards / np.pi
        if exact and g["exact_src"] is not None:  # small source clusters: patch by patch
            link, patch, coef, which = g["exact_src"]
            for c in range(3):
                I[which, c] = np.bincount(link, weights=coef * B[patch, c], minlength=links.n_links)[which]
        I[~cs_] = (B if Bx is None else Bx)[g["src_element"]] * g["src_factor"][:, None]
        Phi = g["inv_d2"][:, None] * I
        return Phi, w, g["d"], g["cr"], g["r_R"], g["a_R"], g["r_S"]

    def _source_power(self, ends, nodes, B, Bx=None):
        """Power [W] (max over channels) that each end sends out: sum A B over a cluster's
        patches, A Bx of an element (its exposed radiosity, :mod:`hradio.exposure`)."""
        ends = np.asarray(ends)
        c = ends < 0
        P = np.empty(len(ends))
        if c.any():
            P[c] = self.powers(nodes, B)[cluster_index(ends[c])].max(axis=1)
        e = ends[~c]
        P[~c] = nodes.areas[e] * (B if Bx is None else Bx)[e].max(axis=1)
        return P

    def _area(self, ends, nodes):
        """Surface area [m^2] of each end: its patches' for a cluster, its own for an element."""
        ends = np.asarray(ends)
        c = ends < 0
        return np.where(c, self.ct.area[cluster_index(np.minimum(ends, -1))], nodes.areas[np.maximum(ends, 0)])

    def _max_radiosity(self, ends, nodes, B, Bx=None, spread=None):
        """Largest radiosity [W/m^2] (max over channels) on each end: over a cluster's patches,
        each patch's (exposed) radiosity plus the spread of its leaves (``spread``, max - min
        over a node's leaves; 0 when not given), which bounds its brightest leaf."""
        Bx = B if Bx is None else Bx
        top = Bx.max(axis=1) + (0.0 if spread is None else spread.max(axis=1))
        ends = np.asarray(ends)
        c = ends < 0
        out = np.empty(len(ends))
        if c.any():
            ct = self.ct
            out[c] = reduce_ranges(np.maximum, top[: self.n_patches][ct.order], ct.start, ct.stop, ct.level,
                                   cluster_index(ends[c]))
        out[~c] = top[ends[~c]]
        return out

    def _aproj(self, links, w, cr, nodes):
        a = np.empty(links.n_links)
        a[cr] = self.ct.projected_area(cluster_index(links.receiver[cr]), w[cr])
        e = links.receiver[~cr]
        a[~cr] = nodes.areas[e] * np.maximum(np.einsum("ij,ij->i", nodes.normals[e], w[~cr]), 0.0)
        return a

    #: Second-order clamped-cosine expansion: max(n . w, 0) ~ 3/32 + (n . w) / 2 + 15/32 (n . w)^2
    #: (1/4 + x/2 + 5/16 P2(x)), as coefficients of 1, n_a and n_a n_b (xx yy zz xy xz yz).
    _PAIRS = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))

    def _receiver_basis(self, links, nodes):
        """(m, 10) kappa-weighted coefficients of the expansion per cluster-receiver link, and
        (p, 10) the basis 1, n, n n at every patch normal (cached with the geometry)."""
        g = self._geometry(links, nodes)
        if "basis" in g:
            return g["rcv_cluster"], g["basis"], g["patch_basis"]
        cr, w = g["sh2"], g["w"]
        kappa = self._kappa(links, nodes)[cr]
        wc = w[cr]
        cols = [np.full(len(wc), 3 / 32)] + [wc[:, a] / 2.0 for a in range(3)]
        cols += [(15 / 32 if a == b else 2 * 15 / 32) * wc[:, a] * wc[:, b] for a, b in self._PAIRS]
        basis = kappa[:, None] * np.stack(cols, axis=1)
        n_p = nodes.normals[: self.n_patches]
        patch_basis = np.concatenate([np.ones((len(n_p), 1)), n_p,
                                      np.stack([n_p[:, a] * n_p[:, b] for a, b in self._PAIRS], axis=1)], axis=1)
        ci = cluster_index(links.receiver[cr])
        order = np.argsort(ci, kind="stable")
        first = np.flatnonzero(np.r_[True, ci[order][1:] != ci[order][:-1]]) if len(ci) else np.zeros(0, np.int64)
        g["rcv_cluster"] = (order, first, ci[order][first])
        g["basis"], g["patch_basis"] = basis[order], patch_basis
        return g["rcv_cluster"], g["basis"], patch_basis

    def gather(self, nodes, B, n_nodes, *, Bx=None, exposure=None):
        """Irradiance H (n_nodes, 3) that the cluster links deliver to element nodes (``B`` the
        area-mean and ``Bx`` the exposed radiosity of every node, see :meth:`_transfer`). A cluster
        receiver hands each of its patches the irradiance of an exposed surface of its
        orientation, times the patch's ``exposure`` (its area mean; default 1)."""
        H = np.zeros((n_nodes, 3))
        L = self.links
        if L.n_links == 0:
            return H
        Phi, w, d, cr, r_R, a_R, _ = self._transfer(L, nodes, B, Bx, exact=True)
        g = self._geometry(L, nodes)
        e, cosr = g["rcv_element"], g["cos_r"]
        for c in range(3):
            H[:, c] += np.bincount(e, weights=Phi[~cr, c] * cosr, minlength=n_nodes)
        if g["exact_rcv"] is not None:  # small receiver clusters: each patch its own cosine
            link, patch, scale, _ = g["exact_rcv"]
            scale = scale * (1.0 if exposure is None else exposure[patch])
            for c in range(3):
                H[:, c] += np.bincount(patch, weights=scale * Phi[link, c], minlength=n_nodes)
        cr = g["sh2"]  # the other cluster receivers go through the second-order expansion
        if cr.any():
            (order, first, owner), basis, patch_basis = self._receiver_basis(L, nodes)
            m = self.ct.n_clusters
            # irradiance at normal n from flux f along w: f max(n . w, 0) in the second-order
            # expansion; summed over a cluster's links (sorted by cluster): coefficients of 1, n, n n
            coef = np.zeros((m, 3, basis.shape[1]))
            flux = Phi[cr][order]
            for c in range(3):  # colour channels
                coef[owner, c] = np.add.reduceat(flux[:, c, None] * basis, first, axis=0)
            for lev in range(1, int(self.ct.level.max()) + 1):  # push down the cluster levels
                idx = np.nonzero(self.ct.level == lev)[0]
                coef[idx] += coef[self.ct.parent[idx]]
            Hp = np.maximum(np.einsum("pcq,pq->pc", coef[self.patch_cluster], patch_basis), 0.0)
            if exposure is not None:
                Hp *= exposure[: self.n_patches, None]
            H[: self.n_patches] += Hp
        return H

    # ---------------------------------------------------------------- refinement
    @property
    def n_hidden(self) -> int:
        """Links waiting outside the sweeps: hidden (all rays blocked) and negligible ones."""
        return sum(part.n_links for part in self._hidden) + self.n_negligible

    def hidden_links(self) -> ClusterLinks:
        parts = self._hidden + self._negligible
        return ClusterLinks.concatenate(parts) if parts else ClusterLinks.empty()

    def wake_hidden(self) -> None:
        """Hand the hidden (and negligible) links to the next :meth:`refine` pass, for the oracle
        to test with a new radiosity."""
        self._wake = True

    @property
    def n_negligible(self) -> int:
        return sum(part.n_links for part in self._negligible)

    def refine(self, nodes, B, reflectance_max, *, eps, total_power, max_new: int | None = None, Bx=None,
               spread=None, min_area=None):
        """One pass: open the cluster links that must or should be opened. Returns the new
        element <- element pairs (receiver, source) for the element-link evaluator, and whether
        anything changed."""
        if self._wake:
            self._wake = False
            if self._hidden or self._negligible:
                self.links = ClusterLinks.concatenate([self.links, *self._hidden, *self._negligible])
                self._hidden, self._negligible = [], []
        L = self.links
        self.last_opened = 0
        if L.n_links == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), False
        # the flux each link would carry if fully visible: its error counts even when the rays
        # found it hidden (H = 0)
        Phi_open, w, d, cr, r_R, a_R, r_S = self._transfer(
            ClusterLinks(L.receiver, L.source, np.ones(L.n_links)), nodes, B, Bx)
        self_link = L.receiver == L.source
        admissible = (d > ADMISSIBILITY * (r_R + r_S)) & ~self_link
        rho = np.where(cr, 1.0, reflectance_max[np.maximum(L.receiver, 0)])
        partial = (L.visibility > 0) & (L.visibility < 1)
        u = np.where(partial, 1.0, 1.0 / (self.n_rays + 2.0))
        aproj = self._aproj(L, w, cr, nodes)
        err = rho * Phi_open.max(axis=1) * aproj * ((r_R + r_S) / d + u)
        # a non-admissible link between small ends whose receiver cannot take more than a
        # negligible power from its source (rho_R min(P_S, A_R Bmax_S) bounds it) is left
        # unopened and carries nothing: it waits with the hidden links and is tested again with
        # the next radiosity (NEGLIGIBLE_SHARE = 0 turns it off)
        negligible = ~admissible & (NEGLIGIBLE_SHARE > 0)
        if negligible.any():
            A_R = self._area(L.receiver, nodes)
            if min_area is not None:  # both ends within a few of the finest elements
                small = NEGLIGIBLE_AREA * min_area
                negligible &= (A_R <= small) & (self._area(L.source, nodes) <= small)
        if negligible.any():
            bound = rho * np.minimum(self._source_power(L.source, nodes, B, Bx),
                                     A_R * self._max_radiosity(L.source, nodes, B, Bx, spread))
            negligible &= bound < NEGLIGIBLE_SHARE * eps * total_power
        open_ = (~admissible & ~negligible) | (admissible & (err > eps * total_power))
        if max_new is not None:  # the link budget: open only the worst links it still allows
            counts = self.ct.child_ptr[1:] - self.ct.child_ptr[:-1]
            end = np.where(L.receiver < 0, L.receiver, L.source)
            fan = counts[cluster_index(np.minimum(end, -1))].astype(np.float64)
            fan = np.where(self_link, fan**2, fan)
            priority = np.where(open_, np.where(admissible, err, np.inf), -1.0)
            order = np.argsort(-priority, kind="stable")
            allowed = order[np.cumsum(fan[order]) <= max(max_new, 0)]
            keep_open = np.zeros_like(open_)
            keep_open[allowed] = True
            self.budget_limited = bool((open_ & ~keep_open).any())
            open_ &= keep_open
        left = ~open_ & negligible  # kept, and carrying nothing: they wait like hidden links
        dormant = ~open_ & (L.visibility == 0) & ~negligible
        if left.any():
            self._negligible.append(L.select(left))
        if dormant.any():
            self._hidden.append(L.select(dormant))
        dormant |= left
        if not open_.any():
            if dormant.any():
                self.links = L.select(~dormant)
            return np.zeros(0, np.int64), np.zeros(0, np.int64), False
        self.last_opened = int(open_.sum())
        sel = L.select(open_)
        keep = L.select(~open_ & ~dormant)
        s_self = sel.receiver == sel.source
        # which end: the cluster end with the larger radius (element ends are never opened here)
        rR, rS = r_R[open_], r_S[open_]
        rc, sc = sel.receiver < 0, sel.source < 0
        open_rcv = rc & (~sc | (rR >= rS)) & ~s_self
        open_src = ~open_rcv & sc & ~s_self
        parts_r, parts_s = [], []
        # self-links: every ordered pair of children (a child patch with itself is planar: skipped)
        if s_self.any():
            ci = cluster_index(sel.receiver[s_self])
            own, kid = self.ct.children(ci)
            counts = np.bincount(own, minlength=len(ci))
            # all pairs within each owner group
            start = np.cumsum(counts) - counts
            pair_counts = counts**2
            grp = np.repeat(np.arange(len(ci)), pair_counts)
            local = segment_arange(pair_counts)
            a = kid[start[grp] + local // counts[grp]]
            b = kid[start[grp] + local % counts[grp]]
            ok = (a != b) | (a < 0)
            parts_r.append(a[ok])
            parts_s.append(b[ok])
        if open_rcv.any():
            own, kid = self.ct.children(cluster_index(sel.receiver[open_rcv]))
            parts_r.append(kid)
            parts_s.append(sel.source[open_rcv][own])
        if open_src.any():
            own, kid = self.ct.children(cluster_index(sel.source[open_src]))
            parts_r.append(sel.receiver[open_src][own])
            parts_s.append(kid)
        new_r = np.concatenate(parts_r) if parts_r else np.zeros(0, np.int64)
        new_s = np.concatenate(parts_s) if parts_s else np.zeros(0, np.int64)
        both_el = (new_r >= 0) & (new_s >= 0)
        fresh = self.evaluate(new_r[~both_el], new_s[~both_el], nodes)
        self.links = ClusterLinks(np.concatenate([keep.receiver, fresh.receiver]),
                                  np.concatenate([keep.source, fresh.source]),
                                  np.concatenate([keep.visibility, fresh.visibility]))
        return new_r[both_el], new_s[both_el], True
