"""Generated scenes: furnished closed rooms of a chosen triangle count, for scaling studies
(clustering, solvers), and two rooms joined by a door gap, for indirect light (validation).

``generate_room(n_triangles, seed=..., path=DIR)`` writes ``DIR/room.xml`` (Mitsuba 3 scene XML)
and ``DIR/meshes/*.ply`` (binary little-endian PLY written with numpy). The scene is the same kind
at every size:

- a closed box room [0, W] x [0, H] x [0, D] (metres, y up): floor, ceiling and four walls, each a
  separate, regularly tessellated PLY shape with a one-sided ``diffuse`` BSDF facing inward;
- furniture standing on the floor, one object per cell of a grid over the floor (so objects
  never intersect each other, the walls or the ceiling): boxes (rotated about y, bottom face
  omitted since it lies on the floor), UV spheres resting on the floor and vertical cylinders
  (top cap, no bottom), all one-sided, facing outward, sharing a palette of diffuse reflectances
  (every channel in [0.08, 0.85], so < 1);
- ``LIGHT_GRID`` rectangular area lights just below the ceiling, facing down (-y);
- a perspective sensor at the front wall looking down into the furniture.

The number of objects grows as sqrt(N) and so does their tessellation, so the triangle count is
close to N: objects are tessellated in order with a running budget (each takes its share of what
is left, so rounding errors do not accumulate), and the room's six faces absorb the remainder
(a fixed share of N, tessellated into grids proportional to their areas). Everything is drawn
from ``numpy.random.default_rng(seed)``: the same seed gives byte-identical files.

There is no closed-form radiosity for these rooms; they exist to measure cost against size.

``generate_door_gap(path=DIR)`` writes ``DIR/door-gap.xml`` and its PLY meshes: two closed box
rooms side by side, A at x in [0, 3] and B at x in [3.1, 6.1] (z in [0, 4], y in [0, 2.5] m),
sharing one 10 cm thick wall pierced by a 5 cm wide slit from the floor to 20 cm below the
ceiling (``GAP``): a door left ajar by 5 cm, without the door. The only light is a ceiling
rectangle in room A, placed so that no straight line from it passes through the slit (every such
line is steeper in z than the slit's 0.05 / 0.1 aspect allows, so it ends on a jamb): room B is
lit only by light that has already bounced off room A's surfaces or the slit's jambs, and the
perspective sensor in B, looking at the wall with the slit and the room's interior, sees light
after two or more bounces. Every surface is a one-sided ``diffuse`` BSDF facing into the rooms
(and the slit), the faces tessellated in cells of about ``DOOR_GAP_CELL``, a box stands in each
room; about 3,000 triangles. No randomness: the files are identical on every run. It is the
scene of issue 16 (hierarchical refinement relative to the scene's total power leaves a room that
receives 1 % of it under-refined, hence too dark).

Run: ``python scenes/generate.py --triangles 100000 -o /tmp/room100k [--seed 0]`` or
``python scenes/generate.py --door-gap -o /tmp/door-gap``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import time

import numpy as np

#: Room size W x H x D in metres (x, y up, z).
ROOM_SIZE = (8.0, 3.0, 6.0)
#: Area lights: a grid of (along x, along z) rectangles just below the ceiling.
LIGHT_GRID = (3, 2)
#: Half extents (x, z) of one light [m] and its radiance L_e [W/(m^2 sr)] per RGB channel.
LIGHT_HALF_SIZE = (0.35, 0.35)
LIGHT_RADIANCE = (12.0, 11.0, 9.5)
#: Lights hang this far below the ceiling [m], so the two surfaces never coincide.
LIGHT_DROP = 0.005
#: Share of the triangle budget given to the room's six faces (they absorb rounding).
ROOM_SHARE = 0.1
#: Furniture stays this far from the walls [m]; the front strip (z < FRONT_CLEARANCE) is left
#: empty for the camera.
WALL_MARGIN = 0.3
FRONT_CLEARANCE = 1.2
#: Tallest object [m]: well below the lights.
MAX_OBJECT_HEIGHT = 1.6
#: Smallest accepted triangle count (below it the coarsest objects overshoot the 5% budget).
MIN_TRIANGLES = 300
#: Object kinds and how often each is drawn.
KINDS = ("box", "sphere", "cylinder")
KIND_PROBABILITIES = (0.5, 0.25, 0.25)
#: Number of diffuse materials the furniture shares (one PLY shape per material).
PALETTE_SIZE = 12

_ROOM_REFLECTANCE = {
    "floor": (0.45, 0.36, 0.27), "ceiling": (0.80, 0.80, 0.78),
    "wall_x0": (0.70, 0.62, 0.50), "wall_x1": (0.55, 0.62, 0.70),
    "wall_z0": (0.72, 0.72, 0.68), "wall_z1": (0.62, 0.70, 0.55),
}


@dataclasses.dataclass
class Room:
    """What :func:`generate_room` wrote."""

    xml: pathlib.Path
    n_triangles: int
    seed: int
    size: tuple  # (W, H, D) [m]
    n_objects: int
    n_lights: int
    #: Triangles per shape id, in XML order.
    shape_triangles: dict


# ---------------------------------------------------------------- templates (indexed meshes)
def _grid(nu: int, nv: int):
    """Unit square [0, 1]^2 as nu x nv quads: (vertices (k, 2), faces (2 nu nv, 3)), wound so the
    winding normal of (u, v, 0) is +w for a right-handed (u, v, w)."""
    u, v = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    uv = np.stack([u.ravel(), v.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = (i * (nv + 1) + j).ravel()
    b, c, d = a + (nv + 1), a + (nv + 1) + 1, a + 1
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return uv, faces


def _orient(vertices, faces, inward_point, *, outward: bool):
    """Re-wind faces so each winding normal points away from (outward) or towards the point."""
    t = vertices[faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    towards = np.einsum("ij,ij->i", n, inward_point - t.mean(axis=1)) > 0
    flip = towards if outward else ~towards
    faces = faces.copy()
    faces[flip] = faces[flip][:, ::-1]
    return faces


def _quad(corner, edge_u, edge_v, nu, nv):
    """Planar quad corner + s edge_u + t edge_v, tessellated nu x nv."""
    uv, faces = _grid(nu, nv)
    vertices = corner + uv[:, :1] * edge_u + uv[:, 1:] * edge_v
    return vertices, faces


def _merge(parts):
    """Concatenate indexed meshes [(vertices, faces), ...] into one."""
    offsets = np.cumsum([0] + [len(v) for v, _ in parts[:-1]])
    return (np.concatenate([v for v, _ in parts]),
            np.concatenate([f + o for (_, f), o in zip(parts, offsets)]))


def box_template(s: int):
    """Unit box [-1/2, 1/2] x [0, 1] x [-1/2, 1/2] without its bottom, each face s x s quads,
    wound outward: 10 s^2 triangles."""
    e = np.eye(3)
    faces = [
        _quad(np.array([-0.5, 1.0, -0.5]), e[0], e[2], s, s),  # top
        _quad(np.array([-0.5, 0.0, -0.5]), e[0], e[1], s, s),  # z = -1/2
        _quad(np.array([-0.5, 0.0, 0.5]), e[0], e[1], s, s),  # z = +1/2
        _quad(np.array([-0.5, 0.0, -0.5]), e[2], e[1], s, s),  # x = -1/2
        _quad(np.array([0.5, 0.0, -0.5]), e[2], e[1], s, s),  # x = +1/2
    ]
    v, f = _merge(faces)
    return v, _orient(v, f, np.array([0.0, 0.5, 0.0]), outward=True)


def sphere_template(n_theta: int):
    """Unit UV sphere centred at the origin, n_theta bands and 2 n_theta segments, wound outward:
    4 n_theta (n_theta - 1) triangles."""
    n_phi = 2 * n_theta
    theta = np.arange(1, n_theta) * np.pi / n_theta
    phi = np.arange(n_phi) * 2 * np.pi / n_phi
    t, p = np.meshgrid(theta, phi, indexing="ij")
    ring = np.stack([np.sin(t) * np.cos(p), np.cos(t), np.sin(t) * np.sin(p)], -1).reshape(-1, 3)
    vertices = np.concatenate([[[0.0, 1.0, 0.0]], ring, [[0.0, -1.0, 0.0]]])
    k = np.arange(n_phi)
    k1 = (k + 1) % n_phi
    top = np.stack([np.zeros(n_phi, int), 1 + k, 1 + k1], 1)
    south = len(vertices) - 1
    last = 1 + (n_theta - 2) * n_phi
    bottom = np.stack([np.full(n_phi, south), last + k1, last + k], 1)
    r = np.arange(n_theta - 2)[:, None]
    a, b = 1 + r * n_phi + k, 1 + r * n_phi + k1
    c, d = a + n_phi, b + n_phi
    bands = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    faces = np.concatenate([top, bands, bottom])
    return vertices, _orient(vertices, faces, np.zeros(3), outward=True)


def cylinder_template(n: int, h: int):
    """Unit cylinder of radius 1 about the y axis, y in [0, 1], n segments and h rows of side
    quads, plus a top cap fan (no bottom), wound outward: n (2 h + 1) triangles."""
    phi = np.arange(n) * 2 * np.pi / n
    y = np.linspace(0.0, 1.0, h + 1)
    yy, pp = np.meshgrid(y, phi, indexing="ij")
    side = np.stack([np.cos(pp), yy, np.sin(pp)], -1).reshape(-1, 3)
    k = np.arange(n)
    k1 = (k + 1) % n
    r = np.arange(h)[:, None]
    a, b = r * n + k, r * n + k1
    quads = np.concatenate([np.stack([a, b, b + n], -1).reshape(-1, 3), np.stack([a, b + n, a + n], -1).reshape(-1, 3)])
    # the cap has its own vertices (face normals; no sharing across the rim)
    cap_v = np.concatenate([[[0.0, 1.0, 0.0]], side[h * n:]])
    cap_f = np.stack([np.zeros(n, int), 1 + k, 1 + k1], 1)
    side_f = _orient(side, quads, np.array([0.0, 0.5, 0.0]), outward=True)
    cap_f = _orient(cap_v, cap_f, np.array([0.0, 0.5, 0.0]), outward=True)
    return _merge([(side, side_f), (cap_v, cap_f)])


def _tessellation(kind: str, budget: float):
    """Template parameters whose triangle count is nearest ``budget``, and that count."""
    if kind == "box":  # 10 s^2
        s = max(1, round(math.sqrt(budget / 10)))
        return (s,), 10 * s * s
    if kind == "sphere":  # 4 t (t - 1)
        t = max(3, round(0.5 + math.sqrt(0.25 + budget / 4)))
        return (t,), 4 * t * (t - 1)
    n = max(6, round(math.sqrt(budget)))  # cylinder: n (2 h + 1)
    h = max(1, round((budget / n - 1) / 2))
    return (n, h), n * (2 * h + 1)


_TEMPLATES = {"box": box_template, "sphere": sphere_template, "cylinder": cylinder_template}


# ---------------------------------------------------------------- PLY and XML
def write_ply(path, vertices, faces, comment: str) -> None:
    """Binary little-endian PLY with float32 x, y, z and uchar-counted int32 triangles."""
    header = (f"ply\nformat binary_little_endian 1.0\ncomment {comment}\n"
              f"element vertex {len(vertices)}\nproperty float x\nproperty float y\nproperty float z\n"
              f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n")
    tri = np.empty(len(faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    tri["n"] = 3
    tri["i"] = faces
    with open(path, "wb") as fh:
        fh.write(header.encode("ascii"))
        fh.write(np.ascontiguousarray(vertices, dtype="<f4").tobytes())
        fh.write(tri.tobytes())


def _rgb(c) -> str:
    return ", ".join(f"{x:.6g}" for x in c)


def _ply_shape(shape_id, filename, bsdf_id) -> str:
    return (f'    <shape type="ply" id="{shape_id}">\n'
            f'        <string name="filename" value="meshes/{filename}"/>\n'
            f'        <boolean name="face_normals" value="true"/>\n'
            f'        <ref id="{bsdf_id}"/>\n'
            f"    </shape>")


def _scene_xml(comment: str, *, fov, origin: str, target: str, bsdfs, shapes) -> str:
    """A Mitsuba 3 scene: the opening comment, a path integrator, a perspective sensor (320 x
    240, box filter) looking from ``origin`` at ``target``, then the BSDFs and the shapes."""
    return f"""<?xml version="1.0" encoding="utf-8"?>
