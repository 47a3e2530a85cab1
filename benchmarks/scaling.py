"""Cost of the clustered hierarchical radiosity solver against scene size: seconds per phase, links
and peak memory for generated furnished rooms of N triangles, with fitted exponents, read as ratios
to a Mitsuba path-traced render of one of the rooms in the same run.

Clustering (Smits, Arvo & Greenberg 1994; Sillion 1995; :mod:`hradio.clusters`) replaces
the k (k - 1) initial links between k patches by one link of the root cluster to itself, so the
links and the time should grow about linearly in the triangle count (targets of the issue
"Clustering": exponents <= 1.2 for both).

**Scenes.** For each N of ``--sizes`` (default 1000 4000 16000 64000; up to 1M triangles;
``--quick``: 1000 4000) :func:`scenes.generate.generate_room` (seed ``--seed``, default 0) writes a
furnished closed room of about N triangles into a temporary directory (:mod:`tempfile`).
``--scene PATH`` measures one given Mitsuba XML instead (for instance
``../shared/scenes/staircase/scene.xml``).

**One size, one process.** Each size is measured in a fresh subprocess (this script with the
hidden flag ``--one N``, or ``--one PATH``), so peak memories do not accumulate: the peak is
``resource.getrusage(RUSAGE_SELF).ru_maxrss`` [KiB on Linux] read at its end (it includes the
Python, Mitsuba and drjit runtime, about the ``baseline`` printed, read after the warm-up). A size
whose process fails or runs past ``--timeout`` seconds (default 900) is reported in the table as
such. In the subprocess, an untimed warm-up (solve and render of a 300-triangle room at the same
options) compiles the kernels first; then the timed phases:

- ``import``: ``hradio.load_scene`` of the XML;
- ``hradio.solve(scene, method="hierarchical", eps=eps, clustering=True)`` (``--eps``, default
  1e-2), whose ``stats["seconds"]`` split it into ``initial links`` (cluster hierarchy),
  ``refine`` (oracle and splits), ``eval links`` (form factors and visibility of new links) and
  ``sweeps`` (gather / push-pull);
- ``render``: ``solution.render`` of sensor 0 at ``--width`` (default 128) pixels wide, the height
  following the sensor's aspect (128 x 96 for the rooms), ``--spp`` 4, through
  :func:`hradio.sensors.with_resolution`;
- ``total``: import + solve + render.

Beside the actual links (element + cluster) the table prints the a-priori estimate of
:func:`hradio.solvers.hierarchical.estimate` (``eps``, ``clustering=True``).

**Exponents.** Least squares on log-log of total seconds and of links against triangles
(:func:`hierarchical.fit_exponent`), printed with the targets: over the sizes that stayed within
the link budget (status not ``budget``: a size that stopped at the budget made fewer links than
``eps`` asked for, which flattens both curves), and over all sizes that ran.

**Mitsuba reference time:** ``mi.render`` of the 16000-triangle room (or, without it in
``--sizes``, the largest size; with ``--scene``, that scene) with its ``path`` integrator
(max_depth -1) through sensor 0 at the same resolution as hradio's render, ``--ref-spp`` 16,
best of 2 warmed-up renders, measured in this process before and after the subprocesses (the
faster is used: the load of a shared machine changes during a run).

Run: ``python benchmarks/scaling.py [--sizes 1000 4000 16000 64000] [--eps 1e-2] [--quick]
[--scene PATH] [--timeout 900]``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import pathlib
import resource
import subprocess
import sys
import tempfile
import time
import warnings


from _common import ROOT, format_table, sync
from hierarchical import fit_exponent

DEFAULT_SIZES = [1000, 4000, 16000, 64000]
QUICK_SIZES = [1000, 4000]
MAX_SIZE = 1_000_000
#: The room the Mitsuba reference renders, when it is among the sizes.
REFERENCE_SIZE = 16000
#: Targets of the issue "Clustering".
TARGET_EXPONENT = 1.2
#: Triangles of the warm-up room each subprocess solves untimed first.
WARMUP_TRIANGLES = 300
RESULT_PREFIX = "SCALING-RESULT "
PHASES = [("import", "import"), ("initial_links", "init links"), ("refine", "refine"),
          ("links", "eval links"), ("solve", "sweeps"), ("render", "render"), ("total", "total")]


def _generate_room(n: int, *, seed: int, path):
    """:func:`scenes.generate.generate_room` (scenes/ is a directory of scripts, not a package)."""
    if str(ROOT / "scenes") not in sys.path:
        sys.path.insert(0, str(ROOT / "scenes"))
    from generate import generate_room

    return generate_room(n, seed=seed, path=path)


@contextlib.contextmanager
def scene_path(target: str, *, seed: int):
    """Yield the XML path of ``target``: an existing file, or a room of ``int(target)`` triangles
    generated into a temporary directory (removed afterwards)."""
    if not target.isdigit():
        yield pathlib.Path(target)
        return
    with tempfile.TemporaryDirectory(prefix=f"hradio-room{target}-") as tmp:
        yield _generate_room(int(target), seed=seed, path=tmp).xml


def render_size(sensor, width: int) -> tuple[int, int]:
    """(width, height) with the sensor film's aspect ratio (320 x 240 -> 128 x 96)."""
    w, h = (int(v) for v in sensor.film().crop_size())
    return int(width), max(1, round(width * h / w))


