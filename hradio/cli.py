"""The ``hradio`` command line: render a scene (or a saved solution) to OpenEXR, describe a scene.

    hradio render SCENE.xml -o OUT.exr [--method hierarchical|dense] [--max-edge L] [--eps E] [--min-area A]
                  [--sensor N|all] [--mode gather|smooth|flat|albedo] [--spp N] [--png] [--exposure S]
                  [--save-solution SOL.npz] [--gltf OUT.glb [--gltf-mode vertex|lightmap]]
                  [--checkpoint FILE [--resume]] [--importance sensors|none]
                  [--eye X Y Z --center X Y Z [--up X Y Z] [--fov DEG] [--resolution W H]]
    hradio render SOL.npz -o OUT.exr ...      (re-render a saved solution, no solve)
    hradio info SCENE.xml
    hradio sweep SCENE.xml [SCENE.xml ...] --grid eps=1e-3,1e-4 [--grid ...] -o OUT.json [--chart OUT.png]
                 [--scheduler ADDRESS | --workers N | --serial]   (hradio.sweep)
    hradio illuminance SCENE.xml -o OUT.csv --corner X Y Z --edges UX UY UZ VX VY VZ --counts NU NV
                  [--normal X Y Z] [--offset D] [--samples N] [--solution SOL.npz] [--eps E]

Every input is checked before any work starts (options, output names and folders, the scene, its
sensors, film sizes and the memory of the solve and of the render); a refusal is one line naming
the file, the object and the fix, with exit status 2. A failure during the run exits 1, Ctrl-C
130. Outputs are written atomically, so a failed run leaves nothing half-written.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time
import warnings

from hradio.gltf import GLTF_MODES, GLTF_SUFFIXES
from hradio.render import DEFAULT_SPP, INDIRECT_MODES, RENDER_MODES

#: Importer warnings printed by `hradio render` (all of them: `hradio info`).
MAX_WARNINGS_SHOWN = 10
#: Elements the CLI aims for when no --max-edge is given (dense solver).
DEFAULT_ELEMENT_BUDGET = 3000
#: ``--importance`` when none is given, for a hierarchical solve of a scene: the refinement
#: follows what the scene's sensors see (:mod:`hradio.hierarchy.importance`; the measurements
#: that decided it: benchmarks/RESULTS.md, "importance"). ``hradio.solve`` keeps it off.
DEFAULT_IMPORTANCE = "sensors"


def _parser():
    from hradio import __version__

    p = argparse.ArgumentParser(prog="hradio", description="Hierarchical radiosity renderer (Mitsuba 3 + drjit).",
                                epilog="example: hradio render scenes/cornell-box.xml -o cbox.exr --png; "
                                       "`hradio render --help` lists the options")
    p.add_argument("--version", action="version", version=f"hradio {__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="solve a scene and render it to OpenEXR")
    r.add_argument("scene", help="Mitsuba 3 XML or MGF (.mgf) scene, or a solution .npz saved by --save-solution")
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
    r.add_argument("--importance", choices=("sensors", "none"), default=None,
                   help="hierarchical: refine finer what the scene's sensors see and coarser what they do not "
                        "(the solution stays valid from any view; only its resolution follows them), or treat "
                        f"every surface alike (default {DEFAULT_IMPORTANCE or 'none'})")
    r.add_argument("--sensor", default="0", metavar="N|all", help="sensor index, or 'all' (default 0)")
    r.add_argument("--mode", choices=RENDER_MODES, default="gather",
                   help="gather (default): direct light per pixel by shadow rays, indirect light from the "
                        "solution; smooth / flat: the solution alone; albedo: the reflectance")
    r.add_argument("--spp", type=int, default=None,
                   help="samples per pixel (default: " + ", ".join(f"{k} {v}" for k, v in DEFAULT_SPP.items()) + ")")
    r.add_argument("--indirect", choices=INDIRECT_MODES, default="solution",
                   help="gather's indirect light: from the solution (default) or from cosine rays")
    r.add_argument("--png", action="store_true", help="also write an sRGB PNG preview beside the EXR")
    r.add_argument("--exposure", type=float, default=0.0, help="PNG and glTF colour exposure in stops (default 0)")
    r.add_argument("--memory-budget", default=None, metavar="SIZE",
                   help="hierarchical: memory the solve may use, bytes or e.g. 4GiB, 512MB; refinement stops "
                        "before its links would need more (status 'budget'; default half the available memory, "
                        "at most 4 GiB)")
    r.add_argument("--link-budget", type=int, default=None,
                   help="hierarchical: also stop refining at this many links (status 'budget')")
    r.add_argument("--clustering", choices=("auto", "on", "off"), default="auto",
                   help="hierarchical: cluster the patches (default auto: on above 512 patches)")
    r.add_argument("--save-solution", default=None, help="also save the solution (.npz) to re-render later")
    r.add_argument("--gltf", default=None, help="also export the solution as glTF 2.0 (.glb, or .gltf + .bin)")
    r.add_argument("--gltf-mode", choices=GLTF_MODES, default="vertex",
                   help="glTF: smooth radiosity as vertex colours (default) or as a lightmap texture")
    r.add_argument("--rtol", type=float, default=1e-6, help="solver tolerance (default 1e-6)")
    r.add_argument("--checkpoint", default=None, metavar="FILE",
                   help="hierarchical: write the solve's state to FILE after every refinement round")
    r.add_argument("--resume", action="store_true",
                   help="with --checkpoint: continue from FILE if it exists (same scene and options)")
    r.add_argument("--quiet", action="store_true",
                   help="print nothing but errors (no estimate, progress, warnings or timings)")
    r.add_argument("--eye", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="render through a perspective camera at this point instead of the scene's "
                        "sensors (needed for MGF scenes, which have none); with --center")
    r.add_argument("--center", type=float, nargs=3, metavar=("X", "Y", "Z"), default=None,
                   help="the point the --eye camera looks at")
    r.add_argument("--up", type=float, nargs=3, metavar=("X", "Y", "Z"), default=(0.0, 0.0, 1.0),
                   help="the --eye camera's up direction (default 0 0 1)")
    r.add_argument("--fov", type=float, default=None,
                   help="the --eye camera's horizontal field of view in degrees (default 45)")
    r.add_argument("--resolution", type=int, nargs=2, metavar=("W", "H"), default=None,
                   help="the --eye camera's film in pixels (default 640 480)")
    _add_import_arguments(r)
    r.set_defaults(solver_defaults={name: r.get_default(name) for name in SOLVER_OPTIONS})
    i = sub.add_parser("info", help="describe how hradio imports a scene")
    i.add_argument("scene")
    _add_import_arguments(i)
    from hradio.sweep import add_command

    add_command(sub)
    _illuminance_parser(sub)
    return p


def _add_import_arguments(parser) -> None:
    """``--windows`` and ``--non-diffuse``: how :func:`hradio.load_scene` maps glass and other
    non-diffuse BSDFs (its keyword arguments of the same names)."""
    from hradio.scene.materials import NON_DIFFUSE_POLICIES, WINDOW_POLICIES

    parser.add_argument("--windows", choices=WINDOW_POLICIES, default="remove",
                        help="glass between the light and the room: remove it (light passes as through an open "
                             "window), transmit (thin glass filters each ray by its Fresnel transmittance) or "
                             "error (default remove)")
    parser.add_argument("--non-diffuse", choices=NON_DIFFUSE_POLICIES, default="albedo",
                        help="other non-diffuse BSDFs: map them to a diffuse albedo with a warning, or refuse "
                             "them (default albedo)")


def _import_options(args) -> dict:
    """The keyword arguments of :func:`hradio.load_scene` given on the command line."""
    return {"windows": args.windows, "non_diffuse": args.non_diffuse}


def _say(quiet: bool, text: str) -> None:
    """Write a line of news (not an error) to stderr, unless ``--quiet``."""
    if not quiet:
        print(text, file=sys.stderr)


def _count(n: float) -> str:
    """A count rounded to 2 significant digits, with thousands separators ("110,000")."""
    return f"{float(f'{n:.2g}'):,.0f}"


#: Defaults of `hradio illuminance`'s solve options, filled in when it solves; with a saved
#: solution (:func:`_check_saved_solve`) only the options given on the command line count.
ILLUMINANCE_DEFAULTS = {"method": "hierarchical", "rtol": 1e-6, "windows": "remove", "non_diffuse": "albedo"}
#: Of those, the ones :meth:`hradio.Solution.save` does not record (they shape the scene, not the
#: solve): a saved solution cannot say whether it was made with them.
UNRECORDED_OPTIONS = ("windows", "non_diffuse")


def _illuminance_parser(sub) -> None:
    """`hradio illuminance`: irradiance and lux on a work-plane grid (hradio.illuminance)."""
    e = sub.add_parser("illuminance", help="irradiance (W/m^2) and illuminance (lux) on a work-plane grid, to CSV")
    e.add_argument("scene", help="Mitsuba 3 XML scene")
    e.add_argument("-o", "--output", required=True, help="output .csv: x,y,z,nx,ny,nz,E_r,E_g,E_b,lux")
    e.add_argument("--corner", type=float, nargs=3, required=True, metavar=("X", "Y", "Z"),
                   help="one corner of the work plane (scene units)")
    e.add_argument("--edges", type=float, nargs=6, required=True, metavar=("UX", "UY", "UZ", "VX", "VY", "VZ"),
                   help="the plane's two edge vectors from the corner")
    e.add_argument("--counts", type=int, nargs=2, required=True, metavar=("NU", "NV"),
                   help="grid cells along each edge (a point at every cell centre)")
    e.add_argument("--normal", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="direction the points face (default: U x V)")
    e.add_argument("--offset", type=float, default=0.0, help="move the plane along the normal (default 0)")
    e.add_argument("--samples", type=int, default=None, help="light samples and cosine rays per point (default 256)")
    e.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    e.add_argument("--solution", default=None,
                   help="solution .npz: reused if it exists (solved from SCENE; a solve option given that the "
                        "file was not solved with is refused), else the solve is saved there")
    e.add_argument("--method", choices=("hierarchical", "dense"), help="solver (default hierarchical)")
    e.add_argument("--eps", type=float, default=None, help="hierarchical refinement threshold (see render)")
    e.add_argument("--max-edge", type=float, default=None, help="longest element edge (see render)")
    e.add_argument("--rtol", type=float, help=f"solver tolerance (default {ILLUMINANCE_DEFAULTS['rtol']})")
    e.add_argument("--quiet", action="store_true", help="print nothing but errors")
    _add_import_arguments(e)
    # a work plane is no sensor's view: its solve keeps every surface alike (importance none);
    # the options a saved solve is checked against default to None, so that given ones are known
    e.set_defaults(min_area=None, link_budget=None, memory_budget=None, clustering="auto", checkpoint=None,
                   resume=False, importance="none", **dict.fromkeys(ILLUMINANCE_DEFAULTS))


def _check_saved_solve(args, solution, saved) -> None:
    """Refuse the solve options of ``hradio illuminance`` given with a saved ``--solution`` that
    it was not solved with (``--method`` against the solution's method, ``--eps``, ``--max-edge``
    and ``--rtol`` against its options), and the import options it does not record: none is
    silently ignored."""
    from hradio.errors import OptionError

    fix = f"drop it, or give another --solution file (or remove {saved}) to solve again with it"
    for key in ("method", "eps", "max_edge", "rtol", *UNRECORDED_OPTIONS):
        given = getattr(args, key)
        if given is None:
            continue
        flag = f"--{key.replace('_', '-')}"
        if key in UNRECORDED_OPTIONS:
            raise OptionError(f"{flag} {given}: --solution {saved} is a saved solve, which does not record the "
                              f"{flag} it was imported with; {fix}")
        stored = solution.method if key == "method" else solution.options.get(key)
        if given != stored:
            was = f"without {flag}" if stored is None else f"with {flag} {stored}"
            raise OptionError(f"{flag} {given}: --solution {saved} was solved {was}; {fix}")


def _illuminance(args):
    import hradio
    from hradio.errors import OptionError
    from hradio.illuminance import DEFAULT_SAMPLES, irradiance_at, work_plane
    from hradio.io import check_output
    from hradio.mesh import max_edge_for_budget

    check_output(args.output, (".csv",), "-o")
    points, normals = work_plane(args.corner, args.edges[:3], args.edges[3:], args.counts, normal=args.normal,
                                 offset=args.offset)
    samples = DEFAULT_SAMPLES if args.samples is None else args.samples
    saved = pathlib.Path(args.solution) if args.solution else None
    if saved is not None and saved.is_file():
        solution = hradio.load_solution(saved)
        source = pathlib.Path(args.scene).resolve()
        if solution.scene.source != str(source):
            raise OptionError(f"--solution {saved} was solved from {solution.scene.source}, not {source}; "
                              "give another file, or remove it to solve again")
        _check_saved_solve(args, solution, saved)
    else:
        for key, value in ILLUMINANCE_DEFAULTS.items():
            if getattr(args, key) is None:
                setattr(args, key, value)
        if saved is not None:
            check_output(saved, (".npz",), "--solution")
        options = _options(args)
        scene = _load_scene_reporting(args.scene, args.quiet, _import_options(args))
        if args.method == "dense" and options["max_edge"] is None:
            options["max_edge"] = max_edge_for_budget(scene, DEFAULT_ELEMENT_BUDGET)
        args.running = True
        solution = hradio.solve(scene, method=args.method, progress=not args.quiet, **options)
        _say(args.quiet, f"solve ({solution.method}): {solution.message}")
        if saved is not None:
            solution.save(saved)
    args.running = True
    result = irradiance_at(solution, points, normals, samples=samples, seed=args.seed)
    result.write_csv(args.output)
    _say(args.quiet, f"wrote {args.output} ({len(points)} points; illuminance {result.illuminance.min():.4g} to "
         f"{result.illuminance.max():.4g} lux, 683 lm/W x Y)")
    return 0


def _options(args) -> dict:
    """The solver options of the command line, checked (types and ranges) before the scene is
    read; the dense default ``max_edge`` needs the scene and is filled in later."""
    from hradio.errors import OptionError
    from hradio.solvers.dense import check_dense_options
    from hradio.solvers.options import HierarchicalOptions

    options = {"rtol": args.rtol}
    if args.method == "dense":
        if args.eps is not None or args.min_area is not None:
            raise OptionError("--eps and --min-area apply to --method hierarchical; use --max-edge")
        if args.link_budget is not None or args.memory_budget is not None or args.clustering != "auto":
            raise OptionError("--link-budget, --memory-budget and --clustering apply to --method hierarchical")
        if args.checkpoint is not None or args.resume:
            raise OptionError("--checkpoint and --resume apply to --method hierarchical")
        if args.importance == "sensors":
            raise OptionError("--importance sensors applies to --method hierarchical")
        options["max_edge"] = args.max_edge
        check_dense_options(max_edge=args.max_edge, rtol=args.rtol)
        return options
    for key in ("eps", "min_area", "max_edge", "link_budget", "memory_budget"):
        if getattr(args, key) is not None:
            options[key] = getattr(args, key)
    if args.clustering != "auto":
        options["clustering"] = args.clustering == "on"
    importance = args.importance or DEFAULT_IMPORTANCE or "none"
    if importance != "none":
        options["importance"] = importance
    if args.resume and args.checkpoint is None:
        raise OptionError("--resume needs --checkpoint FILE, the checkpoint to resume from")
    if args.checkpoint is not None:
        from hradio.io import check_output

        check_output(args.checkpoint, (pathlib.Path(args.checkpoint).suffix.lower(),), "--checkpoint")
        options["checkpoint"], options["resume"] = args.checkpoint, args.resume
    HierarchicalOptions(**options)
    return options


#: Options of the solve: with a saved solution (nothing is solved) a value other than the render
#: parser's default is refused rather than silently ignored.
SOLVER_OPTIONS = ("method", "max_edge", "eps", "min_area", "link_budget", "memory_budget", "clustering", "rtol",
                  "checkpoint", "resume", "importance", "windows", "non_diffuse")


def _refuse_solver_options(args) -> None:
    """A saved solution is rendered as it was solved: refuse the solver's options with it."""
    from hradio.errors import OptionError

    defaults = args.solver_defaults
    given = [f"--{k.replace('_', '-')}" for k in SOLVER_OPTIONS if getattr(args, k) != defaults[k]]
    if given:
        raise OptionError(f"{', '.join(given)}: {args.scene} is a saved solution, rendered as it was solved; "
                          "drop these options, or render the scene's XML to solve it again")


