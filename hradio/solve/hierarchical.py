"""Hierarchical radiosity with adaptive refinement (the default solver).

Hanrahan, Salzman & Aupperle (1991), "A rapid hierarchical radiosity algorithm": every patch is
the root of an element tree (four-way splits, :mod:`hradio.hierarchy`); light is exchanged over
*links* receiver <- source (:mod:`hradio.links`) placed at the coarsest pair of levels where the
transfer is accurate enough according to a refinement oracle (:mod:`hradio.refine`). The solver
alternates (multigridding, Cohen & Wallace 1993 §7.6):

1. **refine** all links with the current radiosity, level-synchronously: one pass evaluates the
   oracle on every link, splits the chosen ends (whole-array ``ElementTree.split``), and replaces
   each refined link by four links to the children, evaluated in one batch;
2. **solve** by Jacobi sweeps of gather + push-pull (irradiance H [W/m^2], radiosity B):
   gather  H[r] += F_rs S_rs over all links, S_rs the source's exposed radiosity (the
           kernel-weighted mean of its children's where it has them), and where r has children
           each child k gets its share w_k of it (the link's point form factors at the
           children, times their exposures, normalised so the link's power is kept);
   push    H[child] += pw_child H[parent], from the roots down, pw the exposure weight
           (:mod:`hradio.exposure`: buried children get nothing, exposed ones share it);
   leaves  B[leaf] = E[leaf] + rho[leaf] H[leaf];
   pull    B[node] = sum_children A_c B_c / A_node (and the exposed mean), leaves up;

until the links no longer change and the sweeps have converged (stopping test of
:mod:`hradio.solve.state`). Initial links join every pair of patches that face each other, or,
with clustering (:mod:`hradio.solve.clustering`), the root cluster to itself.

   Two things keep the sweeps right and fast: *closure* (``closure=True``,
   :meth:`_Hierarchy.set_closure`) scales each leaf's cluster irradiance so that its sum of form
   factors, measured by a furnace probe whenever the links change, is 1 where the leaf is
   enclosed and never above 1 elsewhere; *Anderson mixing* (:mod:`hradio.solve.acceleration`)
   combines each Jacobi sweep with the last few, so bright enclosures converge in tens of sweeps.

3. **final gather**: the converged links are flattened onto the leaves below their receivers,
   each leaf with its own form factor to the link's source (the link keeps its visibility), and
   the sweeps run again. An element that gathers over links at several levels then keeps
   closure (sum_s F_ls = 1 in an enclosure) instead of inheriting its ancestors' averages; this
   is the final gather pass of hierarchical radiosity practice (Lischinski, Tampieri & Greenberg
   1993 gather the converged links per pixel; here per leaf). Where a link is partly visible,
   each leaf also casts its own shadow rays to the link's source.

With ``max_edge`` the element trees are first split uniformly to the dense solver's mesh (a base
mesh): the leaves then set the resolution and ``eps`` only the links' accuracy, so the links no
longer grow with the leaves (Hanrahan et al.'s minimum area A_eps plays this role).

Python loops run over refinement passes, sweeps and tree levels only.
"""

from __future__ import annotations

import time

import numpy as np

from ..hierarchy import ElementTree
from ..links import Links, evaluate_links
from ..mesh import Elements, make_elements, patches_of
from ..refine import get_oracle
from ..scene import Scene
from .acceleration import Anderson
from .state import SolverState, check_stopping, relative_change

#: Default minimum element area, as a fraction of the total area of all patches.
MIN_AREA_FRACTION = 1e-5
#: Relative tolerance of the near-pair form factor quadrature on links (and the final gather).
#: Looser than the dense solver's 1e-5: a link's quadrature error is part of the oracle's error
#: bound, so a link whose form factor is not accurate enough is refined rather than integrated
#: harder. Measured (December 2026): at 1e-4 the furnace box's worst element improves from 4e-5
#: to 1e-6 (its mean from 1.1e-6 to 8.4e-7, the stopping rule's level, against a limit of
#: 2.5e-5), but the Cornell box's solve takes 0.4 s (20 %) longer.
LINK_NEAR_RTOL = 1e-3
#: The links' (and the final gather's) quadrature: near pairs to LINK_NEAR_RTOL, and the rules
#: used as close to the source as they stay within it. Worst relative error of the rules against
#: the adaptive quadrature (rtol 1e-9) on 20,000 random pairs, by gap (receiver's bounding
#: sphere to the source triangle, in receiver diameters; December 2026): 7-point rule 1.3e-4 at
#: >= 1, 4.1e-4 at >= 0.75, 2.7e-3 at >= 0.5; 28-point rule 7.2e-5 at >= 0.5, 2.5e-4 at
#: >= 0.35, 1.2e-3 at >= 0.25. The dense solver keeps the kernel's 3 and 1 (1e-6 and below).
LINK_QUADRATURE = {"near_rtol": LINK_NEAR_RTOL, "far_ratio": 0.75, "mid_ratio": 0.35}
#: Scenes with more patches than this are clustered by default.
CLUSTER_MIN_PATCHES = 512
#: Stopping tolerance of the sweeps between refinement rounds (``rtol`` is met by the last round,
#: or with a final gather by the sweeps after it).
INTERMEDIATE_RTOL = 1e-3
#: Multigridding ends when a refinement round refines fewer than this share of the links: the
#: radiosity then hardly moves any more, and further rounds only nudge a few links that sit at
#: the threshold (each round costs a gather plan, a closure probe and sweeps over *all* links).
#: Measured on the Cornell box at eps 1e-6 (December 2026): the rounds after the first
#: 1.036M links refined 3,300, 449, 188, 84, ... links (0.3 %, 0.04 %, ...), 11 rounds and
#: 45 % of the solve's time for the last 0.4 % of its links. 0 gives the strict rule.
SETTLED_SHARE = 1e-3
#: Closure (``set_closure``): a leaf's element links may gather at most MAX_GAIN / rho of a
#: uniform environment, so that no leaf amplifies light by itself (rho G < 1).
MAX_GAIN = 0.999
#: Closure: a leaf's cluster irradiance is raised at most this many times.
MAX_RAISE = 2.0
#: Default refinement threshold: a link is refined when it may misplace more than this fraction
#: of the scene's total emitted power. 1.7e-5: the Cornell box's image at the command line's
#: defaults is then no worse than the dense solver's (CIEDE2000 0.948 against 0.952, 3.2-4.0 s
#: against 4.0-4.2 s at the command line on this project's 2-core machine, December 2026; 2e-5
#: gave 0.980).
DEFAULT_EPS = 1.7e-5


