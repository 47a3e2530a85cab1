"""Quadrature rules on a triangle, in barycentric coordinates, with weights that sum to one.

A rule integrates f over a triangle T as ``area(T) * sum_q w_q f(x_q)`` with
``x_q = sum_i lambda_qi v_i``. Rules here:

- :data:`DUNAVANT_5`: Dunavant's 7-point rule, exact for polynomials of degree 5
  (D. A. Dunavant, "High degree efficient symmetrical Gaussian quadrature rules for the
  triangle", Int. J. Numer. Meth. Eng. 21 (1985) 1129-1148, table of degree 5; the closed forms
  of the points and weights are Radon's, 1948). It carries an *embedded* degree-2 rule on a
  subset of its points (the centroid and the outer orbit), so a second, lower-order estimate of
  the same integral costs nothing: ``|I_5 - I_2|`` is the error estimate of the far-pair kernel.
- :func:`duffy_gauss_legendre`: the tensor Gauss-Legendre rule on the unit square collapsed onto
  the triangle by the Duffy map (M. G. Duffy, SIAM J. Numer. Anal. 19 (1982) 1260-1262);
  ``n * n`` points, exact for polynomials of degree ``2n - 2`` on the triangle.
- :func:`subdivided`: a rule applied on the four midpoint children of the triangle, the step of
  the adaptive schemes in :mod:`hradio.formfactor.quadrature`.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np


@dataclasses.dataclass(frozen=True, eq=False)
class TriangleRule:
    """Barycentric points ``(n, 3)`` and weights ``(n,)`` (sum 1) of a triangle quadrature rule.

    ``low_weights`` (optional, ``(n,)``, sum 1) is an embedded lower-order rule on the same points
    (zeros where it does not use a point); ``degree`` and ``low_degree`` are the polynomial
    degrees integrated exactly.
    """

    name: str
    barycentric: np.ndarray
    weights: np.ndarray
    degree: int
    low_weights: np.ndarray | None = None
    low_degree: int | None = None

    @property
    def n_points(self) -> int:
        return int(self.weights.shape[0])

    def points(self, vertices: np.ndarray) -> np.ndarray:
        """Quadrature points ``(..., n, 3)`` of triangles ``vertices`` ``(..., 3, 3)``."""
        return np.einsum("qi,...ik->...qk", self.barycentric, vertices)


def _orbit(a: float, b: float) -> list[tuple[float, float, float]]:
    """The three barycentric points obtained by permuting ``(a, b, b)``."""
    return [(a, b, b), (b, a, b), (b, b, a)]


def _dunavant_5() -> TriangleRule:
    s15 = np.sqrt(15.0)
    b_in, b_out = (6.0 + s15) / 21.0, (6.0 - s15) / 21.0  # 0.4701420641, 0.1012865073
    w_in, w_out = (155.0 + s15) / 1200.0, (155.0 - s15) / 1200.0  # 0.1323941528, 0.1259391805
    bary = np.array(
        [(1 / 3, 1 / 3, 1 / 3)] + _orbit(1 - 2 * b_in, b_in) + _orbit(1 - 2 * b_out, b_out)
    )
    weights = np.array([9.0 / 40.0] + [w_in] * 3 + [w_out] * 3)
    # Embedded degree-2 rule on the centroid and the outer orbit: the two weights are fixed by
    # sum w = 1 and by integrating lambda_1^2 exactly (mean of lambda_1^2 over a triangle = 1/6).
    m2 = ((1 - 2 * b_out) ** 2 + 2 * b_out**2) / 3.0
    w_orbit = (1.0 / 6.0 - 1.0 / 9.0) / (m2 - 1.0 / 9.0)
    low = np.array([1.0 - w_orbit, 0, 0, 0] + [w_orbit / 3.0] * 3)
    return TriangleRule("dunavant-5", bary, weights, 5, low, 2)


#: Dunavant's degree-5, 7-point rule with its embedded degree-2 rule (see module docstring).
DUNAVANT_5 = _dunavant_5()


@functools.lru_cache(maxsize=None)
def duffy_gauss_legendre(n: int) -> TriangleRule:
    """Tensor ``n``-point Gauss-Legendre on the square, collapsed onto the triangle (Duffy)."""
    x, w = np.polynomial.legendre.leggauss(n)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    u, v = np.meshgrid(x, x, indexing="ij")
    wu, wv = np.meshgrid(w, w, indexing="ij")
    l1 = u.ravel()
    l2 = ((1.0 - u) * v).ravel()
    weights = (2.0 * wu * wv * (1.0 - u)).ravel()  # Jacobian (1 - u), reference area 1/2
    bary = np.stack([1.0 - l1 - l2, l1, l2], axis=1)
    return TriangleRule(f"duffy-gauss-legendre-{n}", bary, weights / weights.sum(), 2 * n - 2)


#: Barycentric corners of the four midpoint children of a triangle, ``(4, 3, 3)``:
#: child c has corners ``CHILDREN[c] @ (v0, v1, v2)``; all keep the parent's orientation.
CHILDREN = np.array(
    [
        [[1, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5]],
        [[0.5, 0.5, 0], [0, 1, 0], [0, 0.5, 0.5]],
        [[0.5, 0, 0.5], [0, 0.5, 0.5], [0, 0, 1]],
        [[0.5, 0.5, 0], [0, 0.5, 0.5], [0.5, 0, 0.5]],
    ]
)


def children(vertices: np.ndarray) -> np.ndarray:
    """Midpoint children ``(..., 4, 3, 3)`` of triangles ``(..., 3, 3)``, ordered as :data:`CHILDREN`."""
    v0, v1, v2 = vertices[..., 0, :], vertices[..., 1, :], vertices[..., 2, :]
    m01, m12, m20 = 0.5 * (v0 + v1), 0.5 * (v1 + v2), 0.5 * (v2 + v0)
    out = np.empty(vertices.shape[:-2] + (4, 3, 3))
    for c, corners in enumerate(((v0, m01, m20), (m01, v1, m12), (m20, m12, v2), (m01, m12, m20))):
        for j, corner in enumerate(corners):
            out[..., c, j, :] = corner
    return out


def subdivided(rule: TriangleRule, levels: int = 1) -> TriangleRule:
    """``rule`` on each of the ``4**levels`` midpoint descendants of the triangle.

    Same degree as ``rule`` with ``4**levels`` times the points; its embedded low rule is the
    low rule of ``rule`` on each descendant.
    """
    corners = np.eye(3)[None]
    for _ in range(levels):
        corners = children(corners).reshape(-1, 3, 3)
    bary = np.einsum("qi,cik->cqk", rule.barycentric, corners).reshape(-1, 3)
    count = corners.shape[0]
    weights = np.tile(rule.weights, count) / count
    low = None if rule.low_weights is None else np.tile(rule.low_weights, count) / count
    return TriangleRule(
        f"{rule.name}x{count}", bary, weights, rule.degree, low, rule.low_degree
    )
