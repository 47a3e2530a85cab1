"""Shadow-ray throughput of :mod:`hradio.visibility` against raw ``mi.Scene.ray_test``.

For each scene and ray count N, N seeded random point pairs on random triangles are tested
several ways, measured in the same run on the same rays (best of ``--repeats`` rounds after a
warm-up round that compiles the kernels; in each round every path is timed once, so all paths see
the same load of a shared machine; ``dr.sync_thread()`` before every clock read):

- ``numpy``: ``Visibility.visible(origins, normals, targets, normals)``, numpy in and out (so it
  includes the numpy <-> drjit conversion);
- ``drjit``: ``Visibility.visible_dr`` on arrays already on the device (offsets, normalisation
  and the ray test, evaluated);
- ``raw``: ``vis.mi_scene.ray_test(ray)`` on an ``mi.Ray3f`` already holding the same offset
  origins, directions and maxt (the ray tracer alone, the ceiling hradio can reach);
- ``numpy, flat gather (proposed)``: the numpy path with the conversion proposed for
  ``Visibility.visible`` (:func:`visible_flat`), to show what it would gain.

The ratio hradio / raw is the figure of merit (target >= 0.8). ``pair_fraction`` is measured as
triangle pairs per second at its default 4 rays per pair. ``--breakdown`` times the stages of the
numpy path separately, to show where any gap to the raw rate goes.

Run: ``python benchmarks/visibility.py [--sizes 1e5 1e6 4e6] [--scenes cornell modern-hall]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _common import CORNELL_BOX, MODERN_HALL, best_of, format_table, random_surface_pairs, sync

SCENES = {"cornell": CORNELL_BOX, "modern-hall": MODERN_HALL}


def raw_rays(vis, p, n_p, q, n_q):
    """The offset rays visible_dr traces, built once (numpy, float32) as an evaluated mi.Ray3f."""
    import drjit as dr
    import mitsuba as mi

    o = p + n_p * np.float32(vis.offset)
    t = q + n_q * np.float32(vis.offset)
    d = t - o
    dist = np.linalg.norm(d, axis=1)
    d = d / np.maximum(dist, 1e-30)[:, None]
    maxt = (dist * np.float32(1.0 - 1e-4)).astype(np.float32)
    ray = mi.Ray3f(mi.Point3f(np.ascontiguousarray(o.T)), mi.Vector3f(np.ascontiguousarray(d.T)))
    ray.maxt = mi.Float(maxt)
    dr.eval(ray)
    return ray


def device_arrays(p, n_p, q, n_q):
    """The four inputs as evaluated mi.Point3f / mi.Vector3f arrays."""
    import drjit as dr
    import mitsuba as mi

    arrays = (mi.Point3f(np.ascontiguousarray(p.T)), mi.Vector3f(np.ascontiguousarray(n_p.T)),
              mi.Point3f(np.ascontiguousarray(q.T)), mi.Vector3f(np.ascontiguousarray(n_q.T)))
    dr.eval(*arrays)
    return arrays


def breakdown(vis, p, n_p, q, n_q, repeats):
    """Seconds of each stage of Visibility.visible's numpy path (same rays)."""
    import drjit as dr
    import mitsuba as mi

    def transpose():
        return [np.ascontiguousarray(a.T) for a in (p, n_p, q, n_q)]

    cols = transpose()

    def to_drjit():
        arrs = (mi.Point3f(cols[0]), mi.Vector3f(cols[1]), mi.Point3f(cols[2]), mi.Vector3f(cols[3]))
        dr.eval(*arrs)
        return arrs

    arrs = to_drjit()
    vis_mask = vis.visible_dr(*arrs)
    dr.eval(vis_mask)
    out = np.empty(p.shape[0], dtype=bool)

    def kernel():
        m = vis.visible_dr(*arrs)
        dr.eval(m)

    def back():
        out[:] = vis_mask.numpy()

    return {
        "transpose (n,3)->(3,n) copies": best_of(transpose, repeats=repeats),
        "numpy -> mi.Point3f/Vector3f": best_of(to_drjit, repeats=repeats),
        "visible_dr kernel": best_of(kernel, repeats=repeats),
        "mi.Bool -> numpy out[:]": best_of(back, repeats=repeats),
    }


def interleaved_best(fns: dict, repeats: int) -> dict:
    """Best seconds of each function, timed in interleaved rounds (one call of each per round)
    so that every path sees the same machine load; one untimed warm-up round first."""
    best = {k: float("inf") for k in fns}
    for r in range(repeats + 1):  # rounds; round 0 compiles the kernels
        for k, fn in fns.items():
            sync()
            t0 = time.perf_counter()
            fn()
            sync()
            if r:
                best[k] = min(best[k], time.perf_counter() - t0)
    return best


def visible_flat(vis, p, n_p, q, n_q):
    """The numpy -> drjit conversion proposed for Visibility.visible: upload each (n, 3) float32
    array as one flat mi.Float (zero-copy, no transpose) and gather its (x, y, z) rows inside
    the same kernel as the ray test (dr.gather of an mi.Point3f from a flat array reads 3
    consecutive floats per index)."""
    import drjit as dr
    import mitsuba as mi

    idx = dr.arange(mi.UInt32, p.shape[0])
    arrs = [dr.gather(t, mi.Float(a.reshape(-1)), idx)
            for t, a in ((mi.Point3f, p), (mi.Vector3f, n_p), (mi.Point3f, q), (mi.Vector3f, n_q))]
    mask = vis.visible_dr(*arrs)
    dr.eval(mask)
    return mask.numpy()