def measure_one(target: str, args) -> dict:
    """Import, solve and render one scene (the body of ``--one``); returns the row's numbers."""
    import drjit as dr

    import hradio
    from hradio.sensors import with_resolution

    from hradio.solvers.options import estimate
    hradio.ensure_variant()
    options = dict(method="hierarchical", eps=args.eps, clustering=True)

    def run(path) -> dict:
        seconds = {}
        t0 = time.perf_counter()
        with warnings.catch_warnings(record=True) as caught:  # importer notes: counted, not printed
            warnings.simplefilter("always", hradio.HradioWarning)
            scene = hradio.load_scene(path)
        seconds["import"] = time.perf_counter() - t0
        solution = hradio.solve(scene, **options)
        seconds.update({k: solution.stats["seconds"][k] for k in ("initial_links", "refine", "links", "solve")})
        seconds["solve_total"] = solution.stats["seconds"]["total"]
        size = None
        if scene.sensors:
            size = render_size(scene.sensors[0], args.width)
            sensor = with_resolution(scene.sensors[0], *size)
            sync()
            t0 = time.perf_counter()
            solution.render(sensor, spp=args.spp)
            sync()
            seconds["render"] = time.perf_counter() - t0
        seconds["total"] = seconds["import"] + seconds["solve_total"] + seconds.get("render", 0.0)
        st = solution.stats
        return {
            "triangles": scene.n_triangles, "warnings": len(caught), "status": solution.status,
            "render_size": size, "seconds": seconds,
            "estimate": estimate(scene, eps=args.eps, clustering=True),
            **{k: int(st[k]) for k in ("n_patches", "n_elements", "n_links", "n_element_links", "n_cluster_links",
                                       "n_clusters", "n_initial_links", "refinement_passes", "iterations")},
        }

    with scene_path(str(WARMUP_TRIANGLES), seed=args.seed) as path:  # compiles the kernels, untimed
        run(path)
    baseline = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with scene_path(target, seed=args.seed) as path:
        result = run(path)
    result.update(peak_kib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, baseline_kib=baseline,
                  threads=dr.thread_count())
    return result


def run_subprocess(target: str, args) -> dict | str:
    """:func:`measure_one` of ``target`` in a fresh process: its result, or why it has none."""
    cmd = [sys.executable, str(pathlib.Path(__file__).resolve()), "--one", target, "--eps", repr(args.eps),
           "--seed", str(args.seed), "--width", str(args.width), "--spp", str(args.spp)]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=args.timeout)
    except subprocess.TimeoutExpired:
        return f"timed out after {args.timeout:g} s"
    wall = time.perf_counter() - t0
    for line in proc.stdout.splitlines()[::-1]:  # the result is the last line of its kind
        if line.startswith(RESULT_PREFIX):
            result = json.loads(line[len(RESULT_PREFIX):])
            result["wall"] = wall
            return result
    tail = [s for s in (proc.stderr or proc.stdout).strip().splitlines() if s.strip()]
    return f"failed (exit {proc.returncode}): {tail[-1][:160] if tail else 'no output'}"


