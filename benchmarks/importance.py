"""Importance-driven refinement (``importance="sensors"``) against none, back to back, on
validation cases: leaves, links, solve seconds and the image error against the case's Mitsuba
reference (mean CIEDE2000 and the mean luminance ratio, :mod:`validation.metrics`).

    python3 benchmarks/importance.py [--case cornell-box-quick door-gap-quick] [--oracle bf] [--eps E]

Each case is solved by the hierarchical solver with its validation options (``solve_options``,
``method="hierarchical"``), once without importance and once with it, rendered with the case's
render mode and spp, and compared with the cached reference (computed on first use). Figures go
to benchmarks/RESULTS.md by hand, with the machine's load.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))


def run(case_name: str, *, oracle: str | None, eps: float | None) -> list:
    import hradio
    from _common import validation_case
    from validation import metrics
    from validation.runner import solve_options

    case, scene, ref, mask = validation_case(case_name)
    rows = []
    for importance in (None, "sensors"):  # back to back on the same machine
        options = solve_options(case, "hierarchical")
        if oracle is not None:
            options["oracle"] = oracle
        if eps is not None:
            options["eps"] = eps
        t0 = time.perf_counter()
        solution = hradio.solve(scene, importance=importance, **options)
        seconds = time.perf_counter() - t0
        image = np.asarray(solution.render(case.sensor, mode=case.render_mode, spp=case.render_spp), dtype=np.float32)
        m = metrics.image_metrics(image, ref, emitter_mask=mask)
        s = solution.stats
        rows.append({"case": case_name, "importance": str(importance), "oracle": options.get("oracle", "bf"),
                     "eps": s["eps"], "leaves": s["n_elements"], "links": s["n_links"], "seconds": seconds,
                     "importance_s": s["seconds"].get("importance", 0.0), "sweeps": s["importance_sweeps"],
                     "delta_e_mean": m.delta_e_mean, "delta_e_p95": m.delta_e_p95,
                     "luminance_ratio": m.luminance_ratio, "status": solution.status})
        print(_row(rows[-1]), flush=True)
    return rows


def _row(r: dict) -> str:
    return (f"{r['case']:<18s} {r['importance']:<8s} {r['oracle']:<8s} {r['eps']:<9.3g} {r['leaves']:>8d} "
            f"{r['links']:>9d} {r['seconds']:>8.1f} {r['importance_s']:>6.1f} {r['sweeps']:>5d} "
            f"{r['delta_e_mean']:>7.3f} {r['delta_e_p95']:>7.3f} {r['luminance_ratio']:>7.4f}  {r['status']}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--case", nargs="+", default=["cornell-box-quick", "door-gap-quick"])
    p.add_argument("--oracle", default=None, help="refinement oracle (default: the case's, bf)")
    p.add_argument("--eps", type=float, default=None, help="eps (default: the case's, the oracle's default)")
    args = p.parse_args(argv)
    print(f"{'case':<18s} {'import.':<8s} {'oracle':<8s} {'eps':<9s} {'leaves':>8s} {'links':>9s} {'solve_s':>8s} "
          f"{'imp_s':>6s} {'swps':>5s} {'dE_mean':>7s} {'dE_p95':>7s} {'lum':>7s}  status")
    for name in args.case:  # cases
        run(name, oracle=args.oracle, eps=args.eps)
    return 0


if __name__ == "__main__":
    sys.exit(main())
