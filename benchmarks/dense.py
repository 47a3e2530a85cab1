"""Cost of the dense radiosity solver (:mod:`hradio.solvers.dense`) on the Cornell box, read as a
ratio to a Mitsuba path-traced render measured in the same run.

For each element budget (``--sizes``, default 1000 4000 16000) the mesh is chosen with
``hradio.mesh.max_edge_for_budget(scene, n)``, and ``hradio.solve(scene, method="dense", ...)``
reports (``solution.stats["seconds"]``) the time to build F (facing test, form factors and
visibility: ``assemble``) and to solve (Jacobi sweeps). Pairs per second counts all n (n - 1) / 2
element pairs over the build time. The reference is ``mi.render`` of the same scenes/cornell-box.xml
(its own ``path`` integrator, max_depth -1) at 256 x 256 with 64 spp, best of 2 warmed-up renders,
measured before and after the solves (the faster is used: the load of a shared machine
changes during a run); the table prints hradio time / Mitsuba time.

The kernels are compiled by an untimed warm-up solve on the unsubdivided box first. 16k elements
need about 1 GiB for F and take minutes on 2 cores.

Run: ``python benchmarks/dense.py [--sizes 1000 4000 16000] [--quick]``.
"""

from __future__ import annotations

import argparse
import time

from _common import CORNELL_BOX, format_table, sync


def mitsuba_reference(path, *, spp: int, resolution: int, repeats: int = 2) -> float:
    """Best seconds of ``repeats`` warmed-up ``mi.render`` calls of the XML scene at ``path``."""
    import mitsuba as mi

    scene = mi.load_file(str(path), resx=str(resolution), resy=str(resolution), spp=str(spp))
    best = float("inf")
    for r in range(repeats + 1):  # render 0 compiles the kernels
        sync()
        t0 = time.perf_counter()
        image = mi.render(scene, spp=spp, seed=r)
        mi.Float(image.array).numpy()  # wait for the image itself
        sync()
        if r:
            best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 4000, 16000], help="element budgets")
    ap.add_argument("--quick", action="store_true", help="only 1000 elements, reference at 16 spp")
    ap.add_argument("--n-rays", type=int, default=4, help="shadow rays per element pair (default 4)")
    ap.add_argument("--spp", type=int, default=64, help="samples per pixel of the reference (default 64)")
    ap.add_argument("--resolution", type=int, default=256, help="reference image side (default 256)")
    ap.add_argument("--progress", action="store_true", help="show the solver's progress bars")
    args = ap.parse_args(argv)
    sizes, spp = ([1000], 16) if args.quick else (args.sizes, args.spp)

    import drjit as dr
    import mitsuba as mi

    import hradio
    from hradio.mesh import max_edge_for_budget

    variant = hradio.ensure_variant()
    scene = hradio.load_scene(CORNELL_BOX)
    print(f"variant {variant}, mitsuba {mi.__version__}, drjit {dr.__version__}, {dr.thread_count()} threads; "
          f"Cornell box, {scene.n_triangles} triangles, n_rays={args.n_rays}")
    t_ref = mitsuba_reference(CORNELL_BOX, spp=spp, resolution=args.resolution)
    samples = args.resolution**2 * spp
    print(f"Mitsuba reference: mi.render {args.resolution}x{args.resolution}, {spp} spp, path max_depth -1: "
          f"{t_ref:.2f} s ({samples / t_ref / 1e6:.2f} M samples/s)")
    hradio.solve(scene, method="dense", max_edge=None, n_rays=args.n_rays)  # compiles the kernels

    results = []
    for n in sizes:  # element budgets
        max_edge = max_edge_for_budget(scene, n)
        try:
            solution = hradio.solve(scene, method="dense", max_edge=max_edge, n_rays=args.n_rays,
                                    progress=args.progress)
        except Exception as exc:  # report the failure in the table and go on with other sizes
            results.append((n, max_edge, f"{type(exc).__name__}: {str(exc).splitlines()[0][:90]}"))
            continue
        results.append((n, max_edge, solution.stats))
        del solution
    # the reference again after the solves: on a shared machine the load changes during the run,
    # so the ratios use the faster of the two
    t_after = mitsuba_reference(CORNELL_BOX, spp=spp, resolution=args.resolution)
    print(f"Mitsuba reference again after the solves: {t_after:.2f} s")
    t_ref = min(t_ref, t_after)
    rows = []
    failures = []
    for n, max_edge, st in results:
        if isinstance(st, str):
            failures.append(f"budget {n} (max_edge {max_edge:.4g}): failed: {st}")
            continue
        sec = st["seconds"]
        build, solve = sec["assemble"], sec["solve"]
        rows.append([
            f"{n}", f"{st['n_elements']}", f"{max_edge:.4g}", f"{st['n_pairs']:.3g}",
            f"{st['n_pairs_nonzero']:.3g}", f"{build:.2f}", f"{sec['form_factors']:.2f}",
            f"{sec['visibility']:.2f}", f"{solve:.2f}", f"{st['iterations']}",
            f"{st['n_pairs'] / build / 1e6:.2f}", f"{build / t_ref:.2f}", f"{sec['total'] / t_ref:.2f}",
        ])
    print(f"\nDense solver, Cornell box (ratios: hradio seconds / Mitsuba render {t_ref:.2f} s)")
    print(format_table(
        ["budget", "elements", "max_edge [mm]", "pairs", "pairs F>0", "build F [s]", "form factors [s]",
         "visibility [s]", "solve [s]", "sweeps", "Mpairs/s", "build/Mitsuba", "total/Mitsuba"],
        rows))
    for line in failures:
        print(line)


if __name__ == "__main__":
    main()
