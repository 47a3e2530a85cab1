"""The gather of hierarchical radiosity: the irradiance every node receives over the links.

Hanrahan, Salzman & Aupperle (1991), procedure ``GatherRad``: a link r <- s adds F_rs S_rs to
the irradiance H [W/m^2] of its receiver r, S_rs the radiosity the link transports (the exposed
radiosity Bx of the source, or where s has children the link-weighted mean of theirs). Where r
has children, each child k also gets its share (w_lk - pw_k) of it, from the link's child
weights and the children's exposures (:mod:`hradio.exposure`), so that after the push
(:func:`hradio.hierarchy.pushpull.push`) child k receives w_lk F_rs S_rs and the link's power
A_r F_rs S_rs is kept. After the final gather (:mod:`hradio.hierarchy.final_gather`) the
flattened links gather leaf by leaf instead.

The gather is a fixed sparse linear map from Bx to H for given links; :func:`gather_plan`
builds its index and weight arrays once (cached until the links or the tree change) and
:func:`irradiance` applies it to every colour channel at once, as row sums of sparse matrices
over the links in receiver order (:mod:`hradio.sparse_rows`, a drjit kernel: the links a node
gathers over are read side by side), and :func:`outgoing` its transpose: what each leaf, as a source, gives away over the links.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..sparse_rows import SparseRows
from .links import Links
from .nodes import Hierarchy
from .pushpull import pull_transpose, push, push_transpose


def receiver_order(links: Links) -> np.ndarray:
    """(n_links,) int64 the links' indices sorted by receiver (stable): the order in which the
    gather plan holds them, so that the links one node gathers over sit side by side."""
    return np.argsort(links.receiver, kind="stable")


@dataclasses.dataclass(eq=False)
class GatherPlan:
    """The gather as fixed sparse maps (:func:`gather_plan`), the links by position in receiver
    order (:func:`receiver_order`; position p is link ``order[p]``).

    source : :class:`~hradio.sparse_rows.SparseRows` (positions x nodes): S_l, the radiosity
        each link transports, from the nodes' Bx (weight 1 on its source, or a_lk on the
        source's four children; float32 weights)
    form_factor : (n_links,) float64 F of every position
    receive : SparseRows (nodes x positions): what each node gathers before the push from
        c_l = F_l S_l: 1 at its receiver, (w_lk - pw_k) at the receiver's children
    final : SparseRows (leaves x positions) of the final gather's pairs, or None before it
    """

    source: SparseRows
    form_factor: np.ndarray
    receive: SparseRows
    final: SparseRows | None


def gather_plan(h: Hierarchy, links: Links) -> GatherPlan:
    """How the sweep gathers: c_l = F_l S_l, then (target node, link, weight) entries, and
    the final gather's (leaf, link, weight) pairs, stored leaf-major and summed per leaf
    (None before the final gather); links by position in receiver order (:class:`GatherPlan`).

    S_l, the radiosity link l transports: the exposed radiosity Bx of its source s, or where
    s has children, sum_k a_lk Bx[s_k] with a_lk proportional to the link's source weights
    times the children's exposures (:class:`~hradio.hierarchy.links.Links`); a sparse map of one
    entry (weight 1) or four (the a_lk) per link.
    Receivers: every link adds c_l to its receiver r. Where r has children, child k also gets
    (w_lk - pw_k) c_l, w_lk = 4 cw_lk e_k / sum_j cw_lj e_j from the link's child weights
    cw and the children's exposures e, pw_k the child's push weight: with the push that
    follows, child k receives w_lk c_l from this link, and sum_k A_k w_lk = A_r keeps the
    link's power. Cached until the links or the tree change."""
    key = (id(links), links.n_links, h.tree.n_nodes)
    if h.plan_key == key:
        return h.plan
    h.plan = h.plan_key = None  # the stale plan's bytes are free before the new one's are taken
    fc_all = h.tree.first_child
    n_l = links.n_links
    final = h.final_pairs
    if final is not None and final["key"] != key:
        final = h.final_pairs = None  # links or tree changed since the final gather
    # the final gather sorted the same links by receiver already: its order, once (then dropped)
    order = final.pop("order", None) if final is not None else None
    order = receiver_order(links) if order is None else order
    # sources
    s = links.source[order]
    fs = fc_all[s]
    inner_s = np.nonzero(fs >= 0)[0]
    skids = fs[inner_s, None] + np.arange(4)
    es = h.exposure[skids]
    a = h.slots(s[inner_s], links.source_weight[order[inner_s]]) * es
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
    # the source map's rows: 1 entry (the source itself) or 4 (its children, weights a)
    per = np.where(leaf_like, 1, 4).astype(np.int32)  # entries < 2^31 (4 per link at most, ids are int32)
    first = np.cumsum(per, dtype=np.int32) - per
    columns = np.empty(int(per.sum()), dtype=np.int32)
    # int32 indices and float32 weights a (read-only factors of the float64 sums): half the bytes
    weights = np.ones(len(columns), dtype=np.float32)
    columns[first[leaf_like]] = s[leaf_like]
    at = first[inner_s[use], None] + np.arange(4)
    columns[at], weights[at] = skids[use], a[use]
    source = SparseRows(None, first, columns, weights, h.tree.n_nodes)
    # receivers
    r = links.receiver[order]
    fc = fc_all[r]
    flat = final["flat"][order] if final is not None else np.zeros(n_l, dtype=bool)
    inner = np.nonzero((fc >= 0) & ~flat)[0]
    kids = fc[inner, None] + np.arange(4)  # (m, 4)
    cw = h.slots(r[inner], links.child_weight[order[inner]]) * h.exposure[kids]
    total = cw.sum(axis=1, keepdims=True)
    w = np.where(total > 0, 4.0 * cw / np.where(total > 0, total, 1.0), h.push_weight[kids])
    delta = (w - h.push_weight[kids]).ravel()
    keep = delta != 0
    own = np.nonzero(~flat)[0]
    # indices as int32 (node and link ids fit: hradio.hierarchy.links.node_ids), half of int64's bytes
    target = np.concatenate([r[own], kids.ravel()[keep]]).astype(np.int32)
    link = np.concatenate([own, np.repeat(inner, 4)[keep]]).astype(np.int32)
    weight = np.concatenate([np.ones(len(own)), delta[keep]])
    h.plan_key = key
    h.plan = GatherPlan(source=source, form_factor=links.form_factor[order],
                        receive=SparseRows.from_entries(target, link, weight, n_l),
                        final=None if final is None else SparseRows(final["leaves"], final["starts"], final["link"],
                                                                     final["weight"], n_l))
    return h.plan


