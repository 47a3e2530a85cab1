"""Textures on triangles: evaluation at surface points, area averages, and baking into bitmaps.

A Mitsuba texture is evaluated at many surface points in one vectorized call
(:func:`eval_texture`); a point is given by its uv (the texture's parameterisation, in which a
``bitmap`` covers [0, 1]^2 through its ``to_uv`` transform), its position (scene units) and its
unit normal. The values are the texture's own: a dimensionless reflectance, or a radiance
[W/(m^2 sr)] for an emitter's texture. A point of a triangle gets the uv interpolated from the
triangle's corners, or on a tessellated analytic shape Mitsuba's own uv of the true surface there
(:func:`interpolate`).

:func:`area_average` averages a texture over each triangle with a stratified, equal-weight rule:
the centroids of the TEXTURE_SUBDIVISION^2 congruent sub-triangles (exact for textures linear in
uv). :func:`texture_grid` and :func:`bake` resample a texture on its own texel grid (a bitmap's
texel centres, or a PROCEDURAL_BAKE_RESOLUTION^2 grid over [0, 1]^2 for a procedural texture) into
a float ``bitmap`` with the same ``to_uv`` and ``filter_type``. Source for the texture plugins and
their parameters: the Mitsuba 3 plugin reference
(https://mitsuba.readthedocs.io/en/stable/src/generated/plugins_textures.html).
"""

from __future__ import annotations

import numpy as np

from .tessellation import surface_uv

#: Subdivision of a triangle for averaging a texture: 4 x 4 -> 16 congruent sub-triangles, each
#: sampled at its centroid (a stratified, equal-weight rule, exact for textures linear in uv).
TEXTURE_SUBDIVISION = 4

#: Resolution of the grid on which a procedural (non-bitmap) texture is baked when its mapping
#: changes values (a principled base_color times 1 - metallic, or a clamp).
PROCEDURAL_BAKE_RESOLUTION = 512


def interpolate(uvs, vertices, bary, surface=None):
    """uv (m, 2) and p (m, 3) at barycentric (m, 2) points of triangles uvs (m,3,2), v (m,3,3).

    With ``surface`` = (kind, to_world) of an analytic shape the uv is Mitsuba's own at p
    (:func:`~hradio.scene.tessellation.surface_uv`), not the corners' interpolated.
    """
    w0 = 1.0 - bary[:, 0] - bary[:, 1]
    p = w0[:, None] * vertices[:, 0] + bary[:, 0:1] * vertices[:, 1] + bary[:, 1:2] * vertices[:, 2]
    if surface is not None:
        return surface_uv(surface[0], surface[1], p), p
    uv = w0[:, None] * uvs[:, 0] + bary[:, 0:1] * uvs[:, 1] + bary[:, 1:2] * uvs[:, 2]
    return uv, p


def eval_texture(texture, uv, p=None, n=None) -> np.ndarray:
    """(m, 3) values of a Mitsuba texture at m surface points, in one vectorized call."""
    import drjit as dr
    import mitsuba as mi

    m = uv.shape[0]
    if m == 0:
        return np.zeros((0, 3))
    si = dr.zeros(mi.SurfaceInteraction3f, m)
    uv32 = np.ascontiguousarray(uv, dtype=np.float32)
    si.uv = mi.Point2f(uv32[:, 0].copy(), uv32[:, 1].copy())
    if p is not None:
        p32 = np.ascontiguousarray(p, dtype=np.float32)
        si.p = mi.Point3f(p32[:, 0].copy(), p32[:, 1].copy(), p32[:, 2].copy())
    if n is not None:
        n32 = np.ascontiguousarray(n, dtype=np.float32)
        si.n = mi.Normal3f(n32[:, 0].copy(), n32[:, 1].copy(), n32[:, 2].copy())
        si.sh_frame = mi.Frame3f(si.n)
    si.wi = mi.Vector3f(0, 0, 1)
    value = texture.eval(si)
    dr.eval(value)
    channels = [np.broadcast_to(np.asarray(value[c], dtype=np.float64), (m,)) for c in range(3)]
    return np.stack(channels, axis=1)


def texture_name(texture) -> str:
    """A texture's name for messages: a bitmap's file name, else its class name."""
    text = str(texture)
    if 'name = "' in text:
        return text.split('name = "', 1)[1].split('"', 1)[0]
    return texture.class_name()


