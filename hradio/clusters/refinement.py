"""Refinement of the cluster links: which to open, which to leave as negligible.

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
larger bounding radius is opened; element ends are left to the element oracle, unless the
element alone is too large for the distance (``SPLIT_ELEMENT_ENDS``: it is split in four).
"""

from __future__ import annotations

import numpy as np

from ..hierarchy.nodes import splittable
from ..segments import segment_arange
from .links import ClusterLinks, cluster_index
from .octree import reduce_ranges

#: A cluster link is kept only if the centres are farther apart than this times r_R + r_S.
ADMISSIBILITY = 1.5
#: A non-admissible link is not opened when the power its receiver could take from its source
#: (times the receiver's reflectance) is below this fraction of eps times the scene's power ...
#: (0 turns the rule off). Without the closure of the cluster links
#: (:func:`hradio.hierarchy.closure.set_closure`) and Anderson-accelerated sweeps, the modern
#: hall's sweeps diverged with it in its lamp holders (reflectance 0.999); with them they
#: converge.
NEGLIGIBLE_SHARE = 1.0
#: ... and both its ends are at most this many times the solve's minimum element area (10 was
#: tried on the hall: more of its lamp holders' near field dropped, 3.87M links instead of 5.03M
#: at eps 1e-4, but CIEDE2000 2.35 instead of 2.23: the holders' inner bounces carry the light
#: of the spots inside them out into the hall).
NEGLIGIBLE_AREA = 1.0
#: Kept cluster links transport fresh rays (:meth:`ClusterRefinement._redraw`), not those the
#: oracle decided from: each kept link is then an unbiased estimate of what it carries (its
#: transfer into room B's elements through a slit 1.003 of a 512-pair Monte Carlo estimate of
#: the same links, against 0.83 on the deciding rays: a link whose rays all missed the slit was
#: kept dark, one that saw through opened; tests/test_cluster_sampling.py).
UNBIASED_VISIBILITY = True
#: With UNBIASED_VISIBILITY, every round the kept links draw their transport rays again, their
#: source points by the new radiosity's power (:mod:`hradio.clusters.links`): links kept in the
#: first round, when only the emitters shine, would otherwise carry points drawn by area for
#: good (on a cluster that straddles a wall, the visibility of its dim side lent to its lit one).
#: Measured on door-gap-quick with the leaf sources and a floor of 1e-5 of the brightest node's
#: radiosity (SOURCE_FLOOR before it became relative to each cluster's own): luminance ratio 1.020
#: (seed 1 1.038), CIEDE2000 2.63 (2.61), where main had 0.918 / 3.58; benchmarks/RESULTS.md,
#: "doorgap2".
REDRAW_EACH_ROUND = True
#: A near link (not admissible) that the link budget leaves unopened transports the mean of up
#: to NEAR_REDRAWS independent draws of its n rays, as many as bring the standard error of its
#: transfer, at most T / (2 sqrt(n m)) for an unoccluded transfer T [W] over m draws, under the
#: error the oracle allows. With one draw, a near link whose rays all came out blocked waited with
#: the hidden links while its lit siblings were opened first, so the near links the budget left
#: in the bathroom's solve were mostly dark draws, carrying a small fraction of what fresh draws
#: of the same links give (benchmarks/transport.py; the figures in benchmarks/RESULTS.md, "tenth
#: session"). Few links need more than one draw (their transfer far above the allowed error).
NEAR_REDRAWS = 8
#: A link to open between a cluster and an element too large for their distance (d <=
#: ADMISSIBILITY r_e, the element's bounding radius alone: no opening of the cluster end can make
#: the link admissible) is opened at the element: it is split in four (as the element oracle
#: would) and the cluster keeps its end. The cluster oracle used to open the cluster end whatever
#: the sizes, and a large element stayed a source of cluster links its children should have
#: carried: the bathroom's light panel (two triangles of 1.3 m^2, bounding radius 1.4 m) kept
#: cluster links to the room's small clusters 0.7-2 of its radius away, partly visible through the
#: window; at the link budget their 8-ray visibility left 78 % of that light on links whose rays had
#: all been blocked (benchmarks/RESULTS.md, "Lead ... 17 December"). Links the cluster end's
#: opening can make admissible still open it (opening the larger end there made a clustered box's
#: element-to-cluster links at d / (r_R + r_S) ~ 1.5 deliver twice their light: tests/test_clustering.py).
SPLIT_ELEMENT_ENDS = True


