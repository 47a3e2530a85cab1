"""BF refinement (Hanrahan, Salzman & Aupperle 1991, "A rapid hierarchical radiosity algorithm").

A link r <- s brings the power rho_r F_rs B_s A_r to the receiver [W]. Hanrahan et al. refine a
link when this transfer is large and its form factor estimate unreliable. Here the oracle
estimates the error of that power when the link is kept as it is,

    error_rs = rho_r * A_r * ( max_c B_s[c] * (H_rs spread_rs + H_rs quadrature_error_rs + F0_rs u_rs)
                               + F_rs * spread(B_s) )      [W]

- ``spread_rs``: variation of the unoccluded point form factor F0(x -> s) across the receiver
  (a constant receiver cannot follow it), weighted by the visible fraction H_rs;
- ``u_rs``, the uncertainty of the visible fraction: 1 when 0 < H_rs < 1 (the shadow rays
  disagree: a shadow boundary crosses the pair; visibility is what marks shadows), else
  1 / (n + 2) for n rays that all agree (Laplace's rule of succession: n unanimous rays do not
  prove a pair fully visible or fully hidden). This term is Hanrahan's BF criterion itself: a
  transfer B_s F0_rs A_r that is large compared with eps * P is refined whatever the rays said,
  so a small light seen past a blocker is not lost because a handful of rays all missed it;
- ``spread(B_s)``: max - min radiosity over the source's leaves (a constant source hides it);
- H_rs is the link's ``tested_visibility``: the rays the decision is made from, never the
  independent ones a kept link transports (:mod:`hradio.hierarchy.refinement`);

and refines it when error_rs > eps * P, P the scene's total emitted power (max over channels).
With importance (``receiver_weight``, :mod:`hradio.hierarchy.importance`) error_rs is weighted
by how much its receiver matters to what the sensors see.

Each link's error is bounded, not each element's: an element gathers from many links, and where
they all err the same way (corners, where the receiver's far end sees every neighbour at a grazing
angle) its radiosity can be off by much more than eps. That is the price of the method; the
area-weighted error stays small (tests/test_hierarchical.py measures both on the furnace box).
A per-element bound (threshold relative to each link's share F0_rs) was tried and refines every
link between neighbours down to the minimum area, exhausting memory.

The larger element (by area) is split, as the paper argues, unless it is at the minimum area;
then the other; a link whose two ends are both at the minimum area is kept.
"""

from __future__ import annotations

import numpy as np


def transfer_error(links, node_area, node_reflectance, radiosity, radiosity_spread, *, n_rays,
                   receiver_weight=None) -> np.ndarray:
    """error_rs [W] of every link (the module docstring's estimate), times its receiver's
    ``receiver_weight`` (per node, dimensionless; None: 1), e.g. the sensors' importance
    (:mod:`hradio.hierarchy.importance`)."""
    r, s = links.receiver, links.source
    # the channel maxima per node, then per link (far fewer nodes than links; the same values)
    Bs = radiosity.max(axis=1)[s]
    H = links.tested_visibility  # the rays the decision is made from, not those it transports
    partial = (H > 0) & (H < 1)
    u = np.where(partial, 1.0, 1.0 / (n_rays + 2.0))
    rho = node_reflectance.max(axis=1)[r]
    if receiver_weight is not None:
        rho = rho * receiver_weight[r]
    return rho * node_area[r] * (
        Bs * (H * (links.spread + links.quadrature_error) + links.unoccluded * u)
        + links.unoccluded * H * radiosity_spread.max(axis=1)[s]
    )


def split_ends(links, node_area, can_split, over):
    """(refine, split_receiver): refine the links ``over`` their threshold that have an end
    above the minimum area; split the larger end unless it is at the minimum area."""
    r, s = links.receiver, links.source
    splittable_r = can_split[r]
    splittable_s = can_split[s]
    refine = over & (splittable_r | splittable_s)
    larger_is_receiver = node_area[r] >= node_area[s]
    split_receiver = np.where(splittable_r & splittable_s, larger_is_receiver, splittable_r)
    return refine, split_receiver


class BFOracle:
    """The BF oracle above; returns (refine, split_receiver) masks over the links."""

    name = "bf"
    #: default ``eps``: a fraction of the scene's total emitted power
    default_eps = 1.7e-5
    #: the allowed error is the same for every receiver (the cluster refinement then needs no
    #: receiver radiosity)
    receiver_relative = False

    def allowed_error(self, receiver_radiosity, receiver_area, *, eps, total_power, **_):
        """The power error [W] a link may make: eps P, whatever its receiver."""
        return eps * total_power

    def __call__(self, links, node_area, node_reflectance, radiosity, radiosity_spread, *, eps, total_power, can_split,
                 n_rays, receiver_weight=None, **_):
        err = transfer_error(links, node_area, node_reflectance, radiosity, radiosity_spread, n_rays=n_rays,
                             receiver_weight=receiver_weight)
        self.last_error = err
        return split_ends(links, node_area, can_split, err > eps * total_power)
