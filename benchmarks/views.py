"""View independence, measured: one radiosity solve, then gather renders from many sensors,
against Mitsuba path tracing each view to the same error.

The radiosity solution does not depend on the viewer (B_i = E_i + rho_i sum_j F_ij B_j), so one
solve serves every camera; only the per-pixel gather (``mode="gather"``) is paid per view. For
``--views`` sensors placed around and inside the Cornell box (``scenes/cornell-box.xml``), each
view gets a high-spp Mitsuba reference (cached, ``--reference-spp``), hradio's gather image
(default spp) and Mitsuba renders at increasing spp until Mitsuba's mean CIEDE2000 is no worse
than hradio's. Printed: per view hradio's error and render seconds, Mitsuba's spp and seconds at
equal error; in total, hradio's solve + all renders against Mitsuba's renders, as a ratio
measured in the same run. Benchmarks measure; they are not tests.

Run: ``python benchmarks/views.py [--views 10] [--size 128] [--reference-spp 4096]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _common import CORNELL_BOX, format_table

#: Mitsuba spp tried, in order, until it matches hradio's error.
MITSUBA_SPPS = (16, 32, 64, 128, 256, 512, 1024, 2048, 4096)


def _sensors(n: int, size: int):
    """``n`` perspective sensors looking into the box from in front of it and from inside it
    (millimetres, the box spans [0, 556] x [0, 548.8] x [0, 559.2], open at z = 0)."""
    import mitsuba as mi

    sensors = []
    rng = np.random.default_rng(5)
    for k in range(n):
        origin = [rng.uniform(80, 476), rng.uniform(80, 470), rng.uniform(-700, 150)]
        target = [rng.uniform(180, 376), rng.uniform(60, 300), rng.uniform(250, 559)]
        sensors.append(mi.load_dict({
            "type": "perspective", "fov": float(rng.uniform(35, 60)),
            "to_world": mi.ScalarTransform4f().look_at(origin=origin, target=target, up=[0, 1, 0]),
            "film": {"type": "hdrfilm", "width": size, "height": size, "rfilter": {"type": "gaussian"}},
            "sampler": {"type": "independent"}}))
    return sensors


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--views", type=int, default=10)
    parser.add_argument("--size", type=int, default=128, help="film width and height")
    parser.add_argument("--reference-spp", type=int, default=4096)
    args = parser.parse_args(argv)

    import drjit as dr
    import mitsuba as mi

    import hradio
    from validation import metrics as m
    from validation.references import emitter_mask, mitsuba_scene, reference

    hradio.ensure_variant()
    scene = hradio.load_scene(CORNELL_BOX)
    scene.sensors = _sensors(args.views, args.size)
    hradio.solve(scene, eps=1e-3).render(0, mode="gather", spp=1)  # compile the kernels
    clock = time.perf_counter()
    solution = hradio.solve(scene)
    solve_seconds = time.perf_counter() - clock
    mi_scene = mitsuba_scene(scene)
    dr.eval(mi.render(mi_scene, sensor=scene.sensors[0], spp=1, seed=1))  # warm-up
    rows, hradio_total, mitsuba_total = [], solve_seconds, 0.0
    for k in range(args.views):
        truth = reference(scene, k, spp=args.reference_spp, seed=9000 + k, progress=False)
        mask = emitter_mask(scene, k)
        clock = time.perf_counter()
        image = solution.render(k, mode="gather")
        render_seconds = time.perf_counter() - clock
        error = m.image_metrics(image, truth, emitter_mask=mask).delta_e_mean
        hradio_total += render_seconds
        for spp in MITSUBA_SPPS:  # a handful of renders per view
            clock = time.perf_counter()
            mitsuba = np.array(mi.render(mi_scene, sensor=scene.sensors[k], spp=spp, seed=100 + k))[..., :3]
            seconds = time.perf_counter() - clock
            mitsuba_error = m.image_metrics(mitsuba, truth, emitter_mask=mask).delta_e_mean
            if mitsuba_error <= error:
                break
        reached = mitsuba_error <= error
        mitsuba_total += seconds
        rows.append([k, f"{error:.3f}", f"{render_seconds:.2f}", spp if reached else f">{spp}",
                     f"{mitsuba_error:.3f}", f"{seconds:.2f}", f"{seconds / render_seconds:.1f}x"])
    print(f"variant {mi.variant()}, mitsuba {mi.__version__}; Cornell box, {args.views} views of {args.size}x{args.size}, "
          f"reference {args.reference_spp} spp; one hierarchical solve at the defaults: "
          f"{solution.stats['n_elements']} elements in {solve_seconds:.2f} s")
    print(format_table(["view", "hradio gather dE00", "render [s]", "Mitsuba spp at equal error", "Mitsuba dE00",
                        "Mitsuba [s]", "Mitsuba / hradio render"], rows))
    print(f"in all: hradio solve + {args.views} gather renders {hradio_total:.2f} s, Mitsuba {args.views} renders at "
          f"equal error {mitsuba_total:.2f} s: Mitsuba / hradio = {mitsuba_total / hradio_total:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
