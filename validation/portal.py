"""A path tracer that also samples directions towards a portal: references of rooms lit through a
small opening.

Mitsuba's ``path`` integrator finds a room's only light path, a 5 cm gap to the lit room next
door, by cosine-sampled bounces alone, so its images of such a room are mostly noise: in room B
of the door-gap scene two seeds at 4096 spp (64 x 48) differ by a mean CIEDE2000 of 13.9
(measured), and no affordable spp makes it a reference. This integrator (``hradio_portal_path``)
is the same unbiased estimator with one more direction-sampling technique: at a vertex in front
of the portal (a rectangle ``corner + s edge_u + t edge_v``, s, t in [0, 1], its front the side
``edge_u x edge_v`` points to) the next direction is, with probability ``alpha``, drawn towards a
uniform point of the portal, otherwise from the BSDF. The path weight divides by the mixture's
density, ``(1 - alpha) p_bsdf(w) + alpha p_portal(w)`` with ``p_portal(w) = t^2 / (A |cos|)``
where the ray along w crosses the portal at distance t (0 elsewhere): one-sample multiple
importance sampling with the balance heuristic (Veach 1997, sec. 9.2.4), unbiased wherever the
BSDF density is positive, i.e. for any portal. Emitters are sampled at every vertex (next-event
estimation) and weighted against the mixture density by the power heuristic, as Mitsuba's
``path`` does against the BSDF density; Russian roulette from ``rr_depth`` on survives with
the vertex's diffuse albedo (its largest channel, clipped to [0.05, 0.95]) rather than Mitsuba's
min(max throughput, 0.95), which would kill nearly every path right after a portal step (whose
weight 1 / p_portal is small) and give the few survivors huge weights (3x the door-gap's
CIEDE2000 between seeds, measured). It is for the diffuse scenes the references render
(``Scene.to_mitsuba_dict``): delta BSDFs are not handled.

Measured on the door-gap scene (mean CIEDE2000 between two seeds, 32 x 24 at 4096 spp): alpha
0.1, 0.2, 0.3, 0.5, 0.65 give 2.79, 2.39, 2.50, 3.25, 4.20, hence the default 0.2; sampling the
portal only at the first 2 or 3 vertices gives 9.3 and 8.3 (room B's far side is lit by light
that has crossed it several times), hence every depth; at 64 x 48 and 8192 spp: 1.81, against
13.9 for ``path`` at 4096.

Portals of this kind are an old device for light through openings (environment-map portals:
Bitterli, Novak, Jarosz 2015, "Portal-masked environment map sampling"); here the portal is only
a sampling aid: the scene is unchanged and the estimate converges to the same image as ``path``
(tests/test_validation_scenes.py checks it on the furnace, whose image is known exactly; on the
door-gap scene its image mean matched ``path`` at 8192 spp to 0.05 %, measured at alpha 0.5).
"""

from __future__ import annotations

import numpy as np

#: Registered integrator name.
INTEGRATOR = "hradio_portal_path"
#: Default probability of sampling towards the portal at a vertex in front of it.
DEFAULT_ALPHA = 0.2
#: Default number of path vertices (from the sensor) that sample towards the portal.
DEFAULT_DEPTH = 1 << 30

#: Version of the estimator, part of the reference cache key (bump when it changes).
ESTIMATOR = "portal-mixture-albedo-roulette-1"

_registered = False


def cache_key(portal: dict) -> tuple:
    """What determines an image of :func:`portal_integrator` ``(**portal)`` beside the scene:
    the estimator's version and every parameter, defaults included."""
    full = {"alpha": DEFAULT_ALPHA, "depth": DEFAULT_DEPTH, **portal}
    return (ESTIMATOR, tuple(sorted((k, repr(v)) for k, v in full.items())))


def power_heuristic(a, b):
    """Veach's power heuristic (exponent 2) weight of the technique of density ``a`` against ``b``."""
    a2, b2 = dr.square(a), dr.square(b)
    w = a2 / (a2 + b2)
    return dr.select(dr.isfinite(w), w, 0.0)


