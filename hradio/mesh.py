"""Meshing: oriented patches and their regular 4^L subdivision into elements.

A *patch* is one side of one scene triangle that can carry radiosity: the front of every
triangle whose front reflects or emits, and the back of every triangle with a ``twosided`` BSDF.
(A side that neither reflects nor emits has B = 0 for ever; it still blocks light, because
visibility traces the scene's full geometry.)

An *element* is a sub-triangle of a patch. Subdividing a triangle L times at its edge midpoints
(Hanrahan, Salzman & Aupperle 1991, the four-way split used by the hierarchical solver) gives the
regular barycentric grid of m = 2^L cells per edge: m^2 congruent sub-triangles. A sub-triangle is
addressed by its *cell* (i, j, down) with b1 in [i/m, (i+1)/m], b2 in [j/m, (j+1)/m]:

- an "up" cell has corners (i, j), (i+1, j), (i, j+1) (in units of 1/m, as (b1, b2)), i + j <= m - 1;
- a "down" cell has corners (i+1, j), (i+1, j+1), (i, j+1), i + j <= m - 2.

Both keep the parent's winding. Their index inside the patch is ``2 m i - i^2 + 2 j + down``
(rows of constant i, up and down cells interleaved), which :func:`cell_of_point` inverts for a
point given by its barycentric coordinates, so rays that hit the geometry find their element in
closed form.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .scene import BACK, FRONT, Scene
from .scene.textures import AVERAGE_POINTS


@dataclasses.dataclass(eq=False)
class Patches:
    """Oriented triangle sides that carry radiosity (structure of arrays, length n_patches)."""

    triangle: np.ndarray  # (n,) int64 index of the scene triangle
    side: np.ndarray  # (n,) int8, FRONT or BACK
    reflectance: np.ndarray  # (n, 3) per-triangle average
    emission: np.ndarray  # (n, 3) E [W/m^2]

    @property
    def n_patches(self) -> int:
        return int(self.triangle.shape[0])


def patches_of(scene: Scene) -> Patches:
    """All patches of ``scene``: fronts that reflect or emit, backs that reflect."""
    refl = scene.reflectance
    emis = scene.emission
    carries = (refl.max(axis=2) > 0) | (emis.max(axis=2) > 0)  # (n_tri, 2)
    tri, side = np.nonzero(carries)
    return Patches(
        triangle=tri.astype(np.int64),
        side=side.astype(np.int8),
        reflectance=refl[tri, side],
        emission=emis[tri, side],
    )


def oriented_vertices(scene: Scene, triangle: np.ndarray, side: np.ndarray) -> np.ndarray:
    """(n, 3, 3) corners of the given triangle sides, wound counter-clockwise about the side's
    outward normal (the back side swaps corners 1 and 2)."""
    v = scene.vertices[triangle].copy()
    back = side == BACK
    v[back, 1], v[back, 2] = scene.vertices[triangle[back], 2], scene.vertices[triangle[back], 1]
    return v


def cell_count(level: np.ndarray) -> np.ndarray:
    """Number of elements m^2 = 4^L of a patch subdivided L times."""
    return np.left_shift(np.int64(1), 2 * np.asarray(level, dtype=np.int64))


def cell_index(i, j, down, m):
    """Index of cell (i, j, down) in a patch with m cells per edge (see module docstring)."""
    return 2 * m * i - i * i + 2 * j + down


def cells(level: int) -> np.ndarray:
    """(4^L, 3) int64 cells (i, j, down) of one patch at ``level``, in index order."""
    m = 1 << level
    i, j = np.meshgrid(np.arange(m), np.arange(m), indexing="ij")
    i, j = i.ravel(), j.ravel()
    up = np.stack([i, j, np.zeros_like(i)], axis=1)[i + j <= m - 1]
    dn = np.stack([i, j, np.ones_like(i)], axis=1)[i + j <= m - 2]
    allc = np.concatenate([up, dn])
    order = np.argsort(cell_index(allc[:, 0], allc[:, 1], allc[:, 2], m), kind="stable")
    return allc[order]


def cell_corners(i, j, down, m) -> np.ndarray:
    """(n, 3, 2) barycentric corners (b1, b2) of cells, in the parent's winding."""
    i = np.asarray(i, dtype=np.float64)
    j = np.asarray(j, dtype=np.float64)
    d = np.asarray(down, dtype=np.float64)
    m = np.asarray(m, dtype=np.float64)
    c0 = np.stack([i + d, j], axis=-1)
    c1 = np.stack([i + 1, j + d], axis=-1)
    c2 = np.stack([i, j + 1], axis=-1)
    return np.stack([c0, c1, c2], axis=-2) / m[..., None, None]


