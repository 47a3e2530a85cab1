"""Tessellation of Mitsuba's analytic shapes (``sphere``, ``disk``, ``cylinder``) into triangles.

The polygon's chord error is bounded relative to the radius (``tessellation_tolerance``, a fraction
of the radius), and the polygon is then rescaled so that its area equals the analytic area exactly
(so an emitter's power pi * L_e * A is preserved): sphere 4 pi r^2, disk pi r^2 (of any affine
image of the unit disk), cylinder side 2 pi r l. Lengths are the scene's units.

UVs follow Mitsuba's parameterisations (``src/shapes/sphere.cpp``: u = phi / 2 pi, v = theta / pi;
``disk.cpp``: u = r, v = phi / 2 pi; ``cylinder.cpp``: u = phi / 2 pi, v = z), and the front is
the side Mitsuba's normal points to: the local outward normal transformed by the inverse transpose
of ``to_world`` (sphere: normalize(p - centre); disk: its local +z), for the cylinder the world
cross product dp_du x dp_dv (which a mirroring ``to_world`` reverses), each negated by the shape's
flip flag (``has_flipped_normals``). Mitsuba toggles that flag for a sphere or cylinder whose
``to_world`` mirrors (it becomes a negative radius), so the ``flip_normals`` the plugin was given
is :func:`flip_normals_parameter`. Source: the Mitsuba 3 shape plugins
(https://mitsuba.readthedocs.io/en/stable/src/generated/plugins_shapes.html).
"""

from __future__ import annotations

import numpy as np

#: Shape plugins that are tessellated here (every other supported shape is a mesh in Mitsuba).
ANALYTIC_KINDS = ("sphere", "disk", "cylinder")
#: Smallest ``tessellation_tolerance``: a sphere's triangle count grows as 1 / tolerance (about
#: 5.6e5 triangles at 1e-5, 45 MB of corners alone; at 1e-9 it would be 5.6e9, past any memory).
MIN_TESSELLATION_TOLERANCE = 1e-5
#: Largest ``tessellation_tolerance``: a chord error of half the radius is already a tetrahedron
#: for a sphere; beyond it the area-preserving polygon no longer resembles the shape.
MAX_TESSELLATION_TOLERANCE = 0.5

#: Analytic plugins that turn a mirroring ``to_world`` (negative determinant) into a negative
#: radius and toggle their flip flag for it (sphere.cpp and cylinder.cpp ``update``); the disk
#: keeps the mirror in its ``to_world`` and its flip as a z reflection there.
MIRROR_TOGGLES_FLIP = ("sphere", "cylinder")


def flip_normals_parameter(kind: str, to_world: np.ndarray, has_flipped: bool) -> bool:
    """The ``flip_normals`` an analytic plugin was given, from its ``has_flipped_normals()``
    (toggled by Mitsuba for a mirroring sphere or cylinder): what an exported copy must say."""
    mirrored = bool(np.linalg.det(np.asarray(to_world, dtype=np.float64)[:3, :3]) < 0.0)
    return bool(has_flipped) != (kind in MIRROR_TOGGLES_FLIP and mirrored)


def cross_area(tris: np.ndarray) -> np.ndarray:
    """(n, 3) winding cross products (twice the area vector) of triangles (n, 3, 3)."""
    return np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])


