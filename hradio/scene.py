"""Scene import: a Mitsuba 3 scene -> :class:`Scene`, the triangles radiosity works on.

This is the only module that reads Mitsuba plugins (shapes, BSDFs, emitters, textures).
Units are fixed here:

- lengths are the scene's own units (Mitsuba's world space);
- reflectance rho is the diffuse albedo in [0, 1) per RGB channel;
- emission is emitted radiosity E = pi * L_e [W/m^2] of a Mitsuba ``area`` emitter with radiance
  L_e [W/(m^2 sr)] (a Lambertian emitter of radiance L_e emits pi * L_e per unit area).

Sidedness follows Mitsuba exactly: a triangle's *front* is the side its shading normal points to
(the winding normal, unless the mesh carries vertex normals that say otherwise, in which case the
triangle is re-wound so that the winding normal is the front). A ``twosided`` BSDF reflects on both
sides, a one-sided BSDF only on its front; an area emitter emits only from its front.

Analytic shapes (``sphere``, ``disk``, ``cylinder``) are tessellated here, with a chord error
bounded relative to the radius and the polygon rescaled so that its area equals the analytic area
(so an emitter's power pi * L_e * A is preserved). UVs follow Mitsuba's parameterisations
(``sphere.cpp``: u = phi / 2 pi, v = theta / pi; ``disk.cpp``: u = r, v = phi / 2 pi;
``cylinder.cpp``: u = phi / 2 pi, v = z).

Non-diffuse BSDFs are mapped to a diffuse albedo (``non_diffuse="albedo"``, every mapping warned)
or refused (``non_diffuse="error"``); see :func:`load_scene`. Source: Mitsuba 3 plugin reference
(https://mitsuba.readthedocs.io/en/stable/src/generated/plugins_bsdfs.html).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import pathlib
import warnings as _warnings

import numpy as np

from .errors import SceneError, UnsupportedError, HradioWarning

#: Index of the front and back side in the ``(n_triangles, 2, 3)`` per-side arrays.
FRONT, BACK = 0, 1

#: Valid values of ``load_scene(non_diffuse=...)``.
NON_DIFFUSE_POLICIES = ("albedo", "error")

#: Largest reflectance kept. rho = 1 in a closed scene makes I - rho F singular (light is never
#: absorbed), so any channel >= 1 (or < 0, or non-finite) is clamped to [0, MAX_REFLECTANCE].
MAX_REFLECTANCE = 0.999

#: Grey albedo given to ``conductor`` / ``roughconductor`` under ``non_diffuse="albedo"``: a metal
#: has no diffuse lobe, and a radiosity solver can only keep its energy as diffuse reflection;
#: 0.5 is a stated, neutral choice (not a measured value).
CONDUCTOR_ALBEDO = 0.5

#: Grey albedo given to any BSDF type hradio has no mapping for (with a warning).
UNKNOWN_BSDF_ALBEDO = 0.5

#: A triangle whose area is below this fraction of scale^2 (scale = scene bounding box diagonal)
#: is degenerate and dropped.
DEGENERATE_AREA_FRACTION = 1e-12

#: Subdivision of a triangle for averaging a texture: 4 x 4 -> 16 congruent sub-triangles, each
#: sampled at its centroid (a stratified, equal-weight rule, exact for textures linear in uv).
TEXTURE_SUBDIVISION = 4

#: Resolution of the grid on which a procedural (non-bitmap) texture is baked when its mapping
#: changes values (a principled base_color times 1 - metallic, or a clamp).
PROCEDURAL_BAKE_RESOLUTION = 512

_SHAPE_KINDS = {
    "OBJMesh": "obj", "PLYMesh": "ply", "SerializedMesh": "serialized", "Mesh": "mesh",
    "Rectangle": "rectangle", "Cube": "cube", "Sphere": "sphere", "Disk": "disk",
    "Cylinder": "cylinder",
}
_ANALYTIC_KINDS = ("sphere", "disk", "cylinder")
_BSDF_TYPES = {
    "SmoothDiffuse": "diffuse", "TwoSidedBRDF": "twosided", "SmoothPlastic": "plastic",
    "RoughPlastic": "roughplastic", "Principled": "principled", "PrincipledThin": "principledthin",
    "SmoothConductor": "conductor", "RoughConductor": "roughconductor",
    "SmoothDielectric": "dielectric", "ThinDielectric": "thindielectric",
    "RoughDielectric": "roughdielectric", "MaskBSDF": "mask", "BumpMap": "bumpmap",
    "NormalMap": "normalmap", "BlendBSDF": "blendbsdf", "PolarizedPlastic": "pplastic",
    "Hair": "hair", "MeasuredBSDF": "measured", "Null": "null",
}
_EMITTER_TYPES = {
    "AreaLight": "area", "PointLight": "point", "SpotLight": "spot",
    "DirectionalEmitter": "directional", "EnvironmentMapEmitter": "envmap",
    "ConstantBackgroundEmitter": "constant", "SunskyEmitter": "sunsky", "Projector": "projector",
    "DirectionalArea": "directionalarea",
}
_WRAPPERS = ("mask", "bumpmap", "normalmap")
_DIELECTRICS = ("dielectric", "thindielectric", "roughdielectric")


@dataclasses.dataclass(eq=False)
class ShapeInfo:
    """What hradio made of one Mitsuba shape."""

    index: int
    #: Mitsuba id of the shape (or a generated ``shape_<i>``).
    name: str
    #: Plugin type: ``obj``, ``ply``, ``serialized``, ``mesh``, ``rectangle``, ``cube``, ``sphere``,
    #: ``disk``, ``cylinder``.
    kind: str
    #: Plugin name of the BSDF (the nested one for ``twosided``), e.g. ``diffuse``, ``roughplastic``.
    bsdf_type: str
    #: How the BSDF was mapped, in words, e.g. ``"diffuse"``, ``"albedo: diffuse_reflectance of
    #: roughplastic"``, ``"removed: dielectric (radiosity cannot transmit)"``.
    mapping: str
    twosided: bool
    emitter: bool
    #: ``True`` when the shape contributes no triangles (dielectrics).
    removed: bool = False
    #: ``(start, stop)`` rows of this shape in the Scene's triangle arrays (empty when removed).
    triangle_range: tuple[int, int] = (0, 0)
    #: For analytic shapes: how it was tessellated and with what tolerance; ``None`` for meshes.
    tessellation: str | None = None


@dataclasses.dataclass(eq=False)
class _Albedo:
    """The diffuse albedo of one side of one shape: a constant RGB or a Mitsuba texture.

    The same object is evaluated by hradio and exported by :meth:`Scene.to_mitsuba_dict`, so the
    path-traced reference sees exactly the reflectance hradio solved with.
    """

    #: (3,) constant RGB, or None when textured.
    value: np.ndarray | None
    #: mitsuba.Texture when textured (already mapped and clamped), else None.
    texture: object = None
    #: Words for warnings and summaries.
    text: str = ""

    def eval(self, uv: np.ndarray, p: np.ndarray, n: np.ndarray) -> np.ndarray:
        """(m, 3) albedo at m points (uv (m, 2), positions p and normals n (m, 3))."""
        if self.texture is None:
            return np.broadcast_to(self.value, (uv.shape[0], 3)).copy()
        return _eval_texture(self.texture, uv, p, n)

    def mitsuba_value(self):
        """What a ``diffuse`` BSDF's ``reflectance`` entry of a load_dict dict should hold."""
        if self.texture is not None:
            return self.texture
        return {"type": "rgb", "value": [float(c) for c in self.value]}