def cell_of_point(b1, b2, m):
    """Cell (i, j, down) containing barycentric point (b1, b2) in a grid of m cells per edge,
    and the point's barycentric weights (w0, w1, w2) with respect to that cell's corners.
    Works on numpy arrays and on drjit arrays (any namespace providing floor/select)."""
    x = np.clip(np.asarray(b1, dtype=np.float64) * m, 0.0, m)
    y = np.clip(np.asarray(b2, dtype=np.float64) * m, 0.0, m)
    i = np.clip(np.floor(x), 0, m - 1)
    j = np.clip(np.floor(y), 0, np.maximum(m - 1 - i, 0))
    u, v = x - i, y - j
    down = (u + v > 1.0) & (i + j <= m - 2)
    w = np.where(
        down[..., None],
        np.stack([1.0 - v, u + v - 1.0, 1.0 - u], axis=-1),
        np.stack([1.0 - u - v, u, v], axis=-1),
    )
    return i.astype(np.int64), j.astype(np.int64), down.astype(np.int64), w


def barycentric_to_world(vertices: np.ndarray, bary: np.ndarray) -> np.ndarray:
    """Points p = (1 - b1 - b2) v0 + b1 v1 + b2 v2; vertices (n, 3, 3), bary (n, ..., 2)."""
    b1 = bary[..., 0:1]
    b2 = bary[..., 1:2]
    shape = (vertices.shape[0],) + (1,) * (bary.ndim - 2) + (3,)
    v0 = vertices[:, 0].reshape(shape)
    v1 = vertices[:, 1].reshape(shape)
    v2 = vertices[:, 2].reshape(shape)
    return (1.0 - b1 - b2) * v0 + b1 * v1 + b2 * v2


#: Deepest uniform subdivision :func:`level_for_max_edge` gives: 4^30 ~ 1e18 elements per
#: triangle, far beyond any memory, but still exact in the int64 cell arithmetic (m = 2^L).
MAX_UNIFORM_LEVEL = 30


def longest_edges(vertices: np.ndarray) -> np.ndarray:
    """(n,) longest edge of each triangle (n, 3, 3) [scene units]."""
    return np.linalg.norm(vertices - np.roll(vertices, -1, axis=1), axis=2).max(axis=1)


def _levels(edges: np.ndarray, max_edge: float) -> np.ndarray:
    """Smallest L with edge / 2^L <= max_edge, as float64 (inf where max_edge is tiny)."""
    with np.errstate(over="ignore", divide="ignore"):
        return np.ceil(np.log2(np.maximum(edges / max_edge, 1.0)) - 1e-12)


def element_count(edges: np.ndarray, max_edge: float) -> float:
    """Elements of the uniform 4^L meshing at ``max_edge`` of triangles with these longest
    ``edges``: sum 4^L, in float64, so that it is inf rather than wrapped round (an int64
    ``1 << 2L`` is 0 at L = 32) however small ``max_edge`` is."""
    return float(np.sum(np.exp2(2.0 * _levels(np.asarray(edges, dtype=np.float64), max_edge))))


def level_for_max_edge(scene: Scene, triangle: np.ndarray, max_edge: float | None) -> np.ndarray:
    """Smallest L with longest_edge / 2^L <= max_edge, per triangle (0 when max_edge is None)."""
    if max_edge is None:
        return np.zeros(len(triangle), dtype=np.int64)
    if not np.isfinite(max_edge) or max_edge <= 0:
        raise ValueError(f"max_edge must be a positive length, got {max_edge!r}")
    levels = _levels(longest_edges(scene.vertices[triangle]), max_edge)
    if levels.size and levels.max() > MAX_UNIFORM_LEVEL:
        raise ValueError(f"max_edge {max_edge:g} would split a triangle {levels.max():g} times "
                         f"(at most {MAX_UNIFORM_LEVEL}, 4^{MAX_UNIFORM_LEVEL} elements); use a "
                         "larger max_edge")
    return levels.astype(np.int64)


