"""Links of hierarchical radiosity: receiver <- source interactions as structure of arrays.

A link r <- s carries (Hanrahan, Salzman & Aupperle 1991):

- ``form_factor``: F_rs with visibility, F_rs = F^unoccluded_rs * H_rs (dimensionless);
- ``unoccluded``: F^unoccluded_rs from the point-to-polygon closed form integrated over r;
- ``visibility``: H_rs, the visible fraction of ``n_rays`` shadow rays between the two elements
  (0 < H < 1 marks a partially visible pair, i.e. a shadow boundary);
- ``spread``: the variation of the point-to-source form factor across the receiver, max - min of
  F_dA->s at the centroids of r's four children (what a constant-radiosity receiver misses);
- ``quadrature_error``: the kernel's own estimate of |F_high - F_low|.

:func:`evaluate_links` fills all of these for whole arrays of new links at once (drjit kernels
for the form factors and the shadow rays, no Python loop over links).
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(eq=False)
class Links:
    receiver: np.ndarray  # (n,) int64 node id
    source: np.ndarray  # (n,) int64 node id
    form_factor: np.ndarray  # (n,) float64, with visibility
    unoccluded: np.ndarray  # (n,) float64
    visibility: np.ndarray  # (n,) float32
    spread: np.ndarray  # (n,) float64
    quadrature_error: np.ndarray  # (n,) float64

    @property
    def n_links(self) -> int:
        return int(self.receiver.shape[0])

    @classmethod
    def empty(cls) -> "Links":
        z = np.zeros(0)
        return cls(np.zeros(0, np.int64), np.zeros(0, np.int64), z, z, np.zeros(0, np.float32), z, z)

    def select(self, mask) -> "Links":
        return Links(*(getattr(self, f.name)[mask] for f in dataclasses.fields(self)))

    @staticmethod
    def concatenate(parts) -> "Links":
        parts = [p for p in parts if p.n_links] or [Links.empty()]
        return Links(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in dataclasses.fields(Links)))


def child_centroids(vertices: np.ndarray) -> np.ndarray:
    """(n, 4, 3) centroids of the four midpoint children of triangles (n, 3, 3): the three corner
    children at barycentric (2/3, 1/6, 1/6) and permutations, and the middle child at (1/3, 1/3, 1/3)."""
    w = np.array([[2 / 3, 1 / 6, 1 / 6], [1 / 6, 2 / 3, 1 / 6], [1 / 6, 1 / 6, 2 / 3], [1 / 3, 1 / 3, 1 / 3]])
    return np.einsum("kc,ncj->nkj", w, vertices)


#: Links evaluated per batch (bounds the temporaries: about 1 kB a link).
LINK_BATCH = 1 << 19


def evaluate_links(receiver, source, node_vertices, node_normals, visibility, *, n_rays: int, stream_offset: int,
                   near_rtol: float | None = None):
    """:class:`Links` for receiver <- source node pairs, in batches of LINK_BATCH (see
    :func:`_evaluate_batch`)."""
    receiver = np.asarray(receiver, dtype=np.int64)
    source = np.asarray(source, dtype=np.int64)
    parts = [
        _evaluate_batch(receiver[s:s + LINK_BATCH], source[s:s + LINK_BATCH], node_vertices, node_normals, visibility,
                        n_rays=n_rays, stream_offset=stream_offset + s, near_rtol=near_rtol)
        for s in range(0, len(receiver), LINK_BATCH)  # batches of links, each whole-array
    ]
    return Links.concatenate(parts)


def _evaluate_batch(receiver, source, node_vertices, node_normals, visibility, *, n_rays: int, stream_offset: int,
                    near_rtol: float | None = None):
    """:class:`Links` for receiver <- source node pairs, with form factors, errors and visibility.

    ``near_rtol`` loosens the adaptive quadrature of near pairs (the kernel's default when None);
    its error estimate goes into ``quadrature_error``, which the refinement oracle weighs."""
    from .formfactor import point_to_triangle, triangle_form_factors_with_error

    receiver = np.asarray(receiver, dtype=np.int64)
    source = np.asarray(source, dtype=np.int64)
    n = len(receiver)
    if n == 0:
        return Links.empty()
    rv = node_vertices[receiver]
    sv = node_vertices[source]
    F0, err = triangle_form_factors_with_error(rv, sv, **({} if near_rtol is None else {"near_rtol": near_rtol}))
    pts = child_centroids(rv).reshape(-1, 3)
    pf = point_to_triangle(pts, np.repeat(node_normals[receiver], 4, axis=0), np.repeat(sv, 4, axis=0)).reshape(n, 4)
    spread = pf.max(axis=1) - pf.min(axis=1)
    H = np.zeros(n, dtype=np.float32)
    nz = F0 > 0
    if nz.any():
        H[nz] = visibility.pair_fraction(rv[nz], sv[nz], n_rays=n_rays, stream_offset=stream_offset)
    return Links(receiver=receiver, source=source, form_factor=F0 * H, unoccluded=F0, visibility=H,
                 spread=spread, quadrature_error=np.asarray(err, dtype=np.float64))
