"""scenes/generate.py: furnished closed rooms of a chosen triangle count (the scaling study's
scenes). Checked through hradio's importer and Mitsuba's own ray tracer, not the generator's
internals."""

from __future__ import annotations

import importlib.util
import pathlib
import sys
import warnings

import numpy as np
import pytest

import hradio
from hradio.scene import BACK, FRONT

_PATH = pathlib.Path(__file__).resolve().parents[1] / "scenes" / "generate.py"
_spec = importlib.util.spec_from_file_location("hradio_scenes_generate", _PATH)
generate = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = generate  # dataclasses look their module up there
_spec.loader.exec_module(generate)

#: The brief's contract: the triangle count is within 5% of the target.
COUNT_TOLERANCE = 0.05
TARGETS = (1000, 20000)
ROOM_FACES = ("floor", "ceiling", "wall_x0", "wall_x1", "wall_z0", "wall_z1")


@pytest.fixture(scope="module", params=TARGETS, ids=lambda n: f"{n}tri")
def room(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"room{request.param}")
    info = generate.generate_room(request.param, seed=0, path=out)
    with warnings.catch_warnings():
        warnings.simplefilter("error", hradio.HradioWarning)  # a clean scene: nothing mapped or dropped
        scene = hradio.load_scene(info.xml)
    return request.param, info, scene


def _shape_rows(scene, name):
    (info,) = [s for s in scene.shapes if s.name == name]
    return slice(*info.triangle_range)


def test_triangle_count_near_target(room):
    target, info, scene = room
    # what hradio imports (after dropping nothing) is what the generator says it wrote ...
    assert scene.n_triangles == info.n_triangles
    # ... and is within 5% of the request
    assert abs(scene.n_triangles - target) <= COUNT_TOLERANCE * target
    # the XML states the count and the seed in its opening comment
    head = info.xml.read_text()[:400]
    assert f"{info.n_triangles} triangles" in head and "seed 0" in head


def test_lights_face_down_and_emit_pi_radiance(room):
    _, info, scene = room
    emitting = scene.emission[:, FRONT].max(axis=1) > 0
    assert emitting.sum() == 2 * info.n_lights  # each light a rectangle: two triangles
    # every light's front faces down: unit normal (0, -1, 0)
    np.testing.assert_allclose(scene.normals[emitting], np.tile([0.0, -1.0, 0.0], (emitting.sum(), 1)), atol=1e-6)
    # an area emitter emits from its front only, E = pi * L_e (Mitsuba's Lambertian emitter)
    assert np.all(scene.emission[:, BACK] == 0)
    np.testing.assert_allclose(scene.emission[emitting, FRONT],
                               np.pi * np.tile(generate.LIGHT_RADIANCE, (emitting.sum(), 1)), rtol=1e-6)
    # lights hang inside the room, below the ceiling
    W, H, D = info.size
    y = scene.vertices[emitting][..., 1]
    np.testing.assert_allclose(y, H - generate.LIGHT_DROP, rtol=1e-6)


