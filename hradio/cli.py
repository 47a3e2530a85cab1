"""The ``hradio`` command line: render a scene (or a saved solution) to OpenEXR, describe a scene.

    hradio render SCENE.xml -o OUT.exr [--method hierarchical|dense] [--max-edge L] [--eps E] [--min-area A]
                  [--sensor N|all] [--mode gather|smooth|flat|albedo] [--spp N] [--png] [--exposure S]
                  [--save-solution SOL.npz]
    hradio render SOL.npz -o OUT.exr ...      (re-render a saved solution, no solve)
    hradio info SCENE.xml

Errors are reported in one line naming the file and the fix (exit status 2); outputs are written
atomically, so a failed run leaves nothing half-written.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
import warnings

from hradio.render import DEFAULT_SPP, INDIRECT_MODES, RENDER_MODES

#: Importer warnings printed by `hradio render` (all of them: `hradio info`).
MAX_WARNINGS_SHOWN = 10
#: Elements the CLI aims for when no --max-edge is given (dense solver).
DEFAULT_ELEMENT_BUDGET = 3000


def _parser():
    p = argparse.ArgumentParser(prog="hradio", description="Hierarchical radiosity renderer (Mitsuba 3 + drjit).")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="solve a scene and render it to OpenEXR")
    r.add_argument("scene", help="Mitsuba 3 XML scene, or a solution .npz saved by --save-solution")
    r.add_argument("-o", "--output", required=True, help="output .exr (with --sensor all: NAME_<i>.exr)")
    r.add_argument("--method", default="hierarchical", choices=("hierarchical", "dense"),
                   help="solver (default hierarchical)")
    r.add_argument("--max-edge", type=float, default=None,
                   help="dense: longest element edge in scene units (default: about "
                        f"{DEFAULT_ELEMENT_BUDGET} elements); hierarchical: the base mesh, every leaf at most "
                        "this long (default none: the refinement makes the leaves)")
    r.add_argument("--eps", type=float, default=None,
                   help="hierarchical: refinement threshold, a fraction of the emitted power (default 1.7e-5)")
    r.add_argument("--min-area", type=float, default=None,
                   help="hierarchical: smallest element area, scene units^2 (default 1e-5 of the total area)")
    r.add_argument("--sensor", default="0", help="sensor index, or 'all' (default 0)")
    r.add_argument("--mode", choices=RENDER_MODES, default="gather",
                   help="gather (default): direct light per pixel by shadow rays, indirect light from the "
                        "solution; smooth / flat: the solution alone; albedo: the reflectance")
    r.add_argument("--spp", type=int, default=None,
                   help="samples per pixel (default: " + ", ".join(f"{k} {v}" for k, v in DEFAULT_SPP.items()) + ")")
    r.add_argument("--indirect", choices=INDIRECT_MODES, default="solution",
                   help="gather's indirect light: from the solution (default) or from cosine rays")
    r.add_argument("--png", action="store_true", help="also write an sRGB PNG preview beside the EXR")
    r.add_argument("--exposure", type=float, default=0.0, help="PNG exposure in stops (default 0)")
    r.add_argument("--link-budget", type=int, default=None,
                   help="hierarchical: stop refining at this many links (status 'budget')")
    r.add_argument("--clustering", choices=("auto", "on", "off"), default="auto",
                   help="hierarchical: cluster the patches (default auto: on above 512 patches)")
    r.add_argument("--save-solution", default=None, help="also save the solution (.npz) to re-render later")
    r.add_argument("--rtol", type=float, default=1e-6, help="solver tolerance (default 1e-6)")
    r.add_argument("--quiet", action="store_true", help="no progress bars")
    i = sub.add_parser("info", help="describe how hradio imports a scene")
    i.add_argument("scene")
    return p


def _sensor_list(arg, n):
    if arg == "all":
        return list(range(n))
    try:
        k = int(arg)
    except ValueError:
        raise SystemExit(f"hradio: --sensor must be an index or 'all', got {arg!r}") from None
    if not 0 <= k < n:
        raise SystemExit(f"hradio: --sensor {k} is out of range: the scene has {n} sensor(s)")
    return [k]


def _render(args):
    import hradio
    from hradio.mesh import max_edge_for_budget

    timings = {}
    t0 = time.perf_counter()
    src = pathlib.Path(args.scene)
    out = pathlib.Path(args.output)
    if out.suffix.lower() != ".exr":
        raise SystemExit(f"hradio: the output must be an .exr file, got {out}")
    if src.suffix == ".npz":
        solution = hradio.load_solution(src)
        timings["load solution"] = time.perf_counter() - t0
    else:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", hradio.HradioWarning)
            scene = hradio.load_scene(src)
        for w in caught[:MAX_WARNINGS_SHOWN]:
            print(f"warning: {w.message}", file=sys.stderr)
        if len(caught) > MAX_WARNINGS_SHOWN:
            print(f"warning: ... and {len(caught) - MAX_WARNINGS_SHOWN} more; `hradio info {src}` lists them all",
                  file=sys.stderr)
        timings["import"] = time.perf_counter() - t0
        options = {"rtol": args.rtol, "progress": not args.quiet}
        if args.method == "dense":
            if args.eps is not None or args.min_area is not None:
                raise SystemExit("hradio: --eps and --min-area apply to --method hierarchical; use --max-edge")
            options["max_edge"] = args.max_edge or max_edge_for_budget(scene, DEFAULT_ELEMENT_BUDGET)
            setting = f"max_edge {options['max_edge']:.4g}"
        else:
            if args.eps is not None:
                options["eps"] = args.eps
            if args.min_area is not None:
                options["min_area"] = args.min_area
            if args.max_edge is not None:
                options["max_edge"] = args.max_edge
            if args.link_budget is not None:
                options["link_budget"] = args.link_budget
            if args.clustering != "auto":
                options["clustering"] = args.clustering == "on"
            setting = ", ".join(f"{k} {v:.4g}" for k, v in options.items() if k in ("eps", "min_area", "max_edge")) or "defaults"
            from hradio.solvers.options import HierarchicalOptions, estimate

            est = estimate(scene, **{k: v for k, v in options.items() if k in ("eps", "clustering")})
            budget = HierarchicalOptions(link_budget=options.get("link_budget")).budgets()[0]
            print(f"{src}: estimate for this solve: {est['patches']} patches, about {est['links']:.3g} links, "
                  f"{est['memory_gib']:.2g} GiB (a rough model); the link budget is {budget:.3g} links "
                  f"(--link-budget to change it)", file=sys.stderr)
        print(f"{src}: {scene.n_triangles} triangles, {len(scene.shapes)} shapes; {args.method} ({setting})",
              file=sys.stderr)
        solution = hradio.solve(scene, method=args.method, **options)
        for phase, sec in solution.stats.get("seconds", {}).items():
            if phase != "total":
                timings[f"solve: {phase}"] = sec
        links = solution.stats.get("n_links", solution.stats.get("n_pairs_nonzero"))
        print(f"solve ({solution.method}): {solution.message}; {solution.stats['n_elements']} elements, "
              f"{links} links", file=sys.stderr)
        if args.save_solution:
            solution.save(args.save_solution)
    sensors = _sensor_list(args.sensor, len(solution.sensors))
    for k in sensors:
        t = time.perf_counter()
        image = solution.render(k, mode=args.mode, spp=args.spp, progress=not args.quiet, indirect=args.indirect)
        timings[f"render sensor {k}"] = time.perf_counter() - t
        path = out if args.sensor != "all" else out.with_name(f"{out.stem}_{k}{out.suffix}")
        hradio.write_exr(path, image)
        print(f"wrote {path} ({image.shape[1]} x {image.shape[0]})", file=sys.stderr)
        if args.png:
            png = path.with_suffix(".png")
            hradio.write_png(png, image, exposure=args.exposure)
            print(f"wrote {png}", file=sys.stderr)
    timings["total"] = time.perf_counter() - t0
    print("timings:", file=sys.stderr)
    for phase, sec in timings.items():
        print(f"  {phase:<24s} {sec:9.3f} s", file=sys.stderr)
    return 0


def _info(args):
    import hradio
    from hradio.scene import describe

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", hradio.HradioWarning)
        scene = hradio.load_scene(args.scene)
    print(describe(scene))
    if caught:
        print("warnings:")
        for w in caught:
            print(f"  {w.message}")
    return 0


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    from hradio.errors import HradioError

    try:
        return {"render": _render, "info": _info}[args.command](args)
    except (HradioError, FileNotFoundError, ValueError, IndexError, MemoryError) as exc:
        print(f"hradio: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("hradio: interrupted; nothing half-written was left behind", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
