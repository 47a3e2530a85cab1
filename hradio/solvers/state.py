"""What a solver hands its callback after every sweep, and the stopping test it applies.

Stopping test (all solvers): after sweep k, with B^(k) the radiosity,
``residual_k = max|B^(k) - B^(k-1)| / max|B^(k)|`` over all elements and channels; the solve has
converged when ``residual_k <= rtol``. For a Jacobi or Gauss-Seidel sweep with spectral radius
r < 1 the remaining error is at most ``residual_k * r / (1 - r)`` relative to max B.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class SolverState:
    """Passed to ``callback(state)`` after each sweep; return True from the callback to stop."""

    iteration: int
    radiosity: np.ndarray
    residual: float
    phase: str = "solve"


def relative_change(new: np.ndarray, old: np.ndarray) -> float:
    scale = float(np.max(np.abs(new))) if new.size else 0.0
    if scale == 0.0:
        return 0.0
    return float(np.max(np.abs(new - old))) / scale


def check_stopping(rtol, max_iterations) -> None:
    """Validate the stopping options every solver takes: rtol a finite number > 0,
    max_iterations an integer >= 1 (:mod:`hradio.checks`)."""
    from .. import checks

    checks.integer("max_iterations", max_iterations, low=1)
    checks.real("rtol", rtol, low=0.0, hint=" (the relative change of B that ends the sweeps)")
