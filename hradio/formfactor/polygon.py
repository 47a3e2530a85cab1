"""Planar polygons for form factors: validation, normal and area, clipping by a plane, fans.

A polygon is a ``(k, 3)`` float array of corners, counter-clockwise about its front normal
(right-hand rule), so its Newell normal (M. E. Newell's method, see F. S. Hill, "Computer Graphics",
1990) points to the front. Lengths are in the scene's units; areas in units squared.
Clipping is Sutherland-Hodgman against one plane (I. E. Sutherland and G. W. Hodgman,
"Reentrant polygon clipping", Comm. ACM 17 (1974) 32-42).
"""

from __future__ import annotations

import numpy as np

#: Largest distance of a corner from the polygon's plane, relative to the polygon's diameter.
PLANARITY_TOLERANCE = 1e-6
#: Smallest area accepted, relative to the squared diameter (below it the polygon is degenerate).
DEGENERACY_TOLERANCE = 1e-12


def newell_normal(polygon: np.ndarray) -> np.ndarray:
    """Area vector of a planar polygon: unit front normal times area, shape ``(3,)``."""
    return 0.5 * np.cross(polygon, np.roll(polygon, -1, axis=0)).sum(axis=0)


def validate_polygon(polygon, name: str) -> np.ndarray:
    """Return ``polygon`` as a ``(k, 3)`` float64 array, or raise ValueError naming ``name``.

    Checks: shape ``(k, 3)`` with ``k >= 3``, finite coordinates, non-zero area (relative to the
    squared diameter, :data:`DEGENERACY_TOLERANCE`) and planarity (corner distances to the best
    plane at most :data:`PLANARITY_TOLERANCE` times the diameter).
    """
    try:
        p = np.array(polygon, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} polygon is not an array of numbers: {exc}") from None
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 3:
        raise ValueError(
            f"{name} polygon must be a (k, 3) array of k >= 3 corners, got shape {p.shape}; "
            "pass the corners in order, counter-clockwise about the front normal."
        )
    if not np.all(np.isfinite(p)):
        bad = np.nonzero(~np.all(np.isfinite(p), axis=1))[0].tolist()
        raise ValueError(f"{name} polygon has non-finite coordinates at corner(s) {bad}.")
    diameter = float(np.max(np.linalg.norm(p[:, None] - p[None], axis=-1)))
    area_vector = newell_normal(p)
    area = float(np.linalg.norm(area_vector))
    if diameter == 0.0 or area <= DEGENERACY_TOLERANCE * diameter**2:
        raise ValueError(
            f"{name} polygon is degenerate (area {area:.3g} for diameter {diameter:.3g}): its "
            "corners coincide or are collinear; remove it or give it a non-zero area."
        )
    normal = area_vector / area
    offsets = (p - p.mean(axis=0)) @ normal
    worst = float(np.max(np.abs(offsets)))
    if worst > PLANARITY_TOLERANCE * diameter:
        raise ValueError(
            f"{name} polygon is not planar: corner {int(np.argmax(np.abs(offsets)))} lies "
            f"{worst:.3g} from the mean plane (tolerance {PLANARITY_TOLERANCE:g} x diameter "
            f"{diameter:.3g}); split it into triangles."
        )
    return p


def is_convex(polygon: np.ndarray, normal: np.ndarray) -> bool:
    """True when every corner of ``polygon`` turns left about ``normal`` (collinear allowed)."""
    edges = np.roll(polygon, -1, axis=0) - polygon
    turns = np.cross(edges, np.roll(edges, -1, axis=0)) @ normal
    scale = np.max(np.linalg.norm(edges, axis=1)) ** 2
    return bool(np.all(turns >= -1e-12 * scale))


