"""hradio's texture lookup against Mitsuba's: albedo images and element reflectance averages.

**Images.** ``solution.render(sensor, mode="albedo")`` shows the diffuse reflectance rho(x) at
each camera hit, looked up per hit in the scene's own textures (:meth:`Scene.reflectance_at`).
Mitsuba's ``aov`` integrator with ``albedo`` shows ``bsdf.eval_diffuse_reflectance`` at the
first hit of the *original* scene. Both render through the same sensor with the same samples:
hradio renders in passes of ``hradio.render.PASS_SPP`` samples with seeds seed, seed + 1, ...,
and the reference is rendered in the same passes, so every pixel averages the very same camera
rays (a single ``mi.render(spp=N, seed=S)`` with N > PASS_SPP draws other rays, which then differ
by sampling noise wherever a pixel straddles a texel edge). The film has a box pixel filter, so
each ray stays in its own pixel and a pixel's coverage is the fraction of its rays that hit.
The measure is the mean relative difference sum |a - ref| / sum ref over the compared pixels
(pixels where ref = 0 count in the numerator: hradio must show nothing where Mitsuba does not).

Meshes (obj, ply, serialized, rectangle, cube) are traced as the same float32 triangles in both,
so the images agree to float32 rounding of the uv (about 1e-7 relative), plus about 1e-5 for
each ray whose rounded uv falls on the other side of a texel or checker edge. Sphere, disk and
cylinder are tessellated by hradio (``tessellation_tolerance`` 1e-3 of the radius): silhouettes
differ, so they are compared on the pixels whose 3x3 neighbourhood is fully covered in both
images, and the textures there are looked up with Mitsuba's own uv of the true surface.

**Sides.** A ``twosided`` BSDF with different front and back textures shows which side each
image took; flip_normals, face_normals, vertex normals against the winding and mirroring
to_world (negative determinant) all move it. On the back of a one-sided BSDF hradio shows 0:
nothing reflects there (diffuse.cpp ``eval`` is 0 for cos_theta_i <= 0, and hradio's mesh has no
patch there), while Mitsuba's albedo AOV shows the front's reflectance (diffuse.cpp
``eval_diffuse_reflectance`` ignores the side). That is a convention, not a lookup error, so a
one-sided case is compared with the AOV of the same scene whose BSDF is wrapped in a
``twosided`` with a black back (the original where the front is seen, 0 where the back is),
relative to the original's sum (so a back view measures sum |a| against the albedo Mitsuba shows).

**Elements.** A solve keeps one reflectance per element, the area average of rho over it,
computed with the 16-point rule of :func:`hradio.scene.textures.area_average` (the centroids of
the TEXTURE_SUBDIVISION^2 = 16 congruent sub-triangles). The reference average is taken from many
random points in each of those sub-triangles; the rule is exact for a texture linear over the
element, and otherwise off by at most the mean over the sub-triangles of rho's oscillation in
each (its centroid value against its mean).
"""

from __future__ import annotations

import struct
import warnings
import zlib

import numpy as np
import pytest

import hradio
from hradio import backend
from hradio.mesh import cell_corners, cells
from hradio.render import PASS_SPP
from hradio.scene import TEXTURE_SUBDIVISION

backend.ensure_variant()
import mitsuba as mi  # noqa: E402

T = mi.ScalarTransform4f
SIZE = 64
#: Two render passes, so the pass seeding is exercised.
SPP = 2 * PASS_SPP
#: Camera distance along +z (front of the planar shapes) or -z.
DISTANCE = 3.5
MIRROR = T().scale([-1, 1, 1])
#: The albedo image does not depend on the radiosity (rho(x) / rho_element x rho_element), so the
#: image tests take the cheapest solve that gives a Solution.
CHEAP_SOLVE = dict(eps=1.0, max_refinements=1, final_gather=False, closure=False,
                   exposure=False, n_rays=1)


