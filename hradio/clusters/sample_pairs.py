"""The cluster links' sample pairs as drjit kernels: the points on both ends, each pair's
form-factor kernel K, and the shadow rays of the pairs that are traced.

A cluster link's visibility is a kernel-weighted fraction over ``k`` random point pairs
(:meth:`hradio.clusters.links.ClusterSampling.evaluate`, Smits, Arvo & Greenberg 1994). For
each end of each link, point j of the link is drawn as :meth:`~hradio.clusters.links.
ClusterSampling._sample_points` draws it, from the same random numbers (:meth:`~hradio.
clusters.links.ClusterSampling._draws`, numpy's generator): on a cluster end, the node at the
draw's place in the cumulative weights of the cluster's nodes (largest i in [lo, hi - 1] with
cdf[i] <= target, a binary search per point: numpy's ``searchsorted(side="right") - 1`` clipped
to the range), on an element end the element itself; then the barycentric point
(1 - sqrt(u0), u1 sqrt(u0), sqrt(u0) (1 - u1)) of the node's triangle [m], with the node's
normal. Per pair, d = q - p and

    K = min(max(n_p . d, 0) max(-n_q . d, 0) / |d|^4, cap)   [1/m^2],

``cap`` the link's bound pi / max(A_R, A_S). Everything is float64 and spelt out operation by
operation in the order numpy used (its ``einsum`` over rows of three sums x0 y0 + x2 y2 first,
then x1 y1), and drjit does not fuse a product and a sum into one rounding, so the points and K
are the numpy version's bit for bit (tests/test_cluster_sampling.py). The rays then start from
the same points rounded to float32 (:class:`hradio.visibility.Visibility`), which the kernel
stores (float32 points and the node of each, not float64 points and normals: writing those took
three quarters of its time). The points stay in drjit between the kernel and the rays: the
numpy version spent two thirds of the modern hall's cluster-link evaluation making them and
their (n k, 3) copies (benchmarks/RESULTS.md, "speed5"). :func:`clamped_cosines` gives the
near links' mean cosines (:meth:`~hradio.clusters.links.ClusterSampling._mean_cosine`) their
per-patch terms the same way.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..backend import ensure_variant
from ..device_arrays import aligned as _aligned
from ..device_arrays import flat_upload


def _types():
    import mitsuba as mi

    ensure_variant()
    return mi


def _dot(a, b):
    """a . b of two (x, y, z) triples, summed (x + z) + y as numpy's einsum over rows of three."""
    return (a[0] * b[0] + a[2] * b[2]) + a[1] * b[1]


def clamped_cosines(node_normals, node, direction, row) -> np.ndarray:
    """max(n_node[i] . direction[row[i]], 0) (m,) float64 for the entries i, node normals
    (n, 3) and directions (r, 3) gathered inside one kernel (numpy made two (m, 3) copies of
    them first); the same values as numpy's einsum over rows of three (:func:`_dot`)."""
    import drjit as dr

    mi = _types()
    if len(node) == 0:
        return np.zeros(0)
    Float, UInt = mi.Float64, mi.UInt32
    normals = flat_upload(node_normals, Float, np.float64)  # once per node array, as the pairs' own
    towards = Float(_aligned(direction, np.float64).reshape(-1))
    at, of = UInt(_aligned(node, np.uint32)) * 3, UInt(_aligned(row, np.uint32)) * 3
    cos = dr.maximum(_dot([dr.gather(Float, normals, at + c) for c in range(3)],
                          [dr.gather(Float, towards, of + c) for c in range(3)]), 0.0)
    dr.eval(cos)
    return cos.numpy()


@dataclasses.dataclass(eq=False)
class EndSamples:
    """What :func:`sample_pairs` needs of one end of every link: its node id (negative: a
    cluster), for cluster ends the range [lo, hi) of the population's nodes to draw from, the
    population's cumulative weights ``cdf`` and nodes ``node`` (:class:`hradio.clusters.links.
    SamplePopulation`), and the draws: ``pick`` (one per point on a cluster end, in link order)
    with ``pick_start`` (n,) where each link's picks start, and ``u`` (n k, 2)."""

    ids: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    cdf: np.ndarray
    node: np.ndarray
    pick: np.ndarray
    pick_start: np.ndarray
    u: np.ndarray


