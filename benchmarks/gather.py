"""Image error of hradio's render modes on the Cornell box, against Mitsuba in the same run.

One hierarchical solve at the defaults and one at eps 1e-6; each rendered ``smooth`` (16 and 256
spp), ``gather`` with the solution's indirect light (64 and 256 spp) and ``gather`` with
cosine-ray indirect light (256 and 1024 spp), at the validation case's 256 x 256; mean and p95
CIEDE2000 against an 8192-spp Mitsuba reference of the same scene (the sweep's, cached), and
seconds as ratios to a 256-spp Mitsuba render timed in the same run. Shows what each mode's
default spp costs and adds (hradio.render.DEFAULT_SPP). Benchmarks measure; they are not tests.

Run: ``python benchmarks/gather.py``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from _common import format_table

RUNS = (("smooth", {"spp": 16}), ("smooth", {"spp": 256}), ("gather", {"spp": 64}), ("gather", {"spp": 256}),
        ("gather", {"spp": 256, "indirect": "rays"}), ("gather", {"spp": 1024, "indirect": "rays"}))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--reference-spp", type=int, default=8192)
    args = parser.parse_args(argv)

    import drjit as dr
    import mitsuba as mi

    import hradio
    from validation import cases, runner
    from validation import metrics as m
    from validation.references import emitter_mask, mitsuba_scene, reference
    from validation.sweep import REFERENCE_SEED

    hradio.ensure_variant()
    case = cases.CASES["cornell-box"]
    scene = runner.load_case_scene(case)
    truth = reference(scene, 0, spp=args.reference_spp, seed=REFERENCE_SEED, progress=False)
    mask = emitter_mask(scene, 0)
    mi_scene = mitsuba_scene(scene)
    dr.eval(mi.render(mi_scene, spp=1, seed=1))  # warm-up
    clock = time.perf_counter()
    mitsuba = np.array(mi.render(mi_scene, spp=256, seed=2))[..., :3]
    mitsuba_seconds = time.perf_counter() - clock
    mitsuba_error = m.image_metrics(mitsuba, truth, emitter_mask=mask)
    rows = []
    for label, options in (("defaults", {}), ("eps 1e-6", {"eps": 1e-6})):
        clock = time.perf_counter()
        solution = hradio.solve(scene, **options)
        solve_seconds = time.perf_counter() - clock
        for mode, kw in RUNS:
            solution.render(0, mode=mode, spp=1, **{k: v for k, v in kw.items() if k != "spp"})  # compile
            clock = time.perf_counter()
            image = solution.render(0, mode=mode, **kw)
            seconds = time.perf_counter() - clock
            r = m.image_metrics(image, truth, emitter_mask=mask)
            rows.append([label, solution.stats["n_elements"], f"{solve_seconds:.2f}", mode, kw.get("indirect", "-"),
                         kw["spp"], f"{seconds:.2f}", f"{(solve_seconds + seconds) / mitsuba_seconds:.2f}",
                         f"{r.delta_e_mean:.3f}", f"{r.delta_e_p95:.3f}"])
    print(f"variant {mi.variant()}, mitsuba {mi.__version__}; Cornell box 256 x 256, reference {args.reference_spp} spp; "
          f"Mitsuba path 256 spp: {mitsuba_seconds:.2f} s, mean CIEDE2000 {mitsuba_error.delta_e_mean:.3f}, "
          f"p95 {mitsuba_error.delta_e_p95:.3f}")
    print(format_table(["solve", "elements", "solve [s]", "mode", "indirect", "spp", "render [s]",
                        "(solve + render) / Mitsuba 256 spp", "mean dE00", "p95 dE00"], rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