# ------------------------------------------------------------------ files written by the tests
def write_obj(path, v, vt, faces, vn=None):
    """A Wavefront OBJ with positions, texture coordinates and (optionally) normals."""
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v] + [f"vt {a:.9g} {b:.9g}" for a, b in vt]
    lines += [f"vn {x:.9g} {y:.9g} {z:.9g}" for x, y, z in (vn if vn is not None else [])]
    corner = "{0}/{0}/{0}" if vn is not None else "{0}/{0}"
    lines += ["f " + " ".join(corner.format(i + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")


def vertex_arrays(v, uv, n):
    """float32 little-endian columns: positions, optional normals, uvs."""
    return [np.ascontiguousarray(a, dtype="<f4") for a in (v, n, uv) if a is not None]


def write_ply(path, v, uv, faces, n=None):
    """A binary little-endian PLY (x y z [nx ny nz] u v per vertex, triangles as int lists)."""
    props = ["x", "y", "z"] + (["nx", "ny", "nz"] if n is not None else []) + ["u", "v"]
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(v)}"]
    head += [f"property float {p}" for p in props]
    head += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    face_rows = np.zeros(len(faces), dtype=[("n", "u1"), ("i", "<i4", 3)])
    face_rows["n"], face_rows["i"] = 3, faces
    with open(path, "wb") as f:
        f.write(("\n".join(head) + "\n").encode())
        f.write(np.concatenate(vertex_arrays(v, uv, n), axis=1).tobytes() + face_rows.tobytes())


def write_serialized(path, v, uv, faces, n=None):
    """One mesh in Mitsuba's ``serialized`` format (version 4, single precision), as the
    serialized plugin documents it: header 0x041C 0x0004, then a zlib stream of flags
    (0x1000 single precision | 0x0002 uvs | 0x0001 normals), the name, vertex and triangle
    counts (uint64), positions, normals, uvs, uint32 faces; then the end-of-file dictionary
    (offset 0 of the only mesh, uint64, and the mesh count, uint32)."""
    flags = 0x1000 | 0x0002 | (0x0001 if n is not None else 0)
    body = struct.pack("<I", flags) + b"heightfield\0" + struct.pack("<QQ", len(v), len(faces))
    body += b"".join(a.tobytes() for a in vertex_arrays(v, None, n))
    body += np.ascontiguousarray(uv, "<f4").tobytes() + np.ascontiguousarray(faces, "<u4").tobytes()
    with open(path, "wb") as f:
        f.write(struct.pack("<HH", 0x041C, 0x0004) + zlib.compress(body) + struct.pack("<QI", 0, 1))


def heightfield(k=6):
    """A bumpy sheet over [-1, 1]^2, (k + 1)^2 vertices, z = 0.15 sin(2x) cos(1.5y), uv = the
    (x, y) square mapped to [0, 1]^2, unit normals of the height function, 2 k^2 triangles."""
    g = np.linspace(-1.0, 1.0, k + 1)
    x, y = (a.ravel() for a in np.meshgrid(g, g, indexing="xy"))
    v = np.stack([x, y, 0.15 * np.sin(2 * x) * np.cos(1.5 * y)], 1)
    n = np.stack([-0.3 * np.cos(2 * x) * np.cos(1.5 * y), 0.225 * np.sin(2 * x) * np.sin(1.5 * y),
                  np.ones_like(x)], 1)
    a = (np.arange(k)[None, :] + (k + 1) * np.arange(k)[:, None]).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + k + 2], 1),
                            np.stack([a, a + k + 2, a + k + 1], 1)])
    uv = np.stack([(x + 1) / 2, (y + 1) / 2], 1)
    return v, uv, faces, n / np.linalg.norm(n, axis=1, keepdims=True)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The meshes and bitmaps of the cases: a 16 x 16 texture with a distinct value per texel
    (all channels in [0.1, 0.9]), an 8 x 8 texture linear in the texel centres, the OBJ quad
    (faces 1 2 3 and 1 3 4) with and without vertex normals against its winding, and the
    height field as PLY (with and without normals) and serialized."""
    d = tmp_path_factory.mktemp("albedo")
    i, j = np.meshgrid(np.arange(16), np.arange(16), indexing="xy")
    grid = np.stack([0.1 + 0.8 * i / 15, 0.1 + 0.8 * j / 15, 0.2 + 0.6 * ((i + 2 * j) % 3) / 2], -1)
    hradio.write_exr(d / "grid.exr", grid.astype(np.float32))
    c = (np.arange(8) + 0.5) / 8
    ramp = np.stack(np.broadcast_arrays(0.1 + 0.8 * c[None, :], 0.1 + 0.8 * c[::-1, None], 0.5), -1)
    hradio.write_exr(d / "ramp.exr", ramp.astype(np.float32))
    quad = dict(v=[[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]],
                vt=[[0, 0], [1, 0], [1, 1], [0, 1]], faces=[[0, 1, 2], [0, 2, 3]])
    write_obj(d / "quad.obj", **quad)
    write_obj(d / "quad_vn.obj", **quad, vn=[[0, 0, -1]] * 4)  # the normals say -z, the winding +z
    v, uv, f, n = heightfield()
    write_ply(d / "hf.ply", v, uv, f, n)
    write_ply(d / "hf_plain.ply", v, uv, f)
    write_serialized(d / "hf.serialized", v, uv, f, n)
    return d


# ------------------------------------------------------------------ textures and cases
def bitmap(files, name, filter_type, to_uv=None):
    d = {"type": "bitmap", "filename": str(files / name), "filter_type": filter_type}
    return d if to_uv is None else dict(d, to_uv=to_uv)


#: uv transforms: a rotation with scale and offset (the bitmap repeats), and the checker's.
TO_UV = mi.ScalarTransform3f().translate([0.1, -0.2]).rotate(25.0).scale([1.5, 1.2])
CHECKER = {"type": "checkerboard", "color0": 0.75, "color1": 0.25,
           "to_uv": mi.ScalarTransform3f().rotate(10.0).scale([4.0, 3.0])}


def material(files, kind):
    """``nearest``: twosided, nearest-filtered grid in front, checkerboard behind; ``bilinear``:
    twosided, bilinear grid with to_uv in front, nearest grid with to_uv behind; ``one-sided``:
    a diffuse bilinear grid."""
    diffuse = lambda tex: {"type": "diffuse", "reflectance": tex}  # noqa: E731
    if kind == "one-sided":
        return diffuse(bitmap(files, "grid.exr", "bilinear"))
    if kind == "nearest":
        front, back = bitmap(files, "grid.exr", "nearest"), CHECKER
    else:
        front, back = (bitmap(files, "grid.exr", f, TO_UV) for f in ("bilinear", "nearest"))
    return {"type": "twosided", "front": diffuse(front), "back": diffuse(back)}


def shape_of(files, case):
    """The shape (no BSDF) of a case id."""
    obj = lambda name, **kw: {"type": "obj", "filename": str(files / name), **kw}  # noqa: E731
    ply = lambda name, **kw: {"type": "ply", "filename": str(files / name), **kw}  # noqa: E731
    tilted = T().rotate([1, 0, 0], 60.0)
    axis_y = tilted.translate([0, 0, -0.8])  # then the cylinder's length 1.6 is centred
    return {
        "obj": obj("quad.obj"),
        "obj_vertex_normals": obj("quad_vn.obj"),
        "obj_face_normals": obj("quad_vn.obj", face_normals=True),
        "obj_flip": obj("quad.obj", flip_normals=True),
        "obj_mirror": obj("quad.obj", to_world=MIRROR),
        "ply": ply("hf.ply"),
        "ply_face_normals": ply("hf.ply", face_normals=True),
        "ply_no_normals": ply("hf_plain.ply"),
        "ply_mirror_flip": ply("hf.ply", to_world=MIRROR, flip_normals=True),
        "serialized": {"type": "serialized", "filename": str(files / "hf.serialized")},
        "serialized_face_normals": {"type": "serialized", "filename": str(files / "hf.serialized"),
                                    "face_normals": True},
        "rectangle": {"type": "rectangle"},
        "rectangle_flip": {"type": "rectangle", "flip_normals": True},
        "rectangle_mirror": {"type": "rectangle", "to_world": MIRROR},
        "cube": {"type": "cube", "to_world": T().rotate([1, 1, 0], 30.0).scale(0.7)},
        "cube_mirror_flip": {"type": "cube", "flip_normals": True,
                             "to_world": T().rotate([1, 1, 0], 30.0).scale([-0.7, 0.7, 0.7])},
        "sphere": {"type": "sphere", "to_world": tilted.scale(0.9)},
        "sphere_mirror": {"type": "sphere", "to_world": tilted.scale([-0.9, 0.9, 0.9])},
        "sphere_flip": {"type": "sphere", "to_world": tilted.scale(0.9), "flip_normals": True},
        "disk": {"type": "disk"},
        "disk_mirror_flip": {"type": "disk", "to_world": MIRROR, "flip_normals": True},
        "cylinder": {"type": "cylinder", "to_world": axis_y.scale([0.6, 0.6, 1.6])},
        "cylinder_mirror": {"type": "cylinder", "to_world": axis_y.scale([-0.6, 0.6, 1.6])},
    }[case]


def facing_origin(origin, scale):
    """A rectangle of half-width ``scale`` at ``origin``, its front towards (0, 0, 0)."""
    return T().look_at(origin=origin, target=[0, 0, 0], up=[0, 1, 0]).scale(scale)


def sensor(z):
    return {"type": "perspective", "fov": 40.0,
            "to_world": T().look_at(origin=[0.3, -0.2, z], target=[0, 0, 0], up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": SIZE, "height": SIZE, "rfilter": {"type": "box"}}}


def scene_dict(shape, z):
    """The shape seen from (0.3, -0.2, z), with a small area light behind the camera (out of
    view: a scene needs something that emits)."""
    light = {"type": "rectangle", "emitter": {"type": "area", "radiance": 1.0},
             "to_world": facing_origin([0.6, -0.4, 2 * z], 0.2)}
    return {"type": "scene", "cam": sensor(z), "light": light, "shape": shape}


def mitsuba_albedo(d, seed=0):
    """Mitsuba's albedo AOV of scene dict ``d`` in hradio's render passes (module docstring)."""
    scene = mi.load_dict(d)
    aov = mi.load_dict({"type": "aov", "aovs": "albedo:albedo"})
    passes = [min(PASS_SPP, SPP - s) for s in range(0, SPP, PASS_SPP)]
    images = [n * np.array(mi.render(scene, integrator=aov, spp=n, seed=seed + k), dtype=np.float64)
              for k, n in enumerate(passes)]
    return sum(images)[..., :3] / SPP


#: A grey twosided BSDF: its albedo image is 0.5 x each pixel's coverage.
WHITE = {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": 0.5}}


def coverage(z, shape):
    """(H, W) fraction of each pixel's rays that hit ``shape``: a shape dict (given WHITE) or
    a mi.Mesh that carries WHITE."""
    if isinstance(shape, dict):
        shape = dict(shape, bsdf=WHITE)
    return mitsuba_albedo({"type": "scene", "cam": sensor(z), "shape": shape})[..., 0] / 0.5


def fully_covered(cover):
    """Pixels whose 3 x 3 neighbourhood has every ray on the shape."""
    full = np.pad(cover >= 1.0 - 1e-6, 1, constant_values=False)
    h, w = cover.shape
    return np.all([full[i:i + h, j:j + w] for i in range(3) for j in range(3)], axis=0)


def load(d, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the light's default BSDF and the like
        return hradio.load_scene(d, **kw)


def triangles_mesh(vertices):
    """hradio's triangles as one Mitsuba mesh carrying WHITE (for their coverage)."""
    n = len(vertices)
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(WHITE)
    mesh = mi.Mesh("hradio", 3 * n, n, props)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    params["faces"] = mi.UInt32(np.arange(3 * n, dtype=np.uint32))
    params.update()
    return mesh


