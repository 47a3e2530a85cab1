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
    """Validate the stopping options every solver takes."""
    if int(max_iterations) < 1:
        raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
    if not rtol > 0:
        raise ValueError(f"rtol must be > 0, got {rtol!r}")
