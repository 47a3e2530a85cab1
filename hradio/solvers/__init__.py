"""Solvers of the radiosity equation B_i = E_i + rho_i sum_j F_ij B_j (per RGB channel).

``SOLVE_METHODS`` maps a method name to its solver; :func:`hradio.solve` validates the name and
dispatches. ``dense`` (:mod:`hradio.solvers.dense`) is the classic all-pairs method, kept as the
oracle the hierarchical solver is tested against; ``hierarchical``
(:mod:`hradio.solvers.hierarchical`, Hanrahan et al. 1991) is the default. Their options:
:mod:`hradio.solvers.options`; how a solve ends: :mod:`hradio.solvers.status`.
"""

from __future__ import annotations

import dataclasses
import inspect
import os

from ..registry import check_choice
from .dense import solve_dense
from .hierarchical import solve_hierarchical

SOLVE_METHODS = {"hierarchical": solve_hierarchical, "dense": solve_dense}
DEFAULT_METHOD = "hierarchical"


def option_names(method: str) -> frozenset:
    """The keyword options the solver of ``method`` takes: its keyword-only parameters and the
    fields of its options class (``solver.options_class``, where it has one)."""
    solver = SOLVE_METHODS[check_choice(method, SOLVE_METHODS, "method")]
    params = inspect.signature(solver).parameters.values()
    names = {p.name for p in params if p.kind is inspect.Parameter.KEYWORD_ONLY}
    options_class = getattr(solver, "options_class", None)
    if options_class is not None:
        names |= {f.name for f in dataclasses.fields(options_class)}
    return frozenset(names)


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

    Raises
    ------
    TypeError
        ``scene`` is not a :class:`hradio.Scene` (a path must go through
        :func:`hradio.load_scene` first).
    """
    from ..scene import Scene

    if not isinstance(scene, Scene):
        hint = (f"; load it first: hradio.solve(hradio.load_scene({str(scene)!r}))"
                if isinstance(scene, (str, os.PathLike)) else "")
        raise TypeError(f"solve(scene): expected a hradio.Scene, got {type(scene).__name__}{hint}")
    method = check_choice(method or DEFAULT_METHOD, SOLVE_METHODS, "method")
    return SOLVE_METHODS[method](scene, **options)