def albedo_difference(files, case, kind, z, **load_options):
    """(mean relative difference, compared pixels) of hradio's albedo image against Mitsuba's
    for a case seen from z (module docstring: passes, one-sided convention, coverage)."""
    shape = shape_of(files, case)
    bsdf = material(files, kind)
    d = scene_dict(dict(shape, bsdf=bsdf), z)
    scene = load(d, **load_options)
    image = hradio.solve(scene, **CHEAP_SOLVE).render(0, mode="albedo", spp=SPP).astype(np.float64)
    ref = original = mitsuba_albedo(d)
    if kind == "one-sided":  # the convention: black where the back of a one-sided BSDF is seen
        bsdf = {"type": "twosided", "front": bsdf, "back": {"type": "diffuse", "reflectance": 0.0}}
        ref = mitsuba_albedo(scene_dict(dict(shape, bsdf=bsdf), z))
    compared = np.ones(ref.shape[:2], dtype=bool)
    if shape["type"] in ("sphere", "disk", "cylinder"):
        r = scene.shapes[[s.name for s in scene.shapes].index("shape")].triangle_range
        compared = fully_covered(coverage(z, shape)) & fully_covered(
            coverage(z, triangles_mesh(scene.vertices[r[0]:r[1]])))
    diff = np.abs(image - ref)[compared].sum() / original[compared].sum()
    return float(diff), int(compared.sum())


