"""Mitsuba objects by name: the plugin name of a Mitsuba object and its named child objects.

Mitsuba reports a plugin instance by its C++ class name (``SmoothDiffuse``, ``OBJMesh``, ...); the
tables here translate those into the plugin names of the scene format (``diffuse``, ``obj``, ...)
listed in the Mitsuba 3 plugin reference
(https://mitsuba.readthedocs.io/en/stable/src/generated/plugins_shapes.html and the
``plugins_bsdfs`` and ``plugins_emitters`` pages beside it). Nothing here has units.
"""

from __future__ import annotations

#: Shape plugins hradio can turn into triangles, by C++ class name.
SHAPE_KINDS = {
    "OBJMesh": "obj", "PLYMesh": "ply", "SerializedMesh": "serialized", "Mesh": "mesh",
    "Rectangle": "rectangle", "Cube": "cube", "Sphere": "sphere", "Disk": "disk",
    "Cylinder": "cylinder",
}
#: BSDF plugins by C++ class name (a class missing here is named by its lower-cased class name).
BSDF_TYPES = {
    "SmoothDiffuse": "diffuse", "TwoSidedBRDF": "twosided", "SmoothPlastic": "plastic",
    "RoughPlastic": "roughplastic", "Principled": "principled", "PrincipledThin": "principledthin",
    "SmoothConductor": "conductor", "RoughConductor": "roughconductor",
    "SmoothDielectric": "dielectric", "ThinDielectric": "thindielectric",
    "RoughDielectric": "roughdielectric", "MaskBSDF": "mask", "BumpMap": "bumpmap",
    "NormalMap": "normalmap", "BlendBSDF": "blendbsdf", "PolarizedPlastic": "pplastic",
    "Hair": "hair", "MeasuredBSDF": "measured", "Null": "null",
}
#: Emitter plugins by C++ class name (radiosity supports only ``area``).
EMITTER_TYPES = {
    "AreaLight": "area", "PointLight": "point", "SpotLight": "spot",
    "DirectionalEmitter": "directional", "EnvironmentMapEmitter": "envmap",
    "ConstantBackgroundEmitter": "constant", "SunskyEmitter": "sunsky", "Projector": "projector",
    "DirectionalArea": "directionalarea",
}


def child_objects(obj) -> dict:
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


def plugin_name(obj, table) -> str:
    """The plugin name of ``obj`` by ``table`` (one of the tables above)."""
    name = obj.class_name()
    return table.get(name, name.lower())

