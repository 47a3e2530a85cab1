"""Batched drjit kernels for triangle form factors: point-to-triangle and triangle-to-triangle.

``point_to_triangle`` evaluates the closed form of :mod:`hradio.formfactor.pointpolygon` (Lambert's
contour integral, Baum, Rushmeier and Winget 1989) for whole arrays of receiver points against
one source triangle each. The source is clipped to each point's hemisphere without branches: a
triangle cut by a plane keeps at most four corners (Sutherland-Hodgman); every edge is cut to
its part above the plane with ``dr.select``, and the single closing edge, which lies in the
tangent plane, runs from the exit point to the entry point.

``triangle_form_factors`` gives the unoccluded F from receiver triangle i to source triangle i
for n pairs, F_rs = 1/A_r int_{A_r} F_dA->s dA, the receiver integrated by quadrature (far and
mid pairs) or both boundaries by the double contour integral (near pairs):

1. *Classification* (:mod:`hradio.formfactor.classification`: one drjit kernel, then
   ``np.nonzero`` per class): ``zero`` pairs (the source has nothing above the receiver's plane
   or the receiver nothing in front of the source's plane: coplanar, identical and back-facing
   pairs) get F = 0 exactly; ``far`` pairs (the gap from the receiver's bounding sphere to the
   source triangle is at least ``far_ratio`` receiver diameters), ``mid`` pairs (at least
   ``mid_ratio`` diameters) and ``near`` pairs (all others: shared edges and corners, close
   neighbours).
2. *Rule kernel*: one drjit kernel over the gathered far pairs (Dunavant's degree-5 rule on the
   receiver, the closed form at each of its 7 points) and one over the mid pairs (the same rule
   on the receiver's 4 midpoint children, 28 points). The embedded degree-2 rule gives the error
   estimate ``|F_5 - F_2|`` for free. A far or mid receiver that crosses the source's plane is
   first clipped to the source's front (F_dA->s is 0 behind it, a kink the rule would not see)
   and the rule runs on its one or two pieces.
3. *Near pairs* (``near_method``):

   - ``"contour_or_adaptive"`` (default; the dense solver): the double contour integral of
     :mod:`hradio.formfactor.contour` at 24 Gauss-Legendre points per edge piece, its estimate
     the difference with 12; the pairs whose estimate exceeds ``max(near_rtol F, NEAR_ATOL)``
     again at 48 (against 24), then 96 (against 48), each stage one launch over the pairs left;
     the few left after that (small F, where the logarithms cancel to F) by the adaptive scheme
     below to ``near_rtol * FALLBACK_RTOL_FACTOR``. The adaptive scheme alone is not enough for
     the oracle: on pairs that touch at a small angle (nearly folded, normals 110 to 180 degrees
     apart) F_dA->s has features as thin as the angle reaching into the shared corners, the
     same shape at every subdivision level, so a parent and its children agree while both miss
     them and the estimate accepts a wrong value. The contour integral has no such features: its
     inner integral is closed and the outer one's end-point singularities (``u ln u``) are
     fixed by the geometry, not by the angle.
   - ``"adaptive"``: the receiver clipped to the source's front and split under the source's
     edges (:func:`~hradio.formfactor.polygon.split_under_edges`), then integrated by the
     scheme of :mod:`hradio.formfactor.quadrature` with the rule kernel to ``near_rtol``, each
     level one drjit launch over all open sub-triangles. The thin features of a nearly folded
     pair or a small gap then run along piece boundaries, yet as thin, so the estimate can still
     miss ``near_rtol`` there (benchmarks/RESULTS.md, "cleanup"): not for the oracle; it warns.
   - ``"contour"`` (the hierarchy's links): the contour integral at 12 points (against 6), one
     launch at a fixed cost per pair.
4. Scatter back into the (n,) result.

Precision: kernels compute in double precision (``mi.Float64`` of the current variant). The
contour sum of a small far triangle cancels to about ``size / distance`` of its terms, so float32
would lose the 1e-5 relative accuracy the dense solver needs. Results are numpy float64.

Accuracy (tests/test_formfactor.py and tests/test_formfactor_folded.py check the targets): far
and mid pairs against the adaptive numpy reference (rtol 1e-9) below 1e-6 relative; near pairs,
touching or not, folded or not, to ``near_rtol`` (1e-5) against a 20-digit contour integral.
The figures by fold angle, before and after the contour stage, are in benchmarks/RESULTS.md
("quadrature"; ``benchmarks/formfactor_accuracy.py``).

Throughput on 2 CPU cores (llvm_ad_rgb, warm kernels, whole call including classification):
far pairs 3-6 million per second, mid pairs 1-4 million; near pairs: see benchmarks/RESULTS.md.

Constants are Python literals fixed at import (the rule's points and weights, pi), so each kernel
compiles once per process and variant; drjit reuses it for every array size.
"""

