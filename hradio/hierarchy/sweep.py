"""One Jacobi sweep of hierarchical radiosity: gather, push, leaf update.

Hanrahan, Salzman & Aupperle (1991), ``SolveSystem``: the irradiance H [W/m^2] of every node
from the current exposed radiosity over the element links (:func:`hradio.hierarchy.gather.irradiance`,
with the push) plus what the cluster links deliver, scaled by the closure
(:mod:`hradio.hierarchy.closure`; the cluster links transport each leaf's radiosity times its
source scale), plus the direct light of the sources that are not area
emitters (``h.direct``, :mod:`hradio.direct_light`, exact, so not scaled by the closure); then
every leaf's B = E + rho H (W/m^2) and its exposed
radiosity Bx = E + rho H / e (e its exposed fraction). The inner nodes follow by the pull
(:func:`hradio.hierarchy.pushpull.pull`), which the caller applies after any mixing
(:mod:`hradio.solvers.acceleration`).
"""

from __future__ import annotations

import numpy as np

from .closure import close
from .gather import irradiance
from .links import Links
from .nodes import Hierarchy
from .pushpull import push


def closed_parts(h: Hierarchy, H: np.ndarray, extra: np.ndarray | None):
    """The leaves' (element, cluster) irradiance (n_leaves, C) each, the leaf order of
    ``np.flatnonzero(tree.first_child < 0)``: ``H`` (n_nodes, C), the element links' pushed
    irradiance, and the cluster links' ``extra`` (n_nodes, C, pushed in place), each scaled by
    its closure (:func:`~hradio.hierarchy.closure.set_closure`, where it is set for this tree);
    the cluster part is None without ``extra``."""
    leaf = np.flatnonzero(h.tree.first_child < 0)  # rows by take along axis 0: faster than a mask's
    closure = h.closure if h.closure is not None and h.closure.shape[1] == h.tree.n_nodes else None
    He = H.take(leaf, axis=0)
    if closure is not None:
        He = He * closure[0].take(leaf)[:, None]
    if extra is None:
        return He, None
    Hc = push(h, extra).take(leaf, axis=0)  # pushed in place: the cluster gather made it for this sweep
    if closure is not None:
        Hc = Hc * closure[1].take(leaf)[:, None]
    return He, Hc


def closed_irradiance(h: Hierarchy, H: np.ndarray, extra: np.ndarray | None, calibration=None) -> np.ndarray:
    """``H`` (n_nodes, C) with its leaf rows set to the element links' closed irradiance plus the
    cluster links' (:func:`closed_parts`), as ``calibration`` (a
    :class:`~hradio.hierarchy.calibration.Calibration` measured for this tree) scales them; returns H."""
    leaf = np.flatnonzero(h.tree.first_child < 0)
    He, Hc = closed_parts(h, H, extra)
    if Hc is not None:
        if calibration is not None and calibration.n_nodes == h.tree.n_nodes:
            He = calibration.apply(He, Hc)
        else:
            He = He + Hc
    H[leaf] = He
    return H


def sweep(h: Hierarchy, links: Links, extra: np.ndarray | None = None, probe=None, Bx: np.ndarray | None = None):
    """One Jacobi sweep of gather + push: returns the new (B, Bx) (n_nodes, 3) with the leaf
    rows set; :func:`~hradio.hierarchy.pushpull.pull` fills the inner nodes (the caller may mix the leaves first).
    ``extra``: irradiance (n_nodes, 3) gathered elsewhere (cluster links; pushed in place).
    ``probe``: (Bx1, cluster) of the furnace probe (:func:`~hradio.hierarchy.closure.uniform_state`'s exposed
    radiosity and the :class:`~hradio.hierarchy.closure.ClusterProbe` of the cluster links, or None
    without clustering): the element links gather it as a fourth column of this sweep's own
    gather (a third of a gather instead of a whole one), :func:`~hradio.hierarchy.closure.close`
    then sets the closure this sweep already uses; its figures are left in ``closure_stats``. ``Bx``: the exposed radiosity the links transport (default the
    current ``h.Bx``)."""
    t = h.tree
    n = t.n_nodes
    if probe is None:
        H = irradiance(h, links, Bx)
    else:
        Bx1, cluster = probe
        H = irradiance(h, links, Bx=np.concatenate([h.Bx, Bx1[:, :1]], axis=1))
        # a uniform Bx1 has equal channels, so one column is the probe's (set_closure takes
        # the max over channels)
        h.closure_stats = close(h, links, H[:, 3:], cluster)
        H = H[:, :3]
    leaf = np.flatnonzero(t.first_child < 0)  # rows by take along axis 0: faster than a mask's
    H_leaf = closed_irradiance(h, H, extra, h.calibration).take(leaf, axis=0)
    h.ensure_direct()
    H_leaf = H_leaf + h.direct.take(leaf, axis=0)
    e = h.exposure
    E, rho = h.nodes.emission.take(leaf, axis=0), h.nodes.reflectance.take(leaf, axis=0)
    B = np.zeros((n, 3))
    Bx = np.zeros((n, 3))
    B[leaf] = E + rho * H_leaf
    el = e[leaf, None]
    Bx[leaf] = E + rho * H_leaf / np.where(el > 0, el, 1.0)
    return B, Bx
