"""scenes/generate.py --door-gap: two closed rooms joined only by a 5 cm slit, the light in room A,
the sensor in room B, and no straight line from the light through the slit. Checked with
Mitsuba's ray tracer on the written file, not with the generator's internals."""

from __future__ import annotations

import numpy as np
import pytest

import hradio
from hradio.scene import FRONT
from validation.scenes import load_script

generate = load_script("generate.py")


@pytest.fixture(scope="module")
def door_gap(tmp_path_factory):
    info = generate.generate_door_gap(path=tmp_path_factory.mktemp("door-gap"))
    import mitsuba as mi

    hradio.ensure_variant()
    return info, hradio.load_scene(info.xml), mi.load_file(str(info.xml))


def _rays(mi, origins, directions):
    return mi.Ray3f(mi.Point3f(*(origins[:, k].astype(np.float32) for k in range(3))),
                    mi.Vector3f(*(directions[:, k].astype(np.float32) for k in range(3))))


def _inside(points, box, margin=0.0):
    lo, hi = (np.asarray(c) for c in box)
    return np.all((points >= lo + margin) & (points <= hi - margin), axis=1)


def test_same_files_on_every_run(tmp_path):
    a = generate.generate_door_gap(path=tmp_path / "a")
    b = generate.generate_door_gap(path=tmp_path / "b")
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert len(files) == len(a.shape_triangles)  # the XML and one PLY per mesh shape
    for f in files:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    # a few thousand triangles: small enough for a quick validation case
    assert a.n_triangles == b.n_triangles and 2000 <= a.n_triangles <= 5000


def test_one_light_in_room_a_and_the_sensor_in_room_b(door_gap):
    info, scene, mi_scene = door_gap
    emitting = scene.emission[:, FRONT].max(axis=1) > 0
    assert emitting.sum() == 2 and len(mi_scene.emitters()) == 1  # one rectangle
    assert np.all(_inside(scene.vertices[emitting].reshape(-1, 3), info.room_a))
    np.testing.assert_allclose(scene.normals[emitting], [[0, -1, 0]] * 2, atol=1e-6)  # faces down
    origin = np.array(mi_scene.sensors()[0].world_transform().translation()).reshape(1, 3)
    assert _inside(origin, info.room_b, margin=0.1)[0]
    # every reflectance < 1 and one-sided: nothing is twosided
    assert scene.reflectance.max() < 1 and not any(s.twosided for s in scene.shapes)


@pytest.mark.parametrize("room", ["room_a", "room_b"])
def test_rooms_are_closed_except_the_slit(door_gap, room):
    """From points inside either room, rays in all directions all hit a front face (closed,
    facing inward), and a hit beyond the shared wall is reached only through the slit."""
    info, _, mi_scene = door_gap
    import mitsuba as mi

    rng = np.random.default_rng(3)
    lo, hi = (np.asarray(c) for c in getattr(info, room))
    n = 40000
    origins = lo + 0.05 + rng.random((n, 3)) * (hi - lo - 0.1)
    for x0, x1, z0, z1, height in generate._DOOR_GAP_BOXES.values():  # not inside a box
        origins = origins[~_inside(origins, ((x0 - 0.05, 0, z0 - 0.05), (x1 + 0.05, height + 0.05, z1 + 0.05)))]
    d = rng.normal(size=origins.shape)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    si = mi_scene.ray_intersect(_rays(mi, origins, d))
    assert np.array(si.is_valid()).all(), "a ray escaped"
    assert np.all((np.array(si.n) * d.T).sum(axis=0) < 0), "a ray hit a back face"
    hit = np.array(si.p).T
    gap = info.gap
    wall = (gap["x0"], gap["x1"])
    beyond = hit[:, 0] > wall[1] - 1e-4 if room == "room_a" else hit[:, 0] < wall[0] + 1e-4
    plane = wall[0] if room == "room_a" else wall[1]
    t = (plane - origins[beyond, 0]) / d[beyond, 0]
    crossing = origins[beyond] + t[:, None] * d[beyond]
    assert beyond.sum() > 0  # some rays do pass the slit
    assert np.all((crossing[:, 2] >= gap["z0"] - 1e-4) & (crossing[:, 2] <= gap["z1"] + 1e-4)
                  & (crossing[:, 1] <= gap["top"] + 1e-4))


def test_no_line_from_the_light_passes_the_slit(door_gap):
    """Room B gets no direct light: rays from random points of the light towards random points
    of the slit's room-A opening all end on the slit's jambs (or its floor and top), never in
    room B."""
    info, _, mi_scene = door_gap
    import mitsuba as mi

    rng = np.random.default_rng(5)
    n = 50000
    (cx, cz), (hx, hz) = generate.DOOR_GAP_LIGHT["centre"], generate.DOOR_GAP_LIGHT["half"]
    light = np.stack([cx + hx * rng.uniform(-1, 1, n),
                      np.full(n, generate.DOOR_GAP_HEIGHT - generate.LIGHT_DROP - 1e-4),
                      cz + hz * rng.uniform(-1, 1, n)], axis=1)
    gap = info.gap
    target = np.stack([np.full(n, gap["x0"]), gap["top"] * rng.random(n),
                       gap["z0"] + (gap["z1"] - gap["z0"]) * rng.random(n)], axis=1)
    d = target - light
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    si = mi_scene.ray_intersect(_rays(mi, light, d))
    hit = np.array(si.p).T
    assert np.array(si.is_valid()).all()
    assert np.all(hit[:, 0] < gap["x1"] - 1e-4), "light reaches room B directly"
    assert np.all(hit[:, 0] > gap["x0"] - 1e-3)  # it goes into the slit and stops on a jamb