def _concat_elements(a: Elements, b: Elements) -> Elements:
    import dataclasses

    return Elements(*(np.concatenate([getattr(a, f.name), getattr(b, f.name)]) for f in dataclasses.fields(Elements)))


class _Hierarchy:
    """Tree + per-node geometry + radiosity, grown by refinement.

    ``B`` is each node's area-mean radiosity; ``Bx`` its *exposed* radiosity, the mean over the
    part outside solids (:mod:`hradio.exposure`), which is what links transport from a source;
    ``exposure`` the node's exposed area fraction and ``push_weight`` the share w_c of its
    parent's gathered irradiance that a node receives (1 for roots and where exposure is off).
    """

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
        #: (2, n_nodes) scale of each leaf's element and cluster irradiance (set_closure; None:
        #: none yet, or the tree has grown since)
        self.closure = None
        #: shadow rays of the final gather's partly visible pairs (final_gather)
        self.n_final_rays = 0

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

    def _slots(self, nodes, weights):
        """Per-link child columns (vertex order of the node's corners) -> tree slot order: a
        back-side node's corners 1 and 2 are swapped (:func:`hradio.mesh.make_elements`)."""
        w = weights.astype(np.float64)
        back = self.nodes.side[nodes] == 1
        w[back] = w[back][:, [0, 2, 1, 3]]
        return w

    def final_gather(self, links: Links, *, max_pairs: int, visibility=None, n_rays: int = 0,
                     stream_offset: int = 0) -> int:
        """Flatten links onto the leaves below their receivers (the final gather); returns the
        number of (leaf, link) pairs made.

        A link r <- s at an inner receiver r gives each leaf l below r the irradiance
        F_ls H_rs e_l k_rs S_rs, with F_ls the leaf's own unoccluded form factor to s (the
        link kernel's quadrature), H_rs the link's visibility, e the exposures and
        k_rs = sum_l A_l F_ls / sum_l A_l F_ls e_l (the link's power stays on the exposed leaves,
        k = 1 where nothing is buried): the leaf
        gathers with its own geometry instead of an inherited share, so leaf closure
        sum_s F_ls = 1 holds in an enclosure whatever the mix of link levels. Links whose
        receiver has the fewest leaves are flattened first, up to ``max_pairs`` pairs; the others
        keep the child-weighted push. Sweeps use it from now on (see :meth:`_gather_plan`).

        With ``visibility`` (and ``n_rays`` > 0), a pair whose link is partly visible
        (0 < H_rs < 1: a shadow boundary crosses the link) gets its own visible fraction H_ls from
        ``n_rays`` shadow rays between the leaf and s, and the irradiance F_ls H_ls: the shadow
        is then as sharp as the leaves, not as the link (on a fully exposed leaf, where the link's
        k and e_l are 1; a partly buried leaf keeps the link's H, k and e_l).
        """
        from ..formfactor import node_form_factors_with_error
        from ..segments import segment_arange

        t = self.tree
        n = t.n_nodes
        leaf = t.first_child < 0
        levels = self._levels()
        count = leaf.astype(np.int64)  # leaves below each node
        for idx in levels[:0:-1]:  # bottom-up over levels
            count += np.bincount(t.parent[idx], weights=count[idx], minlength=n).astype(np.int64)
        r = links.receiver
        inner = np.nonzero(~leaf[r])[0]
        order = inner[np.argsort(count[r[inner]], kind="stable")]
        allowed = order[np.cumsum(count[r[order]]) <= max_pairs]
        flat = np.zeros(links.n_links, dtype=bool)
        flat[allowed] = True
        self._final = None
        if not flat.any():
            return 0
        fl = np.nonzero(flat)[0]
        by_rcv = fl[np.argsort(r[fl], kind="stable")]  # the flattened links, grouped by receiver
        per = np.bincount(r[fl], minlength=n)
        first = np.cumsum(per) - per
        # The pairs leaf-major (every leaf's pairs contiguous, its root's links first): the
        # sweeps then sum each leaf's pairs as one segment. above[v] = pairs on v's strict
        # ancestors, top-down; a leaf's pairs of ancestor a start at offset[leaf] + above[a].
        above = np.zeros(n, dtype=np.int64)
        for idx in levels[1:]:
            par = t.parent[idx]
            above[idx] = above[par] + per[par]
        leaves = np.nonzero(leaf)[0]
        n_pairs = above[leaves]
        offset = np.cumsum(n_pairs) - n_pairs
        pk = np.empty(int(n_pairs.sum()), dtype=np.int64)
        node = t.parent[leaves]
        while True:  # walk up: one ancestor level per step
            up = np.nonzero(node >= 0)[0]
            if not up.size:
                break
            a = node[up]
            k = per[a]
            within = segment_arange(k)
            pk[np.repeat(offset[up] + above[a], k) + within] = by_rcv[np.repeat(first[a], k) + within]
            node[up] = t.parent[a]
        pl = np.repeat(leaves, n_pairs)
        F = np.empty(len(pl))
        step = 1 << 20
        for b in range(0, len(pl), step):  # batches of pairs, each one set of kernel launches
            e = min(len(pl), b + step)
            F[b:e] = node_form_factors_with_error(self.nodes.vertices, pl[b:e], links.source[pk[b:e]],
                                                  **LINK_QUADRATURE)[0]
        # exposure: the link's visibility already counts rays from buried points as blocked, so
        # its power goes to the exposed leaves, F_ls e_l k with k per link keeping the leaves'
        # own total sum A_l F_ls: k = T / (T - D), T = sum A_l F_ls over the link's pairs and
        # D = sum A_l F_ls (1 - e_l) over those on partly buried leaves (k = 1 where D = 0)
        el_leaf = self.exposure[leaves]
        buried = np.nonzero(el_leaf < 1.0)[0]
        bp = np.repeat(offset[buried], n_pairs[buried]) + segment_arange(n_pairs[buried])  # their pairs
        el_b = np.repeat(el_leaf[buried], n_pairs[buried])
        AF_b = np.repeat(self.nodes.areas[leaves[buried]], n_pairs[buried]) * F[bp]
        D = np.bincount(pk[bp], weights=AF_b * (1.0 - el_b), minlength=links.n_links)
        short = D > 0
        sp = np.nonzero(short[pk])[0]  # the pairs of links that lose some of their power
        T = np.bincount(pk[sp], weights=self.nodes.areas[pl[sp]] * F[sp], minlength=links.n_links)
        exposed = T - D
        k = np.ones(links.n_links)
        k[short] = np.where(exposed[short] > 0, T[short] / np.where(exposed[short] > 0, exposed[short], 1.0), 0.0)
        # the sweep multiplies by F_l S_l = F0_l H_l S_l
        weight = F * (k / np.where(links.unoccluded > 0, links.unoccluded, 1.0))[pk]
        weight[bp] *= el_b
        self.n_final_rays = 0
        if visibility is not None and n_rays > 0:
            Hl = links.visibility
            # not on a partly buried leaf: its few rays would misjudge the buried share that its
            # exposure (from EXPOSURE_SAMPLES rays) divides out of Bx (measured: a sliver 1/64
            # exposed showed 1.58 instead of 2 in a furnace); it keeps the link's H and k
            open_leaf = np.zeros(n, dtype=bool)
            open_leaf[leaves] = el_leaf >= 1.0
            partial = np.nonzero(((Hl > 0) & (Hl < 1))[pk] & (F > 0) & open_leaf[pl])[0]
            for b in range(0, partial.size, step):  # batches of pairs: their corners are 144 B each
                idx = partial[b:b + step]
                Hp = visibility.node_pair_fraction(self.nodes.vertices, pl[idx], links.source[pk[idx]],
                                                   n_rays=n_rays, stream_offset=stream_offset + b)
                weight[idx] = F[idx] * Hp / links.form_factor[pk[idx]]
            self.n_final_rays = int(partial.size) * n_rays
        some = n_pairs > 0
        self._final = {"key": (id(links), links.n_links, n), "flat": flat, "leaves": leaves[some],
                       "starts": offset[some], "link": pk, "weight": weight}
        self._plan_key = None
        return int(len(pl))

    def _gather_plan(self, links: Links):
        """How the sweep gathers: c_l = F_l S_l, then (target node, link, weight) entries, and
        the final gather's (leaf, link, weight) pairs, stored leaf-major and summed per leaf
        (``final``; None before the final gather).

        S_l, the radiosity link l transports: the exposed radiosity Bx of its source s, or where
        s has children, sum_k a_lk Bx[s_k] with a_lk proportional to the link's source weights
        times the children's exposures (:class:`~hradio.links.Links`); given as (links, their
        source) and (links, their sources' four children, a) arrays.
        Receivers: every link adds c_l to its receiver r. Where r has children, child k also gets
        (w_lk - pw_k) c_l, w_lk = 4 cw_lk e_k / sum_j cw_lj e_j from the link's child weights
        cw and the children's exposures e, pw_k the child's push weight: with the push that
        follows, child k receives w_lk c_l from this link, and sum_k A_k w_lk = A_r keeps the
        link's power. Cached until the links or the tree change."""
        key = (id(links), links.n_links, self.tree.n_nodes)
        if getattr(self, "_plan_key", None) == key:
            return self._plan
        fc_all = self.tree.first_child
        n_l = links.n_links
        # sources
        s = links.source
        fs = fc_all[s]
        inner_s = np.nonzero(fs >= 0)[0]
        skids = fs[inner_s, None] + np.arange(4)
        es = self.exposure[skids]
        a = self._slots(s[inner_s], links.source_weight[inner_s]) * es
        total = a.sum(axis=1)
        fallback = es.sum(axis=1)
        by_weight = total > 0
        a[by_weight] /= total[by_weight, None]
        # no weight on an exposed child: the children's exposures share it
        by_exposure = ~by_weight & (fallback > 0)
        a[by_exposure] = es[by_exposure] / fallback[by_exposure, None]
        use = by_weight | by_exposure
        leaf_like = np.ones(n_l, dtype=bool)
        leaf_like[inner_s[use]] = False
        own_src = np.nonzero(leaf_like)[0]
        sources = (own_src, s[own_src], inner_s[use], skids[use], a[use])
        # receivers
        r = links.receiver
        fc = fc_all[r]
        final = getattr(self, "_final", None)
        if final is not None and final["key"] != key:
            final = self._final = None  # links or tree changed since the final gather
        flat = final["flat"] if final is not None else np.zeros(n_l, dtype=bool)
        inner = np.nonzero((fc >= 0) & ~flat)[0]
        kids = fc[inner, None] + np.arange(4)  # (m, 4)
        cw = self._slots(r[inner], links.child_weight[inner]) * self.exposure[kids]
        total = cw.sum(axis=1, keepdims=True)
        w = np.where(total > 0, 4.0 * cw / np.where(total > 0, total, 1.0), self.push_weight[kids])
        delta = (w - self.push_weight[kids]).ravel()
        keep = delta != 0
        own = np.nonzero(~flat)[0]
        target = [r[own], kids.ravel()[keep]]
        link = [own, np.repeat(inner, 4)[keep]]
        weight = [np.ones(len(own)), delta[keep]]
        target, link, weight = np.concatenate(target), np.concatenate(link), np.concatenate(weight)
        self._plan_key = key
        self._plan = (sources, target, link, weight, final)
        return self._plan

    def irradiance(self, links: Links, Bx: np.ndarray | None = None):
        """Gather + push: the irradiance H (n_nodes, C) [W/m^2, area mean] every node receives
        over the element ``links`` from the exposed radiosity ``Bx`` (n_nodes, C) (default the
        current one, C = 3 colour channels; any C: the sweeps add the closure probe's column),
        plus what its ancestors received."""
        n = self.tree.n_nodes
        Bx = self.Bx if Bx is None else Bx
        H = np.zeros((n, Bx.shape[1]))
        (own, own_node, by_kids, kids, a), target, link, weight, final = self._gather_plan(links)
        BxT = np.ascontiguousarray(Bx.T)  # one channel's column contiguous
        S = np.zeros(links.n_links)
        for c in range(Bx.shape[1]):  # colour channels (and probe columns)
            Bc = BxT[c]
            S[own] = Bc[own_node]
            S[by_kids] = np.einsum("ij,ij->i", a, Bc[kids])
            contrib = links.form_factor * S
            H[:, c] += np.bincount(target, weights=weight * contrib[link], minlength=n)
            if final is not None:  # the final gather's pairs, leaf-major: one segment sum per leaf
                g = contrib[final["link"]]
                g *= final["weight"]
                H[final["leaves"], c] += np.add.reduceat(g, final["starts"])
        return self.push(H)

    def push(self, H):
        """Push in place: every node adds its share of what its ancestors gathered; returns H."""
        t = self.tree
        for idx in self._levels()[1:]:
            H[idx] += self.push_weight[idx, None] * H[t.parent[idx]]
        return H

    def _levels(self):
        """Nodes of each level, root level first (cached until the tree grows)."""
        t = self.tree
        if getattr(self, "_levels_key", None) != t.n_nodes:
            self._levels_key = t.n_nodes
            self._levels_cache = [np.nonzero(t.level == L)[0] for L in range(t.max_level + 1)]
            # per level, its nodes that have children and those children (m, 4): a node's four
            # children are the consecutive first_child + 0..3
            parents = [idx[t.first_child[idx] >= 0] for idx in self._levels_cache]
            self._families = [(p, t.first_child[p, None] + np.arange(4)) for p in parents]
        return self._levels_cache

    def uniform_state(self):
        """(B, Bx) of the furnace probe: every leaf's exposed radiosity 1 (its area mean is its
        exposure), pulled up the trees like a solution."""
        t = self.tree
        leaf = t.first_child < 0
        B = np.zeros((t.n_nodes, 3))
        B[leaf] = self.exposure[leaf, None]
        Bx = np.zeros((t.n_nodes, 3))
        Bx[leaf] = 1.0
        return self.pull(B, Bx, spread=False)

    def set_closure(self, H_element, H_cluster=None) -> dict:
        """Closure of every leaf from the furnace probe: ``H_element`` and ``H_cluster`` (None
        without clustering) are what every node gathers over the element and the cluster links
        when every exposed surface has radiosity 1, so a leaf's sum_s F_ls is G = G_e + G_c,
        G = H / e (e its exposure). By closure G is the leaf's enclosed fraction (sum_j F_ij = 1
        in an enclosure, less where light escapes; Cohen & Wallace 1993, ch. 2). Element links
        are reciprocal (A_r F_rs = A_s F_sr to their quadrature), which keeps energy, so they
        are left as they are; the cluster links' far-field model is not, and its errors are what
        closure corrects: the sweeps scale a leaf's cluster irradiance by c_c = (T - G_e) / G_c,
        T = 1 where the leaf is enclosed (all of its ``ENCLOSURE_SAMPLES`` rays hit a patch,
        :meth:`Exposure.enclosure`) and T = min(G, 1) elsewhere (no leaf gathers more than all
        the light around it), 0 <= c_c <= MAX_RAISE. Where the element links alone gather more than
        ``MAX_GAIN / rho`` (a leaf that would amplify light by itself) they are scaled down to
        it. Returns the probe's figures for the stats."""
        leaf = np.nonzero(self.tree.first_child < 0)[0]
        e = self.exposure[leaf]
        inv_e = np.where(e > 0, 1.0 / np.where(e > 0, e, 1.0), 0.0)
        Ge = H_element[leaf].max(axis=1) * inv_e
        Gc = np.zeros_like(Ge) if H_cluster is None else H_cluster[leaf].max(axis=1) * inv_e
        G = Ge + Gc
        enclosed = np.zeros(len(leaf), dtype=bool)
        if self.enclosure_sampler is not None and H_cluster is not None:
            todo = leaf[np.isnan(self.enclosed[leaf])]
            if todo.size:
                self.enclosed[todo] = self.enclosure_sampler.enclosure(self.nodes.vertices[todo],
                                                                       self.nodes.normals[todo], todo)
            enclosed = self.enclosed[leaf] >= 1.0
        target = np.where(enclosed, 1.0, np.minimum(G, 1.0))
        ce = np.ones(len(leaf))
        cc = np.where(Gc > 0, np.maximum(target - Ge, 0.0) / np.where(Gc > 0, Gc, 1.0), 1.0)
        # raise at most MAX_RAISE-fold: a leaf whose cluster links gather almost nothing of a
        # uniform environment (a second-order receiver's expansion cancelling, grazing links)
        # may still take much from a bright one, and an unbounded factor made the staircase's
        # sweeps diverge (measured)
        cc = np.minimum(cc, MAX_RAISE)
        rho = self.nodes.reflectance[leaf].max(axis=1)
        limit = MAX_GAIN / np.maximum(rho, 1e-300)
        over = Ge > limit
        ce[over] = limit[over] / Ge[over]
        self.closure = np.ones((2, self.tree.n_nodes))
        self.closure[0, leaf], self.closure[1, leaf] = ce, cc
        A = self.nodes.areas[leaf]
        return {"max_closure": float(G.max()) if G.size else 0.0,
                "mean_closure": float((A * G).sum() / A.sum()) if G.size else 0.0,
                "n_closure_capped": int((G > 1.0).sum()), "n_closure_raised": int(((cc > 1.0) & (Gc > 0)).sum()),
                "n_gain_capped": int(over.sum()), "enclosed_area": float(A[enclosed].sum() / A.sum()) if G.size else 0.0}

    def sweep(self, links: Links, extra: np.ndarray | None = None, probe=None):
        """One Jacobi sweep of gather + push: returns the new (B, Bx) (n_nodes, 3) with the leaf
        rows set; :meth:`pull` fills the inner nodes (the caller may mix the leaves first).
        ``extra``: irradiance (n_nodes, 3) gathered elsewhere (cluster links; pushed in place).
        ``probe``: (Bx1, H_cluster) of the furnace probe (:meth:`uniform_state`'s exposed
        radiosity and what the cluster links gather from it, or None): the element links gather
        it as a fourth column of this sweep's own gather (a third of a gather instead of a whole
        one), :meth:`set_closure` then sets the closure this sweep already uses; its figures
        are left in ``closure_stats``."""
        t = self.tree
        n = t.n_nodes
        if probe is None:
            H = self.irradiance(links)
        else:
            Bx1, H_cluster = probe
            H = self.irradiance(links, Bx=np.concatenate([self.Bx, Bx1[:, :1]], axis=1))
            # a uniform Bx1 has equal channels, so one column is the probe's (set_closure takes
            # the max over channels)
            self.closure_stats = self.set_closure(H[:, 3:], H_cluster)
            H = H[:, :3]
        leaf = t.first_child < 0
        closure = self.closure if self.closure is not None and self.closure.shape[1] == n else None
        if closure is not None:
            H[leaf] *= closure[0, leaf, None]
        if extra is not None:  # pushed in place: the cluster gather made it for this sweep
            Hc = self.push(extra)
            H[leaf] += Hc[leaf] * (1.0 if closure is None else closure[1, leaf, None])
        e = self.exposure
        E, rho = self.nodes.emission, self.nodes.reflectance
        B = np.zeros((n, 3))
        Bx = np.zeros((n, 3))
        B[leaf] = E[leaf] + rho[leaf] * H[leaf]
        el = e[leaf, None]
        Bx[leaf] = E[leaf] + rho[leaf] * H[leaf] / np.where(el > 0, el, 1.0)
        return B, Bx

    def pull(self, B, Bx, *, spread=True):
        """Fill the inner nodes of (B, Bx) (n_nodes, 3), whose leaf rows are set, from their
        leaves: the area mean and the exposed mean; with ``spread`` also set each node's
        ``spread`` (max - min of its exposed leaves' Bx). Returns (B, Bx)."""
        t = self.tree
        self._levels()
        leaf = t.first_child < 0
        e = self.exposure
        seen = leaf & (e > 0)  # the spread of what a source shows: its exposed leaves
        lo = np.where(seen[:, None], Bx, np.inf)
        hi = np.where(seen[:, None], Bx, -np.inf)
        A = self.nodes.areas
        W = np.where(leaf, A * e, 0.0)  # exposed area of each node's leaves
        for up, kids in reversed(self._families):  # pull: the deepest parents first
            if not up.size:
                continue
            Ak, Wk = A[kids][..., None], W[kids]
            W[up] = Wk.sum(axis=1)
            B[up] = (Ak * B[kids]).sum(axis=1) / np.where(A[up] > 0, A[up], 1.0)[:, None]
            Wu = W[up][:, None]
            Bx[up] = np.where(Wu > 0, (Wk[..., None] * Bx[kids]).sum(axis=1) / np.where(Wu > 0, Wu, 1.0), B[up])
            lo[up] = lo[kids].min(axis=1)
            hi[up] = hi[kids].max(axis=1)
        if spread:
            self.spread = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
        return B, Bx