def bench_scene(name, path, sizes, repeats, seed, show_breakdown):
    import warnings

    import drjit as dr

    import hradio
    from hradio.visibility import Visibility

    t0 = time.perf_counter()
    with warnings.catch_warnings():  # the import's mapping warnings are not what is measured
        warnings.simplefilter("ignore", hradio.HradioWarning)
        scene = hradio.load_scene(path)
    vis = Visibility(scene)
    load_s = time.perf_counter() - t0
    rows, pair_rows, details = [], [], []
    for n in sizes:
        p, n_p, q, n_q = random_surface_pairs(scene.vertices, n, seed=seed)
        ray = raw_rays(vis, p, n_p, q, n_q)
        dev = device_arrays(p, n_p, q, n_q)
        # pair_fraction: n / 4 triangle pairs at 4 rays each, so the same number of rays
        n_pairs = max(1, n // 4)
        rng = np.random.default_rng(seed + 1)
        rv = scene.vertices[rng.integers(0, scene.n_triangles, n_pairs)]
        sv = scene.vertices[rng.integers(0, scene.n_triangles, n_pairs)]
        t = interleaved_best({
            "raw": lambda: dr.eval(vis.mi_scene.ray_test(ray)),
            "drjit": lambda: dr.eval(vis.visible_dr(*dev)),
            "numpy": lambda: vis.visible(p, n_p, q, n_q),
            "numpy, flat gather (proposed)": lambda: visible_flat(vis, p, n_p, q, n_q),
            "pair_fraction": lambda: vis.pair_fraction(rv, sv, n_rays=4),
        }, repeats)
        raw_rate = n / t["raw"]
        for label in ("drjit", "numpy", "numpy, flat gather (proposed)"):
            rate = n / t[label]
            rows.append([name, f"{n:.0e}", label, f"{rate / 1e6:.2f}", f"{raw_rate / 1e6:.2f}",
                         f"{rate / raw_rate:.2f}"])
        # the hradio paths and the raw rays must agree (same offsets, float32 either way)
        blocked = vis.mi_scene.ray_test(ray).numpy()
        agree = min(float(np.mean(vis.visible(p, n_p, q, n_q) == ~blocked)),
                    float(np.mean(visible_flat(vis, p, n_p, q, n_q) == ~blocked)))
        rows.append([name, f"{n:.0e}", "agreement with raw", f"{agree:.5f}", "", ""])
        pf_rate = 4 * n_pairs / t["pair_fraction"]
        pair_rows.append([name, f"{n_pairs:.1e}", f"{n_pairs / t['pair_fraction'] / 1e6:.2f}",
                          f"{pf_rate / 1e6:.2f}", f"{raw_rate / 1e6:.2f}", f"{pf_rate / raw_rate:.2f}"])
        if show_breakdown:
            details.append((name, n, t["numpy"], breakdown(vis, p, n_p, q, n_q, repeats)))
        del ray, dev
        sync()
    return scene, load_s, rows, pair_rows, details


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=float, nargs="+", default=[1e5, 1e6, 4e6], help="rays per call")
    ap.add_argument("--scenes", nargs="+", default=list(SCENES), choices=list(SCENES))
    ap.add_argument("--repeats", type=int, default=3, help="timed rounds, best kept (default 3)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--breakdown", action="store_true", help="time each stage of the numpy path")
    args = ap.parse_args(argv)

    import drjit as dr
    import mitsuba as mi

    import hradio

    variant = hradio.ensure_variant()
    sizes = [int(s) for s in args.sizes]
    print(f"variant {variant}, mitsuba {mi.__version__}, drjit {dr.__version__}, "
          f"{dr.thread_count()} threads; best of {args.repeats} interleaved warmed-up rounds")
    rows, pair_rows, details = [], [], []
    for name in args.scenes:
        path = SCENES[name]
        if not path.is_file():
            print(f"skipping {name}: {path} not found")
            continue
        scene, load_s, r, pr, d = bench_scene(name, path, sizes, args.repeats, args.seed, args.breakdown)
        print(f"{name}: {scene.n_triangles} triangles (loaded in {load_s:.1f} s)")
        rows += r
        pair_rows += pr
        details += d
    print("\nShadow rays (Mrays/s; ratio = hradio / raw ray_test, target >= 0.8)")
    print(format_table(["scene", "N", "hradio path", "hradio Mrays/s", "raw Mrays/s", "ratio"], rows))
    print("\npair_fraction at n_rays=4 (N/4 triangle pairs; ratio = its ray rate / raw)")
    print(format_table(["scene", "pairs", "Mpairs/s", "Mrays/s", "raw Mrays/s", "ratio"], pair_rows))
    for name, n, t_np, stages in details:
        print(f"\nnumpy path breakdown, {name}, N = {n:.0e}: visible() total {1e3 * t_np:.1f} ms")
        for stage, t in stages.items():
            print(f"  {stage:32s} {1e3 * t:8.1f} ms")


if __name__ == "__main__":
    main()
