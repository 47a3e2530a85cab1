"""BF refinement (Hanrahan, Salzman & Aupperle 1991, "A rapid hierarchical radiosity algorithm").

A link r <- s transfers the power rho_r B_s F_rs A_r to the receiver [W]. Hanrahan et al. refine a
link when the transfer is large and the form factor estimate is unreliable; here the oracle bounds
the *error* of the receiver's reflected power when the link is kept as it is:

    error_rs = rho_r * A_r * ( max_c B_s[c] * (spread_rs + quadrature_error_rs + F_rs * partial_rs)
                               + F_rs * spread(B_s) )

- ``spread_rs``: variation of the point form factor across the receiver (a constant receiver
  cannot follow it);
- ``partial_rs`` = 1 when 0 < H_rs < 1: the shadow rays disagree, a shadow boundary crosses the
  pair (visibility is what marks shadows);
- ``spread(B_s)``: max - min radiosity over the source's children (a constant source hides it).

A link is refined when error_rs > eps * P, P the scene's total emitted power (max over channels):
eps is a fraction of the total power. The larger element (by area) is split, as the paper argues,
unless it is at the minimum area; then the other; a link whose two ends are both at the minimum
area is kept.
"""

from __future__ import annotations

import numpy as np


class BFOracle:
    """The BF oracle above; returns (refine, split_receiver) masks over the links."""

    name = "bf"

    def __call__(self, links, node_area, node_reflectance, radiosity, radiosity_spread, *, eps, total_power,
                 can_split):
        r, s = links.receiver, links.source
        Bs = radiosity[s].max(axis=1)
        partial = (links.visibility > 0) & (links.visibility < 1)
        rho = node_reflectance[r].max(axis=1)
        err = rho * node_area[r] * (
            Bs * (links.spread + links.quadrature_error + links.form_factor * partial)
            + links.form_factor * radiosity_spread[s].max(axis=1)
        )
        splittable_r = can_split[r]
        splittable_s = can_split[s]
        refine = (err > eps * total_power) & (splittable_r | splittable_s)
        larger_is_receiver = node_area[r] >= node_area[s]
        split_receiver = np.where(splittable_r & splittable_s, larger_is_receiver, splittable_r)
        return refine, split_receiver