def texture_grid(texture):
    """(uv (m, 2), (h, w), to_uv matrix 3x3 or None, filter) where the texture is sampled to bake.

    A bitmap is sampled at its texel centres (mapped back through its ``to_uv``); a procedural
    texture on a PROCEDURAL_BAKE_RESOLUTION^2 grid over [0, 1]^2.
    """
    import mitsuba as mi

    if "Bitmap" in texture.class_name():
        params = mi.traverse(texture)
        h, w = params["data"].shape[:2]
        to_uv = np.array(params["to_uv"].matrix, dtype=np.float64).reshape(3, 3)
    else:
        h = w = PROCEDURAL_BAKE_RESOLUTION
        to_uv = None
    jj, ii = np.meshgrid(np.arange(h), np.arange(w), indexing="ij")
    texel = np.stack([(ii.ravel() + 0.5) / w, (jj.ravel() + 0.5) / h], axis=1)

    def to_surface(t):
        if to_uv is None:
            return t
        inv = np.linalg.inv(to_uv)
        return t @ inv[:2, :2].T + inv[:2, 2]

    uv = to_surface(texel)
    filter_type = "bilinear"
    if to_uv is not None:
        # A nearest-filtered bitmap is constant within a texel: probe a quarter texel away.
        probe = to_surface(texel + np.array([0.3 / w, 0.3 / h]))
        if np.array_equal(eval_texture(texture, uv), eval_texture(texture, probe)):
            filter_type = "nearest"
    return uv, (h, w), to_uv, filter_type


def bake(values: np.ndarray, shape, to_uv, filter_type):
    """A float (linear) bitmap texture holding ``values`` (m, 3) on the grid of texture_grid."""
    import mitsuba as mi

    h, w = shape
    bitmap = mi.Bitmap(np.ascontiguousarray(values.reshape(h, w, 3), dtype=np.float32))
    d = {"type": "bitmap", "bitmap": bitmap, "raw": True, "filter_type": filter_type}
    if to_uv is not None:
        d["to_uv"] = mi.ScalarTransform3f(to_uv.tolist())
    return mi.load_dict(d)


def constant_value(texture) -> np.ndarray:
    """(3,) value of a spatially constant texture (evaluated at uv = (0.5, 0.5))."""
    return eval_texture(texture, np.full((1, 2), 0.5))[0]


def _subtriangle_centroids(k: int) -> np.ndarray:
    """(k^2, 2) barycentric (b1, b2) centroids of the k^2 congruent sub-triangles of a triangle."""
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    i, j = i.ravel(), j.ravel()
    up = i + j <= k - 1
    down = i + j <= k - 2
    return np.concatenate([np.stack([i[up] + 1 / 3, j[up] + 1 / 3], 1),
                           np.stack([i[down] + 2 / 3, j[down] + 2 / 3], 1)]) / k


#: (TEXTURE_SUBDIVISION^2, 2) barycentric points of the averaging rule: the centroids of the
#: congruent sub-triangles, all inside the triangle (none on an edge, where a texture seam or
#: texel edge would be sampled). Averages over triangles (:func:`area_average`) and over
#: elements (:func:`hradio.mesh.make_elements`) both use it.
AVERAGE_POINTS = _subtriangle_centroids(TEXTURE_SUBDIVISION)


def area_average(albedo, tris, uvs, normals, surface=None) -> np.ndarray:
    """(n, 3) area average of an albedo (:class:`~hradio.scene.materials.Albedo`) over each
    triangle: constant, or the 16-point stratified rule (centroids of the 4 x 4 congruent
    sub-triangles) evaluated in one call per shape; ``surface`` as for :func:`interpolate`."""
    n = len(tris)
    if albedo.texture is None:
        return np.broadcast_to(albedo.value, (n, 3)).copy()
    bary = AVERAGE_POINTS
    s = len(bary)
    b = np.tile(bary, (n, 1))
    rep = np.repeat(np.arange(n), s)
    uv, p = interpolate(uvs[rep], tris[rep], b, surface)
    values = albedo.eval(uv, p, normals[rep])
    return values.reshape(n, s, 3).mean(axis=1)

