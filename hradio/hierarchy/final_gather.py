"""The final gather: every leaf gathers over its ancestors' links with its own form factors.

After refinement the converged links are flattened onto the leaves below their receivers,
each leaf with its own form factor to the link's source; where a link is partly visible the
leaf also casts its own shadow rays. An element that gathers over links at several levels then
keeps closure (sum_s F_ls = 1 in an enclosure) instead of inheriting its ancestors' averages,
and shadows are as sharp as the leaves. This is the final gather pass of hierarchical radiosity
practice (Lischinski, Tampieri & Greenberg 1993 gather the converged links per pixel; here per
leaf). Form factors are dimensionless, irradiance in W/m^2.
"""

from __future__ import annotations

import numpy as np

from .gather import receiver_order
from .links import LINK_QUADRATURE, Links
from .nodes import Hierarchy


def final_gather(h: Hierarchy, links: Links, *, max_pairs: int, visibility=None, n_rays: int = 0,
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
    keep the child-weighted push. Sweeps use it from now on (see :func:`hradio.hierarchy.gather.gather_plan`).

    With ``visibility`` (and ``n_rays`` > 0), a pair whose link is partly visible
    (0 < H_rs < 1: a shadow boundary crosses the link) gets its own visible fraction H_ls from
    ``n_rays`` shadow rays between the leaf and s, and the irradiance F_ls H_ls: the shadow
    is then as sharp as the leaves, not as the link (on a fully exposed leaf, where the link's
    k and e_l are 1; a partly buried leaf keeps the link's H, k and e_l).
    """
    from ..formfactor import node_form_factors_with_error
    from ..segments import segment_arange

    t = h.tree
    n = t.n_nodes
    leaf = t.first_child < 0
    levels = h.levels()
    count = leaf.astype(np.int64)  # leaves below each node
    for idx in levels[:0:-1]:  # bottom-up over levels
        count += np.bincount(t.parent[idx], weights=count[idx], minlength=n).astype(np.int64)
    r = links.receiver
    inner = np.nonzero(~leaf[r])[0]
    order = inner[np.argsort(count[r[inner]], kind="stable")]
    allowed = order[np.cumsum(count[r[order]]) <= max_pairs]
    flat = np.zeros(links.n_links, dtype=bool)
    flat[allowed] = True
    h.final_pairs = None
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
    n_made = len(pl)
    F = np.empty(len(pl))
    step = 1 << 20
    for b in range(0, len(pl), step):  # batches of pairs, each one set of kernel launches
        e = min(len(pl), b + step)
        F[b:e] = node_form_factors_with_error(h.nodes.vertices, pl[b:e], links.source[pk[b:e]],
                                              **LINK_QUADRATURE)[0]
    # exposure: the link's visibility already counts rays from buried points as blocked, so
    # its power goes to the exposed leaves, F_ls e_l k with k per link keeping the leaves'
    # own total sum A_l F_ls: k = T / (T - D), T = sum A_l F_ls over the link's pairs and
    # D = sum A_l F_ls (1 - e_l) over those on partly buried leaves (k = 1 where D = 0)
    el_leaf = h.exposure[leaves]
    buried = np.nonzero(el_leaf < 1.0)[0]
    bp = np.repeat(offset[buried], n_pairs[buried]) + segment_arange(n_pairs[buried])  # their pairs
    el_b = np.repeat(el_leaf[buried], n_pairs[buried])
    AF_b = np.repeat(h.nodes.areas[leaves[buried]], n_pairs[buried]) * F[bp]
    D = np.bincount(pk[bp], weights=AF_b * (1.0 - el_b), minlength=links.n_links)
    short = D > 0
    sp = np.nonzero(short[pk])[0]  # the pairs of links that lose some of their power
    T = np.bincount(pk[sp], weights=h.nodes.areas[pl[sp]] * F[sp], minlength=links.n_links)
    exposed = T - D
    k = np.ones(links.n_links)
    k[short] = np.where(exposed[short] > 0, T[short] / np.where(exposed[short] > 0, exposed[short], 1.0), 0.0)
    # the sweep multiplies by F_l S_l = F0_l H_l S_l
    weight = F * (k / np.where(links.unoccluded > 0, links.unoccluded, 1.0))[pk]
    weight[bp] *= el_b
    h.n_final_rays = 0
    if visibility is not None and n_rays > 0:
        # which links the leaves see again is decided on the rays the oracle tested, not on
        # those the link carries: recasting only where the carried rays were partial would keep
        # the links whose rays all missed a gap at 0 and redraw the lucky ones, a selection that
        # loses the light through the gap (hradio.hierarchy.refinement, transport visibility)
        link_F = links.form_factor  # computed from the stored columns once
        Hl = np.where(link_F > 0, links.tested_visibility, 0.0)
        # not on a partly buried leaf: its few rays would misjudge the buried share that its
        # exposure (from EXPOSURE_SAMPLES rays) divides out of Bx (measured: a sliver 1/64
        # exposed showed 1.58 instead of 2 in a furnace); it keeps the link's H and k
        open_leaf = np.zeros(n, dtype=bool)
        open_leaf[leaves] = el_leaf >= 1.0
        partial = np.nonzero(((Hl > 0) & (Hl < 1))[pk] & (F > 0) & open_leaf[pl])[0]
        for b in range(0, partial.size, step):  # batches of pairs: their corners are 144 B each
            idx = partial[b:b + step]
            Hp = visibility.node_pair_fraction(h.nodes.vertices, pl[idx], links.source[pk[idx]],
                                               n_rays=n_rays, stream_offset=stream_offset + b)
            weight[idx] = F[idx] * Hp / link_F[pk[idx]]
        h.n_final_rays = int(partial.size) * n_rays
    # their weight as float32 (a factor the sweeps only read and multiply into their float64
    # sums: 8 bytes a pair instead of 16); the pairs of weight 0 (the leaf has the source behind
    # it, or all its own shadow rays are blocked: a third of the modern hall's) add nothing to
    # any sum and are left out
    weight = weight.astype(np.float32)
    keep = weight != 0
    kept = np.zeros(len(leaves), dtype=np.int64)  # per leaf
    has = np.nonzero(n_pairs > 0)[0]
    if has.size:
        kept[has] = np.add.reduceat(keep, offset[has], dtype=np.int64)
    some = kept > 0
    # the pairs' link as its position in receiver order (the gather plan's, so that a leaf's
    # pairs read their links side by side), int32 where it fits (half of int64's 8 bytes a pair)
    rank = np.empty(links.n_links, dtype=np.int32 if links.n_links < 2**31 else np.int64)
    order = receiver_order(links)
    rank[order] = np.arange(links.n_links, dtype=rank.dtype)
    link_index = rank[pk]
    del pk, pl, F  # the largest of the pass's arrays, before the kept pairs are copied out
    # "order": the receiver order, handed to the gather plan that follows (which sorts by the same
    # key) so that it is sorted once
    h.final_pairs = {"key": (id(links), links.n_links, n), "flat": flat, "leaves": leaves[some],
                     "starts": (np.cumsum(kept) - kept)[some], "link": link_index[keep], "weight": weight[keep],
                     "order": order}
    h.plan_key = None
    return n_made
