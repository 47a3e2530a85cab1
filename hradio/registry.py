"""Checking a name against a registry: the one place that says which names a dict accepts.

hradio picks its solvers, form factor methods and refinement oracles by name from dicts
(``hradio.solvers.SOLVE_METHODS``, ``hradio.formfactor.FORM_FACTOR_METHODS``,
``hradio.refine.REFINE_ORACLES``). A misspelt name should fail at once with a ValueError that
lists what would have worked, worded the same for every registry; :func:`check_choice` does it.
"""

from __future__ import annotations

from .errors import OptionError


def check_choice(name, choices, what: str) -> str:
    """Return ``name`` if it is a string and a key of ``choices``.

    Otherwise raise :class:`~hradio.errors.OptionError` (a ValueError)
    ``"unknown <what> <name!r>; choose one of: <keys>"``, the keys sorted and quoted.
    ``what`` names the kind of thing chosen, e.g. ``"form factor method"``.
    """
    if not isinstance(name, str) or name not in choices:
        valid = ", ".join(repr(c) for c in sorted(choices))
        raise OptionError(f"unknown {what} {name!r}; choose one of: {valid}")
    return name