def surface_uv(kind: str, to_world: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(m, 2) Mitsuba's uv of an analytic surface at world points (m, 3) on or near it.

    With local = to_world^-1 p and phi = atan2(local y, local x) in [0, 2 pi): sphere
    (phi / 2 pi, theta / pi) of the point's direction from the centre, disk (r, phi / 2 pi),
    cylinder (phi / 2 pi, local z), as ``compute_surface_interaction`` of sphere.cpp, disk.cpp and
    cylinder.cpp. On the tessellation this is the uv of the point projected onto the true surface
    along the radius; interpolating the corners' uvs across a flat triangle is off by up to half
    a segment in phi near a disk's centre or a sphere's pole, whose corner has no phi.
    """
    m, t = to_world[:3, :3], to_world[:3, 3]
    local = (np.asarray(points, dtype=np.float64) - t) @ np.linalg.inv(m).T
    phi = np.arctan2(local[:, 1], local[:, 0])
    u_phi = np.where(phi < 0.0, phi + 2.0 * np.pi, phi) / (2.0 * np.pi)
    if kind == "sphere":
        r = np.maximum(np.linalg.norm(local, axis=1), 1e-300)
        return np.stack([u_phi, np.arccos(np.clip(local[:, 2] / r, -1.0, 1.0)) / np.pi], axis=1)
    if kind == "disk":
        return np.stack([np.hypot(local[:, 0], local[:, 1]), u_phi], axis=1)
    return np.stack([u_phi, local[:, 2]], axis=1)


def _sphere_grid(n_theta: int):
    """Local unit-sphere UV tessellation: (triangles (n,3,3), uvs (n,3,2))."""
    n_phi = 2 * n_theta
    i, j = np.meshgrid(np.arange(n_theta), np.arange(n_phi), indexing="ij")
    i, j = i.ravel(), j.ravel()

    def corner(ti, pj, pole_u=None):
        theta = np.pi * ti / n_theta
        phi = 2.0 * np.pi * pj / n_phi
        p = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)],
                     axis=1)
        u = pj / n_phi
        if pole_u is not None:  # the pole has no phi: use the segment's middle
            at_pole = (ti == 0) | (ti == n_theta)
            u = np.where(at_pole, pole_u, u)
        return p, np.stack([u, ti / n_theta], axis=1)

    mid = (j + 0.5) / n_phi
    a = corner(i, j, mid)
    b = corner(i + 1, j, mid)
    c = corner(i + 1, j + 1, mid)
    d = corner(i, j + 1, mid)
    # Two triangles per quad (a, b, c) and (a, c, d); the one collapsing at a pole is skipped.
    t1 = i < n_theta - 1
    t2 = i > 0
    tris = np.concatenate([np.stack([a[0], b[0], c[0]], 1)[t1], np.stack([a[0], c[0], d[0]], 1)[t2]])
    uvs = np.concatenate([np.stack([a[1], b[1], c[1]], 1)[t1], np.stack([a[1], c[1], d[1]], 1)[t2]])
    return tris, uvs


def _distance_to_origin(tris: np.ndarray) -> np.ndarray:
    """(n,) distance from the origin to the closest point of each triangle (n, 3, 3)."""
    v0, v1, v2 = tris[:, 0], tris[:, 1], tris[:, 2]
    n = cross_area(tris)
    nn = np.einsum("ij,ij->i", n, n)
    t = np.einsum("ij,ij->i", v0, n) / nn
    q = t[:, None] * n  # projection of the origin onto the plane
    inside = np.ones(len(tris), dtype=bool)
    for a, b in ((v0, v1), (v1, v2), (v2, v0)):
        inside &= np.einsum("ij,ij->i", np.cross(b - a, q - a), n) >= 0.0
    best = np.where(inside, np.abs(t) * np.sqrt(nn), np.inf)
    for a, b in ((v0, v1), (v1, v2), (v2, v0)):
        e = b - a
        s = np.clip(-np.einsum("ij,ij->i", a, e) / np.einsum("ij,ij->i", e, e), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(a + s[:, None] * e, axis=1))
    return best


def _polygon_segments(tolerance: float, area_exponent: float) -> tuple[int, float, float]:
    """Fewest rim segments n whose area-preserving polygon stays within ``tolerance`` of the unit
    circle: returns (n, scale k, deviation). area_exponent 2 for a disk (area ~ k^2), 1 for a
    cylinder side (area ~ k, perimeter preserved)."""
    n = np.arange(3, 200000, dtype=np.float64)
    if area_exponent == 2:
        k = np.sqrt(np.pi / (0.5 * n * np.sin(2.0 * np.pi / n)))
    else:
        k = np.pi / (n * np.sin(np.pi / n))
    deviation = np.maximum(k - 1.0, 1.0 - k * np.cos(np.pi / n))
    first = int(np.argmax(deviation <= tolerance))
    if deviation[first] > tolerance:
        raise ValueError(f"tessellation_tolerance={tolerance} is too small")
    return int(n[first]), float(k[first]), float(deviation[first])


def _tessellate_local(kind: str, tolerance: float):
    """Local tessellation of a unit analytic shape, before area scaling.

    Returns (triangles (n,3,3), uvs (n,3,2), local front normals (n,3), rescale(tris, k) and the
    exponent of k in the area, a deviation(k) function).
    """
    if kind == "disk":
        n, _, _ = _polygon_segments(tolerance, 2)
        j = np.arange(n)
        phi0, phi1 = 2 * np.pi * j / n, 2 * np.pi * (j + 1) / n
        zeros = np.zeros(n)
        center = np.zeros((n, 3))
        rim0 = np.stack([np.cos(phi0), np.sin(phi0), zeros], 1)
        rim1 = np.stack([np.cos(phi1), np.sin(phi1), zeros], 1)
        tris = np.stack([center, rim0, rim1], 1)
        # disk.cpp: uv = (r, phi / 2 pi); the centre takes the segment's middle angle.
        uvs = np.stack([np.stack([zeros, (j + 0.5) / n], 1), np.stack([np.ones(n), j / n], 1),
                        np.stack([np.ones(n), (j + 1) / n], 1)], 1)
        front = np.tile([0.0, 0.0, 1.0], (n, 1))
        return tris, uvs, front, 2, lambda k: max(k - 1.0, 1.0 - k * np.cos(np.pi / n))
    if kind == "cylinder":
        n, _, _ = _polygon_segments(tolerance, 1)
        j = np.arange(n)
        phi0, phi1 = 2 * np.pi * j / n, 2 * np.pi * (j + 1) / n
        zeros, ones = np.zeros(n), np.ones(n)
        a = np.stack([np.cos(phi0), np.sin(phi0), zeros], 1)
        b = np.stack([np.cos(phi1), np.sin(phi1), zeros], 1)
        c, d = b + [0, 0, 1], a + [0, 0, 1]
        # cylinder.cpp: uv = (phi / 2 pi, z) with the local cylinder of radius 1, z in [0, 1].
        ua = np.stack([j / n, zeros], 1)
        ub = np.stack([(j + 1) / n, zeros], 1)
        uc, ud = ub + [0, 1], ua + [0, 1]
        tris = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
        uvs = np.concatenate([np.stack([ua, ub, uc], 1), np.stack([ua, uc, ud], 1)])
        mid = np.concatenate([(phi0 + phi1) / 2] * 2)
        front = np.stack([np.cos(mid), np.sin(mid), np.zeros_like(mid)], 1)
        return tris, uvs, front, 1, lambda k: max(k - 1.0, 1.0 - k * np.cos(np.pi / n))
    # sphere: refine the latitude-longitude grid (a loop over levels) until the area-preserving
    # tessellation is within tolerance; the first guess is the equator cell's chord error a^2/4.
    n_theta = max(2, int(np.ceil(0.75 * np.pi / (2.0 * np.sqrt(tolerance)))))
    while True:
        tris, uvs = _sphere_grid(n_theta)
        k = np.sqrt(4.0 * np.pi / (0.5 * np.linalg.norm(cross_area(tris), axis=1).sum()))
        inner = _distance_to_origin(tris).min()
        deviation = max(k - 1.0, 1.0 - k * inner)
        if deviation <= tolerance:
            break
        n_theta = int(np.ceil(n_theta * 1.1))
    front = tris.mean(axis=1)
    return tris, uvs, front, 2, lambda k, inner=inner: max(k - 1.0, 1.0 - k * inner)


def _analytic_area(kind: str, m: np.ndarray) -> float:
    """Exact area of the analytic surface under ``to_world`` (3x3 linear part m), as Mitsuba
    defines the shape: sphere 4 pi r^2 (r = |m e_x|), disk pi |m e_x x m e_y| (any affine map of
    the unit disk), cylinder 2 pi r l (r = |m e_x|, l = |m e_z|)."""
    ex, ey, ez = m[:, 0], m[:, 1], m[:, 2]
    if kind == "sphere":
        return 4.0 * np.pi * float(ex @ ex)
    if kind == "disk":
        return np.pi * float(np.linalg.norm(np.cross(ex, ey)))
    return 2.0 * np.pi * float(np.linalg.norm(ex) * np.linalg.norm(ez))


def tessellate(kind: str, to_world: np.ndarray, flipped: bool, tolerance: float):
    """World-space triangles (n,3,3), uvs (n,3,2) and a description of an analytic shape;
    ``flipped`` is the shape's ``has_flipped_normals()``."""
    tris, uvs, front, exponent, deviation_of = _tessellate_local(kind, tolerance)
    m, t = to_world[:3, :3], to_world[:3, 3]

    def world(local):
        return local @ m.T + t

    # Area preservation: scale about the local axis/centre by k so the world polygon area equals
    # the analytic one (sphere and disk areas scale as k^2, the cylinder side as k).
    radial = tris.copy()
    if kind == "cylinder":
        radial[..., 2] = 0.0
    target = _analytic_area(kind, m)
    polygon = 0.5 * np.linalg.norm(cross_area(world(tris)), axis=1).sum()
    k = (target / polygon) ** (1.0 / exponent)
    local = tris + (k - 1.0) * radial
    out = world(local)
    # Front: Mitsuba transforms the local normal with the inverse transpose (so mirrors keep it
    # outward), except the cylinder's dp_du x dp_dv, which a mirror reverses; re-wind the
    # triangles whose world winding disagrees, then honour the flip flag.
    front_world = front @ np.linalg.inv(m)
    if kind == "cylinder":
        front_world *= np.sign(np.linalg.det(m))
    wrong = np.einsum("ij,ij->i", cross_area(out), front_world) < 0.0
    if flipped:
        wrong = ~wrong
    out[wrong] = out[wrong][:, [0, 2, 1]]
    uvs[wrong] = uvs[wrong][:, [0, 2, 1]]
    deviation = deviation_of(k)
    text = (f"{kind}: {len(out)} triangles, chord error <= {100.0 * deviation:.3g}% of radius "
            f"(tolerance {100.0 * tolerance:.3g}%), area preserved")
    return out, uvs, text