def mitsuba_reference(path, *, width: int, spp: int, repeats: int = 2) -> tuple[float, tuple[int, int]]:
    """Best seconds of ``repeats`` warmed-up ``mi.render`` calls of the XML at ``path`` with the
    ``path`` integrator (max_depth -1) through sensor 0 at ``width`` pixels (its aspect kept)."""
    import mitsuba as mi

    import hradio
    from hradio.sensors import with_resolution

    hradio.ensure_variant()
    scene = mi.load_file(str(path))
    size = render_size(scene.sensors()[0], width)
    sensor = with_resolution(scene.sensors()[0], *size)
    integrator = mi.load_dict({"type": "path", "max_depth": -1})
    best = float("inf")
    for r in range(repeats + 1):  # render 0 compiles the kernels
        sync()
        t0 = time.perf_counter()
        image = mi.render(scene, sensor=sensor, integrator=integrator, spp=spp, seed=r)
        mi.Float(image.array).numpy()  # wait for the image itself
        sync()
        if r:
            best = min(best, time.perf_counter() - t0)
    return best, size


def report(labels, results, args, t_ref: float | None) -> list:
    """Printable lines: the table, failures and the fitted exponents (no ratios without ``t_ref``)."""
    rows, notes = [], []
    for label, r in zip(labels, results):  # sizes
        if isinstance(r, str):
            rows.append([label, *["-"] * 18, r.split(":")[0]])  # why, in full, below the table
            notes.append(f"{label}: {r}")
            continue
        sec = r["seconds"]
        est = r["estimate"]["links"]
        rows.append([
            label, f"{r['triangles']}", f"{r['n_patches']}", f"{r['n_elements']}",
            f"{r['n_element_links']}+{r['n_cluster_links']}", f"{r['n_links']}", f"{r['n_clusters']}",
            f"{r['n_initial_links']}", f"{est:.3g}", f"{r['n_links'] / est:.2f}",
            *(f"{sec[p]:.2f}" if p in sec else "-" for p, _ in PHASES), f"{sec['total'] / t_ref:.1f}" if t_ref else "-",
            f"{r['peak_kib'] / 1024:.0f}", f"{r['status']} ({r['refinement_passes']}/{r['iterations']})",
        ])
        if r["warnings"]:
            notes.append(f"{label}: {r['warnings']} importer warnings")
    ok = [r for r in results if not isinstance(r, str)]
    lines = [format_table(
        ["N", "triangles", "patches", "leaves", "elem+cluster links", "links", "clusters", "initial links",
         "est. links", "links/est.", *(f"{h} [s]" for _, h in PHASES), "total/Mitsuba", "peak [MiB]",
         "status (passes/sweeps)"], rows)]
    if ok:
        lines.append(f"peak = ru_maxrss of each size's own process; baseline (runtime + warm-up) "
                     f"{min(r['baseline_kib'] for r in ok) / 1024:.0f} MiB; {ok[0]['threads']} drjit threads")
    lines += notes
    # sizes that stopped at the link budget have fewer links (and less work) than eps asked for,
    # which flattens both curves: the exponents are fitted without them, and over all sizes
    free = [r for r in ok if r["status"] != "budget"]
    for label, group in (("sizes within the link budget", free), ("all sizes", ok)):
        if len({r["triangles"] for r in group}) < 2 or (label == "all sizes" and len(group) == len(free)):
            continue
        tri = [r["triangles"] for r in group]
        for name, values in [("total seconds", [r["seconds"]["total"] for r in group]),
                             ("links", [r["n_links"] for r in group])]:
            p = fit_exponent(tri, values)
            verdict = "meets" if p <= TARGET_EXPONENT else "MISSES"
            lines.append(f"{name} ~ triangles^{p:.2f} ({label}: least squares on log-log over {len(group)} sizes, "
                         f"{min(tri)}..{max(tri)} triangles; target <= {TARGET_EXPONENT}: {verdict})")
    if len({r["triangles"] for r in ok}) < 2:
        if not args.scene:
            lines.append("exponents: need at least two sizes that ran")
    elif len({r["triangles"] for r in free}) < 2:
        lines.append("exponents within the link budget: need at least two such sizes")
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=DEFAULT_SIZES,
                    help=f"triangle counts of the generated rooms (default 1000 4000 16000 64000; at most {MAX_SIZE})")
    ap.add_argument("--quick", action="store_true", help="sizes 1000 4000")
    ap.add_argument("--scene", help="measure this Mitsuba XML instead of generated rooms")
    ap.add_argument("--eps", type=float, default=1e-2, help="refinement threshold (default 1e-2)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the generated rooms (default 0)")
    ap.add_argument("--width", type=int, default=128,
                    help="render width in pixels, height from the sensor's aspect (default 128)")
    ap.add_argument("--spp", type=int, default=4, help="samples per pixel of hradio's render (default 4)")
    ap.add_argument("--ref-spp", type=int, default=16, help="samples per pixel of the Mitsuba reference (default 16)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per size before it is reported timed out")
    ap.add_argument("--one", help=argparse.SUPPRESS)  # internal: measure one size in this process
    args = ap.parse_args(argv)
    if args.one is not None:
        print(RESULT_PREFIX + json.dumps(measure_one(args.one, args)), flush=True)
        return
    sizes = QUICK_SIZES if args.quick else args.sizes
    if any(not 300 <= n <= MAX_SIZE for n in sizes):
        ap.error(f"--sizes must lie in [300, {MAX_SIZE}], got {sizes}")
    if args.scene and not pathlib.Path(args.scene).is_file():
        ap.error(f"--scene {args.scene}: no such file")

    import drjit as dr
    import mitsuba as mi

    import hradio

    variant = hradio.ensure_variant()
    targets = [str(pathlib.Path(args.scene).resolve())] if args.scene else [str(n) for n in sizes]
    labels = [pathlib.Path(args.scene).name] if args.scene else [str(n) for n in sizes]
    ref_target = targets[0] if args.scene else str(REFERENCE_SIZE if REFERENCE_SIZE in sizes else max(sizes))
    print(f"variant {variant}, mitsuba {mi.__version__}, drjit {dr.__version__}, {dr.thread_count()} threads; "
          f"hierarchical solver, clustering=True, eps {args.eps:g}; render {args.width} px wide, {args.spp} spp; "
          f"timeout {args.timeout:g} s per size; "
          + (f"scene {args.scene}" if args.scene else f"generated rooms, seed {args.seed}"))
    def reference(path, when: str) -> float | None:
        try:
            t, size = mitsuba_reference(path, width=args.width, spp=args.ref_spp)
        except Exception as exc:  # no ratios, but the hradio measurements still run
            print(f"Mitsuba reference {when} failed: {type(exc).__name__}: {str(exc).splitlines()[0][:200]}")
            return None
        print(f"Mitsuba reference {when}: mi.render {'room ' + ref_target if not args.scene else args.scene} "
              f"{size[0]}x{size[1]}, {args.ref_spp} spp, path max_depth -1: {t:.3f} s")
        return t

    with scene_path(ref_target, seed=args.seed) as path:
        t_before = reference(path, "before the solves")
        results = []
        for target, label in zip(targets, labels):  # sizes, each in its own process
            t0 = time.perf_counter()
            results.append(run_subprocess(target, args))
            print(f"  {label}: {'done' if isinstance(results[-1], dict) else results[-1]} "
                  f"({time.perf_counter() - t0:.0f} s wall)", flush=True)
        t_after = reference(path, "after the solves")
    times = [t for t in (t_before, t_after) if t is not None]
    t_ref = min(times) if times else None
    ratio = f"Mitsuba render {t_ref:.3f} s" if t_ref else "no Mitsuba reference: no ratios"
    print(f"\nClustered hierarchical solver, eps {args.eps:g} (seconds; total/Mitsuba = hradio total / {ratio}; "
          "links = element + cluster links; est. = hierarchical.estimate)")
    print("\n".join(report(labels, results, args, t_ref)))


if __name__ == "__main__":
    main()
