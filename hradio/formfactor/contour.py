"""Triangle-to-triangle form factors by the double contour integral, for touching and close pairs.

Stokes' theorem turns the unoccluded area-to-area form factor into a double integral over the
two boundaries (Mitalas & Stephenson 1966; the form that Schroder & Hanrahan, "On the form factor
between two polygons", SIGGRAPH 1993, start from and integrate in closed form):

    F_rs = 1 / (2 pi A_r) * sum_i sum_j (d_i . d_j) int_0^1 int_0^1 ln |p_i(s) - q_j(t)| dt ds

over the edges p_i(s) = p_i + s d_i of the receiver and q_j(t) = q_j + t d_j of the source, both
wound counter-clockwise about their front normals, A_r the receiver's area [m^2]. It holds where
each polygon lies in front of the other's plane, so both triangles are first clipped to the
other's front half-space (Sutherland-Hodgman, at most four corners each; the point-to-polygon
closed form clips the source at the receiver's tangent plane the same way).

The inner integral is closed: with u the coordinate along edge j from the foot of p's
perpendicular and h the distance of p from edge j's line,
int ln sqrt(u^2 + h^2) du = u ln sqrt(u^2 + h^2) - u + h atan(u / h), continuous (and finite)
where p touches edge j, so a shared edge or a shared corner is no singularity of the outer
integrand, only of its derivative (a u ln u term). The outer integral runs over each edge of the
receiver split at the points nearest the source edge's two ends and at the point where the two
edges' lines pass closest (where that term sits), each piece mapped by s = a + (b - a) (3 u^2 -
2 u^3) (whose vanishing derivative at both ends smooths the u ln u terms) and integrated by
Gauss-Legendre; a piece of zero width (two split points that coincide, or one at an end of the
edge) adds nothing and is skipped. The cost is bounded per pair (16 edge pairs x 4 pieces x the
rule's points, one drjit kernel for all pairs): it does not grow with how close or
how well the pair must be resolved, unlike the adaptive receiver quadrature
(:mod:`hradio.formfactor.quadrature`) whose sub-triangles multiply toward a shared edge.

The error estimate is ``|F_n - F_m|`` between two Gauss-Legendre orders (``n`` points and the
lower ``m``), as conservative as the rule with ``m`` points is worse than the one with ``n``.
The triangle kernels' default near method (:mod:`hradio.formfactor.kernels`, step 3, the dense
solver's) runs it at 24 against 12 points and again at higher orders where that estimate misses
the tolerance: the graded rule converges algebraically on the ``u ln u`` terms, so doubling the
points shrinks the error by orders of magnitude where the difference of the first pair did not
meet it. Pairs that touch at a small angle (nearly folded) are no harder for it than others: the
terms of edges that meet at a shared corner are homogeneous in the distance from it.

Precision: the logarithms' sum cancels to about the form factor's share of the terms, which for
touching and close pairs (the pairs this module is for) is of order 1; far pairs lose
``size / distance`` of their digits and are better served by the receiver rules of
:mod:`hradio.formfactor.kernels`. Computed in double precision (``mi.Float64``).
"""

from __future__ import annotations

import numpy as np

from .classification import PLANE_TOLERANCE

#: Gauss-Legendre points of the outer integral on each of an edge's three pieces, and the lower
#: order whose difference is the error estimate.
OUTER_POINTS = 12
LOWER_POINTS = 6