def clip_polygon(polygon: np.ndarray, origin: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Sutherland-Hodgman: the part of ``polygon`` where ``normal . (x - origin) >= 0``.

    Returns a ``(k', 3)`` array (``k'`` may be 0); corners on the plane are kept. The loop runs
    over the polygon's corners, which are few.
    """
    d = (polygon - origin) @ normal
    out = []
    k = polygon.shape[0]
    for i in range(k):
        j = (i + 1) % k
        if d[i] >= 0.0:
            out.append(polygon[i])
        if (d[i] >= 0.0) != (d[j] >= 0.0):
            t = d[i] / (d[i] - d[j])
            out.append(polygon[i] + t * (polygon[j] - polygon[i]))
    return np.array(out, dtype=np.float64).reshape(-1, 3)


def fan(polygon: np.ndarray) -> np.ndarray:
    """Triangles ``(k - 2, 3, 3)`` of the fan from corner 0.

    For a simple polygon (convex or not) the fan is a *signed* decomposition: integrating with
    each triangle's signed area (about the polygon's normal) gives the integral over the polygon.
    """
    k = polygon.shape[0]
    if k < 3:
        return np.zeros((0, 3, 3))
    idx = np.stack([np.zeros(k - 2, int), np.arange(1, k - 1), np.arange(2, k)], axis=1)
    return polygon[idx]


def signed_areas(triangles: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """Areas ``(..., )`` of triangles ``(..., 3, 3)``, negative where wound clockwise about normal."""
    e1 = triangles[..., 1, :] - triangles[..., 0, :]
    e2 = triangles[..., 2, :] - triangles[..., 0, :]
    return 0.5 * np.cross(e1, e2) @ normal


def clip_triangles(
    triangles: np.ndarray, origins: np.ndarray, normals: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Clip many triangles, each by its own plane, keeping ``normal . (x - origin) >= 0``.

    A triangle cut by a plane keeps one corner (one triangle) or two (a quadrilateral, returned
    as two triangles). Whole-array numpy: the lone corner (the one on its own side of the plane)
    is rotated to position 0, so every case is one formula.

    Returns
    -------
    pieces : (m, 3, 3) array
        The kept triangles, wound like their parents.
    owner : (m,) int64
        Index of the parent triangle of each piece.
    """
    n = triangles.shape[0]
    d = np.einsum("pik,pk->pi", triangles - origins[:, None], normals)
    inside = d >= 0.0
    count = inside.sum(axis=1)
    # Lone corner: the single inside corner (count 1) or the single outside corner (count 2).
    lone = np.where(count == 1, np.argmax(inside, axis=1), np.argmin(inside, axis=1))
    order = (lone[:, None] + np.arange(3)) % 3
    v = np.take_along_axis(triangles, order[..., None], axis=1)
    dv = np.take_along_axis(d, order, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):  # unused lanes divide 0 by 0
        t01 = dv[:, 0] / (dv[:, 0] - dv[:, 1])
        t02 = dv[:, 0] / (dv[:, 0] - dv[:, 2])
        cut01 = v[:, 0] + t01[:, None] * (v[:, 1] - v[:, 0])
        cut02 = v[:, 0] + t02[:, None] * (v[:, 2] - v[:, 0])
    one_in = np.stack([v[:, 0], cut01, cut02], axis=1)
    two_in_a = np.stack([cut01, v[:, 1], v[:, 2]], axis=1)
    two_in_b = np.stack([cut01, v[:, 2], cut02], axis=1)
    full, single, double = count == 3, count == 1, count == 2
    pieces = np.concatenate(
        [triangles[full], one_in[single], two_in_a[double], two_in_b[double]], axis=0
    )
    idx = np.arange(n)
    owner = np.concatenate([idx[full], idx[single], idx[double], idx[double]])
    return pieces, owner


def split_under_edges(
    triangles: np.ndarray, owner: np.ndarray, normals: np.ndarray, sources: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Split receiver triangles along the lines under their source's edges.

    ``triangles`` (m, 3, 3) lie in the planes of receivers ``normals[owner]`` (unit, (n, 3));
    for each edge of the source triangle ``sources[owner]`` ((n, 3, 3)), the plane through the
    edge that contains the receiver's normal cuts them (its trace on the receiver is the edge
    projected there), both sides kept: a source lying close over a receiver gives F_dA->s
    features as thin as its height along those lines, which then run along piece boundaries
    instead of through the pieces. An edge along the normal has no trace and cuts nothing;
    pieces below ``DEGENERACY_TOLERANCE`` of their squared diameter (a corner on a plane) are
    dropped. Returns (pieces, owner) as :func:`clip_triangles`, wound like their parents.
    """
    for k in range(3):  # a loop over the source's three edges
        start = sources[owner, k]
        along = sources[owner, (k + 1) % 3] - start
        cut_normal = np.cross(normals[owner], along)
        cuts = np.linalg.norm(cut_normal, axis=1) > 1e-9 * np.linalg.norm(along, axis=1)
        plus, plus_owner = clip_triangles(triangles, start, cut_normal)
        minus, minus_owner = clip_triangles(triangles[cuts], start[cuts], -cut_normal[cuts])
        triangles = np.concatenate([plus, minus])
        owner = owner[np.concatenate([plus_owner, np.nonzero(cuts)[0][minus_owner]])]
        edges = triangles - np.roll(triangles, 1, axis=1)
        twice_area = np.linalg.norm(np.cross(edges[:, 1], edges[:, 2]), axis=1)
        kept = twice_area > 2.0 * DEGENERACY_TOLERANCE * np.einsum("pik,pik->pi", edges, edges).max(axis=1)
        triangles, owner = triangles[kept], owner[kept]
    return triangles, owner
