"""The far-field transfer over cluster links: flux from a cluster source, irradiance in a
cluster receiver.

Transfer over a cluster link R <- S (centres c_R, c_S, distance d, unit direction w from R to S;
Smits, Arvo & Greenberg 1994; Sillion 1995):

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
  points on patches drawn in proportion to their exposed area A e (:mod:`hradio.exposure`),
  times the link's kernel factor (1 for an admissible link; for a near one, which the link
  budget left unopened, its pairs' mean kernel over the one at the centres,
  :meth:`hradio.clusters.links.ClusterSampling.evaluate`); a *uniform* link (a near one the far
  field carries nothing over: a self-link, coinciding centres) gives every exposed part of its
  receiver H_RS kbar P_S / pi instead, kbar its pairs' mean kernel;
- an element receiver gets irradiance Phi max(n_R . w, 0); a cluster receiver passes it down to
  the patches below it as kappa Phi g(n_i . w), g the clamped cosine max(x, 0) expanded to second
  order in Legendre polynomials, g(x) = 1/4 + x/2 + 5/16 P2(x) (the irradiance kernel of
  Ramamoorthi & Hanrahan 2001; its mean over orientations is exact, its error at most 0.094
  of the flux, at grazing angles), accumulated over links as c0 + c1 . n + n^T C2 n per cluster,
  with kappa = min(1, pi r_R^2 / A_proj,R(w)); a receiver cluster of at most EXACT_PATCHES
  patches gives each patch its own kappa Phi max(n_i . w, 0) instead, with kappa from its true
  projected area sum A_i max(n_i . w, 0) (and, with ``RECEIVER_VISIBILITY``, a partly visible
  link's share of each element-tree leaf below them weighted by that leaf's own visibility of the
  source, :mod:`hradio.clusters.receiver_visibility`). A patch's share is scaled by its exposure e.

**Bound** (Smits et al. 1994 bound cluster transfers by their bounding volumes): the power a
cluster receiver takes from one link is at most Phi pi r_R^2, the flux through the cross-section
of its bounding sphere (kappa enforces it), and a source sends P_S over the sphere of directions,
so the links of one source deliver about P_S in all. The far-field model is not a pointwise
bound, and its error falls as eps opens the links: measured in closed generated rooms (all light
absorbed, exact absorbed/emitted = 1), 0.94 at eps 1e-3 and 0.98 at 1e-4 (1009 triangles), 0.90
at 1e-2 and 0.97 at 1e-3 (15997 triangles); without clustering 1.000. The earlier isotropic
source with a first-order receiver fit was a strict bound but lost 25% of the light (0.75 at eps
1e-3, 1009 triangles). On top of it the solver applies *closure* per leaf
(:func:`hradio.hierarchy.closure.set_closure`): a leaf's cluster irradiance is scaled
so that, in a uniform environment, it gathers no more than all the light around it, and exactly
that where it is enclosed (measured, generated rooms against Mitsuba path-traced images at eps
1e-3: CIEDE2000 2.11 instead of 2.97 with 1009 triangles, 2.64 instead of 2.59 with 15997, relMSE
0.017 / 0.023 and 0.022 / 0.024; absorbed/emitted 0.974 and 0.930, since closure fixes each
receiver's sum of form factors, not each source's). So the solver also scales each leaf's
radiosity as these links send it (:func:`hradio.hierarchy.closure.close`, with the transposed
transfer :meth:`ClusterTransfer.outgoing`): each source's outgoing sum then matches its
gathering sum, by reciprocity, and closed rooms keep their energy (benchmarks/RESULTS.md,
"energy").

A link the refinement could not open because the link budget ran out is evaluated with the
distance floored at r_R + r_S (a self-link at 2 r), which keeps it finite and bounded.
"""

from __future__ import annotations

import numpy as np

from ..formfactor.pointpolygon import irradiance_vector
from ..segments import run_starts, segment_arange
from .links import ClusterLinks, cluster_index

#: Cluster ends with at most this many patches are evaluated patch by patch in the sweeps
#: (exact cosines at both ends; larger ones use the flat + isotropic source and the
#: second-order receiver), within EXACT_ENTRIES (link, patch) entries per end in all, smallest
#: first (8M: about 270 MB each for sources and receivers).
EXACT_PATCHES = 64
EXACT_ENTRIES = 1 << 23
#: An admissible link from an element carries the element's exact unoccluded field at the
#: receiver's centre, Lambert's irradiance vector Phi of the triangle (irradiance B n . Phi,
#: :func:`hradio.formfactor.pointpolygon.irradiance_vector`), instead of the point source at its
#: centre (B A cos_s / (pi d^2) along w): the same far away, but at the 1.5-3 (r_R + r_S) where
#: a large element's links are admissible the point source overestimates (a disc of radius a on
#: its axis at distance d: (d^2 + a^2) / d^2, 1.44 at d = 1.5 a). The bathroom's light panel
#: (two triangles of bounding radius 1.4 m) delivered 1.415 of the Monte Carlo transfer of its
#: live cluster links that way (benchmarks/RESULTS.md, "Lead ... ninth session").
ELEMENT_SOURCE_FIELD = True