<!--
{comment}
-->
<scene version="3.0.0">
    <integrator type="path">
        <integer name="max_depth" value="-1"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="{fov}"/>
        <transform name="to_world">
            <lookat origin="{origin}" target="{target}" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="64"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="320"/>
            <integer name="height" value="240"/>
            <rfilter type="box"/>
        </film>
    </sensor>
{chr(10).join(bsdfs)}
{chr(10).join(shapes)}
</scene>
"""


# ---------------------------------------------------------------- the room
def _room_faces(size, budget: int):
    """The six inward-facing faces, ``budget`` triangles in all, each a grid of quads whose
    share of the budget is its share of the room's area; {name: (vertices, faces)}."""
    W, H, D = size
    e = np.eye(3)
    spec = {  # corner, edge u, edge v (lengths give the grid's aspect)
        "floor": (np.zeros(3), W * e[0], D * e[2]),
        "ceiling": (np.array([0.0, H, 0.0]), W * e[0], D * e[2]),
        "wall_x0": (np.zeros(3), D * e[2], H * e[1]),
        "wall_x1": (np.array([W, 0.0, 0.0]), D * e[2], H * e[1]),
        "wall_z0": (np.zeros(3), W * e[0], H * e[1]),
        "wall_z1": (np.array([0.0, 0.0, D]), W * e[0], H * e[1]),
    }
    area = {k: np.linalg.norm(u) * np.linalg.norm(v) for k, (_, u, v) in spec.items()}
    total = sum(area.values())
    centre = np.array(size) / 2
    out = {}
    for name, (corner, eu, ev) in spec.items():  # six faces
        quads = max(1.0, budget * area[name] / total / 2)
        lu, lv = np.linalg.norm(eu), np.linalg.norm(ev)
        nu = max(1, round(math.sqrt(quads * lu / lv)))
        nv = max(1, round(quads / nu))
        v, f = _quad(corner, eu, ev, nu, nv)
        out[name] = (v, _orient(v, f, centre, outward=False))
    return out


