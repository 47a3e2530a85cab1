"""Visibility H between surface points: shadow rays through Mitsuba 3's ray tracer.

This is the only module that traces shadow rays. The scene's triangles (every shape that was
kept, whether or not it carries radiosity: a black one-sided wall still blocks light) are put
in one Mitsuba mesh, and rays are tested in whole batches with ``mi.Scene.ray_test``.

Self-intersection: a ray from surface point p (normal n, facing the other point) to q starts at
p + delta * n_p and ends at q + delta * n_q, where delta = ``offset`` (default 1e-5 times the scene's
bounding-box diagonal; Mitsuba traces in float32, so an offset far above the float32 spacing of
the coordinates is needed). The ray's maxt is the distance between the offset points times
(1 - 1e-4).

Pair visibility H_ij (the fraction of the receiver-source transfer that is unoccluded) is
estimated with ``n_rays`` rays between uniform random points x on the receiver and y on the
source, drawn from drjit's PCG32 with a fixed seed and the pair's index as its stream, so results
are reproducible bit for bit, whatever the batch size. It is the ratio estimator

    H_ij = sum_k K(x_k, y_k) V(x_k, y_k) / sum_k K(x_k, y_k),   K = max(cos_x, 0) max(cos_y, 0) / r^2,

i.e. visibility weighted by the form factor kernel, so that F_ij = F^unoccluded_ij * H_ij. An
unweighted fraction would count rays from receiver points behind the source's plane (which carry
no transfer, and which the closed-form F^unoccluded already leaves out) as blocked, and bias H
low wherever an element straddles another's plane. Pairs whose samples all have K = 0 get H = 1.

Glass that transmits (``load_scene(windows="transmit")``, :mod:`hradio.glass`) is not in the ray
scene: a ray's weight is then V times the product of the transmittances of the glass it crosses
(:meth:`Visibility.transmitted`, and the same weight in H's numerator). Without glass every
method runs the plain ``ray_test`` alone.
"""

from __future__ import annotations

import numpy as np

from .backend import ensure_variant
from .device_arrays import aligned, flat_upload
from .glass import glass_of
from .scene import Scene

#: Default self-intersection offset, relative to the scene's bounding-box diagonal.
RELATIVE_OFFSET = 1e-5
#: Rays traced per Mitsuba call (bounds the memory of one batch, about 100 bytes a ray).
BATCH_RAYS = 1 << 22


