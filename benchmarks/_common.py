"""Shared helpers of the benchmark scripts: warmed-up best-of-k timing, seeded random point pairs
on a scene's triangles, plain-text tables, and the ``--scene cornell | room | PATH`` choice of the
solve profiles.

Timing follows the drjit rules in /work/shared/docs/mitsuba-notes.md: the first call of a kernel
compiles it, so every measurement is preceded by an untimed warm-up call, and ``dr.eval`` is
asynchronous, so ``dr.sync_thread()`` is called before each clock is read.
"""

from __future__ import annotations

import pathlib
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: The project's Cornell box (millimetres; Cornell's published data).
CORNELL_BOX = ROOT / "scenes" / "cornell-box.xml"
#: A real interior of about 31k triangles, read in place (never copied into the repository).
MODERN_HALL = pathlib.Path("/work/shared/scenes/modern-hall/scene.xml")


def add_scene_arguments(parser) -> None:
    """``--scene``, ``--triangles`` and ``--eps`` of :func:`profiled_scene`."""
    parser.add_argument("--scene", default="cornell", help="cornell, room or a Mitsuba XML path")
    parser.add_argument("--triangles", type=int, default=16000, help="triangles of --scene room (default 16000)")
    parser.add_argument("--eps", type=float, default=None)


def profiled_scene(args, tmp):
    """(Scene, solve options) of ``args.scene``: the Cornell box at eps 1e-6, a generated room of
    ``args.triangles`` (written under ``tmp``) clustered at eps 1e-2, or a scene file at the
    solver's defaults; ``args.eps`` replaces the eps."""
    import sys

    import hradio

    if args.scene == "cornell":
        return hradio.load_scene(CORNELL_BOX), {"eps": 1e-6 if args.eps is None else args.eps}
    if args.scene == "room":
        sys.path.insert(0, str(ROOT / "scenes"))
        from generate import generate_room

        room = generate_room(args.triangles, seed=0, path=tmp)
        return hradio.load_scene(room.xml), {"eps": 1e-2 if args.eps is None else args.eps, "clustering": True}
    return hradio.load_scene(args.scene), ({} if args.eps is None else {"eps": args.eps})


def sync() -> None:
    """Wait for every queued drjit kernel (call before reading a clock)."""
    import drjit as dr

    dr.sync_thread()


def best_of(fn, *, repeats: int = 3, warmup: int = 1) -> float:
    """Best wall-clock seconds of ``repeats`` calls of ``fn()`` after ``warmup`` untimed calls.

    ``fn`` must evaluate its results itself (``dr.eval``); the clock is read after
    ``dr.sync_thread()`` so asynchronous kernels are counted in full.
    """
    for _ in range(warmup):  # compile the kernels
        fn()
        sync()
    times = []
    for _ in range(repeats):  # timed repetitions
        sync()
        t0 = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - t0)
    return min(times)


def random_surface_pairs(vertices: np.ndarray, n: int, *, seed: int = 0):
    """``n`` seeded random point pairs on random triangles of ``vertices`` (k, 3, 3).

    Triangles are drawn uniformly by index, points uniformly by area inside each triangle
    (u, v -> sqrt-warped barycentrics). Each normal is the triangle's unit normal turned towards
    the other point (the side that sees it), as :meth:`hradio.visibility.Visibility.visible`
    expects. Returns float32 (n, 3) arrays ``origins, origin_normals, targets, target_normals``.
    """
    rng = np.random.default_rng(seed)
    k = vertices.shape[0]
    normals = np.cross(vertices[:, 1] - vertices[:, 0], vertices[:, 2] - vertices[:, 0])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)

    def points(tri):
        u = rng.random((len(tri), 2))
        su = np.sqrt(u[:, :1])
        b0, b1 = 1.0 - su, u[:, 1:] * su
        v = vertices[tri]
        return b0 * v[:, 0] + b1 * v[:, 1] + (1.0 - b0 - b1) * v[:, 2]

    i = rng.integers(0, k, n)
    j = rng.integers(0, k, n)
    p, q = points(i), points(j)
    d = q - p
    n_p = normals[i] * np.sign(np.einsum("ij,ij->i", normals[i], d))[:, None]
    n_q = normals[j] * np.sign(-np.einsum("ij,ij->i", normals[j], d))[:, None]
    return tuple(np.ascontiguousarray(a, dtype=np.float32) for a in (p, n_p, q, n_q))


def format_table(headers, rows) -> str:
    """A plain-text table: one header line, a rule, then one line per row (strings as given)."""
    cells = [list(map(str, headers))] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[c]) for r in cells) for c in range(len(headers))]
    line = lambda r: "  ".join(v.rjust(w) if k else v.ljust(w) for k, (v, w) in enumerate(zip(r, widths)))  # noqa: E731
    return "\n".join([line(cells[0]), "  ".join("-" * w for w in widths)] + [line(r) for r in cells[1:]])


def radiosity_at_centroids(solution, elements) -> np.ndarray:
    """(n, 3) radiosity of ``solution`` at the centroids of ``elements`` (any
    :class:`hradio.mesh.Elements` of the same scene, e.g. another solution's, on another mesh).

    Each centroid is taken in barycentric coordinates of its scene triangle (the mean of the
    element's barycentric corners), on the same side; :func:`hradio.hierarchy.locate` descends
    ``solution.tree`` from that side's patch to the leaf holding it, whose value is returned.
    ValueError if some element lies on a triangle side that ``solution`` has no patch for.
    """
    from hradio.hierarchy import locate

    n_tri = solution.scene.n_triangles
    patch_of = np.full(2 * n_tri, -1, dtype=np.int64)  # (triangle, side) -> patch of `solution`
    patch_of[2 * solution.patches.triangle + solution.patches.side] = np.arange(solution.patches.n_patches)
    patch = patch_of[2 * elements.triangle + elements.side.astype(np.int64)]
    if (patch < 0).any():
        raise ValueError(f"{int((patch < 0).sum())} element(s) lie on triangle sides without a patch in the solution")
    centroid = elements.bary.mean(axis=1)  # (n, 2) barycentric (b1, b2)
    node = locate(solution.tree, patch, centroid[:, 0], centroid[:, 1])
    element_of = np.full(solution.tree.n_nodes, -1, dtype=np.int64)  # leaf node -> element index
    element_of[solution.leaves] = np.arange(len(solution.leaves))
    idx = element_of[node]
    if (idx < 0).any():
        raise ValueError("locate() returned inner nodes: the solution's leaves do not cover its tree")
    return solution.radiosity[idx]


def validation_case(name: str):
    """(case, scene, reference image, emitter mask) of the validation case ``name``: the cached
    Mitsuba reference, path-traced on first use (:mod:`validation.references`)."""
    from validation.cases import CASES
    from validation.references import emitter_mask, reference
    from validation.runner import load_case_scene

    case = CASES[name]
    scene = load_case_scene(case)
    ref = reference(scene, case.sensor, spp=case.reference_spp, seed=case.seed, progress=False,
                    portal=case.reference_portal)
    mask = emitter_mask(scene, case.sensor, emitters=case.mask_emitters, shapes=case.mask_shapes)
    return case, scene, ref, mask

