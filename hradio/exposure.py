"""Exposure: the fraction of an element's area that lies outside the scene's solids.

Where one object rests on another (a box on the floor, a cupboard against a wall, a stair
tread on its stringer), part of a surface is buried inside a solid: the floor under the box is
enclosed by the box's faces, seen from their back. Mitsuba's ``diffuse`` BSDF is one-sided, so
a back face is black and no light ever reaches the buried part. A hierarchical link that ends on
a coarse element spreads its power over the whole element, buried part included (Hanrahan,
Salzman & Aupperle 1991 push the gathered irradiance down unchanged), so the buried part lights
up and the exposed part, which should receive all of it, is too dark by the buried fraction.

This module measures, per element, the *exposure* e in [0, 1]: the fraction of ``samples``
(16; 64 more, replacing the first estimate, where it was strictly between 0 and 1) stratified
points x on the element that are not *buried*. A point is buried when it lies inside a solid:
its hemisphere is closed off by the back of sides that carry no radiosity (one-sided surfaces
seen from behind) in every direction. Each point's cosine-distributed ray tests it; where that
ray first hits such a back, ``PROBE_RAYS`` more cosine-distributed rays from the same point
decide: the point is buried only if every one of them hits such a back too. A single back
face in the ray's way is not burial: a one-sided wall's back seen from outside a room, by an
emitter lighting it through a window, closes off only part of the emitter's hemisphere (the
rest escapes or sees into the room), and counting those rays as buried gave that emitter
exposure 0.54 and, through its enclosed fraction, twice the cluster light it sends
(benchmarks/RESULTS.md, "exposure"). Rays that escape or hit any front, or a two-sided back,
leave their point exposed. e = 1 exactly for an element that sees no such back face; e = 0
for one wholly inside a solid (every ray from a buried point hits a back: no noise there).

The hierarchical solver (:mod:`hradio.solvers.hierarchical`) uses it twice, so that power is
conserved and goes where it physically lands:

- push: a child c of p receives w_c H_p with w_c = e_c A_p / sum_siblings(A_k e_k) (the
  exposed children share the parent's gathered power, sum_c A_c w_c = A_p);
- sources: a link's form factor already counts only unblocked (hence exposed) parts of the
  source, so it transports the *exposed* radiosity of the source, the exposure-weighted mean
  sum(A_c e_c B_c) / sum(A_c e_c) of its leaves, not the plain area mean.

An element with e strictly between 0 and 1 straddles a solid's boundary (a floor element at
the edge of a box standing on it): its buried points get no light and its exposed points all
of the element's, which the weights above make exact.

Points: a jittered sqrt(samples) x sqrt(samples) grid in the unit square, warped to the
triangle (b0 = 1 - sqrt(u), b1 = v sqrt(u)); directions cosine-weighted (Malley) from two more
PCG32 numbers; PCG32 stream = the node's id, so values do not depend on batching (a point's
probes draw from the same stream, their own states).
"""

from __future__ import annotations

import numpy as np

#: Points (one ray each) per element; a square number.
EXPOSURE_SAMPLES = 16
#: Points for a second, finer estimate of the elements the first found partly buried (0 < e < 1):
#: only those have a noisy exposure, and E + (B - E) / e divides by it.
PARTIAL_SAMPLES = 64
#: Rays per element for its enclosed fraction (:meth:`Exposure.enclosure`): with 64 an element
#: that sees the void through a fraction q of its hemisphere is taken for enclosed with
#: probability (1 - q)^64, so the expected error of the closure it is given is at most
#: max_q q (1 - q)^64 = 0.6% (at q = 1/65).
ENCLOSURE_SAMPLES = 64
#: Rays of a second, independent estimate of the enclosed fraction where the first was strictly
#: between 0 and 1 (an element that sees an opening or a black surface): the closure makes that
#: fraction the leaf's sum of form factors, so its noise, sqrt(q (1 - q) / n), reaches the leaf's
#: irradiance; 256 rays keep it at or below 3.1% (1.4% at q = 0.95).
PARTIAL_ENCLOSURE_SAMPLES = 256
#: More rays from a point whose first ray hit the inside of a solid: it is buried only if all of
#: them do too. A point that sees the open through a (cosine-weighted) fraction f of its
#: hemisphere is taken for buried with probability (1 - f)^(PROBE_RAYS + 1): at most 2.4e-5 on
#: the emitter outside the window room of tests/test_exposure.py (f >= 0.486), 0.85 at f = 0.01
#: (almost no light reaches it), 1 for a buried point (f = 0).
PROBE_RAYS = 15
#: Rays per Mitsuba call.
BATCH_RAYS = 1 << 22


