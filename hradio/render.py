"""Images of a radiosity solution through a scene's own Mitsuba sensors.

Primary rays come from the sensor (``mi.render`` with the sensor's film, pixel filter and
sample count), hit the scene's triangles (the same mesh that visibility traces), and are mapped
to hradio's elements in closed form: the hit triangle and side give the patch, the hit's
barycentric coordinates descend the element tree one level at a time (:mod:`hradio.hierarchy`).
The displayed radiance of a Lambertian element of radiosity B is L = B / pi [W/(m^2 sr)]; emitters
show (E + rho H) / pi, as they do in Mitsuba. A side that carries no radiosity shows black.

The integrator is a ``mi.SamplingIntegrator`` written in Python with drjit arrays, so it runs on
whatever variant is active (llvm_ad_rgb on a CPU, cuda_ad_rgb on a GPU).
"""

from __future__ import annotations

import numpy as np

from .backend import ensure_variant

#: ``smooth``: interpolated vertex radiosity; ``flat``: each element's own; ``albedo``: the
#: diffuse reflectance rho(x) at each hit (textures at pixel resolution), for checking the
#: texture lookup against Mitsuba's ``aov`` integrator.
RENDER_MODES = ("smooth", "flat", "albedo")

_registered = False


def _register():
    global _registered
    import drjit as dr
    import mitsuba as mi

    if _registered:
        return

    class RadiosityIntegrator(mi.SamplingIntegrator):
        """Looks up hradio's per-element radiosity at the first hit of each camera ray."""

        def __init__(self, props):
            super().__init__(props)
            self.data = None

        def sample(self, scene, sampler, ray, medium=None, active=True):
            d = self.data
            pi = scene.ray_intersect_preliminary(ray, coherent=True, active=active)
            valid = active & pi.is_valid()
            tri = dr.select(valid, mi.UInt32(pi.prim_index), 0)
            n = dr.gather(mi.Vector3f, d["tri_normal"], tri, valid)
            back = dr.dot(ray.d, n) > 0
            side_slot = tri * 2 + dr.select(back, mi.UInt32(1), mi.UInt32(0))
            patch = dr.gather(mi.Int32, d["patch_of_side"], side_slot, valid)
            valid &= patch >= 0
            b1 = pi.prim_uv.x
            b2 = pi.prim_uv.y
            node = mi.UInt32(dr.select(valid, patch, 0))
            for level in range(d["max_level"]):  # one step down the tree per level
                fc = dr.gather(mi.Int32, d["first_child"], node, valid)
                inner = valid & (fc >= 0)
                pcell_i = dr.gather(mi.Int32, d["cell_i"], node, inner)
                pcell_j = dr.gather(mi.Int32, d["cell_j"], node, inner)
                pdown = dr.gather(mi.Int32, d["cell_down"], node, inner)
                ci, cj, cd, _ = _cell_of_point_dr(b1, b2, float(1 << (level + 1)))
                di = dr.clip(ci - 2 * pcell_i, 0, 1)
                dj = dr.clip(cj - 2 * pcell_j, 0, 1)
                corner = dr.select(pdown == 0, di + 2 * dj, dj + (1 - di))
                slot = dr.select(cd != pdown, 3, dr.clip(corner, 0, 2))
                node = dr.select(inner, mi.UInt32(fc + slot), node)
            element = dr.gather(mi.Int32, d["element_of_node"], node, valid)
            valid &= element >= 0
            el = mi.UInt32(dr.select(valid, element, 0))
            if d["smooth"]:
                level = dr.gather(mi.Int32, d["level"], node, valid)
                m = mi.Float(dr.select(valid, mi.Int32(1) << level, 1))
                _, _, _, w = _cell_of_point_dr(b1, b2, m)
                value = mi.Color3f(0.0)
                for k in range(3):
                    value += w[k] * dr.gather(mi.Color3f, d["corner_value"], el * 3 + k, valid)
            else:
                value = dr.gather(mi.Color3f, d["value"], el, valid)
            tex = d.get("texture")
            if tex is not None:  # textured reflectance, per hit: B(x) = E + rho(x) / rho_el (B - E)
                E = dr.gather(mi.Color3f, d["element_emission"], el, valid)
                value = E + (value - E) * _texture_ratio(tex, tri, back, b1, b2, el, valid)
            L = dr.select(valid, value * (1.0 if d["albedo"] else dr.inv_pi), 0.0)
            return mi.Spectrum(L), pi.is_valid(), []

        def aov_names(self):
            return []

        def to_string(self):
            return "HradioRadiosityIntegrator[]"

    mi.register_integrator("hradio_radiosity", lambda props: RadiosityIntegrator(props))
    _registered = True


def _texture_ratio(tex, tri, back, b1, b2, el, valid):
    """rho(x) / rho_element per hit, from the scene's own textures (:meth:`Scene.reflectance_at`,
    numpy, on the evaluated wavefront; 1 where the triangle is not textured)."""
    import drjit as dr
    import mitsuba as mi

    dr.eval(tri, back, b1, b2, el, valid)
    t = np.asarray(tri.numpy(), dtype=np.int64)
    ok = np.asarray(valid.numpy(), dtype=bool) & tex["textured_triangle"][t]
    ratio = np.ones((t.shape[0], 3), dtype=np.float32)
    if ok.any():
        side = np.asarray(back.numpy(), dtype=np.int64)[ok]
        bary = np.stack([np.asarray(b1.numpy())[ok], np.asarray(b2.numpy())[ok]], axis=1)
        rho_x = tex["scene"].reflectance_at(t[ok], side, bary)
        rho_el = tex["element_reflectance"][np.asarray(el.numpy(), dtype=np.int64)[ok]]
        ratio[ok] = np.where(rho_el > 0, rho_x / np.where(rho_el > 0, rho_el, 1.0), 1.0)
    return mi.Color3f(*(mi.Float(np.ascontiguousarray(ratio[:, c])) for c in range(3)))