def _load_scene_reporting(source, quiet: bool, options: dict):
    """``hradio.load_scene(source, **options)``, its first MAX_WARNINGS_SHOWN warnings printed as
    news."""
    import hradio

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", hradio.HradioWarning)
        scene = hradio.load_scene(source, **options)
    for w in caught[:MAX_WARNINGS_SHOWN]:
        _say(quiet, f"warning: {w.message}")
    if len(caught) > MAX_WARNINGS_SHOWN:
        _say(quiet, f"warning: ... and {len(caught) - MAX_WARNINGS_SHOWN} more; `hradio info {source}` lists them all")
    return scene


def _sensor_list(arg: str, sensors: list, *, quiet: bool = False) -> list:
    """Indices of the sensors to render: ``--sensor N`` (refused out of range) or ``all`` (the
    ones hradio can render; none is an error)."""
    from hradio.errors import OptionError
    from hradio.sensors import is_renderable

    n = len(sensors)
    if arg == "all":
        keep = [k for k, s in enumerate(sensors) if is_renderable(s)]
        for k in sorted(set(range(n)) - set(keep)):
            _say(quiet, f"warning: --sensor all skips sensor {k}, which hradio cannot render")
        if not keep:
            raise OptionError(f"--sensor all: the scene has {n} sensor(s) and none hradio can render; add a "
                              "perspective, orthographic or thinlens sensor")
        return keep
    try:
        k = int(arg)
    except ValueError:
        raise OptionError(f"--sensor must be an index or 'all', got {arg!r}") from None
    if n == 0:
        raise OptionError("the scene has no sensor (an MGF file never has one): pass --eye X Y Z "
                          "--center X Y Z (optionally --up, --fov, --resolution) to render through "
                          "a perspective camera, or add a sensor to the scene")
    if not 0 <= k < n:
        raise OptionError(f"--sensor {k} is out of range: the scene has {n} sensor(s)"
                          + ("; use 0" if n == 1 else f"; use 0 to {n - 1}"))
    return [k]