#: Mean relative difference allowed for meshes: float32 rounding of the uv only (measured 1e-7
#: everywhere, 1.0e-5 where one ray's uv rounds across a texel edge); 1e-4 allows ~8 such rays
#: of the 64 x 64 x 32 and no texel offset (a shift by 1e-3 of a texel gives 1e-3 here).
MESH_LIMIT = 1e-4


@pytest.mark.parametrize("z", [DISTANCE, -DISTANCE], ids=["front", "back"])
@pytest.mark.parametrize("case, kind", [
    ("obj", "nearest"), ("obj_vertex_normals", "nearest"), ("obj_face_normals", "nearest"),
    ("obj_flip", "nearest"), ("obj_mirror", "bilinear"), ("obj", "one-sided"),
    ("ply", "bilinear"), ("ply_face_normals", "nearest"), ("ply_no_normals", "bilinear"),
    ("ply_mirror_flip", "nearest"), ("serialized", "bilinear"),
    ("serialized_face_normals", "nearest"), ("rectangle", "nearest"), ("rectangle_flip", "bilinear"),
    ("rectangle_mirror", "nearest"), ("rectangle", "one-sided"), ("cube", "nearest"),
    ("cube_mirror_flip", "bilinear"), ("cube", "one-sided"),
])
def test_mesh_albedo_matches_mitsuba(files, case, kind, z):
    """Meshes are traced as the same triangles in both renderers: MESH_LIMIT."""
    diff, n = albedo_difference(files, case, kind, z)
    assert n == SIZE * SIZE
    assert diff <= MESH_LIMIT, (case, kind, z, diff)