def clip_to_front(triangles: np.ndarray, origins: np.ndarray, normals: np.ndarray):
    """Each triangle (n, 3, 3) clipped to ``normals . (x - origins) >= 0``: (n, 4, 3) corners in
    order (a triangle's fourth corner repeats its first, so its fourth edge has length 0) and the
    number of corners kept (0, 3 or 4). Whole-array Sutherland-Hodgman: every edge offers its
    start corner when inside and its crossing when it crosses, and the offers are compacted in
    order."""
    n = triangles.shape[0]
    d = np.einsum("pik,pk->pi", triangles - origins[:, None], normals)
    inside = d >= 0.0
    nxt = [1, 2, 0]
    v_next = triangles[:, nxt]
    d_next = d[:, nxt]
    crosses = inside != inside[:, nxt]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crosses, d / np.where(crosses, d - d_next, 1.0), 0.0)
    cut = triangles + t[..., None] * (v_next - triangles)
    offers = np.stack([triangles, cut], axis=2).reshape(n, 6, 3)  # corner 0, cut 01, corner 1, ...
    valid = np.stack([inside, crosses], axis=2).reshape(n, 6)
    # the valid offers first, in order (then the others, in order): the order of each of the 64
    # patterns of six flags looked up, not sorted per triangle
    pattern = valid.astype(np.intp) @ (1 << np.arange(6))
    order = _COMPACTION[pattern] + 6 * np.arange(n)[:, None]
    count = _COMPACTION_COUNT[pattern]
    polygon = offers.reshape(-1, 3)[order]
    polygon[count == 3, 3] = polygon[count == 3, 0]
    return polygon, np.where(count >= 3, count, 0)


#: For each pattern of six valid flags (bit k: offer k), the first four offers of the stable order
#: that puts the valid offers first (:func:`clip_to_front`), and the number of valid offers.
_COMPACTION = np.array([sorted(range(6), key=lambda k, p=p: not (p >> k) & 1)[:4] for p in range(64)],
                       dtype=np.intp)
_COMPACTION_COUNT = np.array([bin(p).count("1") for p in range(64)])


def _row_max(a: np.ndarray) -> np.ndarray:
    """(n,) the largest of the three columns of ``a`` (n, 3): ``a.max(axis=1)``, column by column
    (numpy's reduction over a short axis is slow)."""
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), a[:, 2])


def _extent(triangles: np.ndarray) -> np.ndarray:
    """(n,) the largest side of each triangle's bounding box: ``np.ptp(t, axis=1).max(axis=1)``."""
    v0, v1, v2 = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    return _row_max(np.maximum(np.maximum(v0, v1), v2) - np.minimum(np.minimum(v0, v1), v2))


def _gauss_legendre(n: int):
    """Nodes and weights of the n-point Gauss-Legendre rule on [0, 1]."""
    x, w = np.polynomial.legendre.leggauss(n)
    return (x + 1.0) / 2.0, w / 2.0


def _graded_rule(n: int):
    """Gauss-Legendre on [0, 1] through s = 3 u^2 - 2 u^3: nodes s_k and weights w_k phi'(u_k)."""
    u, w = _gauss_legendre(n)
    return u * u * (3.0 - 2.0 * u), w * 6.0 * u * (1.0 - u)


def _inner(p, q0, d, length):
    """int_0^1 ln |p - (q0 + t d)| dt for points p and segments (q0, d), |d| = length > 0."""
    import drjit as dr

    rel = p - q0
    a = dr.dot(rel, d) / length
    h = dr.norm(dr.cross(rel, d)) / length

    def antiderivative(u):
        r2 = u * u + h * h
        return dr.select(r2 > 0, 0.5 * u * dr.log(dr.select(r2 > 0, r2, 1.0)), 0.0) - u + h * dr.atan2(u, h)

    return (antiderivative(length - a) - antiderivative(-a)) / length


def _pieces(p0, dp, q0, dq):
    """(used, lp2, lq, pieces): whether both edges have a length, |dp|^2 and |dq| (1 where not),
    and the four pieces (start, width) of edge p's [0, 1], split at the points nearest q0 and
    q0 + dq and where the two edges' lines pass closest."""
    import drjit as dr

    lp2 = dr.squared_norm(dp)
    lq = dr.norm(dq)
    used = (lp2 > 0) & (lq > 0)
    lp2 = dr.select(used, lp2, 1.0)
    lq = dr.select(used, lq, 1.0)
    b1 = dr.clip(dr.dot(q0 - p0, dp) / lp2, 0.0, 1.0)
    b2 = dr.clip(dr.dot(q0 + dq - p0, dp) / lp2, 0.0, 1.0)
    # the point of edge p's line nearest edge q's line (skew lines), where they pass closest
    w0 = p0 - q0
    pq, qq = dr.dot(dp, dq), lq * lq
    denom = lp2 * qq - pq * pq
    parallel = denom <= 1e-12 * lp2 * qq
    b3 = dr.clip(dr.select(parallel, 0.0, (pq * dr.dot(dq, w0) - qq * dr.dot(dp, w0))
                           / dr.select(parallel, 1.0, denom)), 0.0, 1.0)
    lo = dr.minimum(dr.minimum(b1, b2), b3)
    hi = dr.maximum(dr.maximum(b1, b2), b3)
    mid = b1 + b2 + b3 - lo - hi
    Float = type(lp2)
    bounds = [Float(0.0), lo, mid, hi, Float(1.0)]
    return used, lp2, lq, [(a, b - a) for a, b in zip(bounds[:-1], bounds[1:])]