def _camera(args):
    """The perspective camera of --eye / --center / --up / --fov / --resolution."""
    from hradio.errors import OptionError
    from hradio.sensors import DEFAULT_FOV, DEFAULT_RESOLUTION, perspective

    if args.eye is None or args.center is None:
        raise OptionError("--eye and --center go together: give both (the camera's position and the "
                          "point it looks at)")
    return perspective(args.eye, args.center, args.up, DEFAULT_FOV if args.fov is None else args.fov,
                       resolution=args.resolution or DEFAULT_RESOLUTION)


def _outputs(args, indices: list) -> list:
    """(sensor index, EXR path, PNG path or None) of every image to write, each checked to be
    writable (:func:`hradio.io.check_output`)."""
    from hradio.io import check_output

    out = pathlib.Path(args.output)
    plan = []
    for k in indices:
        path = out if args.sensor != "all" else out.with_name(f"{out.stem}_{k}{out.suffix}")
        check_output(path, (".exr",), "-o")
        png = check_output(path.with_suffix(".png"), (".png",), "--png") if args.png else None
        plan.append((k, path, png))
    return plan


def _render(args):
    import numpy as np

    import hradio
    from hradio import checks
    from hradio.errors import OptionError, RunError
    from hradio.io import check_output
    from hradio.mesh import max_edge_for_budget
    from hradio.sensors import check_sensor

    timings = {}
    t0 = time.perf_counter()
    src = pathlib.Path(args.scene)
    # ---- everything that can be checked without the scene
    check_output(args.output, (".exr",), "-o")
    if args.save_solution:
        check_output(args.save_solution, (".npz",), "--save-solution")
    if args.gltf:
        check_output(args.gltf, GLTF_SUFFIXES, "--gltf")
    if args.spp is None:  # the mode's own default
        args.spp = DEFAULT_SPP[args.mode]
    checks.integer("--spp", args.spp, low=1)
    checks.real("--exposure", args.exposure, hint=" (stops)")
    options = None if src.suffix.lower() == ".npz" else _options(args)
    if options is None:
        _refuse_solver_options(args)
    if args.eye is None and args.center is None and (args.fov is not None or args.resolution is not None):
        raise OptionError("--fov and --resolution set the --eye camera: give --eye X Y Z and --center X Y Z")
    if options is None and (args.eye is not None or args.center is not None):
        raise OptionError("--eye and --center apply to a scene; a saved solution renders through the "
                          "sensors it was saved with")
    camera = _camera(args) if args.eye is not None or args.center is not None else None
    # ---- the scene (or solution), then its sensors and outputs, before any solve
    if options is None:
        solution = hradio.load_solution(src)
        scene = solution.scene
        sensors = solution.sensors
        timings["load solution"] = time.perf_counter() - t0
    else:
        scene = _load_scene_reporting(src, args.quiet, _import_options(args))
        if camera is not None:
            scene.sensors = [camera]
        sensors = scene.sensors
        timings["import"] = time.perf_counter() - t0
    indices = _sensor_list(args.sensor, sensors, quiet=args.quiet)
    plan = _outputs(args, indices)
    textured = bool(scene.textured_shapes.any())
    for k in indices:
        check_sensor(sensors[k], spp=args.spp, textured=textured, name=f"sensor {k} of {src}")
    if options is not None:
        options["progress"] = not args.quiet
        if args.method == "dense":
            if options["max_edge"] is None:
                options["max_edge"] = max_edge_for_budget(scene, DEFAULT_ELEMENT_BUDGET)
            from hradio.solvers.dense import dense_memory

            dense_memory(scene, options["max_edge"])
            setting = f"max_edge {options['max_edge']:.4g}"
        else:
            shown = [f"{k} {v:.4g}" for k, v in options.items() if k in ("eps", "min_area", "max_edge")]
            if "importance" in options:
                shown.append(f"importance {options['importance']}")
            setting = ", ".join(shown) or "defaults"
            from hradio.mesh import patches_of
            from hradio.solvers.options import HierarchicalOptions, estimate

            opts = HierarchicalOptions(**{k: v for k, v in options.items() if k != "progress"})
            opts.base_levels(scene, patches_of(scene))  # refuses a base mesh that cannot fit
            est = estimate(scene, eps=opts.eps, clustering=opts.clustering)
            opts.check_initial_links(est["patches"], est["clustering"])
            from hradio.checks import format_bytes

            budgets = opts.budgets()
            held = budgets.links_held()
            low, high = est["links_range"]
            over = "; the estimate is above it, so the solve may stop there" if est["links"] > held else ""
            _say(args.quiet, f"{src}: estimate for this solve: {est['patches']} patches, about {_count(est['links'])} "
                 f"links ({_count(low)} to {_count(high)}: a fit to measured solves, not a bound), "
                 f"{est['memory_gib']:.2g} GiB; the memory budget is {format_bytes(budgets.memory)} (--memory-budget "
                 f"to change it), about {_count(held)} live links{over}")
        _say(args.quiet, f"{src}: {scene.n_triangles} triangles, {len(scene.shapes)} shapes; {args.method} ({setting})")
    # ---- the run: a fault from here on is a failure of the run (exit 1), not of the input
    args.running = True
    if options is not None:
        solution = hradio.solve(scene, method=args.method, **options)
        for phase, sec in solution.stats.get("seconds", {}).items():
            if phase != "total":
                timings[f"solve: {phase}"] = sec
        links = solution.stats.get("n_links", solution.stats.get("n_pairs_nonzero"))
        _say(args.quiet, f"solve ({solution.method}): {solution.message}; {solution.stats['n_elements']} elements, "
              f"{links} links")
        if args.save_solution:
            solution.save(args.save_solution)
    if args.gltf:
        _say(args.quiet, f"wrote {solution.to_gltf(args.gltf, mode=args.gltf_mode, exposure=args.exposure)}")
    for k, path, png in plan:
        t = time.perf_counter()
        image = solution.render(k, mode=args.mode, spp=args.spp, progress=not args.quiet, indirect=args.indirect)
        timings[f"render sensor {k}"] = time.perf_counter() - t
        if not np.all(np.isfinite(image)):
            raise RunError(f"sensor {k}: the image has {int((~np.isfinite(image)).any(axis=2).sum())} pixels of "
                           f"NaN or infinite radiance; nothing is written for it (a fault of the solve: report it)")
        hradio.write_exr(path, image)
        _say(args.quiet, f"wrote {path} ({image.shape[1]} x {image.shape[0]})")
        if png is not None:
            hradio.write_png(png, image, exposure=args.exposure)
            _say(args.quiet, f"wrote {png}")
    timings["total"] = time.perf_counter() - t0
    _say(args.quiet, "timings:")
    for phase, sec in timings.items():
        _say(args.quiet, f"  {phase:<24s} {sec:9.3f} s")
    return 0


