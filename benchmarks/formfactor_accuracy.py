"""Accuracy and cost of the triangle form factor kernels (:mod:`hradio.formfactor.kernels`, the
dense solver's form factors) on nearly folded pairs, by fold angle.

Pairs from ``tests/folded_pairs.py`` (seeded): ``edge`` (a shared edge), ``partial`` (a
T-junction), ``vertex`` (one shared corner) and ``gap`` (the edge fold lifted off the crease by
1e-6 to 1e-2), each turned about the crease to an opening angle drawn log-uniformly within each
band (the normals are 180 degrees minus the opening apart: the bands span 110 to 180 degrees),
then rotated, scaled and moved at random. The reference is that module's double contour integral
in 20-digit mpmath arithmetic (checked there on Howell's C-14 and C-16).

For each kind and band the table gives the max and median relative error of the near-pair
methods ``adaptive`` (the receiver quadrature alone, the default before the fix; since the
cleanup branch its receiver is split under the source's edges first) and
``contour_or_adaptive`` (the default: the contour integral, the adaptive quadrature only where
its estimate misses the tolerance), both measured in this run, and the time per pair of each
(best of 2 warmed-up calls of ``triangle_form_factors`` on the band's pairs) with their ratio.
This benchmark has no Mitsuba counterpart: form factors are not rendered; the ratio compares the
two methods measured back to back. The mpmath reference costs about 0.1 to 1 s per pair.

Run: ``python benchmarks/formfactor_accuracy.py [--pairs 6] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

from _common import ROOT, format_table

sys.path.insert(0, str(ROOT / "tests"))
from folded_pairs import KINDS, contour_reference, folded_pairs  # noqa: E402

#: Opening-angle bands [degrees]; the normals are 180 - angle apart.
BANDS = ((0.001, 0.01), (0.01, 0.1), (0.1, 1.0), (1.0, 10.0), (10.0, 70.0))
METHODS = ("adaptive", "contour_or_adaptive")


def _timed(receivers, sources, method):
    """(F, best seconds of 2 calls after a warm-up) of triangle_form_factors with ``method``."""
    from hradio.formfactor import triangle_form_factors

    with warnings.catch_warnings():  # the adaptive scheme warns of capped levels: counted in F
        warnings.simplefilter("ignore")
        triangle_form_factors(receivers, sources, near_method=method)
        best = float("inf")
        for _ in range(2):
            t0 = time.perf_counter()
            f = triangle_form_factors(receivers, sources, near_method=method)
            best = min(best, time.perf_counter() - t0)
    return f, best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=6, help="pairs per kind and band (default 6)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the pairs (default 0)")
    args = ap.parse_args()
    from hradio.backend import ensure_variant

    ensure_variant()
    rng = np.random.default_rng(args.seed)
    rows = []
    for kind in KINDS:
        for lo, hi in BANDS:
            angles = 10.0 ** rng.uniform(np.log10(lo), np.log10(hi), args.pairs)
            receivers, sources = folded_pairs(rng, args.pairs, kind, angles)
            expected = np.array([contour_reference(r, s) for r, s in zip(receivers, sources)])
            row = [kind, f"{lo:g}-{hi:g}", f"{180 - hi:g}-{180 - lo:g}", f"{expected.min():.2g}"]
            seconds = []
            for method in METHODS:
                f, s = _timed(receivers, sources, method)
                rel = np.abs(f - expected) / expected
                row += [f"{rel.max():.1e}", f"{np.median(rel):.1e}", f"{1e3 * s / args.pairs:.2f}"]
                seconds.append(s)
            rows.append(row + [f"{seconds[0] / seconds[1]:.1f}"])
    header = ["kind", "opening [deg]", "normals [deg]", "min F"]
    for method in METHODS:
        header += [f"{method} max", "median", "ms/pair"]
    print(format_table(header + ["time adaptive / new"], rows))


if __name__ == "__main__":
    main()