from __future__ import annotations

import warnings

import numpy as np

from ..backend import ensure_variant
from ..device_arrays import aligned as _aligned
from ..device_arrays import flat_upload
from ..errors import HradioWarning
from ..registry import check_choice
from .contour import contour_form_factors
from .classification import FAR_RATIO, MID_RATIO, PairClasses, classify_corners
from .polygon import clip_triangles, split_under_edges
from .quadrature import integrate_receiver
from .rules import DUNAVANT_5, TriangleRule, subdivided

#: Receiver rule of mid pairs: Dunavant's degree-5 rule on the 4 midpoint children.
MID_RULE = subdivided(DUNAVANT_5, 1)
#: Relative tolerance of near pairs: of the contour integral's estimate, and of the adaptive
#: quadrature (whose own estimate can miss it on nearly folded pairs: module docstring, step 3).
NEAR_RTOL = 1e-5
#: Absolute tolerance of the near-pair quadrature (form factors below it are not refined).
NEAR_ATOL = 1e-12
#: ``near_method="contour_or_adaptive"``: the contour integral's Gauss-Legendre points on each
#: piece of an edge, and the lower order whose difference with it is the pair's error estimate,
#: one stage after the other, each for the pairs whose estimate missed the tolerance before.
CHECKED_CONTOUR_POINTS = ((24, 12), (48, 24), (96, 48))
#: ``near_method="contour_or_adaptive"``: the pairs whose contour estimate misses ``near_rtol`` at
#: every stage are integrated adaptively to ``near_rtol`` times this factor. Those pairs are few
#: (of small F, where the contour's logarithms cancel to F) and the adaptive scheme's own
#: estimate can be fooled where a pair touches at a small angle, so they get a tighter tolerance.
FALLBACK_RTOL_FACTOR = 1e-2


def _types():
    import mitsuba as mi

    ensure_variant()
    return mi.Float64, mi.Vector3d


def _index(idx: np.ndarray):
    """int numpy indices -> mi.UInt32 (aligned copy)."""
    import mitsuba as mi

    _types()
    return mi.UInt32(_aligned(idx, np.uint32))


def _vec(a: np.ndarray):
    """(..., 3) numpy -> mi.Vector3d over the leading axes (flattened): one aligned contiguous
    upload, the x, y, z columns gathered inside the kernels that use them (three strided numpy
    copies cost more than the kernels they fed: measured 2.5 of the Cornell box's 5.9 s of link
    evaluation at eps 1e-6)."""
    return _strided(np.asarray(a, dtype=np.float64).reshape(-1, 3), 1)[0]


def _triangle_vecs(tri: np.ndarray):
    """(n, 3, 3) numpy -> [mi.Vector3d] * 3, corners 0, 1, 2 (see :func:`_vec`)."""
    return _strided(np.asarray(tri, dtype=np.float64).reshape(-1, 9), 3)


def _strided(rows: np.ndarray, m: int):
    """(n, 3 m) float64 rows -> m mi.Vector3d, vector k from columns 3k .. 3k + 2."""
    import drjit as dr
    import mitsuba as mi

    Float, _ = _types()
    return _gathered(Float(_aligned(np.ascontiguousarray(rows).reshape(-1))), dr.arange(mi.UInt32, rows.shape[0]), m)


