"""Validation of hradio against Mitsuba path-traced references of the same Scene.

- :mod:`validation.metrics`: CIEDE2000, relMSE, SMAPE, element errors;
- :mod:`validation.references`: :func:`reference` (image) and :func:`element_reference`
  (per-element radiosity), cached on disk;
- :mod:`validation.portal`: the path tracer with portal sampling, for rooms lit through a gap;
- :mod:`validation.scenes`: generated and converted scenes, built into a cache;
- :mod:`validation.cases`: the cases and their tolerances; :mod:`validation.runner` runs them,
  :mod:`validation.report` writes the report, :mod:`validation.sweep` plots error against time;
- ``python -m validation run|references|sweep`` (:mod:`validation.__main__`).
"""

from .references import element_reference, emitter_mask, reference

__all__ = ["element_reference", "emitter_mask", "reference"]
