"""Saving and restoring Mitsuba sensors, so a solution saved to disk renders from the same
cameras later without the original scene file.

A sensor is described by a plain dict: its plugin type (``perspective``, ``orthographic`` or
``thinlens``), ``to_world`` (4 x 4), field of view (degrees, along x), clip planes, and its film
(size, crop) and pixel filter (type, and radius where the filter has one), which
:func:`sensor_from_description` turns back into a Mitsuba sensor with ``mi.load_dict``.
"""

from __future__ import annotations

import numpy as np

_FILTERS = {
    "GaussianFilter": "gaussian",
    "BoxFilter": "box",
    "TentFilter": "tent",
    "LanczosSincFilter": "lanczos",
    "MitchellFilter": "mitchell",
    "CatmullRomFilter": "catmullrom",
}
_SENSORS = {"PerspectiveCamera": "perspective", "OrthographicCamera": "orthographic", "ThinLensCamera": "thinlens"}


def describe_sensor(sensor) -> dict:
    """A JSON-serialisable description of a Mitsuba sensor (see the module docstring)."""
    import mitsuba as mi

    params = mi.traverse(sensor)
    cls = type(sensor).__name__
    name = sensor.class_name() if hasattr(sensor, "class_name") else cls
    kind = _SENSORS.get(name)
    if kind is None:
        # ProjectiveCamera: the Python binding type; tell perspective from orthographic by params.
        kind = "perspective" if "x_fov" in params else "orthographic"
        if "aperture_radius" in params:
            kind = "thinlens"
    desc = {"type": kind}
    to_world = params["to_world"]
    desc["to_world"] = np.array(to_world.matrix, dtype=np.float64).reshape(4, 4).tolist()
    for key in ("x_fov", "near_clip", "far_clip", "aperture_radius", "focus_distance",
                "principal_point_offset_x", "principal_point_offset_y"):
        if key in params:
            desc[key] = float(np.array(params[key]).ravel()[0])
    film = sensor.film()
    desc["film"] = {
        "size": [int(v) for v in film.size()],
        "crop_size": [int(v) for v in film.crop_size()],
        "crop_offset": [int(v) for v in film.crop_offset()],
    }
    rf = film.rfilter()
    rname = rf.class_name() if hasattr(rf, "class_name") else type(rf).__name__
    desc["film"]["rfilter"] = {"type": _FILTERS.get(rname, "gaussian"), "radius": float(rf.radius())}
    return desc


def sensor_from_description(desc: dict, *, sampler: dict | None = None):
    """A Mitsuba sensor from :func:`describe_sensor`'s dict (with ``sampler``, a Mitsuba sampler
    dict, instead of the default independent sampler)."""
    import mitsuba as mi

    from .backend import ensure_variant

    ensure_variant()  # a solution loaded from disk may be the first thing to touch Mitsuba
    film = desc["film"]
    rfilter = {"type": film["rfilter"]["type"]}
    if rfilter["type"] == "tent":
        rfilter["radius"] = film["rfilter"]["radius"]
    d = {
        "type": desc["type"],
        "to_world": mi.ScalarTransform4f(np.array(desc["to_world"])),
        "film": {
            "type": "hdrfilm",
            "width": film["size"][0],
            "height": film["size"][1],
            "crop_width": film["crop_size"][0],
            "crop_height": film["crop_size"][1],
            "crop_offset_x": film["crop_offset"][0],
            "crop_offset_y": film["crop_offset"][1],
            "pixel_format": "rgb",
            "rfilter": rfilter,
        },
    }
    if "x_fov" in desc:
        d["fov"] = desc["x_fov"]
        d["fov_axis"] = "x"
    for key in ("near_clip", "far_clip", "aperture_radius", "focus_distance"):
        if key in desc:
            d[key] = desc[key]
    if "principal_point_offset_x" in desc:
        d["principal_point_offset_x"] = desc["principal_point_offset_x"]
        d["principal_point_offset_y"] = desc["principal_point_offset_y"]
    if sampler is not None:
        d["sampler"] = sampler
    return mi.load_dict(d)


def with_resolution(sensor, width: int, height: int):
    """A copy of ``sensor`` whose film has ``width`` x ``height`` pixels (same camera)."""
    desc = describe_sensor(sensor)
    desc["film"]["size"] = [int(width), int(height)]
    desc["film"]["crop_size"] = [int(width), int(height)]
    desc["film"]["crop_offset"] = [0, 0]
    return sensor_from_description(desc)