def _piece_count(p0, dp, q0, dq):
    """The number of :func:`_pieces` of non-zero width (mi.UInt32): the pieces where two of the
    split points coincide, or one lies at an end of the edge, add nothing to the integral."""
    import drjit as dr

    *_, pieces = _pieces(p0, dp, q0, dq)
    UInt32 = dr.uint32_array_t(type(pieces[0][1]))
    count = dr.zeros(UInt32, dr.width(pieces[1][1]))
    for _, width in pieces:  # trace-time loop over the four pieces
        count += dr.select(width != 0, 1, 0)
    return count


def _edge_pair(p0, dp, q0, dq, rules, count):
    """sum over the rules of int_0^1 int_0^1 ln |p0 + s dp - q0 - t dq| dt ds (one value per rule),
    over the ``count`` pieces of non-zero width of edge p (:func:`_piece_count`), in order, each
    by the rules. A piece of zero width adds (w * 0) * term = 0 to the sums, so leaving it out
    gives the same sums bit for bit at a fraction of the cost. One symbolic loop over (piece,
    rule point): its body is traced once, whatever the rules' sizes, and each lane runs only its
    own pieces (the caller sorts the lanes by ``count`` so that the lanes of a vector agree)."""
    import drjit as dr

    from ..device_arrays import aligned as _aligned

    used, lp2, lq, pieces = _pieces(p0, dp, q0, dq)
    Float = type(lp2)
    UInt32 = dr.uint32_array_t(Float)
    # every rule's points one after the other: node s, weight w and the rule they belong to
    # (aligned buffers: drjit writes a buffer's alignment into the kernel, hradio.device_arrays.ALIGN)
    nodes = Float(_aligned(np.concatenate([n for n, _ in rules])))
    weights = Float(_aligned(np.concatenate([w for _, w in rules])))
    rule_of = UInt32(_aligned(np.concatenate([np.full(len(n), k) for k, (n, _) in enumerate(rules)]), np.uint32))
    per_piece = sum(len(n) for n, _ in rules)

    def piece(m):  # (start, width) of the m-th piece of non-zero width
        seen = dr.zeros(UInt32, 1)
        start, width = dr.zeros(Float, 1), dr.zeros(Float, 1)
        for a, w in pieces:  # trace-time loop over the four pieces
            some = w != 0
            hit = some & (seen == m)
            start, width = dr.select(hit, a, start), dr.select(hit, w, width)
            seen += dr.select(some, 1, 0)
        return start, width

    def cond(step, *totals):
        return step < count * per_piece

    def body(step, *totals):
        m = step // per_piece
        j = step - m * per_piece
        a, width = piece(m)
        s, w, k = dr.gather(Float, nodes, j), dr.gather(Float, weights, j), dr.gather(UInt32, rule_of, j)
        x = dr.fma(dp, a + width * s, p0)
        term = (w * width) * _inner(x, q0, dq, lq)
        return (step + 1,) + tuple(dr.select(k == r, t + term, t) for r, t in enumerate(totals))

    start = (dr.zeros(UInt32, dr.width(lp2)),) + tuple(dr.zeros(Float, dr.width(lp2)) for _ in rules)
    totals = dr.while_loop(start, cond, body, label="contour_edge_pair")[1:]
    return [dr.select(used, t, 0.0) for t in totals]


