"""Form factors between two polygons: the registry of methods and the public numpy API.

``form_factor(receiver, source, method=...)`` returns F from the receiver polygon to the source
polygon (dimensionless, in [0, 1]): the fraction of the energy leaving the receiver, as a
Lambertian emitter, that arrives at the source; F_rs = 1/A_r int int cos cos / (pi r^2).
Reciprocity: A_r F_rs = A_s F_sr.

Methods (:data:`FORM_FACTOR_METHODS`, checked by :func:`validate_method`):

- ``"analytic"``: the point-to-polygon closed form integrated over the receiver by adaptive
  quadrature (:mod:`hradio.formfactor.quadrature`); relative accuracy ``rtol`` (default 1e-9;
  measured: better than 1e-8 on Howell's C-11 and C-14). With a ``scene``, each receiver point's
  closed-form value is weighted by its visible fraction of the source
  (:mod:`hradio.formfactor.occlusion`).
- ``"monte_carlo"``: a seeded estimate with ``samples`` point pairs and its standard error
  (:mod:`hradio.formfactor.montecarlo`); with a ``scene``, each pair is a shadow ray.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..registry import check_choice
from .montecarlo import monte_carlo_form_factor
from .occlusion import occluded_form_factor
from .polygon import is_convex, newell_normal, validate_polygon
from .quadrature import REFERENCE_RTOL, analytic_form_factor

#: Default number of samples (point pairs, or shadow rays) of the sampled estimates.
DEFAULT_SAMPLES = 1 << 16


def _require_convex(polygon: np.ndarray, name: str, what: str) -> None:
    normal = newell_normal(polygon)
    if not is_convex(polygon, normal / np.linalg.norm(normal)):
        raise ValueError(
            f"{name} polygon is not convex, which {what} cannot sample; split it into convex "
            "pieces (or use method='analytic' without a scene)."
        )


def _analytic(receiver, source, *, visibility, samples, seed, rtol):
    if visibility is None:
        return analytic_form_factor(receiver, source, rtol=rtol)
    _require_convex(source, "source", "method='analytic' with a scene")
    return occluded_form_factor(receiver, source, visibility, samples=samples, seed=seed)


def _monte_carlo(receiver, source, *, visibility, samples, seed, rtol):
    _require_convex(receiver, "receiver", "method='monte_carlo'")
    _require_convex(source, "source", "method='monte_carlo'")
    return monte_carlo_form_factor(
        receiver, source, samples=samples, seed=seed, visibility=visibility
    )


#: name -> function ``(receiver, source, *, visibility, samples, seed, rtol) -> (F, error)``.
FORM_FACTOR_METHODS: dict[str, Callable] = {
    "analytic": _analytic,
    "monte_carlo": _monte_carlo,
}


def validate_method(method: str, methods: dict = FORM_FACTOR_METHODS, what: str = "form factor") -> str:
    """Return ``method`` if it names an entry of ``methods``, else raise a ValueError listing them
    (:func:`hradio.registry.check_choice`)."""
    return check_choice(method, methods, f"{what} method")


def _visibility_of(scene):
    """A shadow-ray tester for ``scene``: the object itself if it has ``visible``, else
    :class:`hradio.visibility.Visibility` built on it."""
    if scene is None or hasattr(scene, "visible"):
        return scene
    from ..visibility import Visibility

    return Visibility(scene)


def form_factor_with_error(
    receiver,
    source,
    *,
    method: str = "analytic",
    scene=None,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
    rtol: float = REFERENCE_RTOL,
) -> tuple[float, float]:
    """F from ``receiver`` to ``source`` and its error estimate; see :func:`form_factor`.

    The error is the quadrature's error estimate (``"analytic"`` without a scene), or a standard
    error (``"monte_carlo"``, and ``"analytic"`` with a scene).
    """
    validate_method(method)
    r = validate_polygon(receiver, "receiver")
    s = validate_polygon(source, "source")
    if int(samples) < 1:
        raise ValueError(f"samples must be a positive integer, got {samples!r}.")
    return FORM_FACTOR_METHODS[method](
        r, s, visibility=_visibility_of(scene), samples=int(samples), seed=int(seed), rtol=float(rtol)
    )


def form_factor(receiver, source, **options) -> float:
    """Form factor from polygon ``receiver`` to polygon ``source`` (dimensionless, in [0, 1]):
    :func:`form_factor_with_error` without the error; the keyword options are its own.

    Parameters
    ----------
    receiver, source : (k, 3) array
        Planar polygons, corners counter-clockwise about the front normal. Validated: at least
        3 finite corners, non-zero area, planar within 1e-6 of the diameter (ValueError naming
        the polygon and the fix otherwise).
    method : {"analytic", "monte_carlo"}, default "analytic"
        See :data:`FORM_FACTOR_METHODS`.
    scene : optional
        Occluders: a :class:`hradio.scene.Scene` (shadow rays through
        :class:`hradio.visibility.Visibility`) or any object with that class's ``visible``
        method. ``None`` (default): unoccluded.
    samples : int, default 65536
        Point pairs (monte_carlo) or shadow rays (with a scene).
    seed : int, default 0
        Seed of the sampled estimates.
    rtol : float, default 1e-9
        Relative tolerance of the analytic quadrature.
    """
    return form_factor_with_error(receiver, source, **options)[0]