@dataclasses.dataclass(eq=False)
class Elements:
    """Elements (sub-triangles of patches) as structure of arrays, length n_elements."""

    patch: np.ndarray  # (n,) int64 into Patches
    triangle: np.ndarray  # (n,) int64 scene triangle
    side: np.ndarray  # (n,) int8
    level: np.ndarray  # (n,) int64 L (m = 2^L cells per edge)
    cell: np.ndarray  # (n, 3) int64 (i, j, down)
    bary: np.ndarray  # (n, 3, 2) barycentric corners in the scene triangle's own winding
    vertices: np.ndarray  # (n, 3, 3) world corners wound about the side's normal
    areas: np.ndarray  # (n,)
    normals: np.ndarray  # (n, 3) unit, pointing to the side that carries B
    reflectance: np.ndarray  # (n, 3)
    emission: np.ndarray  # (n, 3)

    @property
    def n_elements(self) -> int:
        return int(self.patch.shape[0])


def make_elements(
    scene: Scene, patches: Patches, patch: np.ndarray, level: np.ndarray, cell: np.ndarray
) -> Elements:
    """Elements for given (patch, level, cell) triples, with geometry, reflectance (textures
    averaged over the element by the rule of :func:`hradio.scene.textures.area_average`: the
    centroids of its 16 congruent sub-triangles) and emission."""
    triangle = patches.triangle[patch]
    side = patches.side[patch]
    m = np.left_shift(np.int64(1), level)
    bary = cell_corners(cell[:, 0], cell[:, 1], cell[:, 2], m)
    tri_v = scene.vertices[triangle]
    world = barycentric_to_world(tri_v, bary)  # (n, 3, 3)
    back = side == BACK
    oriented = world.copy()
    oriented[back, 1], oriented[back, 2] = world[back, 2], world[back, 1]
    n = np.cross(oriented[:, 1] - oriented[:, 0], oriented[:, 2] - oriented[:, 0])
    nn = np.linalg.norm(n, axis=1)
    areas = 0.5 * nn
    normals = n / np.maximum(nn, 1e-300)[:, None]
    reflectance = patches.reflectance[patch].copy()
    textured = _textured_triangles(scene, triangle)
    if textured.any():
        idx = np.nonzero(textured)[0]
        pts = AVERAGE_POINTS  # the rule of the per-triangle averages, in element coordinates
        # points inside each element, expressed in the triangle's barycentric coordinates
        sub = bary[idx]  # (k, 3, 2)
        local = pts[None, :, :]  # (1, q, 2)
        pb = (
            (1 - local[..., 0:1] - local[..., 1:2]) * sub[:, None, 0]
            + local[..., 0:1] * sub[:, None, 1]
            + local[..., 1:2] * sub[:, None, 2]
        )  # (k, q, 2)
        q = pts.shape[0]
        values = scene.reflectance_at(
            np.repeat(triangle[idx], q), np.repeat(side[idx], q), pb.reshape(-1, 2)
        ).reshape(len(idx), q, 3)
        reflectance[idx] = values.mean(axis=1)
    return Elements(
        patch=patch.astype(np.int64),
        triangle=triangle,
        side=side,
        level=level.astype(np.int64),
        cell=cell.astype(np.int64),
        bary=bary,
        vertices=oriented,
        areas=areas,
        normals=normals,
        reflectance=reflectance,
        emission=patches.emission[patch].copy(),
    )


def _textured_triangles(scene: Scene, triangle: np.ndarray) -> np.ndarray:
    flags = getattr(scene, "textured_shapes", None)
    if flags is None:
        return np.zeros(len(triangle), dtype=bool)
    flags = np.asarray(flags, dtype=bool)
    return flags[scene.shape_index[triangle]]


def max_edge_for_budget(scene: Scene, n_elements: int) -> float:
    """The largest ``max_edge`` whose uniform 4^L meshing of ``scene`` gives at most
    ``n_elements`` elements (bisection on a log scale; at least one element per patch)."""
    patches = patches_of(scene)
    edges = longest_edges(scene.vertices[patches.triangle])
    hi = float(edges.max()) if edges.size else 1.0
    if element_count(edges, hi) >= n_elements:
        return hi
    lo = hi / 2.0**20
    for _ in range(60):  # bisection steps
        mid = np.sqrt(lo * hi)
        if element_count(edges, mid) > n_elements:
            lo = mid
        else:
            hi = mid
    return hi