@dataclasses.dataclass(eq=False)
class Scene:
    """Triangles with their diffuse reflectance and emission, as radiosity sees a Mitsuba scene.

    Attributes
    ----------
    vertices : (n_triangles, 3, 3) float64
        World-space corners; the winding normal (v1 - v0) x (v2 - v0) is the front.
    uvs : (n_triangles, 3, 2) float64
        Texture coordinates of the corners (zeros where the mesh has none).
    shape_index : (n_triangles,) int32
        Index into :attr:`shapes`.
    reflectance : (n_triangles, 2, 3) float64
        Diffuse reflectance per side (``[:, FRONT]``, ``[:, BACK]``) and RGB channel, averaged
        over the triangle for textured BSDFs; zero on a side that does not reflect.
    emission : (n_triangles, 2, 3) float64
        Emitted radiosity E = pi * L_e [W/m^2] per side; the back is always zero.
    shapes : list of ShapeInfo
    sensors : list of mitsuba.Sensor
    source : str or None
        Path of the XML file the scene came from.
    warnings : list of str
        Every lossy mapping, once per shape (also issued as :class:`HradioWarning`).
    """

    vertices: np.ndarray
    uvs: np.ndarray
    shape_index: np.ndarray
    reflectance: np.ndarray
    emission: np.ndarray
    shapes: list
    sensors: list
    source: str | None = None
    warnings: list = dataclasses.field(default_factory=list)
    #: Mitsuba BSDF object (mapped, diffuse) per shape, used to evaluate textures; may be None.
    #: (A ``diffuse`` of the mapped albedo, in ``twosided`` where the original was; None when
    #: removed; shared by the shapes that shared the original BSDF.)
    _bsdfs: list = dataclasses.field(default_factory=list, repr=False)
    #: Per shape: ``(front, back)`` :class:`_Albedo` (None on a side that does not reflect, or
    #: ``None`` for a removed shape); what :meth:`reflectance_at` evaluates.
    _albedos: list = dataclasses.field(default_factory=list, repr=False)
    #: Per shape: the geometry to rebuild for :meth:`to_mitsuba_dict` (mesh buffers after
    #: re-winding and dropping, or the analytic plugin's to_world / flip_normals); None if removed.
    _geometry: list = dataclasses.field(default_factory=list, repr=False)
    #: Per shape: the area emitter's radiance texture (mitsuba.Texture), or None.
    _radiance: list = dataclasses.field(default_factory=list, repr=False)

    # ---------------------------------------------------------------- derived geometry
    @property
    def textured_shapes(self) -> np.ndarray:
        """bool (n_shapes,): shapes whose reflectance on some side is a texture (elements then
        average it over their own area, and renders show it per pixel)."""
        return self._textured_sides().any(axis=1)

    def _textured_sides(self) -> np.ndarray:
        """bool (n_shapes, 2): (shape, side) pairs whose reflectance is a texture."""
        flags = np.zeros((len(self.shapes), 2), dtype=bool)
        for k, albedos in enumerate(self._albedos[: len(self.shapes)]):
            if albedos is not None:
                flags[k] = [a is not None and a.texture is not None for a in albedos]
        return flags

    @property
    def n_triangles(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def areas(self) -> np.ndarray:
        """(n_triangles,) triangle areas [length^2]."""
        e1 = self.vertices[:, 1] - self.vertices[:, 0]
        e2 = self.vertices[:, 2] - self.vertices[:, 0]
        return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=1)

    @property
    def normals(self) -> np.ndarray:
        """(n_triangles, 3) unit front normals."""
        e1 = self.vertices[:, 1] - self.vertices[:, 0]
        e2 = self.vertices[:, 2] - self.vertices[:, 0]
        n = np.cross(e1, e2)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    @property
    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        p = self.vertices.reshape(-1, 3)
        return p.min(axis=0), p.max(axis=0)

    @property
    def scale(self) -> float:
        """Length of the bounding box diagonal (sets ray offsets and welding tolerances)."""
        lo, hi = self.bbox
        return float(np.linalg.norm(hi - lo))

    def content_hash(self) -> str:
        """SHA-256 over geometry, reflectance and emission: the key of cached references."""
        h = hashlib.sha256()
        for a in (self.vertices, self.uvs, self.shape_index, self.reflectance, self.emission):
            h.update(np.ascontiguousarray(a).tobytes())
        for s in self.shapes:
            h.update(f"{s.name}|{s.kind}|{s.mapping}|{s.twosided}|{s.removed}".encode())
        return h.hexdigest()

    # ---------------------------------------------------------------- reflectance anywhere
    def reflectance_at(self, triangle_index, side, barycentric) -> np.ndarray:
        """Diffuse reflectance at arbitrary points of the triangles, (m, 3).

        Parameters
        ----------
        triangle_index : (m,) int
            Rows of :attr:`vertices`.
        side : (m,) int
            :data:`FRONT` or :data:`BACK`.
        barycentric : (m, 2) float
            (b1, b2): the point p = (1 - b1 - b2) v0 + b1 v1 + b2 v2 (uv interpolated alike).

        Constant shapes read :attr:`reflectance`; textured shapes evaluate their (mapped,
        clamped) texture in one vectorized call per shape and side.
        """
        tri = np.asarray(triangle_index, dtype=np.int64).reshape(-1)
        side = np.asarray(side, dtype=np.int64).reshape(-1)
        bary = np.asarray(barycentric, dtype=np.float64).reshape(-1, 2)
        if not (tri.shape[0] == side.shape[0] == bary.shape[0]):
            raise ValueError(
                f"reflectance_at: triangle_index ({tri.shape[0]}), side ({side.shape[0]}) and "
                f"barycentric ({bary.shape[0]}) must have the same length"
            )
        if np.any((side != FRONT) & (side != BACK)):
            raise ValueError("reflectance_at: side must be FRONT (0) or BACK (1)")
        out = self.reflectance[tri, side].copy()
        key = self.shape_index[tri].astype(np.int64) * 2 + side
        hit = np.nonzero(self._textured_sides().ravel()[key])[0]
        if hit.size == 0:
            return out
        # group the textured points by (shape, side) with one sort, then one call per group
        order = hit[np.argsort(key[hit], kind="stable")]
        groups, first = np.unique(key[order], return_index=True)
        bounds = np.append(first, len(order))
        touched = np.unique(tri[order])
        n_touched = np.zeros((self.n_triangles, 3))
        v = self.vertices[touched]
        nn = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
        n_touched[touched] = nn / np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-300)
        for g, a, b in zip(groups, bounds[:-1], bounds[1:]):  # textured (shape, side) groups
            sel = order[a:b]
            albedo = self._albedos[g // 2][g % 2]
            t = tri[sel]
            uv, p = _interpolate(self.uvs[t], self.vertices[t], bary[sel])
            out[sel] = albedo.eval(uv, p, n_touched[t])
        return out

    # ---------------------------------------------------------------- export
    def to_mitsuba_dict(self) -> dict:
        """The diffuse-only scene exactly as hradio understood it, as a ``mi.load_dict`` dict.

        Every kept shape keeps its geometry (meshes rebuilt from their buffers after re-winding
        and dropping degenerate triangles; analytic shapes as the same analytic plugin, so
        Mitsuba traces the true surface) with a ``diffuse`` BSDF of the mapped, clamped albedo
        (wrapped in ``twosided`` where the original was), the same area emitters and the same
        sensor objects. No integrator entry: the caller adds one. Removed shapes are absent.
        """
        import mitsuba as mi

        from . import backend

        backend.ensure_variant()
        out: dict = {"type": "scene"}
        for info in self.shapes:
            if info.removed:
                continue
            bsdf = self._bsdfs[info.index]
            radiance = self._radiance[info.index]
            emitter = None if radiance is None else {"type": "area", "radiance": radiance}
            geometry = self._geometry[info.index]
            key = info.name if _safe_key(info.name, out) else f"shape_{info.index:05d}"
            if geometry["kind"] in _ANALYTIC_KINDS:
                entry = {
                    "type": geometry["kind"],
                    "to_world": mi.ScalarTransform4f(geometry["to_world"].tolist()),
                    "flip_normals": bool(geometry["flip_normals"]),
                    "bsdf": bsdf,
                }
                if emitter is not None:
                    entry["emitter"] = emitter
                out[key] = entry
            else:
                out[key] = _rebuild_mesh(info.name or key, geometry, bsdf,
                                         None if emitter is None else mi.load_dict(emitter))
        for i, sensor in enumerate(self.sensors):
            key = sensor.id() if _safe_key(sensor.id(), out) else f"sensor_{i:03d}"
            out[key] = sensor
        return out

    def summary(self) -> str:
        """Human-readable description; see :func:`describe`."""
        return describe(self)


# ==================================================================== public entry points
def load_scene(source, *, non_diffuse: str = "albedo", ignore_unsupported_emitters: bool = False,
               tessellation_tolerance: float = 1e-3) -> Scene:
    """Import a Mitsuba 3 scene as triangles with diffuse reflectance and emission.

    Parameters
    ----------
    source : str, pathlib.Path, mitsuba.Scene or dict
        A Mitsuba 3 XML file, an already loaded scene, or a ``mi.load_dict`` scene dict. Files and
        dicts are loaded with ``optimize=False`` so every shape keeps its identity.
    non_diffuse : {"albedo", "error"}, default "albedo"
        ``"albedo"``: map every non-diffuse BSDF to a diffuse albedo, with one
        :class:`HradioWarning` per shape: plastic / roughplastic -> diffuse_reflectance;
        principled -> base_color * (1 - metallic); conductor / roughconductor ->
        :data:`CONDUCTOR_ALBEDO`; dielectric / thindielectric / roughdielectric -> the shape is
        removed; mask / bumpmap / normalmap -> the nested BSDF's mapping; anything else ->
        :data:`UNKNOWN_BSDF_ALBEDO`. ``"error"``: raise :class:`UnsupportedError` naming every
        shape whose BSDF is not ``diffuse`` (optionally in ``twosided``).
    ignore_unsupported_emitters : bool, default False
        Non-area emitters (point, spot, directional, envmap, constant, ...) raise
        :class:`UnsupportedError` unless this is True, in which case they are dropped with a
        warning.
    tessellation_tolerance : float, default 1e-3
        Largest distance between a tessellated analytic surface (sphere, disk rim, cylinder) and
        the true surface, relative to the radius. The polygon is then rescaled so its area equals
        the analytic area exactly.

    Returns
    -------
    Scene

    Raises
    ------
    SceneError
        Missing file, malformed XML, a Mitsuba load failure, a shape with only degenerate
        triangles, or nothing that emits.
    UnsupportedError
        Non-area emitters (unless ignored), unsupported shape types, or non-diffuse BSDFs under
        ``non_diffuse="error"``.
    TypeError
        ``source`` is none of the accepted types.
    ValueError
        ``non_diffuse`` is not one of :data:`NON_DIFFUSE_POLICIES`.
    """
    if non_diffuse not in NON_DIFFUSE_POLICIES:
        raise ValueError(
            f"non_diffuse={non_diffuse!r} is not valid; choose one of "
            f"{', '.join(repr(p) for p in NON_DIFFUSE_POLICIES)}"
        )
    tolerance = float(tessellation_tolerance)
    if not (0.0 < tolerance < 1.0):
        raise ValueError(
            f"tessellation_tolerance={tessellation_tolerance!r} must be in (0, 1) (a fraction of "
            "the radius; the default is 1e-3)"
        )
    from . import backend

    backend.ensure_variant()
    mi_scene, path = _load_mitsuba(source)
    return _Importer(mi_scene, path, non_diffuse, ignore_unsupported_emitters, tolerance).run()


def describe(scene: Scene) -> str:
    """A text summary: counts, total emitted power (sum of E * area per RGB channel [W]) and one
    line per shape (kind, triangles, BSDF type, mapping, twosided, emitter, tessellation)."""
    areas = scene.areas
    power = (scene.emission[:, FRONT] * areas[:, None]).sum(axis=0)
    n_emitters = sum(1 for s in scene.shapes if s.emitter and not s.removed)
    kept = sum(1 for s in scene.shapes if not s.removed)
    lines = [
        f"source: {scene.source or '(in memory)'}",
        f"triangles: {scene.n_triangles}",
        f"shapes: {len(scene.shapes)} ({kept} kept, {len(scene.shapes) - kept} removed)",
        f"emitters: {n_emitters} area emitter(s), total emitted power "
        f"[{power[0]:.6g}, {power[1]:.6g}, {power[2]:.6g}] W (RGB)",
        f"total area: {areas.sum():.6g}",
        f"sensors: {len(scene.sensors)}",
        f"warnings: {len(scene.warnings)}",
    ]
    for s in scene.shapes:
        n = s.triangle_range[1] - s.triangle_range[0]
        line = (f"  [{s.index}] {s.name or '(unnamed)'}: {s.kind}, {n} triangles, bsdf "
                f"{s.bsdf_type} ({s.mapping}), twosided={s.twosided}, emitter={s.emitter}")
        if s.tessellation:
            line += f", tessellation: {s.tessellation}"
        lines.append(line)
    return "\n".join(lines)


# ==================================================================== loading
def _first_line(message: str, limit: int = 400) -> str:
    text = " ".join(str(message).strip().splitlines()[:3])
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _load_mitsuba(source):
    """(mi.Scene, absolute path or None) from any accepted source; errors as SceneError."""
    import mitsuba as mi

    if isinstance(source, mi.Scene):
        return source, None
    if isinstance(source, (str, os.PathLike)):
        path = pathlib.Path(source).expanduser().resolve()
        if not path.is_file():
            raise SceneError(f"scene file {str(path)!r} does not exist (or is not a file)")
        try:
            scene = mi.load_file(str(path), optimize=False)
        except Exception as exc:  # Mitsuba raises RuntimeError with the parser's message
            raise SceneError(
                f"Mitsuba could not load {str(path)!r}: {_first_line(exc)}. Hint: check that the "
                "file is Mitsuba 3 (or 0.6) scene XML, that every referenced file exists relative "
                "to the XML, and that every property is one the plugin accepts."
            ) from None
        return scene, str(path)
    if isinstance(source, dict):
        try:
            scene = mi.load_dict(source, optimize=False)
        except Exception as exc:
            raise SceneError(
                f"Mitsuba could not load the scene dict: {_first_line(exc)}. Hint: the dict must "
                "be a mi.load_dict scene ({'type': 'scene', ...}) with valid plugin properties."
            ) from None
        if not isinstance(scene, mi.Scene):
            raise SceneError(
                f"the dict loaded as a {type(scene).__name__}, not a scene: give it "
                "'type': 'scene' at the top level"
            )
        return scene, None
    raise TypeError(
        f"load_scene(source): expected a path (str or pathlib.Path) to a Mitsuba XML file, a "
        f"mitsuba.Scene or a mi.load_dict scene dict, got {type(source).__name__}"
    )


def _children(obj) -> dict:
    """The named child objects of a Mitsuba object (one level of its traversal)."""
    import mitsuba as mi

    class Callback(mi.TraversalCallback):
        def __init__(self):
            super().__init__()
            self.objects = {}

        def put(self, name, value, flags, cpptype=None):
            if isinstance(value, mi.Object):
                self.objects[name] = value

    cb = Callback()
    obj.traverse(cb)
    return cb.objects


def _plugin(obj, table) -> str:
    name = obj.class_name()
    return table.get(name, name.lower())


# ==================================================================== texture helpers
def _interpolate(uvs, vertices, bary):
    """uv (m, 2) and p (m, 3) at barycentric (m, 2) points of triangles uvs (m,3,2), v (m,3,3)."""
    w0 = 1.0 - bary[:, 0] - bary[:, 1]
    uv = w0[:, None] * uvs[:, 0] + bary[:, 0:1] * uvs[:, 1] + bary[:, 1:2] * uvs[:, 2]
    p = w0[:, None] * vertices[:, 0] + bary[:, 0:1] * vertices[:, 1] + bary[:, 1:2] * vertices[:, 2]
    return uv, p


def _eval_texture(texture, uv, p=None, n=None) -> np.ndarray:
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


def _texture_name(texture) -> str:
    text = str(texture)
    if 'name = "' in text:
        return text.split('name = "', 1)[1].split('"', 1)[0]
    return texture.class_name()


def _texture_grid(texture):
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
        if np.array_equal(_eval_texture(texture, uv), _eval_texture(texture, probe)):
            filter_type = "nearest"
    return uv, (h, w), to_uv, filter_type


def _bake(values: np.ndarray, shape, to_uv, filter_type):
    """A float (linear) bitmap texture holding ``values`` (m, 3) on the grid of _texture_grid."""
    import mitsuba as mi

    h, w = shape
    bitmap = mi.Bitmap(np.ascontiguousarray(values.reshape(h, w, 3), dtype=np.float32))
    d = {"type": "bitmap", "bitmap": bitmap, "raw": True, "filter_type": filter_type}
    if to_uv is not None:
        d["to_uv"] = mi.ScalarTransform3f(to_uv.tolist())
    return mi.load_dict(d)


def _clamp(values: np.ndarray) -> np.ndarray:
    v = np.nan_to_num(np.asarray(values, dtype=np.float64), nan=0.0, posinf=MAX_REFLECTANCE,
                      neginf=0.0)
    return np.clip(v, 0.0, MAX_REFLECTANCE)


def _out_of_range(values: np.ndarray) -> bool:
    return bool(np.any(~np.isfinite(values)) or np.any(values >= 1.0) or np.any(values < 0.0))


def _fmt(v) -> str:
    return "(" + ", ".join(f"{float(c):.6g}" for c in np.ravel(v)) + ")"


def _constant(texture) -> np.ndarray:
    return _eval_texture(texture, np.full((1, 2), 0.5))[0]


def _albedo(texture, what: str, metallic=None) -> tuple[_Albedo, list]:
    """The (clamped) albedo ``texture * (1 - metallic)``, and the clamp notes (without the shape).

    Constant inputs give a constant; a spatially varying texture is kept as is when the mapping
    is the identity and its values lie in [0, 1), else baked (mapped and clamped) into a float
    bitmap on the texture's own texel grid.
    """
    varying = texture.is_spatially_varying() or (
        metallic is not None and metallic.is_spatially_varying())
    notes: list = []
    if not varying:
        value = _constant(texture)
        if metallic is not None:
            value = value * (1.0 - _constant(metallic)[0])
        if _out_of_range(value):
            clamped = _clamp(value)
            notes.append(f"reflectance {_fmt(value)} clamped to {_fmt(clamped)} "
                         f"(MAX_REFLECTANCE = {MAX_REFLECTANCE})")
            value = clamped
        return _Albedo(value=value, text=f"{what} {_fmt(value)}"), notes
    grid_source = texture if texture.is_spatially_varying() else metallic
    uv, shape, to_uv, filter_type = _texture_grid(grid_source)
    values = _eval_texture(texture, uv)
    if metallic is not None:
        values = values * (1.0 - _eval_texture(metallic, uv)[:, :1])
    name = _texture_name(texture)
    if metallic is None and not _out_of_range(values):
        return _Albedo(value=None, texture=texture,
                       text=f"{what} texture {name!r} (mean {_fmt(values.mean(axis=0))})"), notes
    if _out_of_range(values):
        bad = values[~np.all(np.isfinite(values) & (values >= 0) & (values < 1), axis=1)]
        notes.append(f"texture {name!r}: {bad.shape[0]} texel(s) outside [0, 1) (max "
                     f"{_fmt(np.nanmax(np.where(np.isfinite(bad), bad, np.nan), axis=0))}) clamped "
                     f"to [0, {MAX_REFLECTANCE}] (MAX_REFLECTANCE)")
    values = _clamp(values)
    baked = _bake(values, shape, to_uv, filter_type)
    suffix = " * (1 - metallic)" if metallic is not None else ""
    return _Albedo(value=None, texture=baked,
                   text=f"{what} texture {name!r}{suffix}, baked {shape[1]}x{shape[0]} "
                        f"(mean {_fmt(values.mean(axis=0))})"), notes


def _safe_key(name: str, taken: dict) -> bool:
    """Whether ``name`` can be a load_dict key (and so the shape's id) without a clash."""
    return bool(name) and name not in taken and name != "type" and all(
        c.isalnum() or c in "_-" for c in name)


def _diffuse_dict(albedo: _Albedo) -> dict:
    return {"type": "diffuse", "reflectance": albedo.mitsuba_value()}


def _mapped_bsdf(mapping):
    """The Mitsuba diffuse BSDF of a mapping (None when removed): what the reference renders."""
    import mitsuba as mi

    if mapping.removed:
        return None
    bsdf = _diffuse_dict(mapping.front.albedo)
    if mapping.twosided:
        bsdf = {"type": "twosided", "front": bsdf}
        if mapping.back is not mapping.front:
            bsdf["back"] = _diffuse_dict(mapping.back.albedo)
    return mi.load_dict(bsdf)


# ==================================================================== BSDF mapping
@dataclasses.dataclass
class _Side:
    bsdf_type: str
    mapping: str
    albedo: _Albedo | None  # None: removed (dielectric)
    lossy: bool
    notes: list


def _map_side(bsdf, non_diffuse: str) -> _Side:
    """Map one (non-twosided) BSDF to a diffuse albedo; see load_scene."""
    kind = _plugin(bsdf, _BSDF_TYPES)
    children = _children(bsdf)
    if kind in _WRAPPERS and "nested_bsdf" in children:
        inner = _map_side(children["nested_bsdf"], non_diffuse)
        return _Side(inner.bsdf_type, f"{kind} dropped, {inner.mapping}", inner.albedo, True,
                     inner.notes)
    if kind == "diffuse":
        albedo, notes = _albedo(children["reflectance"], "reflectance")
        return _Side(kind, "diffuse", albedo, False, notes)
    if kind in ("plastic", "roughplastic"):
        albedo, notes = _albedo(children["diffuse_reflectance"], "diffuse_reflectance")
        return _Side(kind, f"albedo: diffuse_reflectance of {kind}", albedo, True, notes)
    if kind == "principled":
        albedo, notes = _albedo(children["base_color"], "base_color * (1 - metallic)",
                                metallic=children.get("metallic"))
        return _Side(kind, "albedo: base_color * (1 - metallic) of principled", albedo, True,
                     notes)
    if kind in ("conductor", "roughconductor"):
        value = np.full(3, CONDUCTOR_ALBEDO)
        return _Side(kind, f"albedo: CONDUCTOR_ALBEDO = {CONDUCTOR_ALBEDO} for {kind}",
                     _Albedo(value=value, text=f"grey {CONDUCTOR_ALBEDO} (CONDUCTOR_ALBEDO)"),
                     True, [])
    if kind in _DIELECTRICS:
        return _Side(kind, f"removed: {kind} (radiosity cannot transmit)", None, True, [])
    value = np.full(3, UNKNOWN_BSDF_ALBEDO)
    return _Side(kind, f"albedo: UNKNOWN_BSDF_ALBEDO = {UNKNOWN_BSDF_ALBEDO} for unmapped {kind}",
                 _Albedo(value=value, text=f"grey {UNKNOWN_BSDF_ALBEDO} (UNKNOWN_BSDF_ALBEDO)"),
                 True, [])


@dataclasses.dataclass
class _Mapping:
    bsdf_type: str
    mapping: str
    twosided: bool
    front: _Side
    back: _Side | None

    @property
    def removed(self) -> bool:
        return self.front.albedo is None

    @property
    def lossy(self) -> bool:
        return self.front.lossy or (self.back is not None and self.back.lossy)


def _map_bsdf(bsdf, non_diffuse: str) -> _Mapping:
    if _plugin(bsdf, _BSDF_TYPES) == "twosided":
        children = _children(bsdf)
        front_bsdf = children["brdf_0"]
        back_bsdf = children.get("brdf_1", front_bsdf)
        front = _map_side(front_bsdf, non_diffuse)
        back = front if back_bsdf is front_bsdf else _map_side(back_bsdf, non_diffuse)
        mapping = front.mapping if back is front else f"front {front.mapping}; back {back.mapping}"
        if back.albedo is None and front.albedo is not None:
            back = _Side(back.bsdf_type, back.mapping, _Albedo(np.zeros(3), text="0"), True, [])
        return _Mapping(front.bsdf_type, mapping, True, front, back)
    front = _map_side(bsdf, non_diffuse)
    return _Mapping(front.bsdf_type, front.mapping, False, front, None)


# ==================================================================== geometry
def _cross_area(tris: np.ndarray) -> np.ndarray:
    """(n, 3) winding cross products (twice the area vector) of triangles (n, 3, 3)."""
    return np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])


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
    n = _cross_area(tris)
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
        k = np.sqrt(4.0 * np.pi / (0.5 * np.linalg.norm(_cross_area(tris), axis=1).sum()))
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


