"""Hierarchical radiosity's element hierarchy and the light transport over it.

Hanrahan, Salzman & Aupperle (1991), "A rapid hierarchical radiosity algorithm". One module
per concept:

- :mod:`~hradio.hierarchy.tree`: the element trees (four-way splits of each patch) as flat arrays;
- :mod:`~hradio.hierarchy.nodes`: :class:`Hierarchy`, the node arrays (geometry, radiosity,
  exposure) grown by refinement;
- :mod:`~hradio.hierarchy.links`: element links receiver <- source and their evaluation;
- :mod:`~hradio.hierarchy.refinement`: the oracle-driven refinement of the links;
- :mod:`~hradio.hierarchy.gather`: the irradiance gathered over the links;
- :mod:`~hradio.hierarchy.pushpull`: push (irradiance down) and pull (radiosity up);
- :mod:`~hradio.hierarchy.sweep`: one Jacobi sweep (gather, push, leaf update);
- :mod:`~hradio.hierarchy.closure`: the furnace probe and each leaf's closure;
- :mod:`~hradio.hierarchy.final_gather`: every leaf's own gather over its ancestors' links.

The solver that drives them is :func:`hradio.solvers.hierarchical.solve_hierarchical`.
"""

from __future__ import annotations

from .links import LINK_QUADRATURE, Links, evaluate_links
from .nodes import Hierarchy
from .tree import ElementTree, child_slot, locate, uniform_elements, uniform_tree

__all__ = ["LINK_QUADRATURE", "ElementTree", "Hierarchy", "Links", "child_slot", "evaluate_links", "locate",
           "uniform_elements", "uniform_tree"]
