"""Name checks against the registries (solvers, form factor methods, refinement oracles)."""

from __future__ import annotations

import pytest

from hradio.registry import check_choice


def test_check_choice_returns_the_name_or_lists_the_choices():
    # Expected: a registered name comes back unchanged; anything else (a misspelling, a
    # non-string) raises a ValueError naming it and every choice, sorted and quoted.
    choices = {"zeta": 1, "alpha": 2}
    assert check_choice("zeta", choices, "thing") == "zeta"
    with pytest.raises(ValueError, match=r"^unknown thing 'beta'; choose one of: 'alpha', 'zeta'$"):
        check_choice("beta", choices, "thing")
    with pytest.raises(ValueError, match=r"unknown thing \['alpha'\]"):
        check_choice(["alpha"], choices, "thing")
