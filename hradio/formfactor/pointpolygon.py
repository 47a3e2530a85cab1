"""Differential-area-to-polygon form factor in closed form (numpy, float64).

For a receiver point x with unit normal n and a planar polygon P whose front faces x,

    F_dA->P = 1/(2 pi) * sum_k  n . g_k * theta_k,   g_k = (R_{k+1} x R_k) / |R_{k+1} x R_k|,

with R_k = v_k - x and theta_k = angle(R_k, R_{k+1}) the angle the k-th edge subtends at x
(Lambert's contour integral; Hottel and Sarofim, "Radiative Transfer", 1967, ch. 2; D. R. Baum,
H. E. Rushmeier and J. M. Winget, "Improving radiosity solutions through the use of analytically
determined form-factors", SIGGRAPH 1989). The sign makes the value positive for corners listed
counter-clockwise about the polygon's front normal. F is dimensionless, in [0, 1].

The formula holds only for the part of P above the receiver's tangent plane: that part is cut
out first (Sutherland-Hodgman against the plane through x with normal n; the new edge that the
cut creates lies in the tangent plane and contributes its full angle, n . g = +-1). The value is
0 when x is behind P's plane. Angles use ``atan2(|a x b|, a . b)``, accurate at every angle,
not ``acos``.

This is the simple numpy twin of the drjit kernel :func:`hradio.formfactor.kernels.point_to_triangle`
and the integrand of the reference area-to-area quadrature.
"""

from __future__ import annotations

import numpy as np

from .polygon import fan, is_convex, newell_normal


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...k,...k->...", a, b)


def _edge_vector(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(b x a, angle(a, b) / |b x a|) of one edge seen from the point (0 for a = b): their
    product is the edge's share of ``2 pi Phi``, Phi the irradiance vector."""
    c = np.cross(b, a)
    s = np.linalg.norm(c, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(s > 0.0, np.arctan2(s, _dot(a, b)) / s, 0.0)
    return c, ratio


def edge_terms(a: np.ndarray, b: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """``n . (b x a) / |b x a| * angle(a, b)``: one edge's share of ``2 pi F`` (0 for a = b)."""
    c, ratio = _edge_vector(a, b)
    return _dot(normal, c) * ratio


def _convex_contour(points: np.ndarray, normals: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """2 pi F of the part of a convex polygon above each point's tangent plane, ``(m,)``."""
    r = polygon[None, :, :] - points[:, None, :]  # (m, k, 3) corners seen from each point
    n = normals[:, None, :]
    d = _dot(r, n)  # height of each corner above the tangent plane
    r_next, d_next = np.roll(r, -1, axis=1), np.roll(d, -1, axis=1)
    inside, inside_next = d > 0.0, d_next > 0.0
    crosses = inside != inside_next
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(crosses, d / (d - d_next), 0.0)
    cut = r + t[..., None] * (r_next - r)  # where the edge pierces the tangent plane
    a = np.where(inside[..., None], r, cut)
    b = np.where(inside_next[..., None], r_next, cut)
    total = np.where(inside | inside_next, edge_terms(a, b, n), 0.0).sum(axis=1)
    # A convex polygon leaves the half-space at most once and re-enters once: the closing edge
    # runs in the tangent plane from the exit point to the entry point.
    exit_point = np.where((inside & ~inside_next)[..., None], cut, 0.0).sum(axis=1)
    entry_point = np.where((~inside & inside_next)[..., None], cut, 0.0).sum(axis=1)
    closing = edge_terms(exit_point, entry_point, normals)
    return total + np.where(crosses.any(axis=1), closing, 0.0)


def point_to_polygon(points, normals, polygon) -> np.ndarray:
    """Form factor from differential areas at ``points`` to ``polygon``, clipped to each hemisphere.

    Parameters
    ----------
    points, normals : (m, 3) or (3,) array
        Receiver points and their unit normals.
    polygon : (k, 3) array
        Planar source polygon, counter-clockwise about its front normal (convex or not: a
        non-convex one is split into a signed fan of triangles).

    Returns
    -------
    (m,) float64 (a float for a single point), in [0, 1].
    """
    x = np.atleast_2d(np.asarray(points, dtype=np.float64))
    n = np.atleast_2d(np.asarray(normals, dtype=np.float64))
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    x, n = np.broadcast_arrays(x, n)
    p = np.asarray(polygon, dtype=np.float64)
    area_vector = newell_normal(p)
    source_normal = area_vector / np.linalg.norm(area_vector)
    pieces = [p] if is_convex(p, source_normal) else list(fan(p))
    two_pi_f = sum(_convex_contour(x, n, piece) for piece in pieces)
    front = (x - p[0]) @ source_normal > 0.0  # the source's front must face the point
    f = np.where(front, np.clip(two_pi_f / (2.0 * np.pi), 0.0, 1.0), 0.0)
    return f if np.ndim(points) > 1 else float(f[0])


def irradiance_vector(points, triangles) -> np.ndarray:
    """The irradiance vector Phi (n, 3) of triangle i at point i: F_dA->T = n . Phi for every
    unit normal n whose hemisphere holds the whole triangle (Lambert's contour integral above
    without the clipping, as one vector: Phi = 1/(2 pi) sum_k g_k theta_k; Arvo 1994, "The
    irradiance Jacobian for partially occluded polyhedral sources"). A Lambertian triangle of
    radiosity B gives irradiance B n . Phi [W/m^2] there. Far away it is A cos_s / (pi d^2) along
    the direction to the triangle; near it, it is the exact field that the point approximation
    is not. 0 where the point is behind the triangle's plane (its front is the counter-clockwise
    winding normal)."""
    x = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = np.asarray(triangles, dtype=np.float64).reshape(-1, 3, 3)
    R = tri - x[:, None, :]
    phi = np.zeros_like(x)
    for k in range(3):  # the three edges
        c, ratio = _edge_vector(R[:, k], R[:, (k + 1) % 3])
        phi += c * ratio[:, None]
    front = _dot(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), x - tri[:, 0]) > 0
    return np.where(front[:, None], phi / (2.0 * np.pi), 0.0)