class ClusterRefinement:
    """The cluster oracle and the links it leaves waiting (part of
    :class:`hradio.clusters.Clustering`)."""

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
        return self.end_max(ends, Bx.max(axis=1) + (0.0 if spread is None else spread.max(axis=1)))

    def end_max(self, ends, values):
        """The largest of per-node ``values`` (n_nodes,) on each end: over a cluster's patches
        (their root nodes), an element's own."""
        ends = np.asarray(ends)
        c = ends < 0
        out = np.empty(len(ends))
        if c.any():
            ct = self.ct
            out[c] = reduce_ranges(np.maximum, values[: self.n_patches][ct.order], ct.start, ct.stop, ct.level,
                                   cluster_index(ends[c]))
        out[~c] = values[ends[~c]]
        return out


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
               spread=None, min_area=None, allowed_error=None, receiver_weight=None, leaves=None,
               leaf_weight=None, split=None, exposure=None):
        """One pass: open the cluster links that must or should be opened. Returns the new
        element <- element pairs (receiver, source) for the element-link evaluator, and whether
        anything changed. ``allowed_error(radiosity, area)``: the power error [W] each link may
        make, from its receiver's radiosity (max over channels) and area (the refinement
        oracle's, :mod:`hradio.refine`); default ``eps * total_power`` for every link.
        ``receiver_weight``: per node (n_nodes,), the sensors' importance weight
        (:mod:`hradio.hierarchy.importance`) that multiplies each link's error and its
        negligible bound; a cluster receiver takes the largest of its patches' (a cluster
        link's error falls on whichever patch faces the source, so the most important one
        decides); None: 1. ``leaves``, ``leaf_weight``: the element trees' leaves and their
        exposed areas A e, on which the links made or redrawn here draw their source points
        (:meth:`~hradio.clusters.links.ClusterSampling.weigh_sources`); None: on the patches.
        ``split(ids)``: splits element nodes ``ids`` of the hierarchy and returns their children
        (len(ids), 4) and the hierarchy's new nodes; with it, a link whose element end alone is
        too large for the distance (and may be split by ``min_area``) is opened at that end
        (:data:`SPLIT_ELEMENT_ENDS`); None: element ends are left to the element oracle.
        ``exposure``: every node's exposed fraction (:mod:`hradio.exposure`; None: 1)."""
        if self._wake:
            self._wake = False
            if self._hidden or self._negligible:
                self.links = ClusterLinks.concatenate([self.links, *self._hidden, *self._negligible])
                self._hidden, self._negligible = [], []
            if REDRAW_EACH_ROUND and self.links.redrawn is not None:
                self.links.redrawn[:] = False  # kept links draw again, by the new radiosity's power
        L = self.links
        self.last_opened = 0
        # the links made or redrawn here see their sources' light
        self.weigh_sources(nodes, B if Bx is None else Bx, leaves, leaf_weight, exposure)
        if L.n_links == 0:
            return np.zeros(0, np.int64), np.zeros(0, np.int64), False
        # the flux each link would carry if fully visible: its error counts even when the rays
        # found it hidden (H = 0)
        Phi_open, w, d, cr, r_R, a_R, r_S = self._transfer(L, nodes, B, Bx, unit_visibility=True)
        self_link = L.receiver == L.source
        admissible = (d > ADMISSIBILITY * (r_R + r_S)) & ~self_link
        rho = np.where(cr, 1.0, reflectance_max[np.maximum(L.receiver, 0)])
        H = L.decision_visibility  # the rays that decide, never those transported
        partial = (H > 0) & (H < 1)
        u = np.where(partial, 1.0, 1.0 / (self.n_rays + 2.0))
        aproj = self._aproj(L, w, cr, nodes)
        if receiver_weight is not None:
            rho = rho * self.end_max(L.receiver, receiver_weight)
        potential = rho * Phi_open.max(axis=1) * aproj  # [W]: the transfer if fully visible
        err = potential * ((r_R + r_S) / d + u)
        # a non-admissible link between small ends whose receiver cannot take more than a
        # negligible power from its source (rho_R min(P_S, A_R Bmax_S) bounds it) is left
        # unopened and carries nothing: it waits with the hidden links and is tested again with
        # the next radiosity (NEGLIGIBLE_SHARE = 0 turns it off)
        allowed = eps * total_power
        if allowed_error is not None:
            area = self._area(L.receiver, nodes)
            allowed = allowed_error(self._source_power(L.receiver, nodes, B, Bx) / np.maximum(area, 1e-300), area)
        negligible = ~admissible & (NEGLIGIBLE_SHARE > 0)
        if negligible.any():
            A_R = self._area(L.receiver, nodes)
            if min_area is not None:  # both ends within a few of the finest elements
                small = NEGLIGIBLE_AREA * float(np.max(min_area))  # the scene's (a node's floor is at most it)
                negligible &= (A_R <= small) & (self._area(L.source, nodes) <= small)
        if negligible.any():
            bound = rho * np.minimum(self._source_power(L.source, nodes, B, Bx),
                                     A_R * self._max_radiosity(L.source, nodes, B, Bx, spread))
            negligible &= bound < NEGLIGIBLE_SHARE * allowed
        open_ = (~admissible & ~negligible) | (admissible & (err > allowed))
        split_src, split_rcv = self._element_ends_to_split(L, r_R, r_S, d, nodes, min_area, split)
        if max_new is not None:  # the link budget: open only the worst links it still allows
            counts = self.ct.child_ptr[1:] - self.ct.child_ptr[:-1]
            end = np.where(L.receiver < 0, L.receiver, L.source)
            fan = counts[cluster_index(np.minimum(end, -1))].astype(np.float64)
            fan = np.where(self_link, fan**2, np.where(split_src | split_rcv, 4.0, fan))
            priority = np.where(open_, np.where(admissible, err, np.inf), -1.0)
            order = np.argsort(-priority, kind="stable")
            chosen = order[np.cumsum(fan[order]) <= max(max_new, 0)]
            keep_open = np.zeros_like(open_)
            keep_open[chosen] = True
            self.budget_limited = bool((open_ & ~keep_open).any())
            open_ &= keep_open
        left = ~open_ & negligible  # kept, and carrying nothing: they wait like hidden links
        # a near link the budget left: as many draws as bring its transfer's standard error,
        # at most T / (2 sqrt(n m)), under the allowed error (NEAR_REDRAWS)
        need = (potential / (2.0 * np.maximum(allowed, 1e-300))) ** 2 / self.n_rays
        draws = np.where(admissible, 1, np.clip(np.ceil(need), 1, NEAR_REDRAWS)).astype(np.int64)
        self._redraw(L, ~open_ & ~negligible & ~L.was_redrawn, nodes, draws)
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
        # which end: the cluster end with the larger radius, or an element end too large for the
        # distance (SPLIT_ELEMENT_ENDS; other element ends are left to the element oracle)
        rR, rS = r_R[open_], r_S[open_]
        rc, sc = sel.receiver < 0, sel.source < 0
        split_src, split_rcv = split_src[open_], split_rcv[open_]
        open_rcv = rc & (~sc | (rR >= rS)) & ~s_self & ~split_src
        open_src = ~open_rcv & sc & ~s_self & ~split_rcv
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
        if split_src.any() or split_rcv.any():  # an element end too large: its four children
            n_src = int(split_src.sum())
            kids, nodes = split(np.concatenate([sel.source[split_src], sel.receiver[split_rcv]]).astype(np.int64))
            parts_r += [np.repeat(sel.receiver[split_src], 4), kids[n_src:].ravel()]
            parts_s += [kids[:n_src].ravel(), np.repeat(sel.source[split_rcv], 4)]
        new_r = np.concatenate(parts_r) if parts_r else np.zeros(0, np.int64)
        new_s = np.concatenate(parts_s) if parts_s else np.zeros(0, np.int64)
        both_el = (new_r >= 0) & (new_s >= 0)
        fresh = self.evaluate(new_r[~both_el], new_s[~both_el], nodes)
        self.links = ClusterLinks.concatenate([keep, fresh])
        return new_r[both_el], new_s[both_el], True

    def _element_ends_to_split(self, L: ClusterLinks, r_R, r_S, d, nodes, min_area, split):
        """(split the source, split the receiver): bool masks over ``L`` of the links between a
        cluster and an element whose bounding radius alone makes the link non-admissible
        (d <= ADMISSIBILITY r_e) and that ``min_area`` lets split in four (:data:`SPLIT_ELEMENT_ENDS`)."""
        none = np.zeros(L.n_links, dtype=bool)
        if split is None or not SPLIT_ELEMENT_ENDS:
            return none, none
        rc, sc = L.receiver < 0, L.source < 0
        may_split = splittable(nodes.areas, min_area)
        return (rc & ~sc & (d <= ADMISSIBILITY * r_S) & may_split[np.maximum(L.source, 0)],
                sc & ~rc & (d <= ADMISSIBILITY * r_R) & may_split[np.maximum(L.receiver, 0)])

    def _redraw(self, L: ClusterLinks, mask, nodes, draws=None) -> None:
        """The transport visibility of the kept links ``L[mask]`` drawn again, in place, from
        fresh rays independent of those the oracle decided from (``tested``), as element links
        do (:mod:`hradio.hierarchy.refinement`, *transport visibility*): a cluster link whose
        rays all missed a slit is kept and one whose rays saw through is opened, so the deciding
        rays are a biased estimate of what the kept links carry (UNBIASED_VISIBILITY False
        keeps them; REDRAW_EACH_ROUND draws them again each round). ``draws``: per link of
        ``L``, how many independent draws of n rays its transport averages (:data:`NEAR_REDRAWS`;
        None: one)."""
        idx = np.nonzero(mask)[0]
        if idx.size == 0 or not UNBIASED_VISIBILITY:
            return
        fresh = self.evaluate(L.receiver[idx], L.source[idx], nodes)
        m = np.ones(idx.size, dtype=np.int64) if draws is None else np.asarray(draws)[idx]
        if m.max() > 1:  # the mean of m draws: of the transfer H kernel, and of the kernel
            carried = fresh.visibility * fresh.kernel
            kernel = fresh.kernel.astype(np.float64)
            for extra in range(1, int(m.max())):  # a loop over draws, not over links
                more = np.nonzero(m > extra)[0]
                again = self.evaluate(L.receiver[idx[more]], L.source[idx[more]], nodes)
                carried[more] += again.visibility * again.kernel
                kernel[more] += again.kernel
            kernel /= m
            fresh.visibility[:] = np.where(kernel > 0, carried / m / np.where(kernel > 0, kernel, 1.0),
                                           fresh.visibility)
            fresh.kernel[:] = kernel
        L.redraw(idx, fresh)
        self._geo = None  # the cached transfer holds the old visibility