def triangle_mesh(name: str, vertices: np.ndarray):
    """A Mitsuba mesh of triangles ``vertices`` (n, 3, 3), one face per row (prim_index = row)."""
    import mitsuba as mi

    ensure_variant()
    n = vertices.shape[0]
    mesh = mi.Mesh(name, 3 * n, n, has_vertex_normals=False, has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    params["faces"] = mi.UInt32(np.arange(3 * n, dtype=np.uint32))
    params.update()
    return mesh


def build_ray_scene(vertices: np.ndarray, lights=()):
    """A Mitsuba scene holding triangles ``vertices`` (n, 3, 3) as one mesh (prim_index = row),
    and ``lights`` (:class:`hradio.lights.Light`) as its emitters (they add no geometry). Glass
    that transmits is not in it (:mod:`hradio.glass` traces it apart)."""
    import mitsuba as mi

    from .lights import emitter_entries

    return mi.load_dict({"type": "scene", "triangles": triangle_mesh("hradio_triangles", vertices),
                         **emitter_entries(lights)})


class Visibility:
    """Shadow-ray tester for one :class:`~hradio.scene.Scene`.

    Parameters
    ----------
    scene : Scene
        Geometry to trace against.
    offset : float, optional
        Self-intersection offset (scene units); default ``RELATIVE_OFFSET * scene.scale``.
    seed : int
        Seed of the point sampler used by :meth:`pair_fraction`.
    """

    def __init__(self, scene: Scene, *, offset: float | None = None, seed: int = 0):
        ensure_variant()
        self.scene = scene
        self.offset = float(offset if offset is not None else RELATIVE_OFFSET * scene.scale)
        self.seed = int(seed)
        self.mi_scene = build_ray_scene(scene.vertices, scene.lights)
        #: The scene's transmitting glass (:class:`hradio.glass.Glass`), None without.
        self.glass = glass_of(scene)
        self.rays_traced = 0

    # ------------------------------------------------------------------ points to points
    def _test(self, o, d, maxt):
        """Occlusion mask for one batch of drjit rays (True = blocked)."""
        import mitsuba as mi

        ray = mi.Ray3f(o, d)
        ray.maxt = maxt
        return self.mi_scene.ray_test(ray)

    def _segment(self, p, n_p, q, n_q):
        """(origin, unit direction, maxt) of the offset shadow rays from p to q."""
        import drjit as dr
        import mitsuba as mi

        off = dr.opaque(mi.Float, self.offset)
        o = p + n_p * off
        t = q + n_q * off
        d = t - o
        dist = dr.norm(d)
        d = d / dr.maximum(dist, 1e-30)
        return o, d, dist * dr.opaque(mi.Float, 1.0 - 1e-4)

    def visible_dr(self, p, n_p, q, n_q):
        """drjit version of :meth:`visible` on mi.Point3f/mi.Vector3f arrays; returns mi.Bool."""
        o, d, maxt = self._segment(p, n_p, q, n_q)
        return ~self._test(o, d, maxt)

    def transmitted_dr(self, p, n_p, q, n_q):
        """drjit version of :meth:`transmitted`; returns mi.Float."""
        import drjit as dr

        o, d, maxt = self._segment(p, n_p, q, n_q)
        seen = ~self._test(o, d, maxt)
        if self.glass is None:
            return dr.select(seen, 1.0, 0.0)
        return dr.select(seen, self.glass.transmittance(o, d, maxt, seen), 0.0)

    def visible(self, origins, origin_normals, targets, target_normals) -> np.ndarray:
        """bool (n,): True where the segment between the (offset) points is unoccluded by the
        opaque triangles (glass never blocks; :meth:`transmitted` weighs it).

        ``origin_normals`` / ``target_normals`` must point to the side each point sees the other
        from (the side that carries radiosity).
        """
        return self._batched(self.visible_dr, bool, origins, origin_normals, targets, target_normals)

    def transmitted(self, origins, origin_normals, targets, target_normals) -> np.ndarray:
        """float32 (n,): the segment's weight, 0 where opaque triangles block it, else the
        product of the transmittances of the glass it crosses (:mod:`hradio.glass`; 1 without
        glass). Arguments as for :meth:`visible`."""
        if self.glass is None:
            return self.visible(origins, origin_normals, targets, target_normals).astype(np.float32)
        return self._batched(self.transmitted_dr, np.float32, origins, origin_normals, targets, target_normals)

    def transmitted_arrays(self, p, n_p, q, n_q) -> np.ndarray:
        """:meth:`transmitted` of drjit arrays (mi.Vector3f each, of equal width): the same
        values for the same float32 points, without a round trip of the points through numpy."""
        import drjit as dr
        import mitsuba as mi

        n = dr.width(p)
        out = np.empty(n, dtype=np.float32)
        for s in range(0, n, BATCH_RAYS):  # batches of rays, each one drjit kernel
            e = min(n, s + BATCH_RAYS)
            whole = s == 0 and e == n
            idx = None if whole else dr.arange(mi.UInt32, s, e)
            ends = [v if whole else dr.gather(mi.Vector3f, v, idx) for v in (p, n_p, q, n_q)]
            vis = self.transmitted_dr(mi.Point3f(ends[0]), ends[1], mi.Point3f(ends[2]), ends[3])
            dr.eval(vis)
            out[s:e] = vis.numpy()
        self.rays_traced += n
        return out

    def _batched(self, kernel, dtype, *points) -> np.ndarray:
        """``kernel(p, n_p, q, n_q)`` over the (n, 3) numpy arrays ``points``, in batches."""
        import drjit as dr
        import mitsuba as mi

        arrays = [np.ascontiguousarray(a, dtype=np.float32).reshape(-1, 3) for a in points]
        n = arrays[0].shape[0]
        out = np.empty(n, dtype=dtype)
        for s in range(0, n, BATCH_RAYS):  # batches of rays, each one drjit kernel
            e = min(n, s + BATCH_RAYS)
            # flat (zero-copy) uploads; the (n, 3) -> Vector3f gather happens inside the kernel
            idx = dr.arange(mi.UInt32, e - s)
            p, n_p, q, n_q = (dr.gather(mi.Vector3f, mi.Float(aligned(a[s:e].reshape(-1), np.float32)), idx)
                              for a in arrays)
            vis = kernel(mi.Point3f(p), n_p, mi.Point3f(q), n_q)
            dr.eval(vis)
            out[s:e] = vis.numpy()
        self.rays_traced += n
        return out

    # ------------------------------------------------------------------ triangles to triangles
    def pair_fraction(self, receiver_vertices, source_vertices, *, n_rays: int = 4, stream_offset: int = 0,
                      streams: np.ndarray | None = None):
        """Visible fraction H (n,) float32 between triangle pairs, from ``n_rays`` rays each.

        ``receiver_vertices`` and ``source_vertices`` are (n, 3, 3) corners wound about the normal
        of the side that carries radiosity. Pair k uses PCG32 stream ``stream_offset + k``, or
        ``stream_offset + streams[k]`` where ``streams`` is given.
        """
        import drjit as dr
        import mitsuba as mi

        rv = np.asarray(receiver_vertices, dtype=np.float32)
        sv = np.asarray(source_vertices, dtype=np.float32)

        def ends(s, e):
            return (rv[s:e], None), (sv[s:e], None)

        return self._fractions(ends, rv.shape[0], n_rays, stream_offset, streams)

    def node_pair_fraction(self, node_vertices, receiver, source, *, n_rays: int = 4, stream_offset: int = 0,
                           streams: np.ndarray | None = None):
        """:meth:`pair_fraction` of the pairs ``node_vertices[receiver[k]]`` <-
        ``node_vertices[source[k]]``, the same values bit for bit: the corners are gathered per
        ray from one upload of ``node_vertices`` (m, 3, 3) instead of two arrays of pairs."""
        import mitsuba as mi

        flat = flat_upload(node_vertices, mi.Float, np.float32)  # once per node array (hradio.device_arrays)
        receiver = np.asarray(receiver, dtype=np.uint32)
        source = np.asarray(source, dtype=np.uint32)

        def ends(s, e):
            return ((flat, mi.UInt32(aligned(receiver[s:e], np.uint32))),
                    (flat, mi.UInt32(aligned(source[s:e], np.uint32))))

        return self._fractions(ends, receiver.shape[0], n_rays, stream_offset, streams)

    def node_child_pair_fraction(self, node_vertices, receiver, source, *, split_source: bool = False,
                                 n_rays: int = 4, streams: np.ndarray | None = None):
        """:meth:`pair_fraction` (pair j = 4 k + c) of the 4 n pairs child c of
        ``node_vertices[receiver[k]]`` <- ``node_vertices[source[k]]`` (with ``split_source``:
        the receiver <- child c of the source), the children those of
        :func:`hradio.hierarchy.links.child_triangles` (corner children at vertices 0, 1, 2,
        then the middle one), the same values bit for bit: the child's corners are made per ray
        from the nodes' float64 corners (the midpoints in float64, then rounded to float32, as
        numpy made and rounded them), not uploaded as (4 n, 3, 3) arrays."""
        import mitsuba as mi

        # once per node array (hradio.device_arrays)
        whole = flat_upload(node_vertices, mi.Float, np.float32)
        exact = flat_upload(node_vertices, mi.Float64, np.float64)
        split, kept = (source, receiver) if split_source else (receiver, source)
        split = np.repeat(np.asarray(split, dtype=np.uint32), 4)
        kept = np.repeat(np.asarray(kept, dtype=np.uint32), 4)
        child = np.tile(np.arange(4, dtype=np.uint32), len(receiver))

        def ends(s, e):
            children = (exact, mi.UInt32(aligned(split[s:e], np.uint32)), mi.UInt32(aligned(child[s:e], np.uint32)))
            other = (whole, mi.UInt32(aligned(kept[s:e], np.uint32)))
            return (other, children) if split_source else (children, other)

        return self._fractions(ends, split.shape[0], n_rays, 0, streams)

    def _fractions(self, ends, n, n_rays, stream_offset, streams):
        out = np.empty(n, dtype=np.float32)
        if n == 0:
            return out
        per = max(1, BATCH_RAYS // max(n_rays, 1))
        for s in range(0, n, per):  # batches of pairs
            e = min(n, s + per)
            ids = np.arange(s, e, dtype=np.uint64) if streams is None else np.asarray(streams[s:e], dtype=np.uint64)
            out[s:e] = self._pair_batch(*ends(s, e), e - s, n_rays, ids + np.uint64(stream_offset)).numpy()
        self.rays_traced += n * n_rays
        return out

    def _pair_batch(self, rend, send, k, n_rays, pair_streams):
        """Visible fraction of k pairs; each end is (corners (k, 3, 3), None), (flat node
        corners, mi.UInt32 node of each pair) or (flat float64 node corners, node, child 0-3 of
        the node) (:func:`_child_corners`)."""
        import drjit as dr
        import mitsuba as mi

        pair = dr.arange(mi.UInt32, k)
        idx = dr.repeat(pair, n_rays)  # pair index of each ray: 0,0,..,1,1,..
        stream = dr.gather(mi.UInt64, mi.UInt64(aligned(pair_streams, np.uint64)), idx)
        sub = dr.arange(mi.UInt32, k * n_rays) % n_rays
        rng = mi.PCG32(size=k * n_rays, initstate=mi.UInt64(self.seed) * 0x9E3779B97F4A7C15 + mi.UInt64(sub), initseq=stream)

        def corners(end):  # flat corners, gathered per ray inside the kernel
            if len(end) == 3:  # midpoint child of a node (node_child_pair_fraction)
                return _child_corners(*end, idx)
            v, node = end
            if node is None:  # one upload of the (k, 3, 3) pairs' corners
                flat = mi.Float(aligned(np.asarray(v).reshape(-1), np.float32))
                row = idx
            else:  # the nodes' corners, uploaded once; row = the pair's node
                flat, row = v, dr.gather(mi.UInt32, node, idx)
            return [dr.gather(mi.Point3f, flat, row * 3 + c) for c in range(3)]

        # stratified points: ray k of a pair takes cell k of a gx x gy grid on the receiver's
        # unit square and cell pi(k) of a gy x gx grid on the source's, pi(k) = (k + shift) mod n
        # with a per-pair shift (padded stratification; the sqrt warp below keeps cells equal
        # in area on the triangle)
        gx = max(g for g in range(1, int(n_rays**0.5) + 1) if n_rays % g == 0)
        gy = n_rays // gx
        shift = (mi.UInt32(stream & 0xFFFFFFFF) * 2654435761 + self.seed * 40503) % n_rays
        sub_s = (sub + shift) % n_rays

        def sample(c, rng, cell, nx, ny):
            u1 = (mi.Float(cell // ny) + rng.next_float32()) / nx
            u2 = (mi.Float(cell % ny) + rng.next_float32()) / ny
            su = dr.sqrt(u1)
            b0 = 1 - su
            b1 = u2 * su
            return c[0] * b0 + c[1] * b1 + c[2] * (1 - b0 - b1)

        def normal(c):
            return dr.normalize(dr.cross(c[1] - c[0], c[2] - c[0]))

        rc, sc = corners(rend), corners(send)
        p = sample(rc, rng, sub, gx, gy)
        q = sample(sc, rng, sub_s, gy, gx)
        n_p, n_q = normal(rc), normal(sc)
        d = q - p
        r2 = dr.squared_norm(d)
        kernel = dr.maximum(dr.dot(n_p, d), 0.0) * dr.maximum(-dr.dot(n_q, d), 0.0) / dr.maximum(r2 * r2, 1e-30)
        seen = dr.zeros(mi.Float, k)
        total = dr.zeros(mi.Float, k)
        weighted = kernel * self.transmitted_dr(p, n_p, q, n_q)  # 0/1 without glass
        dr.scatter_reduce(dr.ReduceOp.Add, seen, weighted, idx)
        dr.scatter_reduce(dr.ReduceOp.Add, total, kernel, idx)
        frac = dr.select(total > 0, seen / total, 1.0)
        dr.eval(frac)
        return frac


def _child_corners(flat, node, child, idx):
    """The float32 corners (three mi.Point3f) of midpoint child ``child`` (mi.UInt32, 0-3 per
    pair) of ``node`` (per pair) from the nodes' flat float64 corners, for the rays of pair
    ``idx``: corner children (v0, m01, m20), (m01, v1, m12), (m20, m12, v2), then the middle one
    (m01, m12, m20), as :func:`hradio.hierarchy.links.child_triangles` makes them."""
    import drjit as dr
    import mitsuba as mi

    row, kid = dr.gather(mi.UInt32, node, idx), dr.gather(mi.UInt32, child, idx)
    v = [dr.gather(mi.Vector3d, flat, row * 3 + c) for c in range(3)]
    m01, m12, m20 = (v[0] + v[1]) / 2, (v[1] + v[2]) / 2, (v[2] + v[0]) / 2
    first, second, third = (kid == c for c in range(3))
    c0 = dr.select(first, v[0], dr.select(second, m01, dr.select(third, m20, m01)))
    c1 = dr.select(first, m01, dr.select(second, v[1], dr.select(third, m12, m12)))
    c2 = dr.select(first, m20, dr.select(second, m12, dr.select(third, v[2], m20)))
    return [mi.Point3f(c) for c in (c0, c1, c2)]