def _initial_links(h: _Hierarchy, visibility, n_rays, scale):
    from .dense import FacingTest, _pairs

    k = h.patches.n_patches
    i, j = _pairs(0, k, k)
    if len(i):
        keep = FacingTest(h.nodes.vertices, 1e-6 * scale)(i, j)
        i, j = i[keep], j[keep]
    rcv = np.concatenate([i, j])
    src = np.concatenate([j, i])
    links = evaluate_links(rcv, src, h.nodes.vertices, h.nodes.normals, visibility, n_rays=n_rays, stream_offset=0,
                           quadrature=LINK_QUADRATURE, node_exposure=h.exposure)
    return links.select(links.unoccluded > 0)


#: Links per patch at eps = 1e-3 and their growth eps^-LINKS_EPS_EXPONENT, used by
#: :func:`estimate`, fitted to the modern hall with clustering, the negligible near field and
#: closure (57,192 patches: 5.35M links at eps 1.7e-5, 5.39M at 1e-5, measured 16 December 2026;
#: the lamp holders' near field is most of them, so eps changes little). Earlier fits: 190 per
#: patch and eps^-0.4 (the hall without the negligible near field, budget-bound; the Cornell box).
LINKS_PER_PATCH_AT_1E3 = 83.0
LINKS_EPS_EXPONENT = 0.03
#: Bytes per link during refinement (arrays plus the evaluation temporaries), measured.
BYTES_PER_LINK = 700.0
#: A hidden link (all its shadow rays blocked; see ``hidden`` in :func:`solve_hierarchical`) is
#: stored but never evaluated again, about an eighth of a live link's bytes: it counts as this
#: fraction of a link against the link budget.
HIDDEN_LINK_SHARE = 1.0 / 8.0
#: Bytes per (leaf, link) pair of the final gather (index, link, weight, and the gather's
#: temporaries in the sweeps).
BYTES_PER_FINAL_PAIR = 40.0
#: Bytes per leaf of a base mesh (``max_edge``): the node arrays (geometry, radiosity, exposure,
#: closure) of the leaf and its share of the inner nodes, with the sweeps' temporaries. The
#: final gather's pairs (a few hundred per leaf) have their own budget, ``max_final_pairs``.
BYTES_PER_BASE_LEAF = 2e3
#: Default memory the links may use: half the free memory, at most this (4 GiB), so that large
#: scenes stay within about 8 GiB in all on a workstation.
DEFAULT_MEMORY_LIMIT = 4 << 30