#: Mean relative difference allowed for the tessellated shapes, on fully covered pixels. The
#: disk's polygon lies in the disk's plane, so rays hit the same points and only float32 rounding
#: remains (measured <= 4e-7): MESH_LIMIT. A sphere's or cylinder's polygon lies within
#: tessellation_tolerance x radius of the true surface, so a ray hits it up to about that
#: distance / cos(incidence) from Mitsuba's hit; a smooth texture then differs by its gradient
#: times the shift, and the rays between the two positions of a texel or checker edge flip.
#: Measured, per view (front, back): sphere bilinear 5.5e-4, 3.9e-4; sphere_mirror and
#: sphere_flip (the checker outside) 8.6e-4, 7.2e-4 and 7.4e-4, 9.5e-4; one-sided sphere 3.7e-4,
#: 2.1e-4; cylinder 9.6e-4, 7.5e-4; cylinder_mirror 9.7e-4, 7.8e-4: at most 1.0 x the tolerance
#: of 1e-3, and proportional to it (test_analytic_difference_is_the_tessellation). Limit:
#: 2 x the tolerance.
TESSELLATION_LIMIT = 2e-3
ANALYTIC_LIMITS = {
    ("sphere", "bilinear"): TESSELLATION_LIMIT,
    ("sphere_mirror", "nearest"): TESSELLATION_LIMIT,
    ("sphere_flip", "nearest"): TESSELLATION_LIMIT,
    ("sphere", "one-sided"): TESSELLATION_LIMIT,
    ("disk", "nearest"): MESH_LIMIT,
    ("disk_mirror_flip", "bilinear"): MESH_LIMIT,
    ("disk", "one-sided"): MESH_LIMIT,
    ("cylinder", "bilinear"): TESSELLATION_LIMIT,
    ("cylinder_mirror", "nearest"): TESSELLATION_LIMIT,
}