class ClusterTransfer:
    """Power, geometry and transfer of the cluster links (part of
    :class:`hradio.clusters.Clustering`: needs ``ct``, ``n_patches``, ``links``,
    ``patch_cluster`` and :meth:`~hradio.clusters.links.ClusterSampling._ends`)."""

    def _cluster_sums(self, values):
        """Sums of per-patch ``values`` (n_patches, ...) over every cluster's patch range: running
        sums in cluster order, differenced at the ranges' ends (one series per trailing entry,
        each series contiguous: the same sums as over the rows, faster)."""
        series = np.ascontiguousarray(values.reshape(len(values), -1).T).take(self.ct.order, axis=1)
        cs = np.zeros((len(series), series.shape[1] + 1))
        np.cumsum(series, axis=1, out=cs[:, 1:])
        sums = cs[:, self.ct.stop] - cs[:, self.ct.start]
        return np.ascontiguousarray(sums.T).reshape((len(self.ct.stop),) + values.shape[1:])

    def powers(self, nodes, B):
        """Exitant power [W] (n_clusters, 3) of every cluster: sum over its patches of A B."""
        return self._cluster_sums(B[: self.n_patches] * nodes.areas[: self.n_patches, None])

    def moments(self, nodes, B):
        """(n_clusters, 3 channels, 3) sum over a cluster's patches of A B n."""
        a = nodes.areas[: self.n_patches, None, None]
        return self._cluster_sums(a * B[: self.n_patches, :, None] * nodes.normals[: self.n_patches, None, :])

    def _geometry(self, links: ClusterLinks, nodes, *, store=True) -> dict:
        """Everything about links that does not depend on the radiosity (cached for the current
        ``self.links``, which the sweeps reuse until the next refinement pass; ``store=False``:
        use the cache but neither fill it nor make the sweeps' exact entries)."""
        cached = getattr(self, "_geo", None)
        if links is self.links and cached is not None and cached["links"] is links:
            return cached
        store = store and links is self.links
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
        src_factor = nodes.areas[es] * cos_s / np.pi
        if ELEMENT_SOURCE_FIELD:  # admissible links from elements: the triangle's own field
            from .refinement import ADMISSIBILITY

            field = dist[~cs_] > ADMISSIBILITY * (r_R[~cs_] + r_S[~cs_])
            rows = np.nonzero(~cs_)[0][field]
            phi = irradiance_vector(c_R[rows], nodes.vertices[es[field]])
            size = np.linalg.norm(phi, axis=1)
            w[rows] = np.where(size[:, None] > 0, phi / np.where(size > 0, size, 1.0)[:, None], w[rows])
            src_factor[field] = size * d[rows] ** 2  # so that I / d^2 is |Phi| B
        er = links.receiver[~cr]
        cos_r = np.maximum(np.einsum("ij,ij->i", nodes.normals[er], w[~cr]), 0.0)
        geo = {"links": links, "cr": cr, "cs": cs_, "r_R": r_R, "a_R": a_R, "r_S": r_S, "w": w, "d": d,
               "src_cluster": cluster_index(links.source[cs_]), "src_element": es,
               "src_factor": src_factor, "rcv_element": er, "cos_r": cos_r,
               "inv_d2": np.where(links.uniform, 0.0, links.visibility * links.kernel / (d * d)),
               "uniform": np.nonzero(links.uniform)[0],
               "uniform_flux": (links.visibility * links.kernel / np.pi)[links.uniform]}
        geo["exact_src"] = geo["exact_rcv"] = None
        if store:
            src = self._exact_entries(links.source, -w, nodes)
            if src is not None:  # Lambertian intensity factor A_p cos_p / pi per source patch
                link, patch, cos, which = src
                geo["exact_src"] = (link, patch, cos * nodes.areas[patch] / np.pi, which)
            rcv = self._exact_entries(links.receiver, w, nodes)
            if rcv is not None:  # kappa cos_p per receiver patch, kappa from the true A_proj
                link, patch, cos, which = rcv
                aproj = np.bincount(link, weights=cos * nodes.areas[patch], minlength=links.n_links)
                kappa = np.minimum(1.0, np.pi * r_R**2 / np.maximum(aproj, 1e-300))
                geo["exact_rcv"] = self.leaf_shares(links, (link, patch, cos * kappa[link], which), nodes)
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
        return link.astype(np.int32), patch.astype(np.int32), cos, which  # int32: half the bytes

    def _transfer(self, links: ClusterLinks, nodes, B, Bx=None, exact=False, unit_visibility=False):
        """Flux density Phi (n, 3), direction w (n, 3), receiver flags and geometry. A cluster
        source radiates I(v) = (P - |M|) / (4 pi) + max(M . v, 0) / pi towards v (from its power
        P, from the area-mean ``B``, and moment M = sum A B n), an element source its exposed
        radiosity ``Bx`` (default ``B``; see :mod:`hradio.exposure`) as a Lambertian surface.
        ``exact``: source clusters of at most EXACT_PATCHES patches sum their patches'
        sum A_i B_i max(n_i . v, 0) / pi instead (the sweeps; the oracle uses the model).
        ``unit_visibility``: the flux as if every link were fully visible (H = 1; the oracle),
        from the same cached geometry."""
        g = self._geometry(links, nodes, store=not unit_visibility)
        cs_, w = g["cs"], g["w"]
        I = np.empty((links.n_links, 3))
        if cs_.any():
            ci = g["src_cluster"]
            M = self.moments(nodes, B)  # (clusters, 3 channels, 3)
            # the isotropic part per cluster, then per link (the same values, fewer of them)
            iso = np.maximum(self.powers(nodes, B) - np.sqrt(np.einsum("mcj,mcj->mc", M, M)), 0.0) / (4 * np.pi)
            # (take along axis 0: the rows of X[ci], without fancy indexing's cost per row)
            towards = np.maximum(-np.einsum("mcj,mj->mc", M.take(ci, axis=0), w[cs_]), 0.0)  # M . (-w)
            I[cs_] = iso.take(ci, axis=0) + towards / np.pi
        if exact and g["exact_src"] is not None:  # small source clusters: patch by patch
            link, patch, coef, which = g["exact_src"]
            for c in range(3):  # channel by channel: 1-d takes, not (n, 3) row copies
                I[which, c] = np.bincount(link, weights=coef * B[:, c].take(patch), minlength=links.n_links)[which]
        I[~cs_] = (B if Bx is None else Bx).take(g["src_element"], axis=0) * g["src_factor"][:, None]
        Phi = (1.0 / (g["d"] * g["d"]) if unit_visibility else g["inv_d2"])[:, None] * I
        return Phi, w, g["d"], g["cr"], g["r_R"], g["a_R"], g["r_S"]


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
        first = run_starts(ci[order])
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
        if "rcv_element_links" not in g:
            g["rcv_element_links"] = np.flatnonzero(~cr)
        for c in range(3):  # channel by channel: 1-d takes, not (n, 3) row copies
            H[:, c] += np.bincount(e, weights=Phi[:, c].take(g["rcv_element_links"]) * cosr, minlength=n_nodes)
        if g["exact_rcv"] is not None:  # small receiver clusters: each patch its own cosine
            link, patch, scale, _ = g["exact_rcv"]
            if g.get("exact_rcv_exposure", (False,))[0] is not exposure:  # the sweeps pass the same array
                g["exact_rcv_exposure"] = (exposure, scale * (1.0 if exposure is None else exposure[patch]))
            scale = g["exact_rcv_exposure"][1]
            for c in range(3):
                H[:, c] += np.bincount(patch, weights=scale * Phi[:, c].take(link), minlength=n_nodes)
        cr = g["sh2"]  # the other cluster receivers go through the second-order expansion
        if cr.any():
            (order, first, owner), basis, patch_basis = self._receiver_basis(L, nodes)
            m = self.ct.n_clusters
            # irradiance at normal n from flux f along w: f max(n . w, 0) in the second-order
            # expansion; summed over a cluster's links (sorted by cluster): coefficients of 1, n, n n
            coef = np.zeros((m, 3, basis.shape[1]))
            flux = Phi[cr].take(order, axis=0)
            for c in range(3):  # colour channels
                coef[owner, c] = np.add.reduceat(flux[:, c, None] * basis, first, axis=0)
            coef = self.ct.push_down(coef)  # down the cluster levels
            Hp = np.maximum(np.einsum("pcq,pq->pc", coef.take(self.patch_cluster, axis=0), patch_basis), 0.0)
            if exposure is not None:
                Hp *= exposure[: self.n_patches, None]
            H[: self.n_patches] += Hp
        if g["uniform"].size:
            self._uniform_gather(L, g, nodes, B, Bx, H, exposure)
        return H

    def _link_source_power(self, links, idx, nodes, B, Bx, exposure):
        """(m, 3) power [W] the sources of links ``idx`` send: a cluster's sum A B, an element's
        exposed A e Bx."""
        src = links.source[idx]
        P = np.empty((len(idx), 3))
        c = src < 0
        P[c] = self.powers(nodes, B)[cluster_index(src[c])]
        es = src[~c]
        e = 1.0 if exposure is None else exposure[es, None]
        P[~c] = nodes.areas[es, None] * e * (B if Bx is None else Bx)[es]
        return P

    def _uniform_gather(self, L, g, nodes, B, Bx, H, exposure):
        """Add to H the uniform links' irradiance (:meth:`ClusterSampling.evaluate`): the
        irradiance H_RS kbar P_S / pi [W/m^2] on every exposed part of the receiver, kbar the
        pairs' mean kernel (points by area at the receiver, by power at the source), P_S the
        source's power: the mean over the receiver of the irradiance from the source."""
        idx = g["uniform"]
        flux = g["uniform_flux"][:, None] * self._link_source_power(L, idx, nodes, B, Bx, exposure)
        rcv = L.receiver[idx]
        c = rcv < 0
        for ch in range(3):
            H[:, ch] += np.bincount(rcv[~c], weights=flux[~c, ch], minlength=len(H))
        if c.any():
            per = np.zeros((self.ct.n_clusters, 3))
            np.add.at(per, cluster_index(rcv[c]), flux[c])
            e = np.ones(self.n_patches) if exposure is None else exposure[: self.n_patches]
            H[: self.n_patches] += self.ct.push_down(per)[self.patch_cluster] * e[:, None]

    def outgoing(self, nodes, B, Bx, U, *, exposure=None):
        """The transpose of :meth:`gather` at the state (B, Bx), per unit of power sent: ``U``
        (n_nodes,) what a unit of irradiance delivered to each node is worth (e.g. A cc pushed up
        the element trees, :func:`hradio.hierarchy.pushpull.push_transpose`). Returns f
        (n_nodes,): what a unit of power sent by the leaves below a source node is worth over
        the cluster links from that node, a patch root also holding the links from the clusters
        above it; a leaf's outgoing sum is the sum of f over itself and its element ancestors.
        A model source cluster's intensity is shared by its patches in proportion to their
        power (I / P_S a watt), a small one's patch by patch (A_p cos_p / pi over A_p), an
        element's over its exposed power A e Bx. The second-order receiver is taken as linear
        (its clamp at 0 left out)."""
        L = self.links
        n = len(U)
        f = np.zeros(n)
        if L.n_links == 0:
            return f
        Phi, _, _, cr, _, _, _ = self._transfer(L, nodes, B, Bx, exact=True)
        g = self._geometry(L, nodes)
        e = np.ones(n) if exposure is None else exposure
        R = np.zeros(L.n_links)  # what a unit of each link's flux density is worth at its receiver
        R[~cr] = U[g["rcv_element"]] * g["cos_r"]
        if g["exact_rcv"] is not None:
            link, patch, scale, _ = g["exact_rcv"]
            R += np.bincount(link, weights=scale * e[patch] * U[patch], minlength=L.n_links)
        if g["sh2"].any():
            (order, _, _), basis, patch_basis = self._receiver_basis(L, nodes)
            Q = self._cluster_sums((U * e)[: self.n_patches, None] * patch_basis)
            idx = np.nonzero(g["sh2"])[0][order]
            R[idx] = np.einsum("lq,lq->l", basis, Q[cluster_index(L.receiver[idx])])
        D = Phi[:, 0] * R  # what each link delivers, weighted
        model = g["cs"].copy()
        if g["exact_src"] is not None:  # small source clusters: patch by patch
            link, patch, coef, which = g["exact_src"]
            model &= ~which
            f += np.bincount(patch, weights=coef * g["inv_d2"][link] * R[link] / nodes.areas[patch], minlength=n)
        ci = cluster_index(L.source[model])
        P = self.powers(nodes, B)[:, 0]
        fc = np.bincount(ci, weights=D[model] / np.where(P[ci] > 0, P[ci], np.inf), minlength=self.ct.n_clusters)
        f[: self.n_patches] += self.ct.push_down(fc)[self.patch_cluster]
        es = g["src_element"]
        Ps = nodes.areas[es] * e[es] * (B if Bx is None else Bx)[es, 0]
        f += np.bincount(es, weights=D[~g["cs"]] / np.where(Ps > 0, Ps, np.inf), minlength=n)
        idx = g["uniform"]
        if idx.size:  # uniform links: per watt sent, kbar H_RS / pi on every exposed receiver part
            rcv = L.receiver[idx]
            c = rcv < 0
            worth = np.empty(idx.size)
            worth[~c] = U[rcv[~c]]
            worth[c] = self._cluster_sums((U * e)[: self.n_patches])[cluster_index(rcv[c])]
            D = g["uniform_flux"] * worth
            src = L.source[idx]
            s_c = src < 0
            fu = np.bincount(cluster_index(src[s_c]), weights=D[s_c], minlength=self.ct.n_clusters)
            f[: self.n_patches] += self.ct.push_down(fu)[self.patch_cluster]
            f += np.bincount(src[~s_c], weights=D[~s_c], minlength=n)
        return f
