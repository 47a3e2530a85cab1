"""Anderson acceleration of the radiosity sweeps (a fixed-point iteration x = g(x)).

A Jacobi sweep of B = E + rho F B converges like (rho F)^k: the error shrinks per sweep by the
spectral radius r of rho F, close to the largest reflectance in a closed room, so a bright
enclosure (a lamp holder of reflectance 0.999 in the modern hall) needs thousands of sweeps.
Anderson mixing (Anderson 1965; Walker & Ni 2011, "Anderson acceleration for fixed-point
iterations", SIAM J. Numer. Anal. 49(4), their Algorithm AA with depth m) takes the next iterate
as the combination of the last m + 1 sweep outputs whose residuals f = g(x) - x combine to the
smallest one:

    gamma = argmin || f_k - dF gamma ||_2,     x_{k+1} = g(x_k) - dG gamma,

dF and dG the differences of successive residuals and sweep outputs. For a linear map it is
equivalent to GMRES on (I - rho F) x = E (Walker & Ni, Theorem 2.2), so it converges in far
fewer sweeps than Jacobi; the cluster transfers make the map mildly nonlinear, which Anderson
mixing tolerates. Safeguards: the least-squares problem is solved with a relative cut-off on
small singular values; an iterate is clipped to ``lower`` (B >= E: irradiance is never
negative); when a residual grows more than ``RESTART_GROWTH`` times over the one before, the
mixed step is thrown away (plain step g(x) instead) and the history restarts; after
``MAX_RESTARTS`` restarts in a row the mixer gives plain sweeps only (Jacobi, which converges
wherever the map is a contraction).

Everything is whole-array numpy: the sweep vector (leaves x channels) and an (n, m) history.
"""

from __future__ import annotations

import numpy as np

#: Mixing depth m (previous sweeps combined).
DEPTH = 6
#: Restart the history when the residual norm exceeds this many times the one before.
RESTART_GROWTH = 2.0
#: Restarts in a row after which only plain sweeps are taken.
MAX_RESTARTS = 3
#: Relative cut-off of singular values in the least-squares problem.
RCOND = 1e-10


class Anderson:
    """Anderson mixer for x = g(x) on flat float64 vectors; :meth:`step` returns x_{k+1}."""

    def __init__(self, *, depth: int = DEPTH, lower: np.ndarray | None = None):
        if depth < 1:
            raise ValueError(f"Anderson depth must be >= 1, got {depth!r}")
        self.depth = int(depth)
        self.lower = lower
        self.restarts = 0
        self._in_a_row = 0
        self.plain = False  # True once mixing has been given up
        self._prev = np.inf
        self._reset()

    def _reset(self):
        self._last = None  # (f, g(x)) of the last step: f = g(x) - x its residual
        self._df = []  # successive differences of the residuals, f_j+1 - f_j, the last depth
        self._dg = []  # and of the outputs g(x_j), each computed once

    def step(self, x: np.ndarray, gx: np.ndarray) -> np.ndarray:
        f = gx - x
        norm = float(np.linalg.norm(f))
        grew = not norm <= RESTART_GROWTH * self._prev  # also true for a non-finite residual
        self._prev = norm
        if grew and self._last is not None:  # the last mixed step went wrong: restart from the plain step
            self.restarts += 1
            self._in_a_row += 1
            self.plain |= self._in_a_row >= MAX_RESTARTS
            self._reset()
            return self._clip(gx.copy())
        if not grew and self._df:  # a mixed step that worked
            self._in_a_row = 0
        if self.plain:
            return self._clip(gx.copy())
        if self._last is not None:
            self._df.append(f - self._last[0])
            self._dg.append(gx - self._last[1])
        self._last = (f, gx)
        if len(self._df) > self.depth:
            self._df.pop(0)
            self._dg.pop(0)
        if not self._df:
            return self._clip(gx.copy())
        # dF column-major: the least-squares solver copies its matrix into column-major order,
        # column by column, which is then a contiguous copy (the same values, so the same gamma)
        dF = np.empty((len(f), len(self._df)), order="F")
        for j, column in enumerate(self._df):  # over the history (at most depth columns)
            dF[:, j] = column
        dG = np.stack(self._dg, axis=1)  # row-major: dG @ gamma sums each row's products as before
        gamma = np.linalg.lstsq(dF, f, rcond=RCOND)[0]
        return self._clip(gx - dG @ gamma)

    def _clip(self, out):
        if self.lower is not None:
            np.maximum(out, self.lower, out=out)
        return out