@pytest.mark.parametrize("z", [DISTANCE, -DISTANCE], ids=["front", "back"])
@pytest.mark.parametrize("case, kind", list(ANALYTIC_LIMITS))
def test_analytic_albedo_matches_mitsuba(files, case, kind, z):
    """Tessellated sphere, disk and cylinder: ANALYTIC_LIMITS on the fully covered pixels."""
    diff, n = albedo_difference(files, case, kind, z)
    assert n > 0.25 * SIZE * SIZE
    assert diff <= ANALYTIC_LIMITS[case, kind], (case, kind, z, diff)


def test_analytic_difference_is_the_tessellation(files):
    """The cylinder's difference is the tessellation's: it falls in proportion to
    tessellation_tolerance (measured 9.3e-3, 9.6e-4, 1.0e-4 at 1e-2, 1e-3, 1e-4: each step at
    least 5 x smaller here) and at 1e-4 meets the 1e-3 aim with room (limit 2.5e-4)."""
    diffs = [albedo_difference(files, "cylinder", "bilinear", DISTANCE,
                               tessellation_tolerance=tol)[0] for tol in (1e-2, 1e-3, 1e-4)]
    assert diffs[0] > 5 * diffs[1] > 25 * diffs[2], diffs
    assert diffs[2] <= 2.5e-4, diffs


# ------------------------------------------------------------------ element reflectance
def at(corners, weights):
    """Points (1 - w1 - w2) c0 + w1 c1 + w2 c2 of triangles ``corners`` (..., 3, 2)."""
    w1, w2 = weights[..., :1], weights[..., 1:]
    return (1 - w1 - w2) * corners[..., 0, :] + w1 * corners[..., 1, :] + w2 * corners[..., 2, :]