def _points(end: EndSamples, k: int, corners):
    """(point, node): the point as three mi.Float64, and the node it lies on (mi.UInt32), one
    lane per (link, sample); ``corners`` the nodes' corners, uploaded flat (m * 9)."""
    import drjit as dr

    mi = _types()
    Float, UInt = mi.Float64, mi.UInt32
    n = len(end.ids)
    lane = dr.arange(UInt, n * k)
    link = lane // k
    sample = lane - link * k
    ids = dr.gather(mi.Int32, mi.Int32(_aligned(end.ids, np.int32)), link)
    cluster = ids < 0
    lo = dr.gather(UInt, UInt(_aligned(end.lo, np.uint32)), link, cluster)
    hi = dr.gather(UInt, UInt(_aligned(end.hi, np.uint32)), link, cluster)
    cdf = Float(_aligned(end.cdf, np.float64))
    c_lo = dr.gather(Float, cdf, lo, cluster)
    pick = Float(_aligned(end.pick, np.float64)) if len(end.pick) else Float(0.0)
    start = dr.gather(UInt, UInt(_aligned(end.pick_start, np.uint32)), link, cluster)
    target = c_lo + dr.gather(Float, pick, start + sample, cluster) * (dr.gather(Float, cdf, hi, cluster) - c_lo)
    # binary search: the largest i in [lo, hi - 1] with cdf[i] <= target (lo if none)
    a, b = UInt(lo), dr.select(cluster, hi - 1, lo)

    def body(a, b):
        mid = (a + b + 1) // 2
        below = dr.gather(Float, cdf, mid, a < b) <= target
        return dr.select(below, mid, a), dr.select(below, b, mid - 1)

    a, b = dr.while_loop(state=(a, b), cond=lambda a, b: a < b, body=body)
    node = UInt(dr.select(cluster, dr.gather(mi.Int32, mi.Int32(_aligned(end.node, np.int32)), a, cluster), ids))
    u = Float(_aligned(end.u, np.float64).reshape(-1))
    u0, u1 = dr.gather(Float, u, 2 * lane), dr.gather(Float, u, 2 * lane + 1)
    su = dr.sqrt(u0)
    w = (1 - su, u1 * su, su * (1 - u1))
    base = node * 9
    point = []
    for c in range(3):  # coordinates (trace-time loop)
        corner = [dr.gather(Float, corners, base + (3 * j + c)) for j in range(3)]
        point.append((corner[0] * w[0] + corner[1] * w[1]) + corner[2] * w[2])
    return point, node


def _normal(normals, node, Float):
    """The nodes' normals (three ``Float``) at ``node`` from the flat float64 upload ``normals``."""
    import drjit as dr

    mi = _types()
    return [Float(dr.gather(mi.Float64, normals, node * 3 + c)) for c in range(3)]


def _upload(node_vertices, node_normals):
    mi = _types()  # once per node array (hradio.device_arrays)
    return flat_upload(node_vertices, mi.Float64, np.float64), flat_upload(node_normals, mi.Float64, np.float64)


def end_points(end: EndSamples, k: int, node_vertices, node_normals) -> tuple[np.ndarray, np.ndarray]:
    """The points (n k, 3) float64 [m] of one end, and the normals (n k, 3) of their nodes, as
    numpy arrays: the points :func:`sample_pairs` makes (for checks against the numpy
    reference, :meth:`hradio.clusters.links.ClusterSampling._sample_points`)."""
    import drjit as dr

    mi = _types()
    corners, normals = _upload(node_vertices, node_normals)
    point, node = _points(end, k, corners)
    normal = _normal(normals, node, mi.Float64)
    dr.eval(*point, *normal)
    return np.stack([c.numpy() for c in point], axis=1), np.stack([c.numpy() for c in normal], axis=1)


@dataclasses.dataclass(eq=False)
class SamplePairs:
    """The k sample pairs of n links (lane l = link l // k): each pair's kernel ``K`` (n k,)
    float64 numpy, and for the rays the points rounded to float32 (mi.Float triples) and the
    nodes they lie on (mi.UInt32), evaluated; ``normals`` the nodes' normals, uploaded flat."""

    K: np.ndarray
    p: list
    node_p: object
    q: list
    node_q: object
    normals: object

    def transmitted(self, visibility, traced: np.ndarray) -> np.ndarray:
        """float32 (n k,): the rays' weight (:meth:`hradio.visibility.Visibility.transmitted`) of
        the pairs where ``traced``, 0 elsewhere; points and normals rounded to float32 as numpy
        rounds them."""
        import drjit as dr

        mi = _types()
        out = np.zeros(len(self.K), dtype=np.float32)
        index = np.flatnonzero(traced)
        if index.size == 0:
            return out
        lanes = mi.UInt32(_aligned(index, np.uint32))
        ends = []
        for point, node in ((self.p, self.node_p), (self.q, self.node_q)):
            ends.append(mi.Vector3f(*(dr.gather(mi.Float, c, lanes) for c in point)))
            ends.append(mi.Vector3f(*_normal(self.normals, dr.gather(mi.UInt32, node, lanes), mi.Float)))
        out[index] = visibility.transmitted_arrays(*ends)
        return out


def sample_pairs(receiver: EndSamples, source: EndSamples, k: int, cap: np.ndarray, node_vertices,
                 node_normals) -> SamplePairs:
    """The k sample pairs of each link (module docstring): ``receiver`` and ``source`` its ends,
    ``cap`` (n,) each link's bound of K [1/m^2], ``node_vertices`` (m, 3, 3) and ``node_normals``
    (m, 3) the hierarchy's nodes."""
    import drjit as dr

    mi = _types()
    Float = mi.Float64
    corners, normals = _upload(node_vertices, node_normals)
    p, node_p = _points(receiver, k, corners)
    q, node_q = _points(source, k, corners)
    n_p, n_q = _normal(normals, node_p, Float), _normal(normals, node_q, Float)
    d = [q[c] - p[c] for c in range(3)]
    r2 = dr.maximum(_dot(d, d), 1e-300)
    K = dr.maximum(_dot(n_p, d), 0.0) * dr.maximum(-_dot(n_q, d), 0.0) / (r2 * r2)
    lane = dr.arange(mi.UInt32, len(receiver.ids) * k)
    K = dr.minimum(K, dr.gather(Float, Float(_aligned(cap, np.float64)), lane // k))
    # the rays need the points in float32 only (stored so: a third of the kernel's time went to
    # writing them in float64) and the normals of their nodes
    p32, q32 = [mi.Float(c) for c in p], [mi.Float(c) for c in q]
    dr.eval(K, *p32, node_p, *q32, node_q)
    return SamplePairs(K.numpy(), p32, node_p, q32, node_q, normals)