def _gathered(flat, row, m: int):
    """m mi.Vector3d from rows ``row`` (mi.UInt32) of ``flat``, an uploaded (rows, 3 m) float64
    array: vector k from columns 3k .. 3k + 2. Lazy gathers, fused into the kernels that use
    them (node arrays are uploaded once and read per pair this way)."""
    import drjit as dr

    Float, vec = _types()
    base = row * (3 * m)
    return [vec(*(dr.gather(Float, flat, base + (3 * k + c)) for c in range(3))) for k in range(m)]


def _edge_term(a, b, n):
    """``n . (b x a) / |b x a| * angle(a, b)`` (0 for a degenerate edge)."""
    import drjit as dr

    c = dr.cross(b, a)
    s = dr.norm(c)
    ratio = dr.select(s > 0, dr.atan2(s, dr.dot(a, b)) / s, 0)
    return dr.dot(n, c) * ratio


def point_to_triangle_dr(x, n, v0, v1, v2, n_s):
    """drjit closed form: F from points ``x`` (normals ``n``) to triangles ``v0 v1 v2``.

    All arguments are ``mi.Vector3d`` arrays of equal width (or width 1); ``n_s`` is the
    triangle's front normal (any length). Returns ``mi.Float64`` in [0, 1].
    """
    import drjit as dr

    Float = type(x.x)
    vec = type(x)
    r = [v0 - x, v1 - x, v2 - x]
    d = [dr.dot(n, ri) for ri in r]  # height of each corner above the tangent plane
    inside = [di > 0 for di in d]
    total = Float(0)
    exit_point, entry_point = vec(0), vec(0)
    crosses = dr.zeros(type(inside[0]), 1)
    for i in range(3):  # the three edges (trace-time loop: no Python loop over data)
        j = (i + 1) % 3
        cuts = inside[i] ^ inside[j]
        t = dr.select(cuts, d[i] / (d[i] - d[j]), 0)
        cut = dr.fma(r[j] - r[i], t, r[i])  # where edge ij pierces the tangent plane
        a = dr.select(inside[i], r[i], cut)
        b = dr.select(inside[j], r[j], cut)
        total += dr.select(inside[i] | inside[j], _edge_term(a, b, n), 0)
        exit_point = dr.select(inside[i] & ~inside[j], cut, exit_point)
        entry_point = dr.select(~inside[i] & inside[j], cut, entry_point)
        crosses |= cuts
    # Closing edge of the clipped polygon, in the tangent plane, exit -> entry.
    total += dr.select(crosses, _edge_term(exit_point, entry_point, n), 0)
    front = dr.dot(n_s, x - v0) > 0  # the source's front must face the point
    return dr.select(front, dr.clip(total * (0.5 / dr.pi), 0, 1), 0)


def point_to_triangle(points, normals, triangles) -> np.ndarray:
    """Form factor from differential areas to triangles, one triangle per point (drjit kernel).

    Parameters
    ----------
    points, normals : (n, 3) array
        Receiver points and their normals (normalised here).
    triangles : (n, 3, 3) array
        Source triangles; the front is the counter-clockwise winding normal.

    Returns
    -------
    (n,) float64 in [0, 1], clipped to each point's hemisphere; 0 behind the triangle.
    """
    import drjit as dr

    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    x, n = _vec(points), dr.normalize(_vec(normals))
    v0, v1, v2 = _triangle_vecs(tri)
    f = point_to_triangle_dr(x, n, v0, v1, v2, dr.cross(v1 - v0, v2 - v0))
    dr.eval(f)
    return np.array(f.numpy(), dtype=np.float64)