def contour_form_factors(receivers: np.ndarray, sources: np.ndarray, *, points: int = OUTER_POINTS,
                         lower_points: int = LOWER_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """Unoccluded F (n,) from receiver triangle i to source triangle i (n, 3, 3), each wound
    counter-clockwise about its front, by the double contour integral (module docstring), and
    the error estimate ``|F_points - F_lower_points|`` (n,). Pairs with nothing of one in front
    of the other get 0. One drjit kernel, one lane per pair of receiver and source edges that
    contributes (both of non-zero length, not perpendicular), summed per pair."""
    import drjit as dr

    from .kernels import _aligned, _index, _types

    rv = np.asarray(receivers, dtype=np.float64).reshape(-1, 3, 3)
    sv = np.asarray(sources, dtype=np.float64).reshape(-1, 3, 3)
    n = rv.shape[0]
    if n == 0:
        return np.zeros(0), np.zeros(0)
    n_r = np.cross(rv[:, 1] - rv[:, 0], rv[:, 2] - rv[:, 0])
    twice_area = np.linalg.norm(n_r, axis=1)
    n_s = np.cross(sv[:, 1] - sv[:, 0], sv[:, 2] - sv[:, 0])
    r_poly, r_count = clip_to_front(rv, sv[:, 0], n_s)
    s_poly, s_count = clip_to_front(sv, rv[:, 0], n_r)
    # coplanar pairs (nothing of one strictly in front of the other) see nothing
    size = np.maximum(_extent(rv), _extent(sv))
    tolerance = PLANE_TOLERANCE * size
    facing = ((_row_max(np.einsum("pik,pk->pi", sv - rv[:, :1], n_r)) > tolerance * twice_area)
              & (_row_max(np.einsum("pik,pk->pi", rv - sv[:, :1], n_s))
                 > tolerance * np.linalg.norm(n_s, axis=1)))
    ok = (r_count >= 3) & (s_count >= 3) & (twice_area > 0) & facing
    scale = np.where(ok, 1.0 / (np.pi * np.where(twice_area > 0, twice_area, 1.0)), 0.0)  # 1 / (2 pi A_r)
    # one lane per edge pair that contributes: both edges of non-zero length (a triangle's
    # fourth edge has none) and not perpendicular (d_i . d_j = 0)
    dp_all = np.roll(r_poly, -1, axis=1) - r_poly
    dq_all = np.roll(s_poly, -1, axis=1) - s_poly
    dots = np.einsum("pik,pjk->pij", dp_all, dq_all)
    active = np.nonzero(((dots != 0.0) & ok[:, None, None]).ravel())[0]  # the pairs that see each other
    if active.size == 0:
        return np.zeros(n), np.zeros(n)
    Float, Vector = _types()
    R, S = Float(_aligned(r_poly.reshape(-1))), Float(_aligned(s_poly.reshape(-1)))
    code = _index(active)

    def edges(lanes=None):  # (p0, dp, q0, dq) of every lane, or of the lanes ``lanes`` (mi.UInt32)
        c = code if lanes is None else dr.gather(type(code), code, lanes)
        pair, i, j = c // 16, (c // 4) % 4, c % 4

        def corner(flat, k):
            base = 12 * pair + 3 * (k % 4)
            return Vector(*(dr.gather(Float, flat, base + c) for c in range(3)))

        p0, q0 = corner(R, i), corner(S, j)
        return p0, corner(R, i + 1) - p0, q0, corner(S, j + 1) - q0

    # how many of each lane's four pieces have a width (about half of them do not); the lanes
    # sorted by it, so that the lanes of a vector loop over as many pieces
    count = _piece_count(*edges())
    dr.eval(count)
    count = count.numpy()
    lanes = np.argsort(count, kind="stable")
    rules = [_graded_rule(points), _graded_rule(lower_points)]
    values = _edge_pair(*edges(_index(lanes)), rules, _index(count[lanes]))
    dr.eval(*values)
    terms = [np.empty(active.size) for _ in rules]
    for t, v in zip(terms, values):
        t[lanes] = v.numpy()
    owner = active // 16
    weight = dots.ravel()[active]
    sums = [np.bincount(owner, weight * t, minlength=n) for t in terms]
    high, low = (total * scale for total in sums)
    return np.clip(high, 0.0, 1.0), np.abs(high - low)