def _info(args):
    import hradio
    from hradio.scene import describe

    if pathlib.Path(args.scene).suffix.lower() == ".npz":  # a saved solution: its scene and its solve
        solution = hradio.load_solution(args.scene)
        print(describe(solution.scene))
        print(f"solution: {solution.method}, {solution.message}; {solution.stats['n_elements']} elements")
        return 0
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", hradio.HradioWarning)
        scene = hradio.load_scene(args.scene, **_import_options(args))
    print(describe(scene))
    if caught:
        print("warnings:")
        for w in caught:
            print(f"  {w.message}")
    return 0


#: Exit statuses: the input was refused (before any work), the run failed, interrupted (SIGINT).
EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED = 2, 1, 130


def main(argv=None) -> int:
    """Run ``hradio`` with ``argv``; returns the exit status: 0 done, EXIT_BAD_INPUT (2) for
    input refused before any work (scene, options, outputs, sensors, memory), EXIT_FAILED (1)
    for a failure during the run, EXIT_INTERRUPTED (130) on Ctrl-C. Every error is one line."""
    args = _parser().parse_args(argv)
    args.running = False
    from hradio.errors import HradioError, RunError

    try:
        from hradio.sweep import command as _sweep

        return {"render": _render, "info": _info, "sweep": _sweep, "illuminance": _illuminance}[args.command](args)
    except KeyboardInterrupt:
        print("hradio: interrupted; nothing half-written was left behind", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:  # one line each, never a traceback
        refused = isinstance(exc, HradioError) and not isinstance(exc, RunError)
        if not args.running:
            refused |= isinstance(exc, (TypeError, ValueError, IndexError, OSError))
        text = " ".join(str(exc).split())
        if refused:
            print(f"hradio: error: {text}", file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f"hradio: failed: {type(exc).__name__}: {text}", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