def node_child_form_factors(node_vertices, node_normals, receiver, source) -> tuple[np.ndarray, np.ndarray]:
    """Point form factors of the pairs ``receiver[i]`` <- ``source[i]`` (indices into the node
    triangles ``node_vertices`` (m, 3, 3) and their unit normals (m, 3)) one level down, as the
    hierarchy's links need them (:mod:`hradio.hierarchy.links`):

    - ``at_receiver_children`` (n, 4): F from the centroids of the receiver's four midpoint
      children (barycentric (2/3, 1/6, 1/6) and permutations, then (1/3, 1/3, 1/3)), with the
      receiver's normal, to the source triangle;
    - ``to_source_children`` (n, 4): F from the receiver's centroid to the source's four
      midpoint children (corner children at vertices 0, 1, 2, then the middle one).

    :func:`point_to_triangle` of the same points and triangles to rounding; the corners are
    gathered inside one kernel from the node arrays instead of (4n, 3, 3) arrays built in numpy.
    """
    import drjit as dr

    receiver = np.asarray(receiver, dtype=np.int64).ravel()
    source = np.asarray(source, dtype=np.int64).ravel()
    n = receiver.shape[0]
    Float, _ = _types()
    flat = _node_corners(node_vertices, Float)
    if n == 0:
        return np.zeros((0, 4)), np.zeros((0, 4))
    ri, si = _index(receiver), _index(source)
    r0, r1, r2 = _gathered(flat, ri, 3)
    s0, s1, s2 = _gathered(flat, si, 3)
    normals = flat_upload(node_normals, Float, np.float64, check=lambda a: np.reshape(a, (-1, 3)))
    nr = dr.normalize(_gathered(normals, ri, 1)[0])
    cross_s = dr.cross(s1 - s0, s2 - s0)
    a, b = 2.0 / 3.0, 1.0 / 6.0
    points = [r0 * a + r1 * b + r2 * b, r0 * b + r1 * a + r2 * b, r0 * b + r1 * b + r2 * a, (r0 + r1 + r2) / 3.0]
    at_children = [point_to_triangle_dr(x, nr, s0, s1, s2, cross_s) for x in points]
    m01, m12, m20 = (s0 + s1) / 2, (s1 + s2) / 2, (s2 + s0) / 2
    xr = (r0 + r1 + r2) / 3.0
    to_children = [point_to_triangle_dr(xr, nr, c0, c1, c2, dr.cross(c1 - c0, c2 - c0))
                   for c0, c1, c2 in ((s0, m01, m20), (m01, s1, m12), (m20, m12, s2), (m01, m12, m20))]
    dr.eval(*at_children, *to_children)
    return (np.stack([np.asarray(f.numpy(), dtype=np.float64) for f in at_children], axis=1),
            np.stack([np.asarray(f.numpy(), dtype=np.float64) for f in to_children], axis=1))


def _rule_kernel_unrolled(r0, r1, r2, s0, s1, s2, rule: TriangleRule):
    """The same integral with the rule unrolled: one lane per pair, every rule point traced
    in it (fewer memory reads per pair; faster for large batches, see _rule_kernel)."""
    import drjit as dr

    n_r = dr.normalize(dr.cross(r1 - r0, r2 - r0))
    n_s = dr.cross(s1 - s0, s2 - s0)
    high = dr.zeros(type(r0.x), 1)
    low = dr.zeros(type(r0.x), 1)
    low_weights = rule.low_weights if rule.low_weights is not None else rule.weights
    for (b0, b1, b2), w, w_low in zip(rule.barycentric, rule.weights, low_weights):
        x = r0 * float(b0) + r1 * float(b1) + r2 * float(b2)
        f = point_to_triangle_dr(x, n_r, s0, s1, s2, n_s)
        high += float(w) * f
        if w_low != 0.0:
            low += float(w_low) * f
    return high, low


def _rule_kernel(r0, r1, r2, s0, s1, s2, rule: TriangleRule):
    """Receiver-rule integral of the closed form; returns (F, F_low) as drjit arrays.

    One lane per (pair, rule point): the closed form is traced once whatever the rule's size
    (unrolling it per point made the Python-side tracing, not the kernel, the cost of small
    batches), and ``dr.block_sum`` adds each pair's points. From ``RULE_LANES_MAX_PAIRS`` pairs
    on, the unrolled kernel is used: each lane then reads its pair's corners once instead of
    once per point (measured on 2 cores: 2,000 pairs 5 ms against 31 ms unrolled, 200,000 pairs
    0.095 s against 0.103 s, 1,000,000 pairs 0.60 s against 0.37 s)."""
    import drjit as dr

    n = max(dr.width(v) for v in (r0, r1, r2, s0, s1, s2))
    if n >= RULE_LANES_MAX_PAIRS:
        return _rule_kernel_unrolled(r0, r1, r2, s0, s1, s2, rule)

    Float = type(r0.x)
    UInt32 = dr.uint32_array_t(Float)
    p = rule.n_points
    b0, b1, b2, w, w_low = _rule_arrays(rule, Float)
    lane = dr.arange(UInt32, n * p)
    pair = lane // p
    point = lane - pair * p
    R0, R1, R2, S0, S1, S2 = (dr.gather(type(v), v, pair) if dr.width(v) > 1 else v for v in (r0, r1, r2, s0, s1, s2))
    x = R0 * dr.gather(Float, b0, point) + R1 * dr.gather(Float, b1, point) + R2 * dr.gather(Float, b2, point)
    n_r = dr.normalize(dr.cross(R1 - R0, R2 - R0))
    f = point_to_triangle_dr(x, n_r, S0, S1, S2, dr.cross(S1 - S0, S2 - S0))
    high = dr.block_sum(f * dr.gather(Float, w, point), p)
    low = dr.block_sum(f * dr.gather(Float, w_low, point), p)
    return high, low