def test_room_is_closed_box_facing_inward(room):
    _, info, scene = room
    W, H, D = info.size
    expected_area = {"floor": W * D, "ceiling": W * D, "wall_x0": D * H, "wall_x1": D * H,
                     "wall_z0": W * H, "wall_z1": W * H}
    inward = {"floor": (0, 1, 0), "ceiling": (0, -1, 0), "wall_x0": (1, 0, 0), "wall_x1": (-1, 0, 0),
              "wall_z0": (0, 0, 1), "wall_z1": (0, 0, -1)}
    for name in ROOM_FACES:
        rows = _shape_rows(scene, name)
        # a face's triangles tile exactly its W x D, D x H or W x H rectangle
        assert scene.areas[rows].sum() == pytest.approx(expected_area[name], rel=1e-6)
        np.testing.assert_allclose(scene.normals[rows], np.tile(inward[name], (rows.stop - rows.start, 1)),
                                   atol=1e-6)
    lo, hi = scene.bbox
    np.testing.assert_allclose(lo, [0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(hi, [W, H, D], rtol=1e-7)
    # reflectances are varied and every channel < 1 (a closed room with rho = 1 never absorbs)
    rho = scene.reflectance[:, FRONT]
    assert rho.max() < 1 and len(np.unique(rho.round(6), axis=0)) >= 8


def test_furniture_inside_room(room):
    _, info, scene = room
    W, H, D = info.size
    names = [s.name for s in scene.shapes if s.name.startswith("furniture_")]
    assert names
    for name in names:
        v = scene.vertices[_shape_rows(scene, name)].reshape(-1, 3)
        m = generate.WALL_MARGIN
        assert v[:, 0].min() >= m - 1e-6 and v[:, 0].max() <= W - m + 1e-6
        assert v[:, 2].min() >= generate.FRONT_CLEARANCE - 1e-6 and v[:, 2].max() <= D - m + 1e-6
        assert v[:, 1].min() >= -1e-6 and v[:, 1].max() <= generate.MAX_OBJECT_HEIGHT + 1e-6


def test_every_ray_from_the_camera_hits_a_front_face(room):
    """Closure and sidedness at once: from the camera (inside the room, outside every object),
    rays in all directions must all hit something (the room is closed) and hit it on its front
    (room faces inward, furniture and lights outward / down)."""
    import drjit as dr
    import mitsuba as mi

    _, info, _ = room
    mi_scene = mi.load_file(str(info.xml))
    origin = mi_scene.sensors()[0].world_transform().translation()
    n = 20000
    rng = np.random.default_rng(1)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ray = mi.Ray3f(dr.zeros(mi.Point3f, n) + origin, mi.Vector3f(*(mi.Float(d[:, k].astype(np.float32)) for k in range(3))))
    si = mi_scene.ray_intersect(ray)
    valid = si.is_valid().numpy()
    assert valid.all(), f"{(~valid).sum()} of {n} rays escaped the room"
    cos = dr.dot(si.n, ray.d).numpy()
    assert np.all(cos < 0), f"{(cos >= 0).sum()} rays hit a back face"


def test_same_seed_identical_files_other_seed_differs(tmp_path):
    a = generate.generate_room(1000, seed=3, path=tmp_path / "a")
    b = generate.generate_room(1000, seed=3, path=tmp_path / "b")
    c = generate.generate_room(1000, seed=4, path=tmp_path / "c")
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert pathlib.Path("room.xml") in files and len(files) > 6
    for f in files:
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    assert a.n_triangles == b.n_triangles
    # another seed places other furniture (not only another comment line)
    def furniture(d):
        return b"".join(p.read_bytes() for p in sorted((d / "meshes").glob("furniture_*.ply")))

    assert furniture(tmp_path / "a") != furniture(tmp_path / "c")


def test_rejects_too_few_triangles(tmp_path):
    with pytest.raises(ValueError, match="at least"):
        generate.generate_room(10, path=tmp_path)


def test_dense_solve_lights_the_floor(tmp_path):
    info = generate.generate_room(1000, seed=0, path=tmp_path)
    scene = hradio.load_scene(info.xml)
    solution = hradio.solve(scene, method="dense", max_edge=None)
    assert solution.success
    floor = _shape_rows(scene, "floor")
    on_floor = (solution.elements.triangle >= floor.start) & (solution.elements.triangle < floor.stop)
    B = solution.radiosity[on_floor]
    # the floor sees the lights: positive radiosity in every channel (area-weighted mean) ...
    mean = (B * solution.elements.areas[on_floor, None]).sum(axis=0) / solution.elements.areas[on_floor].sum()
    assert np.all(mean > 0)
    # ... and bounded by the Neumann series of B = E + rho F B with row sums of F <= 1:
    # max B <= max E / (1 - max rho), so a non-emitter has B <= rho * max E / (1 - max rho)
    E_max = scene.emission.max()
    rho_max = scene.reflectance.max()
    rho_floor = np.array(generate._ROOM_REFLECTANCE["floor"])
    assert np.all(B <= rho_floor * E_max / (1 - rho_max))