def _tessellate(kind: str, to_world: np.ndarray, flipped: bool, tolerance: float):
    """World-space triangles (n,3,3), uvs (n,3,2) and a description of an analytic shape."""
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
    polygon = 0.5 * np.linalg.norm(_cross_area(world(tris)), axis=1).sum()
    k = (target / polygon) ** (1.0 / exponent)
    local = tris + (k - 1.0) * radial
    out = world(local)
    # Front: Mitsuba transforms the local normal with the inverse transpose (so mirrors keep it
    # outward); re-wind the triangles whose world winding disagrees, then honour flip_normals.
    front_world = front @ np.linalg.inv(m)
    wrong = np.einsum("ij,ij->i", _cross_area(out), front_world) < 0.0
    if flipped:
        wrong = ~wrong
    out[wrong] = out[wrong][:, [0, 2, 1]]
    uvs[wrong] = uvs[wrong][:, [0, 2, 1]]
    deviation = deviation_of(k)
    text = (f"{kind}: {len(out)} triangles, chord error <= {100.0 * deviation:.3g}% of radius "
            f"(tolerance {100.0 * tolerance:.3g}%), area preserved")
    return out, uvs, text


def _mesh_geometry(shape):
    """Mesh buffers (world space) re-wound so that the winding normal is Mitsuba's front."""
    v = np.array(shape.vertex_positions_buffer().numpy(), dtype=np.float64).reshape(-1, 3)
    f = np.array(shape.faces_buffer().numpy(), dtype=np.int64).reshape(-1, 3)
    normals = (np.array(shape.vertex_normals_buffer().numpy(), dtype=np.float64).reshape(-1, 3)
               if shape.has_vertex_normals() else None)
    texcoords = (np.array(shape.vertex_texcoords_buffer().numpy(), dtype=np.float64).reshape(-1, 2)
                 if shape.has_vertex_texcoords() else None)
    if f.size and (f.max() >= len(v) or f.min() < 0):
        raise SceneError(f"shape {shape.id()!r}: face indices outside its {len(v)} vertices")
    winding = _cross_area(v[f])
    # Mitsuba's shading normal: interpolated vertex normals (else the winding), negated by
    # flip_normals (the buffers hold the unflipped normals).
    front = normals[f].sum(axis=1) if normals is not None else winding
    wrong = np.einsum("ij,ij->i", winding, front) < 0.0
    if shape.has_flipped_normals():
        wrong = ~wrong
    f[wrong] = f[wrong][:, [0, 2, 1]]
    return {"kind": "mesh", "vertices": v, "faces": f, "normals": normals, "texcoords": texcoords,
            "flip_normals": shape.has_flipped_normals()}