#: Batches of at least this many pairs use the unrolled receiver-rule kernel (see _rule_kernel).
RULE_LANES_MAX_PAIRS = 200_000
_RULE_ARRAYS: dict = {}


def _rule_arrays(rule: TriangleRule, Float):
    """The rule's barycentric columns, weights and low weights as (aligned) drjit arrays, cached."""
    low = rule.low_weights if rule.low_weights is not None else rule.weights
    key = (rule.name, rule.barycentric.tobytes(), rule.weights.tobytes(), low.tobytes(), Float)
    if key not in _RULE_ARRAYS:
        cols = [rule.barycentric[:, 0], rule.barycentric[:, 1], rule.barycentric[:, 2], rule.weights, low]
        _RULE_ARRAYS[key] = tuple(Float(_aligned(c)) for c in cols)
    return _RULE_ARRAYS[key]


def _pair_corners(rv: np.ndarray, sv: np.ndarray):
    """The six corner arrays (receiver 0-2, source 0-2) of all pairs as mi.Vector3d."""
    return [*_triangle_vecs(rv), *_triangle_vecs(sv)]


def classify_pairs(
    receivers: np.ndarray,
    sources: np.ndarray,
    *,
    far_ratio: float = FAR_RATIO,
    mid_ratio: float = MID_RATIO,
) -> PairClasses:
    """Split pairs into zero / far / mid / near (:mod:`hradio.formfactor.classification`);
    one drjit kernel."""
    rv = _as_triangles(receivers, "receivers")
    sv = _as_triangles(sources, "sources")
    return classify_corners(_pair_corners(rv, sv), far_ratio, mid_ratio)


