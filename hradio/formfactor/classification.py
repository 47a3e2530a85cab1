"""Classification of triangle pairs for the form factor kernels: which receiver rule each needs.

The cost and accuracy of integrating F_dA->s over a receiver triangle depend on how smooth the
integrand is there, which is set by how far the receiver lies from the source triangle compared
with its own size. :func:`classify_corners` sorts n pairs in one drjit kernel (then
``np.nonzero`` per class) so that :mod:`hradio.formfactor.kernels` runs each class with the
cheapest rule that meets its accuracy target:

- ``zero``: the source has nothing above the receiver's plane or the receiver nothing in front
  of the source's plane (coplanar, identical and back-facing pairs): F = 0 exactly;
- ``far``: the gap from the receiver's bounding sphere to the source triangle is at least
  ``far_ratio`` receiver diameters (the receiver rule, Dunavant's 7 points by default);
- ``mid``: the gap is at least ``mid_ratio`` diameters (the rule on the 4 midpoint children);
- ``near``: all others (shared edges and corners, close neighbours: adaptive quadrature);
- ``cut``: the far and mid pairs whose receiver crosses the source's plane (F_dA->s is 0 behind
  it, a kink the rule would not see, so the receiver is clipped first).
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Far pairs: gap (receiver's bounding sphere to the source triangle) >= FAR_RATIO x receiver
#: diameter. The 7-point rule is then accurate to about 1e-6 relative (worst of random pairs:
#: 8e-7 at 3, 1e-5 at 1.5).
FAR_RATIO = 3.0
#: Mid pairs: gap >= MID_RATIO x receiver diameter; the 28-point rule's worst error at 0.75 was
#: 6e-7 relative on random pairs (3e-5 at 0.5).
MID_RATIO = 1.0
#: Heights within this fraction of the pair's size count as "on the plane".
PLANE_TOLERANCE = 1e-10
#: Class codes of :func:`_classify_dr`.
ZERO, FAR, MID, NEAR = 0, 1, 2, 3
#: Flag added to a class code when the receiver crosses the source's plane.
CUT = 4


@dataclasses.dataclass(frozen=True)
class PairClasses:
    """Indices (int64 arrays) of the pair classes of :func:`classify_corners`.

    ``cut`` lists the far and mid pairs whose receiver crosses the source's plane (their
    receiver is clipped before the rule is applied); they also appear in ``far`` or ``mid``.
    """

    zero: np.ndarray
    far: np.ndarray
    mid: np.ndarray
    near: np.ndarray
    cut: np.ndarray


def _max3(a, b, c):
    import drjit as dr

    return dr.maximum(dr.maximum(a, b), c)


def _point_triangle_distance(p, t):
    """Distance from points ``p`` to triangles ``t`` (three Vector3d): the distance to the plane
    where ``p`` projects inside the triangle, else to the nearest of its edges."""
    import drjit as dr

    n = dr.cross(t[1] - t[0], t[2] - t[0])
    nn = dr.squared_norm(n)
    inside = nn > 0
    for i in range(3):  # p's projection on the inner side of every edge
        a, b = t[i], t[(i + 1) % 3]
        inside &= dr.dot(dr.cross(b - a, p - a), n) >= 0
    plane = dr.abs(dr.dot(p - t[0], n)) / dr.sqrt(dr.select(nn > 0, nn, 1))
    edge = None
    for i in range(3):  # nearest point of each edge
        a, b = t[i], t[(i + 1) % 3]
        ab = b - a
        ll = dr.squared_norm(ab)
        u = dr.clip(dr.dot(p - a, ab) / dr.select(ll > 0, ll, 1), 0, 1)
        d = dr.norm(p - dr.fma(ab, u, a))
        edge = d if edge is None else dr.minimum(edge, d)
    return dr.select(inside, plane, edge)


def _classify_dr(r, s, far_ratio, mid_ratio):
    """Class code per pair (ZERO, FAR, MID, NEAR, plus CUT) from corner lists of Vector3d."""
    import drjit as dr

    n_r = dr.cross(r[1] - r[0], r[2] - r[0])
    n_s = dr.cross(s[1] - s[0], s[2] - s[0])
    len_r, len_s = dr.norm(n_r), dr.norm(n_s)
    n_r = dr.select(len_r > 0, n_r / len_r, 0)
    n_s = dr.select(len_s > 0, n_s / len_s, 0)
    c_r, c_s = (r[0] + r[1] + r[2]) / 3, (s[0] + s[1] + s[2]) / 3
    rad_r = dr.sqrt(_max3(*(dr.squared_norm(v - c_r) for v in r)))
    rad_s = dr.sqrt(_max3(*(dr.squared_norm(v - c_s) for v in s)))
    tol = PLANE_TOLERANCE * dr.maximum(rad_r, rad_s)
    h_s = [dr.dot(v - r[0], n_r) for v in s]  # source corners above the receiver's plane
    h_r = [dr.dot(v - s[0], n_s) for v in r]  # receiver corners in front of the source's plane
    zero = (_max3(*h_s) <= tol) | (_max3(*h_r) <= tol) | (len_r == 0) | (len_s == 0)
    cut = -_max3(*(-h for h in h_r)) < -tol  # some receiver corner behind the source's plane
    # gap: a lower bound of the distance from every receiver point to the source triangle, the
    # distance that sets how smooth F_dA->s is over the receiver (the source's size does not
    # enter: it is integrated in closed form). The receiver's bounding sphere to the triangle,
    # or where the source lies wholly above the receiver's plane its lowest corner's height
    # (the receiver lies in that plane). (The gap between the two bounding spheres, used
    # before, made a small receiver within a large source's sphere "near" however far it was
    # from the source itself: 5% of the Cornell box's final-gather pairs, half of its time.)
    gap = dr.maximum(_point_triangle_distance(c_r, s) - rad_r, -_max3(*(-h for h in h_s)))
    UInt32 = dr.uint32_array_t(type(len_r))
    code = dr.full(UInt32, NEAR, dr.width(gap))
    code = dr.select(gap >= mid_ratio * 2 * rad_r, MID, code)
    code = dr.select(gap >= far_ratio * 2 * rad_r, FAR, code)
    code = dr.select(cut, code | CUT, code)
    return dr.select(zero, ZERO, code)


def classify_corners(corners, far_ratio: float, mid_ratio: float) -> PairClasses:
    """Class codes of the pairs whose six corner arrays (receiver 0-2, source 0-2, mi.Vector3d)
    are ``corners``, gathered by class: one drjit kernel, then ``np.nonzero`` per class."""
    import drjit as dr
    import mitsuba as mi

    code = _classify_dr(
        corners[:3],
        corners[3:],
        dr.opaque(mi.Float64, far_ratio),
        dr.opaque(mi.Float64, mid_ratio),
    )
    dr.eval(code)
    code = code.numpy()
    kind = code & ~np.uint32(CUT)
    cut = ((code & CUT) != 0) & ((kind == FAR) | (kind == MID))
    return PairClasses(*(np.nonzero(m)[0] for m in (kind == ZERO, kind == FAR, kind == MID, kind == NEAR, cut)))