def _rebuild_mesh(name: str, geometry: dict, bsdf, emitter):
    """A mitsuba.Mesh with the geometry hradio kept (front = winding, so no flip_normals)."""
    import mitsuba as mi

    v, f = geometry["vertices"], geometry["faces"]
    normals, texcoords = geometry["normals"], geometry["texcoords"]
    props = mi.Properties()
    props["bsdf"] = bsdf
    if emitter is not None:
        props["emitter"] = emitter
    mesh = mi.Mesh(name, len(v), len(f), props, has_vertex_normals=normals is not None,
                   has_vertex_texcoords=texcoords is not None)
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(np.ascontiguousarray(v.ravel(), dtype=np.float32))
    params["faces"] = mi.UInt(np.ascontiguousarray(f.ravel(), dtype=np.uint32))
    if normals is not None:
        # The faces were re-wound to the flipped front, so the normals must say the same.
        sign = -1.0 if geometry["flip_normals"] else 1.0
        params["vertex_normals"] = mi.Float(
            np.ascontiguousarray((sign * normals).ravel(), dtype=np.float32))
    if texcoords is not None:
        params["vertex_texcoords"] = mi.Float(
            np.ascontiguousarray(texcoords.ravel(), dtype=np.float32))
    params.update()
    return mesh


# ==================================================================== the importer
class _Importer:
    """One import: loops over shapes only; every per-triangle step is a whole-array numpy or
    drjit operation on that shape."""

    def __init__(self, mi_scene, path, non_diffuse, ignore_emitters, tolerance):
        self.mi_scene = mi_scene
        self.path = path
        self.non_diffuse = non_diffuse
        self.ignore_emitters = ignore_emitters
        self.tolerance = tolerance
        self.warnings: list = []
        self.where = f" in {path}" if path else ""

    def warn(self, text: str) -> None:
        self.warnings.append(text)
        _warnings.warn(text, HradioWarning, stacklevel=4)

    # ------------------------------------------------------------ emitters
    def check_emitters(self) -> None:
        others = []
        for e in self.mi_scene.emitters():
            kind = _plugin(e, _EMITTER_TYPES)
            if kind != "area":
                others.append(f"{e.id() or '(unnamed)'} ({kind})")
        if not others:
            return
        listing = ", ".join(others)
        if not self.ignore_emitters:
            raise UnsupportedError(
                f"radiosity supports only area emitters on shapes; the scene{self.where} has "
                f"{len(others)} other emitter(s): {listing}. Replace them with area emitters, or "
                "pass ignore_unsupported_emitters=True to drop them."
            )
        self.warn(f"dropped {len(others)} unsupported emitter(s){self.where}: {listing} "
                  "(radiosity supports only area emitters)")

    # ------------------------------------------------------------ main
    def run(self) -> Scene:
        self.check_emitters()
        shapes = list(self.mi_scene.shapes())
        mappings: dict = {}
        records = []
        offending = []
        for index, shape in enumerate(shapes):
            name = shape.id() or f"shape_{index}"
            kind = _SHAPE_KINDS.get(shape.class_name())
            if kind is None:
                raise UnsupportedError(
                    f"shape {name!r}{self.where} is a {shape.class_name()}, which hradio cannot "
                    "turn into triangles; supported: obj, ply, serialized, mesh, rectangle, cube, "
                    "sphere, disk, cylinder"
                )
            bsdf = shape.bsdf()
            key = bsdf
            if key not in mappings:
                mapping = _map_bsdf(bsdf, self.non_diffuse)
                mappings[key] = (mapping, _mapped_bsdf(mapping))
            mapping, mapped = mappings[key]
            if mapping.lossy:
                offending.append(f"{name} ({_plugin(bsdf, _BSDF_TYPES)}"
                                 + (f" of {mapping.bsdf_type})" if mapping.twosided else ")"))
            records.append((index, name, kind, shape, mapping, mapped))
        if self.non_diffuse == "error" and offending:
            raise UnsupportedError(
                f"non_diffuse='error': {len(offending)} shape(s){self.where} have a BSDF that is "
                f"not diffuse: {', '.join(offending)}. Use diffuse (optionally in twosided) BSDFs, "
                "or pass non_diffuse='albedo' to map them to a diffuse albedo."
            )

        # Geometry per shape (before dropping degenerate triangles, which needs the scene scale).
        geometry = []
        for index, name, kind, shape, mapping, _ in records:
            if mapping.removed:
                geometry.append(None)
                continue
            if kind in _ANALYTIC_KINDS:
                to_world = np.array(_to_world(shape), dtype=np.float64)
                tris, uvs, text = _tessellate(kind, to_world, shape.has_flipped_normals(),
                                              self.tolerance)
                geometry.append(({"kind": kind, "to_world": to_world,
                                  "flip_normals": shape.has_flipped_normals()}, tris, uvs, text))
            else:
                g = _mesh_geometry(shape)
                tris = g["vertices"][g["faces"]]
                uvs = (g["texcoords"][g["faces"]] if g["texcoords"] is not None
                       else np.zeros(g["faces"].shape + (2,)))
                geometry.append((g, tris, uvs, None))
        finite = [t.reshape(-1, 3)[np.all(np.isfinite(t.reshape(-1, 3)), axis=1)]
                  for g in geometry if g is not None for t in [g[1]]]
        points = np.concatenate(finite) if finite else np.zeros((0, 3))
        scale = float(np.linalg.norm(points.max(0) - points.min(0))) if len(points) else 0.0
        min_area = DEGENERATE_AREA_FRACTION * scale * scale

        infos, vertices, uvs_all, shape_idx, refl, emis = [], [], [], [], [], []
        albedos, bsdfs, geometries, radiances = [], [], [], []
        start = 0
        any_emitter = False
        for (index, name, kind, shape, mapping, mapped), g in zip(records, geometry):
            emitter = shape.emitter()
            is_area = emitter is not None and _plugin(emitter, _EMITTER_TYPES) == "area"
            info = ShapeInfo(index=index, name=name, kind=kind, bsdf_type=mapping.bsdf_type,
                             mapping=mapping.mapping, twosided=mapping.twosided, emitter=is_area,
                             removed=mapping.removed, triangle_range=(start, start))
            infos.append(info)
            front, back = mapping.front, mapping.back
            if mapping.removed:
                text = f"shape {name!r}: {mapping.mapping}"
                if is_area:
                    text += "; its area emitter is dropped with it"
                self.warn(text)
                for per_shape in (albedos, bsdfs, geometries, radiances):
                    per_shape.append(None)
                continue
            if mapping.lossy:
                used = front.albedo.text
                if back is not None and back is not front:
                    used = f"front {front.albedo.text}, back {back.albedo.text}"
                self.warn(f"shape {name!r}: BSDF {mapping.bsdf_type} mapped to a diffuse albedo "
                          f"({mapping.mapping}); albedo used: {used}")
            for side in (front, back) if back is not None and back is not front else (front,):
                for note in side.notes:
                    self.warn(f"shape {name!r}: {note}")
            geom, tris, uvs, tess = g
            info.tessellation = tess
            # Drop degenerate (tiny or non-finite) triangles.
            area = 0.5 * np.linalg.norm(_cross_area(tris), axis=1)
            good = np.all(np.isfinite(tris.reshape(len(tris), -1)), axis=1) & np.isfinite(area)
            good &= area > min_area  # strict: a zero-size scene keeps nothing
            if not np.any(good):
                why = (f"all {len(tris)} triangles are degenerate (area < "
                       f"{DEGENERATE_AREA_FRACTION:g} * scale^2 or non-finite coordinates)")
                if is_area:
                    # Its light would vanish silently: refuse.
                    raise SceneError(f"shape {name!r} ({kind}){self.where} carries an area emitter "
                                     f"but {why}; fix or remove the shape")
                # Real exports contain collapsed parts (the staircase has 20 shapes of zero-area
                # triangles): they reflect nothing and emit nothing, so drop them with a warning.
                info.removed = True
                info.mapping = f"removed: {why}"
                self.warn(f"shape {name!r} ({kind}): {why}; the shape is removed")
                for per_shape in (albedos, bsdfs, geometries, radiances):
                    per_shape.append(None)
                continue
            if not np.all(good):
                self.warn(f"shape {name!r}: dropped {int((~good).sum())} degenerate triangle(s) "
                          f"of {len(tris)} (area < {DEGENERATE_AREA_FRACTION:g} * scale^2 or "
                          "non-finite coordinates)")
                tris, uvs = tris[good], uvs[good]
                if geom["kind"] == "mesh":
                    geom = dict(geom, faces=geom["faces"][good])
            n = len(tris)
            normals = _cross_area(tris)
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            rho = np.zeros((n, 2, 3))
            rho[:, FRONT] = self.average(front.albedo, tris, uvs, normals)
            back_albedo = None
            if back is not None:
                back_albedo = back.albedo
                rho[:, BACK] = (rho[:, FRONT] if back is front
                                else self.average(back.albedo, tris, uvs, normals))
            e = np.zeros((n, 2, 3))
            radiance = None
            if is_area:
                any_emitter = True
                radiance = _children(emitter)["radiance"]
                # Emitted radiosity of a Lambertian emitter: E = pi * L_e, front side only.
                radiance_albedo = (_Albedo(value=_constant(radiance))
                                   if not radiance.is_spatially_varying()
                                   else _Albedo(value=None, texture=radiance))
                e[:, FRONT] = np.pi * self.average(radiance_albedo, tris, uvs, normals)
            info.triangle_range = (start, start + n)
            start += n
            vertices.append(tris)
            uvs_all.append(uvs)
            shape_idx.append(np.full(n, index, dtype=np.int32))
            refl.append(rho)
            emis.append(e)
            albedos.append((front.albedo, back_albedo if back is not front else front.albedo)
                           if back is not None else (front.albedo, None))
            bsdfs.append(mapped)
            geometries.append(geom)
            radiances.append(radiance)
        if not any_emitter:
            raise SceneError(
                f"nothing emits{self.where}: radiosity would be zero everywhere; add an area "
                "emitter to a shape (<emitter type=\"area\"> with a radiance) that is not removed"
            )
        return Scene(
            vertices=np.concatenate(vertices), uvs=np.concatenate(uvs_all),
            shape_index=np.concatenate(shape_idx), reflectance=np.concatenate(refl),
            emission=np.concatenate(emis), shapes=infos, sensors=list(self.mi_scene.sensors()),
            source=self.path, warnings=self.warnings, _bsdfs=bsdfs, _albedos=albedos,
            _geometry=geometries, _radiance=radiances,
        )

    @staticmethod
    def average(albedo: _Albedo, tris, uvs, normals) -> np.ndarray:
        """(n, 3) area average over each triangle: constant, or the 16-point stratified rule
        (centroids of the 4 x 4 congruent sub-triangles) evaluated in one call per shape."""
        n = len(tris)
        if albedo.texture is None:
            return np.broadcast_to(albedo.value, (n, 3)).copy()
        bary = _SUBTRIANGLE_CENTROIDS
        s = len(bary)
        b = np.tile(bary, (n, 1))
        rep = np.repeat(np.arange(n), s)
        uv, p = _interpolate(uvs[rep], tris[rep], b)
        values = albedo.eval(uv, p, normals[rep])
        return values.reshape(n, s, 3).mean(axis=1)


def _subtriangle_centroids(k: int) -> np.ndarray:
    """(k^2, 2) barycentric (b1, b2) centroids of the k^2 congruent sub-triangles of a triangle."""
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    i, j = i.ravel(), j.ravel()
    up = i + j <= k - 1
    down = i + j <= k - 2
    return np.concatenate([np.stack([i[up] + 1 / 3, j[up] + 1 / 3], 1),
                           np.stack([i[down] + 2 / 3, j[down] + 2 / 3], 1)]) / k


_SUBTRIANGLE_CENTROIDS = _subtriangle_centroids(TEXTURE_SUBDIVISION)


def _to_world(shape) -> list:
    """4x4 world_from_local matrix of an analytic shape (includes centre/radius/p0-p1)."""
    import mitsuba as mi

    m = mi.traverse(shape)["to_world"].matrix
    return np.array(m, dtype=np.float64).reshape(4, 4).tolist()