def _as_triangles(a, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim != 3 or arr.shape[1:] != (3, 3):
        raise ValueError(
            f"{name} must be an (n, 3, 3) array of triangle corners (pair, corner, xyz); got "
            f"shape {arr.shape}."
        )
    if not np.all(np.isfinite(arr)):
        bad = np.nonzero(~np.all(np.isfinite(arr), axis=(1, 2)))[0][:10].tolist()
        raise ValueError(f"{name} has non-finite corners in triangle(s) {bad}.")
    return arr


def _node_corners(node_vertices, Float):
    """The nodes' corners (m, 3, 3) float64 as one flat ``Float`` upload, checked
    (:func:`_as_triangles`) and made once per node array (:func:`hradio.device_arrays.flat_upload`)."""
    return flat_upload(node_vertices, Float, np.float64, check=lambda a: _as_triangles(a, "node_vertices"))


def _rule_average(receiver_corners, source_corners, rule: TriangleRule):
    """Rule average of F_dA->s over receiver triangles: (high, low) numpy float64 arrays."""
    import drjit as dr

    high, low = _rule_kernel(*receiver_corners, *source_corners, rule)
    dr.eval(high, low)
    return high.numpy(), low.numpy()


def _unit_normals(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit winding normals (m, 3) and twice the areas (m,) of triangles (m, 3, 3)."""
    v = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(v, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(length[:, None] > 0, v / length[:, None], 0.0), length


def _front_pieces(rv: np.ndarray, sv: np.ndarray, *, under_source_edges: bool = False):
    """Receivers clipped to the front of their source's plane: pieces, owner, area weights;
    with ``under_source_edges`` also split under the source's edges (``split_under_edges``)."""
    n_r, twice_area = _unit_normals(rv)
    n_s, _ = _unit_normals(sv)
    pieces, owner = clip_triangles(rv, sv[:, 0], n_s)
    if under_source_edges:
        pieces, owner = split_under_edges(pieces, owner, n_r, sv)
    e1, e2 = pieces[:, 1] - pieces[:, 0], pieces[:, 2] - pieces[:, 0]
    weights = np.einsum("pk,pk->p", np.cross(e1, e2), n_r[owner]) / twice_area[owner]
    return pieces, owner, weights


def triangle_form_factors_with_error(receiver_vertices, source_vertices,
                                     **options) -> tuple[np.ndarray, np.ndarray]:
    """Unoccluded form factors of n triangle pairs and an error estimate for each.

    Parameters
    ----------
    receiver_vertices, source_vertices : (n, 3, 3) array (numpy, or anything numpy converts,
        such as a drjit tensor)
        Triangle i of each array is pair i; the front of each triangle is its counter-clockwise
        winding normal.
    rule : TriangleRule, default DUNAVANT_5
        Receiver rule of far pairs; mid pairs use it on the 4 midpoint children. Its embedded
        low rule (the rule itself if it has none) gives the error estimate.
    far_ratio : float, default FAR_RATIO (3.0)
        Far pairs (7-point rule) have a gap (receiver's bounding sphere to the source triangle)
        of at least ``far_ratio`` receiver diameters.
    mid_ratio : float, default MID_RATIO (1.0)
        Mid pairs (28-point rule) have a gap of at least ``mid_ratio`` receiver diameters.
    near_rtol : float, default NEAR_RTOL (1e-5)
        Relative tolerance of near pairs (``"contour_or_adaptive"`` and ``"adaptive"``).
    near_method : {"contour_or_adaptive", "adaptive", "contour"}, default "contour_or_adaptive"
        Near pairs by the double contour integral of :mod:`hradio.formfactor.contour` to
        ``near_rtol`` by its estimate, with the adaptive quadrature only where that is not met
        (the module docstring, step 3); by the adaptive receiver quadrature alone (to
        ``near_rtol``; its estimate can be fooled by nearly folded pairs and small gaps, and
        it warns); or by the contour
        integral at one fixed order (fixed cost per pair, ``near_rtol`` unused). An unknown name
        raises :class:`~hradio.errors.OptionError`.

    Returns
    -------
    F : (n,) float64
        F from receiver i to source i, in [0, 1], dimensionless.
    error : (n,) float64
        ``|F_high - F_low|``: for far and mid pairs the difference between the rule and its
        embedded low-order rule, for near pairs the difference between two Gauss-Legendre orders
        of the contour integral or the sum of the accepted refinement changes of the adaptive
        quadrature; all are meant as conservative estimates of the error of F. 0 for pairs with
        F = 0 by classification.
    """
    import drjit as dr

    rv = _as_triangles(receiver_vertices, "receiver_vertices")
    sv = _as_triangles(source_vertices, "source_vertices")
    if rv.shape != sv.shape:
        raise ValueError(
            f"receiver_vertices {rv.shape} and source_vertices {sv.shape} must have the same "
            "shape: one source triangle per receiver triangle."
        )
    if rv.shape[0] == 0:  # no pairs: nothing to launch (drjit cannot gather from empty arrays)
        return np.zeros(0), np.zeros(0)
    corners = _pair_corners(rv, sv)

    def corners_at(index):
        return [dr.gather(type(c), c, index) for c in corners]

    return _form_factors(corners, corners_at, lambda idx: (rv[idx], sv[idx]), rv.shape[0], **options)


def node_form_factors_with_error(node_vertices, receiver, source, **options) -> tuple[np.ndarray, np.ndarray]:
    """:func:`triangle_form_factors_with_error` (the same options) of the pairs
    ``node_vertices[receiver[i]]`` <- ``node_vertices[source[i]]``, the same values bit for bit,
    with the corners gathered inside the kernels from one upload of ``node_vertices`` (m, 3, 3)
    instead of two (n, 3, 3) arrays made and copied per call: for the hierarchy's links and
    final-gather pairs, many pairs over few nodes, building those arrays cost more than the
    kernels (measured: 0.8 s of numpy gathers against 0.4 s of kernels for the Cornell box's 3.5M
    final-gather pairs)."""
    import drjit as dr
    import mitsuba as mi

    Float, _ = _types()
    flat = _node_corners(node_vertices, Float)
    V = np.asarray(node_vertices, dtype=np.float64)  # checked by _node_corners
    receiver = np.asarray(receiver, dtype=np.int64).ravel()
    source = np.asarray(source, dtype=np.int64).ravel()
    if receiver.shape != source.shape:
        raise ValueError(f"receiver {receiver.shape} and source {source.shape} must have one entry per pair")
    m = V.shape[0]
    for name, a in (("receiver", receiver), ("source", source)):
        if a.size and (a.min() < 0 or a.max() >= m):
            raise ValueError(f"{name} indices must lie in [0, {m}) (rows of node_vertices)")
    if receiver.size == 0:  # no pairs: nothing to launch (drjit cannot gather from empty arrays)
        return np.zeros(0), np.zeros(0)
    ends = (_index(receiver), _index(source))

    def corners_at(index=None):
        return [v for e in ends for v in _gathered(flat, e if index is None else dr.gather(mi.UInt32, e, index), 3)]

    return _form_factors(corners_at(), corners_at, lambda idx: (V[receiver[idx]], V[source[idx]]),
                         receiver.shape[0], **options)


def _form_factors(corners, corners_at, arrays_at, n, *, rule: TriangleRule = DUNAVANT_5,
                  far_ratio: float = FAR_RATIO, mid_ratio: float = MID_RATIO,
                  near_rtol: float = NEAR_RTOL, near_method: str = "contour_or_adaptive"):
    """The classification and the rules of :func:`triangle_form_factors_with_error` over n pairs
    given as ``corners`` (six mi.Vector3d), ``corners_at(index)`` (the same for a mi.UInt32
    subset) and ``arrays_at(idx)`` (numpy (k, 3, 3) receiver and source corners of a subset).
    Its keyword options, with their defaults, are those of the two public pair functions, which
    pass theirs through."""
    f, err = np.zeros(n), np.zeros(n)
    classes = classify_corners(corners, far_ratio, mid_ratio)
    is_cut = np.zeros(n, bool)
    is_cut[classes.cut] = True

    mid_rule = MID_RULE if rule is DUNAVANT_5 else subdivided(rule, 1)
    for members, class_rule in ((classes.far, rule), (classes.mid, mid_rule)):
        # Receivers in front of the source's plane: the rule on the whole receiver.
        idx = members[~is_cut[members]]
        if idx.size:
            picked = corners_at(_index(idx))
            high, low = _rule_average(picked[:3], picked[3:], class_rule)
            f[idx], err[idx] = high, np.abs(high - low)
        # Receivers cut by the source's plane: the rule on the (one or two) pieces in front.
        idx = members[is_cut[members]]
        if idx.size:
            rv_cut, sv_cut = arrays_at(idx)
            pieces, owner, weights = _front_pieces(rv_cut, sv_cut)
            source = sv_cut[owner]
            high, low = _rule_average(
                _triangle_vecs(pieces),
                _triangle_vecs(source),
                class_rule,
            )
            f[idx] = np.bincount(owner, weights * high, minlength=idx.size)
            err[idx] = np.bincount(owner, np.abs(weights * (high - low)), minlength=idx.size)

    near = {"contour": lambda rv, sv: contour_form_factors(rv, sv),
            "adaptive": lambda rv, sv: _near_pairs(rv, sv, rule, near_rtol, warn=True),
            "contour_or_adaptive": lambda rv, sv: _checked_contour_pairs(rv, sv, rule, near_rtol)}
    check_choice(near_method, near, "near-pair method (near_method)")
    if classes.near.size:
        f[classes.near], err[classes.near] = near[near_method](*arrays_at(classes.near))
    return np.clip(f, 0.0, 1.0), err


def triangle_form_factors(receiver_vertices, source_vertices, **options) -> np.ndarray:
    """Unoccluded F (n,) float64 from receiver triangle i to source triangle i.

    Same arguments as :func:`triangle_form_factors_with_error`, which also returns the error.
    """
    return triangle_form_factors_with_error(receiver_vertices, source_vertices, **options)[0]


def _checked_contour_pairs(rv, sv, rule: TriangleRule, rtol: float) -> tuple[np.ndarray, np.ndarray]:
    """Near pairs by the contour integral, stage by stage (:data:`CHECKED_CONTOUR_POINTS`) for the
    pairs whose estimate still exceeds ``max(rtol F, NEAR_ATOL)``; those left after the last
    stage by the adaptive quadrature to ``rtol * FALLBACK_RTOL_FACTOR``."""
    f, err = np.zeros(rv.shape[0]), np.zeros(rv.shape[0])
    retry = np.arange(rv.shape[0])
    for points, lower in CHECKED_CONTOUR_POINTS:  # a loop over refinement stages
        if retry.size == 0:
            break
        f[retry], err[retry] = contour_form_factors(rv[retry], sv[retry], points=points, lower_points=lower)
        retry = retry[err[retry] > np.maximum(rtol * f[retry], NEAR_ATOL)]
    if retry.size:
        f[retry], err[retry] = _near_pairs(rv[retry], sv[retry], rule, rtol * FALLBACK_RTOL_FACTOR)
    return f, err


def _near_pairs(rv, sv, rule: TriangleRule, rtol: float, *, warn: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Adaptive receiver quadrature of near pairs, every level one drjit launch; with ``warn``
    (``near_method="adaptive"``) a HradioWarning that its estimate can be fooled."""
    import drjit as dr

    if warn:
        warnings.warn(f"near_method='adaptive': {rv.shape[0]} near pair(s) by the receiver quadrature, whose estimate "
                      "can be fooled where a pair nearly touches (folded, or a small gap) by more than near_rtol; "
                      "the default near_method='contour_or_adaptive' meets it there", HradioWarning, stacklevel=5)
    # Only the part of the receiver in front of the source's plane sees it (F_dA->s = 0 behind);
    # clipping there keeps the kink of the integrand out of the quadrature, and splitting under
    # the source's edges its thin features where the source lies close over the receiver.
    pieces, owner, weights = _front_pieces(rv, sv, under_source_edges=True)
    sources = _triangle_vecs(sv)

    def average(pair, triangles):
        index = _index(pair)
        source = [dr.gather(type(c), c, index) for c in sources]
        return _rule_average(_triangle_vecs(triangles), source, rule)[0]

    def average_children(pair, triangles):
        # the four midpoint children formed inside the kernel (the same arithmetic as
        # rules.children): numpy (m, 4, 3, 3) children and their upload cost more than the
        # kernel on the modern hall (22 s of its 49 s of near pairs went to rules.children)
        import mitsuba as mi

        m = len(pair)
        lane = dr.arange(mi.UInt32, 4 * m)
        parent = lane // 4
        child = lane - 4 * parent
        v0, v1, v2 = (dr.gather(type(v), v, parent) for v in _triangle_vecs(triangles))
        m01, m12, m20 = 0.5 * (v0 + v1), 0.5 * (v1 + v2), 0.5 * (v2 + v0)
        first, second, third = (child == k for k in range(3))
        c0 = dr.select(first, v0, dr.select(second, m01, dr.select(third, m20, m01)))
        c1 = dr.select(first, m01, dr.select(second, v1, dr.select(third, m12, m12)))
        c2 = dr.select(first, m20, dr.select(second, m12, dr.select(third, v2, m20)))
        index = dr.gather(mi.UInt32, _index(pair), parent)
        source = [dr.gather(type(c), c, index) for c in sources]
        return _rule_average([c0, c1, c2], source, rule)[0].reshape(m, 4)

    f, err = integrate_receiver(
        pieces, owner, weights, average, rv.shape[0], rtol=rtol, atol=NEAR_ATOL,
        average_children=average_children,
    )
    return np.clip(f, 0.0, 1.0), err