def element_average_errors(solution, rng, n_elements=150, per_subtriangle=64):
    """For up to ``n_elements`` textured elements (drawn at random): the error of hradio's
    element reflectance against the mean of rho over ``per_subtriangle`` uniform random points in
    each of the averaging rule's 16 sub-triangles, that mean's standard error (stratified), and
    the rule's error bound, the mean over the sub-triangles of rho's sampled oscillation there
    (max - min over the points and the sub-triangle's centroid)."""
    scene, el = solution.scene, solution.elements
    textured = np.nonzero(scene.textured_shapes[scene.shape_index[el.triangle]])[0]
    pick = np.sort(rng.choice(textured, size=min(n_elements, len(textured)), replace=False))
    k = TEXTURE_SUBDIVISION
    sub = cell_corners(*cells(int(np.log2(k))).T, k)  # (16, 3, 2) sub-triangles, element-local
    r = rng.random((len(pick), k * k, per_subtriangle, 2))
    r = np.where(r.sum(-1, keepdims=True) > 1.0, 1.0 - r, r)  # uniform in the unit triangle
    points = np.concatenate([r, np.full(r.shape[:2] + (1, 2), 1.0 / 3.0)], axis=2)  # + centroid
    local = at(sub[None, :, None], points)  # in the element's barycentrics
    bary = at(el.bary[pick][:, None, None], local)  # in the triangle's (the element's corners)
    n = k * k * points.shape[2]
    rho = scene.reflectance_at(np.repeat(el.triangle[pick], n), np.repeat(el.side[pick], n),
                               bary.reshape(-1, 2)).reshape(len(pick), k * k, -1, 3)
    samples = rho[:, :, :-1]
    reference = samples.mean(axis=(1, 2))
    standard_error = np.sqrt((samples.var(axis=2, ddof=1) / per_subtriangle).sum(axis=1)) / (k * k)
    bound = (rho.max(axis=2) - rho.min(axis=2)).mean(axis=1)
    return solution.element_reflectance[pick] - reference, standard_error, bound, el.level[pick]


def refined_solution(shape):
    """A hierarchical solve of ``shape`` lit by a light 1.2 in front of it (eps 1e-4: elements
    of levels 0 to 3, to 6 on the cube)."""
    d = scene_dict(shape, DISTANCE)
    d["light"]["to_world"] = facing_origin([0.2, 0.1, 1.2], 0.3)
    return hradio.solve(load(d), eps=1e-4, final_gather=False)


@pytest.mark.parametrize("case, kind", [("obj", "nearest"), ("ply", "bilinear"), ("cube", "nearest"),
                                        ("disk", "bilinear"), ("cylinder", "nearest")])
def test_element_reflectance_is_the_area_average(files, case, kind):
    """Every element's reflectance is the area average of rho over it, within the 16-point
    rule's bound (module docstring) plus 5 standard errors of the reference and 1e-6 (float32
    texture values), on elements at several levels of a hierarchical solve. Measured: largest
    |error| 0.086 (obj), 0.082 (ply), 0.068 (cube), 0.20 (disk), 0.12 (cylinder), on elements
    spanning many texels or checker cells, at most 0.31 of that allowance."""
    solution = refined_solution(dict(shape_of(files, case), bsdf=material(files, kind)))
    error, standard_error, bound, level = element_average_errors(solution, np.random.default_rng(7))
    assert len(np.unique(level)) >= 2, "elements of several levels"
    assert np.all(np.abs(error) <= bound + 5 * standard_error + 1e-6), np.abs(error).max()


def test_element_reflectance_is_exact_for_a_linear_texture(files):
    """A bilinear 8 x 8 bitmap linear in its texel centres, mapped by to_uv into the hull of
    those centres, is linear in uv over the whole quad and so over every element (both sides:
    level 3 in front, facing the light, level 0 behind): the 16-point rule is exact there, so
    the element reflectance must equal the random-point average within 5 standard errors of
    that average and 1e-6 (float32 texture values). Measured: largest |error| 1.1e-3 (a level-0
    element, standard error 1.1e-3), at most 0.65 of the allowance; a rule off the centroids
    fails here (the earlier folded 4 x 4 grid, centred at (0.34375, 0.34375): 2.9 of it)."""
    inside = mi.ScalarTransform3f().translate([0.125, 0.125]).scale(0.75)
    ramp = bitmap(files, "ramp.exr", "bilinear", inside)
    twosided = {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": ramp}}
    solution = refined_solution(dict(shape_of(files, "obj"), bsdf=twosided))
    error, standard_error, _, level = element_average_errors(solution, np.random.default_rng(8))
    assert len(np.unique(level)) >= 2, "elements of several levels"
    assert np.all(np.abs(error) <= 5 * standard_error + 1e-6), np.abs(error).max()