def estimate(scene: Scene, *, eps: float = DEFAULT_EPS, clustering: bool | None = None) -> dict:
    """Rough a-priori size of a hierarchical solve: patches, links and peak memory [GiB].

    A model fitted to measured runs, not a bound: links ~ LINKS_PER_PATCH_AT_1E3 * patches *
    (eps / 1e-3)^-LINKS_EPS_EXPONENT with clustering; without it the k (k - 1) initial links
    come first."""
    k = int(patches_of(scene).n_patches)
    if clustering is None:
        clustering = k > CLUSTER_MIN_PATCHES
    links = LINKS_PER_PATCH_AT_1E3 * k * (eps / 1e-3) ** -LINKS_EPS_EXPONENT
    if not clustering:
        links = max(links, float(k) * (k - 1))
    return {"patches": k, "links": links, "memory_gib": links * BYTES_PER_LINK / 2**30, "clustering": clustering}


def solve_hierarchical(
    scene: Scene,
    *,
    eps: float = DEFAULT_EPS,
    min_area: float | None = None,
    max_edge: float | None = None,
    rtol: float = 1e-6,
    max_iterations: int = 1000,
    max_refinements: int = 256,
    n_rays: int = 8,
    seed: int = 0,
    oracle: str = "bf",
    clustering: bool | None = None,
    exposure: bool = True,
    final_gather: bool = True,
    closure: bool = True,
    acceleration: str | None = "anderson",
    max_final_pairs: int | None = None,
    link_budget: int | None = None,
    memory_limit: int | None = None,
    callback=None,
    progress: bool = False,
):
    """Hierarchical radiosity (Hanrahan et al. 1991) with BF refinement and multigridding.

    Parameters
    ----------
    scene : Scene
    eps : float
        Refinement threshold as a fraction of the scene's total emitted power (default 1.7e-5):
        a link whose estimated error of transferred power exceeds ``eps * P`` is refined.
    min_area : float, optional
        No element is split below this area (scene units^2); default ``1e-5`` of the total area,
        or with ``max_edge`` the area of the smallest element of the base mesh.
    max_edge : float, optional
        Base mesh: before refinement every patch is split uniformly until no element edge is
        longer than ``max_edge`` (scene units; the dense solver's mesh of the same ``max_edge``),
        so the leaves are at least that fine (with the default ``min_area``, then the smallest
        base element's area, they are the base mesh); None (default): the leaves are only what
        the refinement makes. The links are still placed hierarchically above the leaves, each at
        the coarsest pair of levels the oracle accepts, and the final gather gives every leaf
        its own form factor to each of its ancestors' sources: the leaf count sets the image's
        resolution and ``eps`` the links' accuracy, so the links hardly grow with the leaves
        (Cornell box at eps 1e-5: links ~ leaves^0.12 from 968 to 61,952 leaves; the final
        gather's pairs ~ leaves^1.11; Hanrahan et al. 1991, whose minimum area A_eps plays this
        role). A base mesh
        of more than ``memory_limit / BYTES_PER_BASE_LEAF`` leaves is refused with
        :class:`~hradio.errors.MemoryBudgetError` before anything is computed.
    rtol : float
        Stopping test of the sweeps (max relative change of B, default 1e-6).
    max_iterations : int
        Jacobi sweeps at most, over the whole solve (default 1000).
    max_refinements : int
        Refinement passes at most, over all rounds (default 256; each pass goes one level
        down, each round starts again from the top with the new radiosity). Reaching it ends
        the solve with status ``"max_refinements"`` (complete for the links made so far).
    n_rays : int
        Shadow rays per link, and per (leaf, link) pair of the final gather where the link is
        partly visible (default 8).
    seed : int
        Visibility sampler seed: the same seed gives the same links and radiosity bit for bit.
    oracle : str
        Name in :data:`hradio.refine.REFINE_ORACLES` (default ``"bf"``).
    clustering : bool, optional
        Start from one link, the root cluster to itself, over an octree of clusters
        (:mod:`hradio.solve.clustering`; Smits et al. 1994, Sillion 1995) instead of linking
        every facing pair of patches (k^2 links). Default: on for scenes of more than
        ``CLUSTER_MIN_PATCHES`` patches.
    exposure : bool
        Weigh the push-down and the sources by each element's exposed area fraction
        (:mod:`hradio.exposure`), so that surfaces buried inside solids (a floor under a box)
        stay dark and their share of the light lands on the exposed part (default True;
        ``EXPOSURE_SAMPLES`` rays per node). False gives Hanrahan et al.'s plain push.
    final_gather : bool
        After the refinement has converged, let every leaf gather over the links of its
        ancestors with its own form factors (:meth:`_Hierarchy.final_gather`) and sweep again
        (default True): leaf closure then holds in enclosures (the furnace is exact) and
        elements do not inherit their parent's geometry. Where such a link is partly visible
        (a shadow boundary crosses it) the leaf also casts its own ``n_rays`` shadow rays to the
        source, so shadows are as sharp as the leaves rather than the links.
    closure : bool
        Scale each leaf's cluster irradiance so that its sum of form factors, measured by a
        furnace probe each time the links change, is 1 where the leaf is enclosed and at most 1
        elsewhere, and cap element links where a leaf would amplify light by itself
        (:meth:`_Hierarchy.set_closure`; default True). Without it the far-field cluster model's
        errors reach the radiosity unchecked, and a nearly closed object of reflectance close to
        1 can amplify them until the sweeps diverge (the modern hall's lamp holders).
    acceleration : {"anderson", None}
        How the sweeps converge: ``"anderson"`` (default) mixes each Jacobi sweep with the last
        few (:mod:`hradio.solve.acceleration`; GMRES-like, tens of sweeps where plain Jacobi
        needs thousands in bright enclosures); None gives plain Jacobi sweeps.
    max_final_pairs : int, optional
        (leaf, link) pairs the final gather may make (about 40 bytes each); default: what a
        quarter of ``memory_limit`` holds. Links with the fewest leaves below go first.
    link_budget : int, optional
        Stop refining once the links (element and cluster) exceed this count; the solution is
        then completed with the links made so far and ``status`` is ``"budget"``. Default: as
        many as ``memory_limit`` holds at ``BYTES_PER_LINK`` each.
    memory_limit : int, optional
        Bytes the links may use; default half the available memory, at most
        ``DEFAULT_MEMORY_LIMIT`` (4 GiB). Sets the default link
        budget, so a large scene stops refining gracefully instead of exhausting memory.
    callback : callable, optional
        ``callback(SolverState)`` after each sweep; return True to stop.
    progress : bool
        Progress bars.
    """
    from tqdm import tqdm

    from ..exposure import Exposure
    from ..solution import Solution
    from ..visibility import Visibility

    if not eps > 0:
        raise ValueError(f"eps must be > 0, got {eps!r}")
    check_stopping(rtol, max_iterations)
    if acceleration not in ("anderson", None):
        raise ValueError(f"acceleration must be \"anderson\" or None, got {acceleration!r}")
    oracle_fn = get_oracle(oracle)
    if link_budget is None or max_final_pairs is None:
        from .dense import available_memory

        limit = memory_limit if memory_limit is not None else min(available_memory() // 2, DEFAULT_MEMORY_LIMIT)
        if link_budget is None:
            link_budget = max(1000, int(limit / BYTES_PER_LINK))
        if max_final_pairs is None:
            max_final_pairs = max(0, int(limit / 4 / BYTES_PER_FINAL_PAIR))
    base_levels = None
    min_area_given = min_area
    patches = patches_of(scene)
    if max_edge is not None:
        from ..errors import MemoryBudgetError
        from ..mesh import level_for_max_edge
        from .dense import available_memory

        base_levels = level_for_max_edge(scene, patches.triangle, max_edge)
        n_base = int(np.sum(np.left_shift(np.int64(1), 2 * base_levels)))
        limit = memory_limit if memory_limit is not None else min(available_memory() // 2, DEFAULT_MEMORY_LIMIT)
        if n_base * BYTES_PER_BASE_LEAF > limit:
            raise MemoryBudgetError(
                f"max_edge {max_edge:g} makes a base mesh of {n_base} elements, about "
                f"{n_base * BYTES_PER_BASE_LEAF / 2**30:.2f} GiB of element arrays, more than the "
                f"{limit / 2**30:.2f} GiB allowed (memory_limit); use a larger max_edge, or none (the "
                "refinement then makes the leaves it needs)")
    seconds = {"initial_links": 0.0, "refine": 0.0, "links": 0.0, "solve": 0.0, "final_gather": 0.0, "closure": 0.0}
    t_start = time.perf_counter()
    visibility = Visibility(scene, seed=seed)
    sampler = Exposure(scene, visibility, seed=seed) if exposure or closure else None
    h = _Hierarchy(scene, sampler if exposure else None, sampler if closure else None, patches=patches)
    if min_area is None:
        min_area = MIN_AREA_FRACTION * float(h.nodes.areas.sum())
    if base_levels is not None:
        h.split_to(base_levels)
        if min_area_given is None:  # the leaves are the base mesh (like the dense solver's)
            min_area = float(h.nodes.areas[h.tree.first_child < 0].min())
    if clustering is None:
        clustering = h.patches.n_patches > CLUSTER_MIN_PATCHES
    cl = None
    if clustering:
        from ..clusters import build_clusters
        from .clustering import Clustering

        roots = np.arange(h.patches.n_patches)
        cl = Clustering(build_clusters(h.nodes.vertices[roots], h.nodes.areas[roots], h.nodes.normals[roots]),
                        h.patches.n_patches, visibility, n_rays, seed,
                        patch_weight=h.nodes.areas[roots] * h.exposure[roots])
        links = Links.empty()
        n_initial = 1
    else:
        links = _initial_links(h, visibility, n_rays, scene.scale)
        n_initial = links.n_links
    streams = 2 * n_initial
    seconds["initial_links"] = time.perf_counter() - t_start
    patch_rows = slice(0, h.patches.n_patches)  # the roots (a base mesh adds nodes below them)
    total_power = float((h.nodes.emission[patch_rows] * h.nodes.areas[patch_rows, None]).sum(axis=0).max())
    budget_hit = False

    # Hidden links: links the oracle kept although all their shadow rays were blocked (F = 0).
    # They carry nothing in the sweeps or the final gather, so they wait here instead, outside
    # the gather plan and (mostly) outside the link budget; every refinement round tests them
    # again with the new radiosity (a bright source behind an unanimous "hidden" may still need
    # refining: the oracle's u = 1 / (n + 2)). In a building most near-field links are hidden
    # (modern hall: 56% of the element links), and they used to fill the budget.
    hidden = []  # one part per refinement pass, joined only when they are tested again

    def n_all_links(settled=()):
        n_hidden = sum(part.n_links for part in hidden) + (cl.n_hidden if cl is not None else 0)
        return (links.n_links + sum(part.n_links for part in settled) + (cl.links.n_links if cl is not None else 0)
                + int(n_hidden * HIDDEN_LINK_SHARE))
    residuals = []
    iterations = 0
    status = "max_iterations"
    passes = 0
    rounds = 0
    bar = tqdm(desc="hierarchical", disable=not progress, leave=False, unit="pass")

    closure_stats = {"max_closure": None, "mean_closure": None, "n_closure_capped": 0, "n_closure_raised": 0,
                     "n_gain_capped": 0, "enclosed_area": 0.0}

    def cluster_gather(B, Bx):
        return None if cl is None else cl.gather(h.nodes, B, h.tree.n_nodes, Bx=Bx, exposure=h.exposure)

    def solve_sweeps(tol):
        nonlocal iterations, status
        probe = None
        if closure:  # the furnace probe of the current links (a column of the first sweep)
            t1 = time.perf_counter()
            B1, Bx1 = h.uniform_state()
            Hc = cluster_gather(B1, Bx1)
            probe = (Bx1, None if Hc is None else h.push(Hc))
            seconds["closure"] += time.perf_counter() - t1
        leaf = h.tree.first_child < 0
        nl = int(leaf.sum())
        mixer = None
        if acceleration == "anderson":  # on the leaves' (B, Bx): the inner nodes follow by the pull
            E_leaf = h.nodes.emission[leaf]
            mixer = Anderson(lower=np.concatenate([E_leaf, E_leaf]).ravel())
        while iterations < max_iterations:  # solver sweeps
            B, Bx = h.sweep(links, cluster_gather(h.B, h.Bx), probe)
            if probe is not None:
                closure_stats.update(h.closure_stats)
                probe = None
            res = relative_change(B[leaf], h.B[leaf])
            iterations += 1
            residuals.append(res)
            if mixer is not None and res > tol:
                x = np.concatenate([h.B[leaf], h.Bx[leaf]]).ravel()
                mixed = mixer.step(x, np.concatenate([B[leaf], Bx[leaf]]).ravel()).reshape(2 * nl, 3)
                B[leaf], Bx[leaf] = mixed[:nl], mixed[nl:]
            h.B, h.Bx = h.pull(B, Bx)  # once per sweep, after any mixing
            if callback is not None and callback(SolverState(iterations, h.B, res)):
                status = "stopped"
                return False
            if res <= tol:
                return True
        status = "max_iterations"
        return False

    while True:
        # ---- refinement passes with the current radiosity. B is fixed during them, so a link
        # the oracle kept stays kept for the rest of the round: it is set aside in ``settled``
        # (one part per pass, not copied again), and ``links`` holds only the links still to be
        # tested (at first all of them, then the children made by the last pass)
        t0 = time.perf_counter()
        changed = False
        if hidden:  # the radiosity has changed: test the hidden links again
            links, hidden = Links.concatenate([links, *hidden]), []
        if cl is not None:
            cl.wake_hidden()
        settled = []
        n_refined = 0  # links refined (element) or opened (cluster) in this round
        while passes < max_refinements:
            if link_budget is not None and n_all_links(settled) >= link_budget:
                budget_hit = True
                break
            cl_changed = False
            if cl is not None:  # open cluster links; element pairs join the element links
                t1 = time.perf_counter()
                er, es, cl_changed = cl.refine(h.nodes, h.B, h.nodes.reflectance.max(axis=1), Bx=h.Bx, eps=eps,
                                               total_power=total_power, max_new=link_budget - n_all_links(settled),
                                               spread=h.spread, min_area=min_area)
                budget_hit |= cl.budget_limited
                n_refined += cl.last_opened
                if er.size:
                    new = evaluate_links(er, es, h.nodes.vertices, h.nodes.normals, visibility, n_rays=n_rays,
                                         stream_offset=streams, quadrature=LINK_QUADRATURE, node_exposure=h.exposure)
                    streams += 2 * new.n_links
                    new = new.select(new.unoccluded > 0)
                    links = Links.concatenate([links, new])
                seconds["links"] += time.perf_counter() - t1
            can_split = h.nodes.areas / 4.0 >= min_area * (1 - 1e-9)
            refine, split_rcv = oracle_fn(links, h.nodes.areas, h.nodes.reflectance, h.Bx, h.spread,
                                          eps=eps, total_power=total_power, can_split=can_split, n_rays=n_rays)
            room = (link_budget - n_all_links(settled)) // 3  # a refined link becomes four
            if refine.sum() > max(room, 0):  # refine the worst links the budget still allows
                budget_hit = True
                error = np.where(refine, oracle_fn.last_error, -np.inf)
                worst = np.argsort(-error, kind="stable")[:max(room, 0)]
                refine = np.zeros_like(refine)
                refine[worst] = True
            dormant = (links.visibility == 0) & ~refine
            if dormant.any():
                hidden.append(links.select(dormant))
            kept = ~refine & ~dormant
            if kept.any():
                settled.append(links.select(kept))
            if not refine.any() and not cl_changed:
                links = Links.empty()
                break
            changed = True
            passes += 1
            n_refined += int(refine.sum())
            if not refine.any():
                links = Links.empty()
                continue
            sel = links.select(refine)
            by_rcv = split_rcv[refine]
            h.split(sel.receiver[by_rcv])
            h.split(sel.source[~by_rcv])
            # children replace a refined link's split end: 4 links each
            cr = h.tree.first_child[sel.receiver[by_rcv]][:, None] + np.arange(4)
            rcv_a = cr.ravel()
            src_a = np.repeat(sel.source[by_rcv], 4)
            cs = h.tree.first_child[sel.source[~by_rcv]][:, None] + np.arange(4)
            rcv_b = np.repeat(sel.receiver[~by_rcv], 4)
            src_b = cs.ravel()
            t1 = time.perf_counter()
            new = evaluate_links(np.concatenate([rcv_a, rcv_b]), np.concatenate([src_a, src_b]), h.nodes.vertices,
                                 h.nodes.normals, visibility, n_rays=n_rays, stream_offset=streams,
                                 quadrature=LINK_QUADRATURE, node_exposure=h.exposure)
            streams += 2 * new.n_links
            seconds["links"] += time.perf_counter() - t1
            links = new.select(new.unoccluded > 0)
            bar.update(1)
            bar.set_postfix(nodes=h.tree.n_nodes, links=links.n_links + sum(p.n_links for p in settled))
        links = Links.concatenate([*settled, links])
        seconds["refine"] += time.perf_counter() - t0
        # a round that refined only a sliver of the links is the last one (SETTLED_SHARE)
        # (never the first round: it refined with the emission alone, before any light bounced)
        rounds += 1
        settling = changed and rounds > 1 and n_refined <= SETTLED_SHARE * n_all_links()
        # ---- solve with the current links: loosely while refinement goes on (multigridding
        # only needs the light roughly in place to refine), to rtol once it has stopped
        # (with a final gather to follow, the last round does not sweep at all: the final
        # gather's sweeps meet rtol, and converging the links' own solution first was measured
        # to cost a third of the sweeps on the Cornell box's 15,488-leaf mesh)
        final_round = not changed or settling or budget_hit or passes >= max_refinements
        t0 = time.perf_counter()
        if final_round and final_gather:
            ok = True
        else:
            ok = solve_sweeps(rtol if final_round else max(rtol, INTERMEDIATE_RTOL))
        seconds["solve"] += time.perf_counter() - t0
        if not ok:
            break
        if budget_hit:
            status = "budget"
            break
        if not changed or settling:
            status = "converged"
            break
        if passes >= max_refinements:
            status = "max_refinements"
            break
    n_final_pairs = 0
    if final_gather and status in ("converged", "budget", "max_refinements"):
        t0 = time.perf_counter()
        n_final_pairs = h.final_gather(links, max_pairs=max_final_pairs,
                                       visibility=visibility, n_rays=n_rays, stream_offset=streams)
        seconds["final_gather"] = time.perf_counter() - t0
        kept = status  # the sweeps to rtol: over the final gather (or the links alone, when it
        t0 = time.perf_counter()  # made no pairs: every link already ends on leaves)
        if solve_sweeps(rtol):
            status = kept
        seconds["solve"] += time.perf_counter() - t0
    bar.close()
    seconds["refine"] -= seconds["links"]
    seconds["solve"] -= seconds["closure"]
    seconds["total"] = time.perf_counter() - t_start

    hidden_all = Links.concatenate(hidden) if hidden else Links.empty()
    cluster_hidden = None if cl is None else cl.hidden_links()
    tree = h.tree
    leaves = tree.leaves()
    elements = Elements(*(getattr(h.nodes, f)[leaves] for f in Elements.__dataclass_fields__))
    radiosity = h.B[leaves]
    levels = tree.level
    lmax = tree.max_level
    stats = {
        "n_triangles": scene.n_triangles,
        "n_patches": h.patches.n_patches,
        "n_elements": len(leaves),
        "n_nodes": tree.n_nodes,
        "n_links": links.n_links + hidden_all.n_links + (0 if cl is None else cl.links.n_links + cluster_hidden.n_links),
        "n_element_links": links.n_links + hidden_all.n_links,
        "n_cluster_links": 0 if cl is None else cl.links.n_links + cluster_hidden.n_links,
        "n_hidden_links": hidden_all.n_links + (0 if cl is None else cluster_hidden.n_links),
        "n_negligible_links": 0 if cl is None else cl.n_negligible,
        "n_clusters": 0 if cl is None else cl.ct.n_clusters,
        "clustering": bool(clustering),
        "n_initial_links": n_initial,
        "n_rays": visibility.rays_traced + (0 if sampler is None else sampler.rays_traced),
        "n_exposure_rays": 0 if sampler is None else sampler.rays_traced,
        "n_final_gather_pairs": n_final_pairs,
        "n_final_gather_rays": h.n_final_rays,
        **closure_stats,
        "refinement_passes": passes,
        "iterations": iterations,
        "residuals": residuals,
        "elements_per_level": np.bincount(levels[leaves], minlength=lmax + 1).tolist(),
        "links_per_level": np.bincount(levels[np.concatenate([links.receiver, hidden_all.receiver])], minlength=lmax + 1).tolist(),
        "min_area": min_area,
        "eps": eps,
        "seconds": seconds,
    }
    message = {
        "converged": f"converged: links stable (to {SETTLED_SHARE:g} of them) after {passes} refinement passes, {iterations} sweeps "
                     f"(relative change {residuals[-1]:.2e} <= rtol {rtol:g})",
        "max_iterations": f"not converged after {iterations} sweeps (relative change {residuals[-1]:.2e} > rtol {rtol:g})",
        "stopped": f"stopped by the callback after {iterations} sweeps",
        "max_refinements": f"refinement stopped at max_refinements = {max_refinements} passes with links still "
                           f"changing; the solution is complete for the links made so far ({iterations} sweeps, "
                           f"relative change {residuals[-1] if residuals else float('nan'):.2e})",
        "budget": f"link budget {link_budget} reached after {passes} refinement passes: the solution is complete "
                  f"for the {n_all_links()} links made so far ({iterations} sweeps, relative change "
                  f"{residuals[-1] if residuals else float('nan'):.2e})",
    }[status]
    sol = Solution(scene=scene, patches=h.patches, tree=tree, leaves=leaves, elements=elements, radiosity=radiosity,
                   stats=stats, status=status, message=message, method="hierarchical",
                   exposure=None if not exposure else h.exposure[leaves],
                   options={"eps": eps, "min_area": min_area, "rtol": rtol, "max_iterations": max_iterations,
                            "max_edge": max_edge, "n_rays": n_rays, "seed": seed, "oracle": oracle, "clustering": bool(clustering),
                            "exposure": bool(exposure), "final_gather": bool(final_gather), "closure": bool(closure),
                            "acceleration": acceleration,
                            "link_budget": link_budget})
    sol._links = Links.concatenate([links, hidden_all]) if hidden_all.n_links else links
    sol._cluster_links = None if cl is None else type(cl.links).concatenate([cl.links, cluster_hidden])
    return sol