def _cell_of_point_dr(b1, b2, m):
    """drjit twin of :func:`hradio.mesh.cell_of_point`: cell (i, j, down) and corner weights."""
    import drjit as dr
    import mitsuba as mi

    x = dr.clip(b1 * m, 0.0, m)
    y = dr.clip(b2 * m, 0.0, m)
    i = dr.clip(dr.floor(x), 0.0, m - 1.0)
    j = dr.clip(dr.floor(y), 0.0, dr.maximum(m - 1.0 - i, 0.0))
    u = x - i
    v = y - j
    down = (u + v > 1.0) & (i + j <= m - 2.0)
    w0 = dr.select(down, 1.0 - v, 1.0 - u - v)
    w1 = dr.select(down, u + v - 1.0, u)
    w2 = dr.select(down, 1.0 - u, v)
    return mi.Int32(i), mi.Int32(j), dr.select(down, mi.Int32(1), mi.Int32(0)), (w0, w1, w2)


#: Samples per pixel of one render pass (a progress bar advances once per pass).
PASS_SPP = 16


def render_solution(solution, sensor, *, mode: str = "smooth", spp: int = 4, seed: int = 0,
                    progress: bool = False) -> np.ndarray:
    """(H, W, 3) float32 radiance image of ``solution`` seen by Mitsuba ``sensor``, rendered in
    passes of at most PASS_SPP samples per pixel (seeds ``seed``, ``seed + 1``, ...) whose
    spp-weighted mean is the image; with ``progress`` a bar counts the passes."""
    import drjit as dr
    import mitsuba as mi

    ensure_variant()
    if mode not in RENDER_MODES:
        raise ValueError(f"mode must be one of {RENDER_MODES}, got {mode!r}")
    if int(spp) < 1:
        raise ValueError(f"spp must be >= 1, got {spp!r}")
    _register()
    integrator = mi.load_dict({"type": "hradio_radiosity"})
    integrator.data = solution._render_data(mode=mode)
    from tqdm import tqdm

    spp = int(spp)
    passes = [min(PASS_SPP, spp - s) for s in range(0, spp, PASS_SPP)]
    acc = None
    for k, n in enumerate(tqdm(passes, desc="render", disable=not progress, leave=False, unit="pass")):
        image = np.array(mi.render(solution._ray_scene(), sensor=sensor, integrator=integrator, spp=n,
                                   seed=int(seed) + k), dtype=np.float64)
        acc = image * n if acc is None else acc + image * n
    dr.sync_thread()
    return (acc / spp).astype(np.float32)[..., :3]


def render_data(scene_vertices, tree, leaves, patches, n_triangles, radiosity, corner_values, *, smooth,
                scene=None, elements=None, albedo=False):
    """drjit arrays the integrator reads (built once per render call). With ``scene`` and
    ``elements`` given and some shape textured, hits on textured triangles modulate the
    element's reflected radiosity B - E by the texture's reflectance there over the element's
    mean reflectance (what the solver used), so texture detail finer than the elements shows.
    With ``albedo`` the per-element values (``radiosity``) are the elements' reflectances, shown
    as they are (no 1 / pi) and modulated alike: the image is rho(x)."""
    import mitsuba as mi

    e1 = scene_vertices[:, 1] - scene_vertices[:, 0]
    e2 = scene_vertices[:, 2] - scene_vertices[:, 0]
    nrm = np.cross(e1, e2)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-300)
    patch_of_side = np.full(2 * n_triangles, -1, dtype=np.int32)
    patch_of_side[2 * patches.triangle + patches.side] = np.arange(patches.n_patches, dtype=np.int32)
    element_of_node = np.full(tree.n_nodes, -1, dtype=np.int32)
    element_of_node[leaves] = np.arange(len(leaves), dtype=np.int32)

    def f(a):
        return mi.Float(np.ascontiguousarray(a, dtype=np.float32).ravel())

    def i(a):
        return mi.Int32(np.ascontiguousarray(a, dtype=np.int32).ravel())

    data = {
        "tri_normal": f(nrm),
        "patch_of_side": i(patch_of_side),
        "first_child": i(tree.first_child),
        "cell_i": i(tree.cell[:, 0]),
        "cell_j": i(tree.cell[:, 1]),
        "cell_down": i(tree.cell[:, 2]),
        "level": i(tree.level),
        "element_of_node": i(element_of_node),
        "max_level": tree.max_level,
        "smooth": bool(smooth),
        "albedo": bool(albedo),
    }
    if smooth:
        data["corner_value"] = f(corner_values)
    else:
        data["value"] = f(radiosity)
    if scene is not None and elements is not None:
        textured = scene.textured_shapes
        if textured.any():
            data["texture"] = {"scene": scene, "textured_triangle": textured[scene.shape_index],
                               "element_reflectance": np.asarray(elements.reflectance, dtype=np.float64)}
            data["element_emission"] = f(np.zeros_like(elements.emission) if albedo else elements.emission)
    return data