def irradiance(h: Hierarchy, links: Links, Bx: np.ndarray | None = None):
    """Gather + push: the irradiance H (n_nodes, C) [W/m^2, area mean] every node receives
    over the element ``links`` from the exposed radiosity ``Bx`` (n_nodes, C) (default the
    current one, C = 3 colour channels; any C: the sweeps add the closure probe's column),
    plus what its ancestors received. The sums run as drjit kernels
    (:meth:`~hradio.sparse_rows.SparseRows.apply`); :func:`irradiance_reference` is the numpy oracle."""
    return _irradiance(h, links, Bx, reference=False)


def irradiance_reference(h: Hierarchy, links: Links, Bx: np.ndarray | None = None):
    """:func:`irradiance` with the sums in numpy (:meth:`~hradio.sparse_rows.SparseRows.apply_reference`):
    the same values to float64 round-off (the order of the additions)."""
    return _irradiance(h, links, Bx, reference=True)


def _irradiance(h: Hierarchy, links: Links, Bx, *, reference: bool):
    n = h.tree.n_nodes
    Bx = h.Bx if Bx is None else Bx
    plan = gather_plan(h, links)
    # c_l = F_l S_l, every channel (and probe column) at once (the kernel's sums times F_l in it)
    if reference:
        contrib = plan.source.apply_reference(Bx)
        contrib *= plan.form_factor[:, None]
    else:
        contrib = plan.source.apply(Bx, scale=plan.form_factor)
    H = np.zeros((n, Bx.shape[1]))
    for part in (plan.receive, plan.final):
        if part is not None:  # the final gather's pairs: one row per leaf, its pairs leaf-major
            H[part.rows] += part.apply_reference(contrib) if reference else part.apply(contrib)
    return push(h, H)


def outgoing(h: Hierarchy, links: Links, weight: np.ndarray) -> np.ndarray:
    """The transpose of :func:`irradiance`: per node, the derivative of sum_l weight_l H_l (H
    what the leaves gather from the exposed radiosity Bx, ``weight`` (n_nodes,) given at the
    leaves, e.g. A ce for the power they receive) by the node's own Bx; its leaf rows are set.
    With ``weight`` = A_r ce_r, a leaf's value over its exposed area A e is its outgoing sum
    sum_r A_r F_rs ce_r / (A_s e_s) of form factors over the element links: the share of
    what it sends out that they deliver (Cohen & Wallace 1993, ch. 2: sum_r A_r F_rs = A_s in
    an enclosure, by reciprocity A_r F_rs = A_s F_sr)."""
    U = np.where(h.tree.first_child < 0, weight, 0.0)
    push_transpose(h, U)
    plan = gather_plan(h, links)
    lam = np.zeros(links.n_links)  # what a unit c_l is worth
    for part in (plan.receive, plan.final):
        if part is not None:
            lam += part.apply_transpose(U[part.rows])
    G = plan.source.apply_transpose(plan.form_factor * lam)
    return pull_transpose(h, G)