def _light_quads(size):
    """Rectangles facing down just below the ceiling: list of (centre, half x, half z)."""
    W, H, D = size
    gx, gz = LIGHT_GRID
    hx, hz = LIGHT_HALF_SIZE
    xs = (np.arange(gx) + 0.5) * W / gx
    zs = FRONT_CLEARANCE + (np.arange(gz) + 0.5) * (D - FRONT_CLEARANCE) / gz
    return [((x, H - LIGHT_DROP, z), hx, hz) for z in zs for x in xs]


def _light_xml(k, centre, hx, hz, radiance=LIGHT_RADIANCE) -> str:
    # Mitsuba's rectangle is [-1, 1]^2 in local xy with normal +z; this matrix maps local x -> x
    # (scaled hx), local y -> z (scaled hz) and local z -> -y: the front faces down.
    cx, cy, cz = centre
    m = f"{hx:.6g} 0 0 {cx:.6g} 0 0 -1 {cy:.6g} 0 {hz:.6g} 0 {cz:.6g} 0 0 0 1"
    return (f'    <shape type="rectangle" id="light_{k}">\n'
            f'        <transform name="to_world"><matrix value="{m}"/></transform>\n'
            f'        <ref id="light_bsdf"/>\n'
            f'        <emitter type="area"><rgb name="radiance" value="{_rgb(radiance)}"/></emitter>\n'
            f"    </shape>")