def _register() -> None:
    # dr.syntax recompiles ``sample`` against the module's globals, so the imports go there
    global _registered, dr, mi
    if _registered:
        return
    import drjit as dr
    import mitsuba as mi

    class PortalPathIntegrator(mi.SamplingIntegrator):
        """See the module docstring; the portal is set by :func:`portal_integrator`."""

        def __init__(self, props):
            super().__init__(props)
            self.rr_depth = props.get("rr_depth", 5)
            self.portal = None

        def aov_names(self):
            return []

        def to_string(self):
            return f"PortalPathIntegrator[portal={self.portal}]"

        def portal_pdf(self, p, w):
            """Solid-angle density at ``p`` of direction ``w`` under uniform portal sampling."""
            corner, eu, ev, normal, area = self.portal["vectors"]
            cosine = dr.dot(w, normal)
            t = dr.dot(corner - p, normal) / cosine
            local = p + t * w - corner
            s = dr.dot(local, eu) / dr.squared_norm(eu)
            r = dr.dot(local, ev) / dr.squared_norm(ev)
            inside = (t > 0) & (s >= 0) & (s <= 1) & (r >= 0) & (r <= 1) & (dr.abs(cosine) > 1e-7)
            return dr.select(inside, dr.square(t) / (area * dr.abs(cosine)), 0.0)

        @dr.syntax
        def sample(self, scene, sampler, ray, medium=None, active=True):
            corner, eu, ev, normal = self.portal["vectors"][:4]
            alpha = self.portal["alpha"]
            ctx = mi.BSDFContext()
            ray = mi.Ray3f(ray)
            active = mi.Bool(active)
            valid = mi.Bool(active)
            depth = mi.UInt32(0)
            L = mi.Spectrum(0.0)
            beta = mi.Spectrum(1.0)
            prev_si = dr.zeros(mi.SurfaceInteraction3f)
            prev_pdf = mi.Float(1.0)
            prev_delta = mi.Bool(True)
            while active:
                si = scene.ray_intersect(ray, active)
                valid &= (depth > 0) | si.is_valid()
                bsdf = si.bsdf(ray)
                # emission where the ray lands, weighted against emitter sampling at prev_si
                hit = mi.DirectionSample3f(scene, si=si, ref=prev_si)
                emitter_pdf = scene.pdf_emitter_direction(prev_si, hit, ~prev_delta)
                L += beta * power_heuristic(prev_pdf, emitter_pdf) * hit.emitter.eval(si, active)
                active &= si.is_valid()
                front = dr.dot(si.p - corner, normal) > 0
                a = dr.select(front & (depth < self.portal["depth"]), alpha, 0.0)
                # next-event estimation, weighted against the mixture density
                lit = active & mi.has_flag(bsdf.flags(), mi.BSDFFlags.Smooth)
                ds, emitter_weight = scene.sample_emitter_direction(si, sampler.next_2d(), True, lit)
                lit &= ds.pdf != 0.0
                value, bsdf_pdf = bsdf.eval_pdf(ctx, si, si.to_local(ds.d), lit)
                mixture = (1.0 - a) * bsdf_pdf + a * self.portal_pdf(si.p, ds.d)
                L += dr.select(lit, beta * power_heuristic(ds.pdf, mixture) * value * emitter_weight, 0.0)
                # next direction: towards the portal with probability a, else from the BSDF
                bs = bsdf.sample(ctx, si, sampler.next_1d(), sampler.next_2d(), active)[0]
                u = sampler.next_2d()
                towards = dr.normalize(corner + u.x * eu + u.y * ev - si.p)
                wo = dr.select(sampler.next_1d() < a, towards, si.to_world(bs.wo))
                value, bsdf_pdf = bsdf.eval_pdf(ctx, si, si.to_local(wo), active)
                mixture = (1.0 - a) * bsdf_pdf + a * self.portal_pdf(si.p, wo)
                beta *= dr.select(mixture > 0, value / mixture, 0.0)
                ray = si.spawn_ray(wo)
                prev_si = si
                prev_pdf = mixture
                prev_delta = mi.Bool(False)
                depth += 1
                active &= dr.max(beta) > 0
                # survival by the surface's albedo, not by the throughput: after a step towards
                # a small portal the throughput is small (1 / p_portal) while what lies behind
                # is bright, and throughput roulette would turn those paths into fireflies
                albedo = dr.max(bsdf.eval_diffuse_reflectance(si, active))
                survival = dr.clip(albedo, 0.05, 0.95)
                roulette = depth >= self.rr_depth
                beta = dr.select(roulette, beta / survival, beta)
                active &= ~roulette | (sampler.next_1d() < survival)
            return L, valid, []

    mi.register_integrator(INTEGRATOR, lambda props: PortalPathIntegrator(props))
    _registered = True


def portal_integrator(corner, edge_u, edge_v, *, alpha: float = DEFAULT_ALPHA,
                      depth: int = DEFAULT_DEPTH):
    """The portal path tracer for the rectangle ``corner + s edge_u + t edge_v`` (scene units),
    sampled with probability ``alpha`` from vertices on its front (``edge_u x edge_v``) side."""
    import mitsuba as mi

    from hradio.backend import ensure_variant

    ensure_variant()
    _register()
    corner, edge_u, edge_v = (np.asarray(v, dtype=np.float64).reshape(3) for v in (corner, edge_u, edge_v))
    normal = np.cross(edge_u, edge_v)
    area = float(np.linalg.norm(normal))
    if not area > 0 or not 0.0 < alpha < 1.0:
        raise ValueError(f"portal_integrator: the portal needs two non-parallel edges and "
                         f"0 < alpha < 1; got edges {edge_u}, {edge_v} and alpha {alpha}.")
    integrator = mi.load_dict({"type": INTEGRATOR})
    integrator.portal = {
        "corner": corner.tolist(), "edge_u": edge_u.tolist(), "edge_v": edge_v.tolist(),
        "alpha": float(alpha), "depth": int(depth),
        "vectors": (mi.Point3f(*corner.tolist()), mi.Vector3f(*edge_u.tolist()),
                    mi.Vector3f(*edge_v.tolist()), mi.Vector3f(*(normal / area).tolist()), area),
    }
    return integrator
