"""Mesh buffers in and out of Mitsuba, with the triangles wound so that the winding is the front.

A triangle's front is the side Mitsuba's shading normal points to: the interpolated vertex normals
where the mesh has them, else the winding normal (v1 - v0) x (v2 - v0), negated by
``flip_normals``. :func:`mesh_geometry` reads a mesh's buffers (world space, scene units) and
re-winds every triangle whose winding disagrees, so that downstream the winding normal alone is the
front; :func:`rebuild_mesh` makes a ``mitsuba.Mesh`` of such buffers again (for the exported
reference scene), with normals that agree with the re-winding. Source: the Mitsuba 3 mesh
(``src/render/mesh.cpp``) and shape plugin reference
(https://mitsuba.readthedocs.io/en/stable/src/generated/plugins_shapes.html).
"""

from __future__ import annotations

import numpy as np

from ..errors import SceneError
from .tessellation import cross_area


def mesh_geometry(shape):
    """Mesh buffers (world space) re-wound so that the winding normal is Mitsuba's front."""
    v = np.array(shape.vertex_positions_buffer().numpy(), dtype=np.float64).reshape(-1, 3)
    f = np.array(shape.faces_buffer().numpy(), dtype=np.int64).reshape(-1, 3)
    normals = (np.array(shape.vertex_normals_buffer().numpy(), dtype=np.float64).reshape(-1, 3)
               if shape.has_vertex_normals() else None)
    texcoords = (np.array(shape.vertex_texcoords_buffer().numpy(), dtype=np.float64).reshape(-1, 2)
                 if shape.has_vertex_texcoords() else None)
    if f.size and (f.max() >= len(v) or f.min() < 0):
        raise SceneError(f"shape {shape.id()!r}: face indices outside its {len(v)} vertices")
    winding = cross_area(v[f])
    # Mitsuba's shading normal: interpolated vertex normals (else the winding), negated by
    # flip_normals (the buffers hold the unflipped normals).
    front = normals[f].sum(axis=1) if normals is not None else winding
    wrong = np.einsum("ij,ij->i", winding, front) < 0.0
    if shape.has_flipped_normals():
        wrong = ~wrong
    f[wrong] = f[wrong][:, [0, 2, 1]]
    return {"kind": "mesh", "vertices": v, "faces": f, "normals": normals, "texcoords": texcoords,
            "flip_normals": shape.has_flipped_normals()}


def rebuild_mesh(name: str, geometry: dict, bsdf, emitter):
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

