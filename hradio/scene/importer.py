"""The import: a Mitsuba 3 scene (XML file, ``mi.load_dict`` dict or ``mitsuba.Scene``) -> :class:`Scene`.

:func:`load_scene` loads the scene with Mitsuba (``optimize=False``, so every shape keeps its
identity) and :class:`_Importer` turns it into triangles, in this order: refuse (or drop) emitters
other than ``area``; map every shape's BSDF to a diffuse albedo (:mod:`.materials`); build each
shape's world-space triangles and uvs (mesh buffers re-wound by :mod:`.meshes`, analytic shapes
tessellated by :mod:`.tessellation`); drop triangles whose area is below DEGENERATE_AREA_FRACTION
of the squared scene scale; and average reflectance and emitted radiosity E = pi * L_e [W/m^2]
over every triangle (:func:`.textures.area_average`). Lengths stay in the scene's units.

Every lossy step is reported once per shape as a :class:`~hradio.errors.HradioWarning` and kept
in :attr:`Scene.warnings`; what cannot be imported faithfully raises
:class:`~hradio.errors.SceneError` or :class:`~hradio.errors.UnsupportedError`.
"""

from __future__ import annotations

import os
import pathlib
import warnings as _warnings

import numpy as np

from ..errors import HradioWarning, SceneError, UnsupportedError
from .materials import NON_DIFFUSE_POLICIES, Albedo, map_bsdf, mapped_bsdf
from .meshes import mesh_geometry
from .model import BACK, FRONT, Scene, ShapeInfo
from .plugins import BSDF_TYPES, EMITTER_TYPES, SHAPE_KINDS, child_objects, plugin_name
from .tessellation import ANALYTIC_KINDS, cross_area, tessellate
from .textures import area_average, constant_value

#: A triangle whose area is below this fraction of scale^2 (scale = scene bounding box diagonal)
#: is degenerate and dropped.
DEGENERATE_AREA_FRACTION = 1e-12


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
    from .. import backend

    backend.ensure_variant()
    mi_scene, path = _load_mitsuba(source)
    return _Importer(mi_scene, path, non_diffuse, ignore_unsupported_emitters, tolerance).run()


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


def _to_world(shape) -> list:
    """4x4 world_from_local matrix of an analytic shape (includes centre/radius/p0-p1)."""
    import mitsuba as mi

    m = mi.traverse(shape)["to_world"].matrix
    return np.array(m, dtype=np.float64).reshape(4, 4).tolist()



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
            kind = plugin_name(e, EMITTER_TYPES)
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
            kind = SHAPE_KINDS.get(shape.class_name())
            if kind is None:
                raise UnsupportedError(
                    f"shape {name!r}{self.where} is a {shape.class_name()}, which hradio cannot "
                    "turn into triangles; supported: obj, ply, serialized, mesh, rectangle, cube, "
                    "sphere, disk, cylinder"
                )
            bsdf = shape.bsdf()
            key = bsdf
            if key not in mappings:
                mapping = map_bsdf(bsdf, self.non_diffuse)
                mappings[key] = (mapping, mapped_bsdf(mapping))
            mapping, mapped = mappings[key]
            if mapping.lossy:
                offending.append(f"{name} ({plugin_name(bsdf, BSDF_TYPES)}"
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
            if kind in ANALYTIC_KINDS:
                to_world = np.array(_to_world(shape), dtype=np.float64)
                tris, uvs, text = tessellate(kind, to_world, shape.has_flipped_normals(),
                                              self.tolerance)
                geometry.append(({"kind": kind, "to_world": to_world,
                                  "flip_normals": shape.has_flipped_normals()}, tris, uvs, text))
            else:
                g = mesh_geometry(shape)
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
            is_area = emitter is not None and plugin_name(emitter, EMITTER_TYPES) == "area"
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
            area = 0.5 * np.linalg.norm(cross_area(tris), axis=1)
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
            normals = cross_area(tris)
            normals /= np.linalg.norm(normals, axis=1, keepdims=True)
            rho = np.zeros((n, 2, 3))
            rho[:, FRONT] = area_average(front.albedo, tris, uvs, normals)
            back_albedo = None
            if back is not None:
                back_albedo = back.albedo
                rho[:, BACK] = (rho[:, FRONT] if back is front
                                else area_average(back.albedo, tris, uvs, normals))
            e = np.zeros((n, 2, 3))
            radiance = None
            if is_area:
                any_emitter = True
                radiance = child_objects(emitter)["radiance"]
                # Emitted radiosity of a Lambertian emitter: E = pi * L_e, front side only.
                radiance_albedo = (Albedo(value=constant_value(radiance))
                                   if not radiance.is_spatially_varying()
                                   else Albedo(value=None, texture=radiance))
                e[:, FRONT] = np.pi * area_average(radiance_albedo, tris, uvs, normals)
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