def inside_sides(scene) -> np.ndarray:
    """bool (n_triangles, 2): True for (triangle, side) pairs that carry no radiosity and are a
    back side (side 1), i.e. the inside of a one-sided solid."""
    from .scene import BACK

    refl = scene.reflectance
    emis = scene.emission
    carries = (refl.max(axis=2) > 0) | (emis.max(axis=2) > 0)
    # a two-sided surface has no inside, even a black one (its back side carries nothing, like
    # a solid's, but it is a sheet: the occluder's blocker, a lamp shade)
    twosided = np.array([bool(s.twosided) for s in scene.shapes], dtype=bool)
    sheet = twosided[scene.shape_index] if twosided.size else np.zeros(len(refl), dtype=bool)
    out = np.zeros(carries.shape, dtype=bool)
    out[:, BACK] = ~carries[:, BACK] & ~sheet
    return out


class Exposure:
    """Exposure sampler for one scene, tracing through ``visibility``'s ray scene."""

    def __init__(self, scene, visibility, *, samples: int = EXPOSURE_SAMPLES,
                 partial_samples: int = PARTIAL_SAMPLES, seed: int = 0):
        import math

        for m in (samples, partial_samples):
            side = int(round(math.sqrt(m)))
            if side * side != m or m < 1:
                raise ValueError(f"exposure samples must be square numbers >= 1, got {m!r}")
        self.samples = int(samples)
        self.partial_samples = int(partial_samples)
        self.seed = int(seed)
        self.visibility = visibility
        self.inside = inside_sides(scene)
        refl, emis = scene.reflectance, scene.emission
        #: (n_triangles, 2) True for the sides that are patches (they reflect or emit).
        self.carries = (refl.max(axis=2) > 0) | (emis.max(axis=2) > 0)
        v = np.asarray(scene.vertices, dtype=np.float32).astype(np.float64)
        #: (n_triangles * 3,) float32 winding normals (unnormalised), the side a ray hits
        self.face_normals = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0]).astype(np.float32).ravel()
        self._tables = None  # the tables above as drjit arrays, uploaded once (:meth:`_device_tables`)
        self.rays_traced = 0
        self.any_inside = bool(self.inside.any())

    def __call__(self, vertices: np.ndarray, normals: np.ndarray, ids: np.ndarray) -> np.ndarray:
        """Exposure (n,) float64 of elements with corners ``vertices`` (n, 3, 3), unit normals
        (n, 3) on their radiosity side, and node ids ``ids`` (the sampler streams)."""
        n = len(vertices)
        out = np.ones(n, dtype=np.float64)
        if n == 0 or not self.any_inside:  # no one-sided back anywhere: everything is exposed
            return out
        out = self._estimate(vertices, normals, ids, self.samples, 0)
        part = np.nonzero((out > 0) & (out < 1))[0]
        if part.size:  # a finer, independent estimate where the element is partly buried
            out[part] = self._estimate(vertices[part], normals[part], ids[part], self.partial_samples, 1)
        return out

    def enclosure(self, vertices: np.ndarray, normals: np.ndarray, ids: np.ndarray, *,
                  samples: int = ENCLOSURE_SAMPLES,
                  partial_samples: int = PARTIAL_ENCLOSURE_SAMPLES) -> np.ndarray:
        """Enclosed fraction (n,) of elements: of ``samples`` cosine-distributed rays from
        stratified points on each element, the share of those not buried (see above) that hit
        the radiosity side of a patch (through transmitting glass, weighted by its transmittance,
        :mod:`hradio.glass`). It estimates sum_j F_ij, all that the element's links can
        gather (1 in an enclosure; rays that escape or hit a black surface lower it). 1 for an
        element wholly buried (nothing to gather, nothing to bound). Where that estimate is strictly
        between 0 and 1 it is replaced by an independent one of ``partial_samples`` rays
        (default :data:`PARTIAL_ENCLOSURE_SAMPLES`)."""
        out = self._estimate(vertices, normals, ids, samples, 2, enclosure=True)
        part = np.nonzero((out > 0) & (out < 1))[0]
        if part.size and partial_samples:
            out[part] = self._estimate(vertices[part], normals[part], ids[part], partial_samples, 3, enclosure=True)
        return out

    def _estimate(self, vertices, normals, ids, m, round_, enclosure=False):
        out = np.empty(len(vertices))
        per = max(1, BATCH_RAYS // m)
        for s in range(0, len(vertices), per):  # batches of elements, each one drjit kernel
            e = min(len(vertices), s + per)
            out[s:e] = self._batch(vertices[s:e], normals[s:e], ids[s:e], m, round_, enclosure=enclosure)
        self.rays_traced += len(vertices) * m
        return out

    def _batch(self, vertices, normals, ids, m, round_, enclosure=False):
        """Exposed fraction of each element, or with ``enclosure`` its enclosed fraction."""
        import drjit as dr
        import mitsuba as mi

        k = len(vertices)
        elem, ray, si, back, buried = self._trace(vertices, normals, ids, m, round_)
        count = dr.zeros(mi.Float, k)
        dr.scatter_reduce(dr.ReduceOp.Add, count, dr.select(buried, 1.0, 0.0), elem)
        if not enclosure:
            dr.eval(count)
            return 1.0 - count.numpy().astype(np.float64) / m
        seen = dr.zeros(mi.Float, k)
        dr.scatter_reduce(dr.ReduceOp.Add, seen, self._patch_weight(ray, si, back, buried), elem)
        dr.eval(count, seen)
        exposed_n = m - count.numpy().astype(np.float64)
        return np.where(exposed_n > 0, seen.numpy() / np.where(exposed_n > 0, exposed_n, 1.0), 1.0)

    def patch_hits(self, vertices, normals, ids, m: int, round_: int):
        """What ``m`` cosine-distributed rays from stratified points on each element hit, for
        rays that read radiosity at their hits (:mod:`hradio.hierarchy.calibration`): arrays over
        the n * m rays, element by element, of (triangle, back side, b1, b2, weight), where the
        weight is 0 for a ray from a buried point or one that misses or hits a side that is not a
        patch, the transmittance of the glass on the way otherwise (1 without glass), and (b1, b2)
        are the hit's barycentrics on the side it hits (a back side's corners are v0, v2, v1).
        ``round_`` (>= 4) picks independent PCG32 states from the exposure's and the enclosure's."""
        import drjit as dr

        elem, ray, si, back, buried = self._trace(vertices, normals, ids, m, round_)
        weight = self._patch_weight(ray, si, back, buried)
        dr.eval(weight, si.prim_index, si.prim_uv)
        self.rays_traced += len(vertices) * m
        hit = weight.numpy() > 0
        prim = np.where(hit, np.asarray(si.prim_index.numpy(), dtype=np.int64), 0)
        uv = np.stack([si.prim_uv.x.numpy(), si.prim_uv.y.numpy()], axis=1).astype(np.float64)
        is_back = back.numpy() & hit
        b1 = np.where(is_back, uv[:, 1], uv[:, 0])
        b2 = np.where(is_back, uv[:, 0], uv[:, 1])
        return prim, is_back, b1, b2, weight.numpy().astype(np.float32)

    def _trace(self, vertices, normals, ids, m, round_):
        """The first hits of ``m`` cosine-distributed rays from stratified points on each element
        (module docstring): (ray's element, ray, preliminary hit, back side hit, point buried)."""
        import drjit as dr
        import mitsuba as mi

        k = len(vertices)
        elem = dr.repeat(dr.arange(mi.UInt32, k), m)
        sub = dr.arange(mi.UInt32, k * m) % m
        stream = dr.gather(mi.UInt64, mi.UInt64(np.ascontiguousarray(ids, dtype=np.uint64)), elem)
        rng = mi.PCG32(size=k * m, initstate=(mi.UInt64(self.seed) * 0x9E3779B97F4A7C15 + mi.UInt64(sub)
                                              + mi.UInt64(round_) * 0xD1B54A32D192ED03), initseq=stream)
        g = int(round(m**0.5))
        u = (mi.Float(sub // g) + rng.next_float32()) / g
        v = (mi.Float(sub % g) + rng.next_float32()) / g
        flat = mi.Float(np.ascontiguousarray(vertices, dtype=np.float32).reshape(-1))
        c = [dr.gather(mi.Point3f, flat, elem * 3 + j) for j in range(3)]
        su = dr.sqrt(u)
        b0 = 1 - su
        b1 = v * su
        p = c[0] * b0 + c[1] * b1 + c[2] * (1 - b0 - b1)
        nrm = dr.gather(mi.Vector3f, mi.Float(np.ascontiguousarray(normals, dtype=np.float32).reshape(-1)), elem)
        frame = mi.Frame3f(nrm)
        local = mi.warp.square_to_cosine_hemisphere(mi.Point2f(rng.next_float32(), rng.next_float32()))
        d = frame.to_world(local)
        ray = mi.Ray3f(p + nrm * dr.opaque(mi.Float, self.visibility.offset), d)
        si, back, inside = self._inside_hit(ray)
        hit = si.is_valid()
        prim = dr.select(hit, si.prim_index, 0)
        dr.eval(si.t, hit, prim, back, inside)  # once: the probes below need ``inside`` evaluated
        buried = self._enclosed(ray.o, nrm, inside, stream, sub, m, round_)
        return elem, ray, si, back, buried

    def _patch_weight(self, ray, si, back, buried):
        """Per ray: 1 where it hits the radiosity side of a patch from a point that is not buried
        (times the transmittance of glass on the way), else 0."""
        import drjit as dr
        import mitsuba as mi

        hit = si.is_valid()
        prim = dr.select(hit, si.prim_index, 0)
        carries = self._device_tables()[2]
        patch = hit & dr.gather(mi.Bool, carries, prim * 2 + dr.select(back, mi.UInt32(1), mi.UInt32(0)), hit)
        weight = dr.select(patch & ~buried, 1.0, 0.0)
        if self.visibility.glass is not None:  # a patch seen through glass counts its transmittance
            weight *= self.visibility.glass.transmittance(ray.o, ray.d, si.t, patch & ~buried)
        return weight

    def _device_tables(self):
        """(winding normals, inside backs, carrying sides) as drjit arrays, uploaded on first use
        (once per sampler, not per batch and per probe batch)."""
        import mitsuba as mi

        if self._tables is None:
            self._tables = (mi.Float(self.face_normals), mi.Bool(np.ascontiguousarray(self.inside[:, 1])),
                            mi.Bool(np.ascontiguousarray(self.carries.ravel())))
        return self._tables

    def _inside_hit(self, ray):
        """(preliminary hit, whether the ray hits a back side, whether that side is the inside
        of a solid) of ``ray``."""
        import drjit as dr
        import mitsuba as mi

        face_normals, inside, _ = self._device_tables()
        si = self.visibility.mi_scene.ray_intersect_preliminary(ray)
        hit = si.is_valid()
        prim = dr.select(hit, si.prim_index, 0)
        normal = dr.gather(mi.Vector3f, face_normals, prim, hit)  # one mesh: prim = triangle
        back = hit & (dr.dot(normal, ray.d) > 0)
        inside_back = dr.gather(mi.Bool, inside, prim, hit)
        return si, back, back & inside_back

    def _enclosed(self, origin, normal, inside, stream, sub, m, round_):
        """Mask over the rays: True where the ray's point (``origin``, ``normal`` its element's)
        is enclosed by the insides of solids, i.e. its ray hit one (``inside``) and so do all
        its ``PROBE_RAYS`` probes (module docstring); probes are traced for those points alone."""
        import drjit as dr
        import mitsuba as mi

        lanes = dr.compress(inside)
        n = dr.width(lanes)
        if n == 0:
            return inside
        open_ = dr.zeros(mi.Float, dr.width(inside))
        per = max(1, BATCH_RAYS // PROBE_RAYS)
        for s in range(0, n, per):  # batches of points (one unless most of a batch hit an inside)
            chunk = dr.gather(mi.UInt32, lanes, dr.arange(mi.UInt32, s, min(n, s + per)))
            lane = dr.repeat(chunk, PROBE_RAYS)
            j = dr.arange(mi.UInt32, dr.width(lane)) % PROBE_RAYS
            probe_sub = mi.UInt64(dr.gather(mi.UInt32, sub, lane)) * PROBE_RAYS + mi.UInt64(j)
            rng = mi.PCG32(size=dr.width(lane),
                           initstate=(mi.UInt64(self.seed) * 0x9E3779B97F4A7C15 + probe_sub
                                      + mi.UInt64(round_ + m) * 0xA24BAED4963EE407),
                           initseq=dr.gather(mi.UInt64, stream, lane))
            local = mi.warp.square_to_cosine_hemisphere(mi.Point2f(rng.next_float32(), rng.next_float32()))
            frame = mi.Frame3f(dr.gather(mi.Vector3f, normal, lane))
            probe = mi.Ray3f(dr.gather(mi.Point3f, origin, lane), frame.to_world(local))
            dr.scatter_reduce(dr.ReduceOp.Add, open_, dr.select(self._inside_hit(probe)[2], 0.0, 1.0), lane)
            dr.eval(open_)
        self.rays_traced += n * PROBE_RAYS
        return inside & (open_ == 0)
