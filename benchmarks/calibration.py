"""Calibration (:mod:`hradio.hierarchy.calibration`) against none, back to back, on validation
cases: leaves, links, solve and calibration seconds, the calibration's rays and mean ratios,
and the image error against the case's Mitsuba reference (mean CIEDE2000, p95, and the mean
luminance ratio hradio / Mitsuba, :mod:`validation.metrics`), smooth and flat.

    python3 benchmarks/calibration.py [--case door-gap-quick bathroom] [--rays 16 64]

Each case is solved by the hierarchical solver with its validation options (``solve_options``),
with ``calibration=0`` and with each of ``--rays``, rendered with the case's render mode and spp
and flat, and compared with the cached reference (path-traced on first use). Figures go to
benchmarks/RESULTS.md by hand, with the machine's load.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

COLUMNS = ("case", "rays", "leaves", "links", "solve_s", "calib_s", "r_emit", "r_refl", "dE", "dE_p95", "lum",
           "dE_flat", "lum_flat", "status")


def run(case_name: str, rays: list) -> list:
    import hradio
    from _common import format_table, validation_case
    from validation import metrics
    from validation.runner import solve_options

    case, scene, ref, mask = validation_case(case_name)
    rows = []
    for n in [0, *rays]:  # back to back on the same machine
        t0 = time.perf_counter()
        solution = hradio.solve(scene, **{**solve_options(case, "hierarchical"), "calibration": n})
        seconds = time.perf_counter() - t0
        s = solution.stats
        row = [case_name, n, s["n_elements"], s["n_links"], f"{seconds:.1f}", f"{s['seconds'].get('calibration', 0.0):.1f}",
               f"{s.get('mean_ratio_emitted', 1.0):.3f}", f"{s.get('mean_ratio_reflected', 1.0):.3f}"]
        for mode in (case.render_mode, "flat"):
            image = np.asarray(solution.render(case.sensor, mode=mode, spp=case.render_spp), dtype=np.float32)
            m = metrics.image_metrics(image, ref, emitter_mask=mask)
            row += [f"{m.delta_e_mean:.3f}", f"{m.delta_e_p95:.2f}", f"{m.luminance_ratio:.4f}"] if mode != "flat" else \
                [f"{m.delta_e_mean:.3f}", f"{m.luminance_ratio:.4f}"]
        rows.append(row + [solution.status])
        print(format_table(COLUMNS, [rows[-1]]), flush=True)
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", nargs="+", default=["door-gap-quick"])
    p.add_argument("--rays", type=int, nargs="+", default=[16], help="calibration rays per leaf (besides 0)")
    args = p.parse_args(argv)
    from _common import format_table

    rows = []
    for name in args.case:
        rows += run(name, args.rays)
    print(format_table(COLUMNS, rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