def _furniture(rng, size, n_objects: int, budget: int):
    """Objects on a grid of floor cells: list of (material index, vertices, faces)."""
    W, H, D = size
    x0, x1 = WALL_MARGIN, W - WALL_MARGIN
    z0, z1 = FRONT_CLEARANCE, D - WALL_MARGIN
    gx = max(1, math.ceil(math.sqrt(n_objects * (x1 - x0) / (z1 - z0))))
    gz = math.ceil(n_objects / gx)
    cw, cd = (x1 - x0) / gx, (z1 - z0) / gz
    half = 0.5 * min(cw, cd)  # largest footprint radius a cell holds
    cells = rng.permutation(gx * gz)[:n_objects]
    kinds = rng.choice(len(KINDS), size=n_objects, p=KIND_PROBABILITIES)
    materials = rng.integers(0, PALETTE_SIZE, n_objects)
    # per-object random draws, all at once: footprint radius, height, rotation, offset in cell
    radius = half * rng.uniform(0.45, 0.85, n_objects)
    height = rng.uniform(0.15, 1.0, n_objects) * MAX_OBJECT_HEIGHT
    angle = rng.uniform(0, np.pi / 2, n_objects)
    aspect = rng.uniform(0.5, 1.0, n_objects)  # box depth / width
    slack = (half - radius)[:, None] * rng.uniform(-1, 1, (n_objects, 2))
    centre_x = x0 + (cells % gx + 0.5) * cw + slack[:, 0]
    centre_z = z0 + (cells // gx + 0.5) * cd + slack[:, 1]
    cache = {}
    objects = []
    left = budget
    for k in range(n_objects):  # objects (shapes of the furniture), each one template transform
        kind = KINDS[kinds[k]]
        params, count = _tessellation(kind, left / (n_objects - k))
        left -= count
        key = (kind, params)
        if key not in cache:
            cache[key] = _TEMPLATES[kind](*params)
        v, f = cache[key]
        r = radius[k]
        if kind == "box":  # footprint half-diagonal = r
            w = 2 * r / math.sqrt(1 + aspect[k] ** 2)
            scale = np.array([w, height[k], w * aspect[k]])
            c, s = math.cos(angle[k]), math.sin(angle[k])
            rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            world = (v * scale) @ rot.T
        elif kind == "sphere":  # resting on the floor, no taller than MAX_OBJECT_HEIGHT
            r = min(r, 0.5 * MAX_OBJECT_HEIGHT)
            world = v * r + np.array([0.0, r, 0.0])
        else:
            world = v * np.array([r, height[k], r])
        world = world + np.array([centre_x[k], 0.0, centre_z[k]])
        objects.append((int(materials[k]), world, f))
    return objects


def generate_room(n_triangles: int, *, seed: int = 0, path) -> Room:
    """Write a furnished closed room of about ``n_triangles`` triangles (see module docstring).

    Parameters
    ----------
    n_triangles : int
        Target triangle count (>= MIN_TRIANGLES); the result is within a few percent of it.
    seed : int
        Seed of every random choice (default 0); the same seed writes identical files.
    path : str or pathlib.Path
        Output directory (created); the scene is ``path/room.xml``, meshes in ``path/meshes``.
        A path ending in ``.xml`` names the XML file itself.

    Returns
    -------
    Room
    """
    n_triangles = int(n_triangles)
    if n_triangles < MIN_TRIANGLES:
        raise ValueError(f"n_triangles={n_triangles} is too small for a furnished room; use at least {MIN_TRIANGLES}")
    path = pathlib.Path(path)
    xml = path if path.suffix == ".xml" else path / "room.xml"
    mesh_dir = xml.parent / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    size = ROOM_SIZE
    lights = _light_quads(size)
    n_objects = max(4, round(math.sqrt(n_triangles) / 3))
    room_budget = max(12, round(ROOM_SHARE * n_triangles))
    objects = _furniture(rng, size, n_objects, n_triangles - room_budget - 2 * len(lights))
    used = sum(len(f) for _, _, f in objects) + 2 * len(lights)
    faces = _room_faces(size, max(12, n_triangles - used))
    palette = rng.uniform(0.08, 0.85, (PALETTE_SIZE, 3))

    shape_triangles = {}
    shapes_xml = []
    for name, (v, f) in faces.items():  # the six room faces
        write_ply(mesh_dir / f"{name}.ply", v, f, f"room {name}, facing inward (scenes/generate.py)")
        shapes_xml.append(_ply_shape(name, f"{name}.ply", f"bsdf_{name}"))
        shape_triangles[name] = len(f)
    for m in range(PALETTE_SIZE):  # furniture, one shape per material
        parts = [(v, f) for mat, v, f in objects if mat == m]
        if not parts:
            continue
        v, f = _merge(parts)
        name = f"furniture_{m}"
        write_ply(mesh_dir / f"{name}.ply", v, f, f"furniture of material {m}, facing outward (scenes/generate.py)")
        shapes_xml.append(_ply_shape(name, f"{name}.ply", f"bsdf_material_{m}"))
        shape_triangles[name] = len(f)
    for k, (centre, hx, hz) in enumerate(lights):  # area lights
        shapes_xml.append(_light_xml(k, centre, hx, hz))
        shape_triangles[f"light_{k}"] = 2
    total = sum(shape_triangles.values())

    W, H, D = size
    bsdfs = [f'    <bsdf type="diffuse" id="bsdf_{k}"><rgb name="reflectance" value="{_rgb(c)}"/></bsdf>'
             for k, c in _ROOM_REFLECTANCE.items()]
    bsdfs += [f'    <bsdf type="diffuse" id="bsdf_material_{m}"><rgb name="reflectance" value="{_rgb(c)}"/></bsdf>'
              for m, c in enumerate(palette)]
    bsdfs.append('    <bsdf type="diffuse" id="light_bsdf"><rgb name="reflectance" value="0.8, 0.8, 0.8"/></bsdf>')
    comment = f"""  Generated furnished room for scaling studies: {total} triangles (target {n_triangles}), seed {seed}.
  Written by scenes/generate.py (generate_room({n_triangles}, seed={seed})).

  A closed room [0, {W:g}] x [0, {H:g}] x [0, {D:g}] m (y up): floor, ceiling and four walls, one-sided
  diffuse, facing inward; {len(objects)} objects (boxes, UV spheres, cylinders) standing on the floor,
  one-sided diffuse facing outward, in {PALETTE_SIZE} materials (reflectance < 1); {len(lights)} rectangular
  area lights of radiance ({_rgb(LIGHT_RADIANCE)}) just below the ceiling, facing down (-y).
  No closed-form radiosity: the scene exists to measure cost against size."""
    text = _scene_xml(comment, fov=65, origin=f"{W / 2:g}, {0.8 * H:g}, 0.25",
                      target=f"{W / 2:g}, 0.5, {0.6 * D:g}", bsdfs=bsdfs, shapes=shapes_xml)
    xml.write_text(text)
    return Room(xml=xml, n_triangles=total, seed=seed, size=size, n_objects=len(objects),
                n_lights=len(lights), shape_triangles=shape_triangles)


# ---------------------------------------------------------------- two rooms and a door gap
#: Room A's and room B's extents along x [m]; both span z in [0, DOOR_GAP_DEPTH] and y in
#: [0, DOOR_GAP_HEIGHT]; the wall between them fills x in [ROOM_A_X[1], ROOM_B_X[0]].
ROOM_A_X = (0.0, 3.0)
ROOM_B_X = (3.1, 6.1)
DOOR_GAP_DEPTH = 4.0
DOOR_GAP_HEIGHT = 2.5
#: The slit through the shared wall: z in [z0, z1], y in [0, top] [m]: 5 cm wide.
GAP = {"z0": 0.6, "z1": 0.65, "top": 2.3}
#: Room A's ceiling light: centre (x, z) and half extents (x, z) [m], radiance [W/(m^2 sr)].
DOOR_GAP_LIGHT = {"centre": (1.5, 3.0), "half": (0.4, 0.4), "radiance": (30.0, 28.0, 24.0)}
#: Target edge of the faces' tessellation cells [m].
DOOR_GAP_CELL = 0.3
#: Diffuse reflectances (every channel < 1).
_DOOR_GAP_REFLECTANCE = {
    "floor": (0.45, 0.36, 0.27), "ceiling": (0.80, 0.80, 0.78), "walls_a": (0.72, 0.70, 0.64),
    "walls_b": (0.70, 0.72, 0.74), "gap": (0.72, 0.70, 0.64), "box_a": (0.25, 0.40, 0.60),
    "box_b": (0.65, 0.30, 0.20),
}
#: Boxes standing on the floors: (x0, x1, z0, z1, height) [m].
_DOOR_GAP_BOXES = {"box_a": (1.0, 2.0, 1.0, 1.6, 0.75), "box_b": (4.8, 5.6, 0.3, 1.1, 0.8)}


@dataclasses.dataclass
class DoorGap:
    """What :func:`generate_door_gap` wrote."""

    xml: pathlib.Path
    n_triangles: int
    #: (lo, hi) corners of room A and room B [m].
    room_a: tuple
    room_b: tuple
    #: The slit: z in [z0, z1], y in [0, top], x through the wall [m].
    gap: dict
    #: Triangles per shape id, in XML order.
    shape_triangles: dict


def door_gap_portal() -> dict:
    """The slit's opening into room B as a rectangle ``corner + s edge_u + t edge_v`` whose front
    (``edge_u x edge_v`` = +x) faces room B: the portal that references of room B sample
    towards (``validation.portal``)."""
    return {"corner": [ROOM_B_X[0], 0.0, GAP["z0"]], "edge_u": [0.0, GAP["top"], 0.0],
            "edge_v": [0.0, 0.0, GAP["z1"] - GAP["z0"]]}


def _panel(corner, edge_u, edge_v, normal, cell=DOOR_GAP_CELL):
    """Planar rectangle corner + s edge_u + t edge_v in cells of about ``cell``, wound so its
    front faces ``normal``."""
    nu = max(1, math.ceil(np.linalg.norm(edge_u) / cell - 1e-9))
    nv = max(1, math.ceil(np.linalg.norm(edge_v) / cell - 1e-9))
    v, f = _quad(np.asarray(corner, float), np.asarray(edge_u, float), np.asarray(edge_v, float), nu, nv)
    centre = np.asarray(corner, float) + 0.5 * (np.asarray(edge_u) + np.asarray(edge_v))
    return v, _orient(v, f, centre + np.asarray(normal, float), outward=False)


def _box_room(x0, x1, skip_x):
    """Floor, ceiling and the walls of a room x in [x0, x1] facing inward, without its wall at
    x = ``skip_x`` (the shared wall, made with the slit): {name: (vertices, faces)}."""
    D, H = DOOR_GAP_DEPTH, DOOR_GAP_HEIGHT
    W = x1 - x0
    e = np.eye(3)
    parts = {
        "floor": _panel((x0, 0, 0), W * e[0], D * e[2], e[1]),
        "ceiling": _panel((x0, H, 0), W * e[0], D * e[2], -e[1]),
        "wall_z0": _panel((x0, 0, 0), W * e[0], H * e[1], e[2]),
        "wall_z1": _panel((x0, 0, D), W * e[0], H * e[1], -e[2]),
    }
    outer = x1 if skip_x == x0 else x0
    parts["wall_outer"] = _panel((outer, 0, 0), D * e[2], H * e[1], e[0] if outer == x0 else -e[0])
    return parts


def _shared_wall_side(x, normal):
    """One face of the shared wall at ``x`` with the slit cut out: two panels beside the slit
    and the lintel above it, one mesh facing ``normal``."""
    D, H = DOOR_GAP_DEPTH, DOOR_GAP_HEIGHT
    z0, z1, top = GAP["z0"], GAP["z1"], GAP["top"]
    e = np.eye(3)
    return _merge([
        _panel((x, 0, 0), z0 * e[2], H * e[1], normal),
        _panel((x, 0, z1), (D - z1) * e[2], H * e[1], normal),
        _panel((x, top, z0), (z1 - z0) * e[2], (H - top) * e[1], normal),
    ])


def _gap_faces():
    """The slit's inside through the wall: its two jambs, its floor and its top, facing in."""
    xa, xb = ROOM_A_X[1], ROOM_B_X[0]
    z0, z1, top = GAP["z0"], GAP["z1"], GAP["top"]
    e, t = np.eye(3), xb - xa
    return _merge([
        _panel((xa, 0, z0), t * e[0], top * e[1], e[2]),
        _panel((xa, 0, z1), t * e[0], top * e[1], -e[2]),
        _panel((xa, 0, z0), t * e[0], (z1 - z0) * e[2], e[1]),
        _panel((xa, top, z0), t * e[0], (z1 - z0) * e[2], -e[1]),
    ])


def _floor_box(x0, x1, z0, z1, height):
    """A box standing on the floor, its five visible faces facing outward."""
    e = np.eye(3)
    w, d = x1 - x0, z1 - z0
    return _merge([
        _panel((x0, height, z0), w * e[0], d * e[2], e[1]),
        _panel((x0, 0, z0), w * e[0], height * e[1], -e[2]),
        _panel((x0, 0, z1), w * e[0], height * e[1], e[2]),
        _panel((x0, 0, z0), d * e[2], height * e[1], -e[0]),
        _panel((x1, 0, z0), d * e[2], height * e[1], e[0]),
    ])


def generate_door_gap(*, path) -> DoorGap:
    """Write the two rooms joined by a 5 cm door gap (see the module docstring).

    ``path`` is the output directory (created; the scene is ``path/door-gap.xml``, meshes in
    ``path/meshes``) or the XML file itself when it ends in ``.xml``. Returns a :class:`DoorGap`.
    """
    path = pathlib.Path(path)
    xml = path if path.suffix == ".xml" else path / "door-gap.xml"
    mesh_dir = xml.parent / "meshes"
    mesh_dir.mkdir(parents=True, exist_ok=True)
    (ax0, ax1), (bx0, bx1) = ROOM_A_X, ROOM_B_X
    D, H = DOOR_GAP_DEPTH, DOOR_GAP_HEIGHT
    meshes = {}  # shape id -> (vertices, faces, bsdf id)
    for room, (x0, x1), shared in (("a", ROOM_A_X, ax1), ("b", ROOM_B_X, bx0)):
        for name, (v, f) in _box_room(x0, x1, shared).items():  # five faces per room
            kind = name if name in ("floor", "ceiling") else f"walls_{room}"
            meshes[f"{room}_{name}"] = (v, f, f"bsdf_{kind}")
    meshes["a_wall_shared"] = (*_shared_wall_side(ax1, (-1, 0, 0)), "bsdf_walls_a")
    meshes["b_wall_shared"] = (*_shared_wall_side(bx0, (1, 0, 0)), "bsdf_walls_b")
    meshes["gap"] = (*_gap_faces(), "bsdf_gap")
    for name, box in _DOOR_GAP_BOXES.items():
        meshes[name] = (*_floor_box(*box), f"bsdf_{name}")

    shape_triangles, shapes_xml = {}, []
    for name, (v, f, bsdf) in meshes.items():
        write_ply(mesh_dir / f"{name}.ply", v, f, f"door-gap {name} (scenes/generate.py)")
        shapes_xml.append(_ply_shape(name, f"{name}.ply", bsdf))
        shape_triangles[name] = len(f)
    (lx, lz), (hx, hz) = DOOR_GAP_LIGHT["centre"], DOOR_GAP_LIGHT["half"]
    shapes_xml.append(_light_xml(0, (lx, H - LIGHT_DROP, lz), hx, hz,
                                 radiance=DOOR_GAP_LIGHT["radiance"]))
    shape_triangles["light_0"] = 2
    total = sum(shape_triangles.values())
    bsdfs = [f'    <bsdf type="diffuse" id="bsdf_{k}"><rgb name="reflectance" value="{_rgb(c)}"/></bsdf>'
             for k, c in _DOOR_GAP_REFLECTANCE.items()]
    bsdfs.append('    <bsdf type="diffuse" id="light_bsdf"><rgb name="reflectance" value="0.8, 0.8, 0.8"/></bsdf>')
    z0, z1, top = GAP["z0"], GAP["z1"], GAP["top"]
    comment = f"""  Two rooms joined by a door gap: {total} triangles. Written by scenes/generate.py
  (generate_door_gap); no randomness.

  Room A x in [{ax0:g}, {ax1:g}], room B x in [{bx0:g}, {bx1:g}], both z in [0, {D:g}], y in [0, {H:g}] m (y up),
  closed boxes sharing the wall x in [{ax1:g}, {bx0:g}], which a slit z in [{z0:g}, {z1:g}], y in [0, {top:g}]
  ({100 * (z1 - z0):g} cm wide, from the floor to {100 * (H - top):g} cm below the ceiling) pierces. One
  rectangular area light, radiance ({_rgb(DOOR_GAP_LIGHT["radiance"])}), on room A's ceiling facing
  down, centred at x = {lx:g}, z = {lz:g}: every line from it through the slit's room-A opening ends on
  a jamb, so room B receives only light that has bounced at least once (off room A or the jambs),
  and the sensor in room B sees it after two or more bounces. Every surface is one-sided diffuse,
  facing into the rooms; no closed-form radiosity (issue 16's scene for indirect light)."""
    text = _scene_xml(comment, fov=75, origin=f"{bx1 - 0.25:g}, 1.7, {D - 0.3:g}",
                      target=f"{bx0:g}, 0.8, 1.0", bsdfs=bsdfs, shapes=shapes_xml)
    xml.write_text(text)
    return DoorGap(xml=xml, n_triangles=total, room_a=((ax0, 0.0, 0.0), (ax1, H, D)),
                   room_b=((bx0, 0.0, 0.0), (bx1, H, D)), gap=dict(GAP, x0=ax1, x1=bx0),
                   shape_triangles=shape_triangles)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    scene = ap.add_mutually_exclusive_group(required=True)
    scene.add_argument("--triangles", type=float, help="furnished room: target triangle count (e.g. 1e6)")
    scene.add_argument("--door-gap", action="store_true", help="two rooms joined by a 5 cm door gap")
    ap.add_argument("-o", "--output", required=True, help="output directory (or .xml file)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    if args.door_gap:
        gap = generate_door_gap(path=args.output)
        print(f"wrote {gap.xml}: {gap.n_triangles} triangles in {time.perf_counter() - t0:.2f} s")
        return
    room = generate_room(int(args.triangles), seed=args.seed, path=args.output)
    print(f"wrote {room.xml}: {room.n_triangles} triangles (target {int(args.triangles)}), "
          f"{room.n_objects} objects, {room.n_lights} lights, seed {room.seed}, "
          f"in {time.perf_counter() - t0:.2f} s")


if __name__ == "__main__":
    main()
