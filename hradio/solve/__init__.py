"""Solvers of the radiosity equation B_i = E_i + rho_i sum_j F_ij B_j (per RGB channel).

``SOLVE_METHODS`` maps a method name to its solver; :func:`solve` validates the name and
dispatches. ``dense`` (:mod:`hradio.solve.dense`) is the classic all-pairs method, kept as the
oracle the hierarchical solver is tested against; ``hierarchical``
(:mod:`hradio.solve.hierarchical`, Hanrahan et al. 1991) is the default.
"""

from __future__ import annotations

from .dense import solve_dense
from .hierarchical import solve_hierarchical

SOLVE_METHODS = {"hierarchical": solve_hierarchical, "dense": solve_dense}
DEFAULT_METHOD = "hierarchical"


def validate_method(method: str, methods: dict, what: str = "method") -> str:
    """Return ``method`` if it names an entry of ``methods``, else raise a helpful ValueError."""
    if method not in methods:
        raise ValueError(f"unknown {what} {method!r}; choose one of: {', '.join(sorted(methods))}")
    return method


def solve(scene, method: str | None = None, **options):
    """Solve the radiosity of ``scene`` (a :class:`hradio.Scene`) with ``method``.

    Parameters
    ----------
    scene : hradio.Scene
    method : str, optional
        A key of :data:`SOLVE_METHODS`; the default is :data:`DEFAULT_METHOD`.
    **options
        Keyword-only options of the chosen solver (see its docstring).

    Returns
    -------
    hradio.Solution
    """
    method = validate_method(method or DEFAULT_METHOD, SOLVE_METHODS)
    return SOLVE_METHODS[method](scene, **options)
