"""Error metrics between a hradio result and its Mitsuba reference.

Images are linear RGB radiance [W/(m^2 sr)], shape ``(H, W, 3)``; element values are radiosity
B [W/m^2], shape ``(n_elements, 3)``. Every metric states its formula and convention here and in
its docstring:

- **CIEDE2000** (Sharma, Wu and Dalal 2005, "The CIEDE2000 color-difference formula:
  implementation notes, supplementary test data, and mathematical observations", Color Research
  and Application 30(1)), computed by colour-science (``colour.delta_E(method="CIE 2000")``) on
  CIELAB values of the linear sRGB images (``colour.RGB_to_XYZ(rgb, "sRGB")`` with linear input,
  then ``colour.XYZ_to_Lab`` with the sRGB white point, D65).

  *Exposure* (one normalisation, applied identically to both images): both images are divided
  by the same white level ``w = Y_p / WHITE_LUMINANCE``, where ``Y_p`` is the
  ``WHITE_PERCENTILE``-th percentile of the *reference's* relative luminance
  Y = 0.2126 R + 0.7152 G + 0.0722 B (Rec. 709 / sRGB primaries) over its unmasked pixels. So
  the reference's 99th percentile maps to Y = 0.8 (L* = 91.6), leaving headroom below display
  white (Y = 1, L* = 100).

  *Mask* (pixels excluded from every image metric): (a) pixels whose filter footprint sees a
  directly visible emitter (supplied by the caller, see
  :func:`validation.references.emitter_mask`): they are far above white and their edges carry the
  anti-aliasing noise of the light's outline rather than any radiosity error; (b) pixels where the
  normalised reference's luminance exceeds 1 ("saturated": L* > 100, where CIELAB is not
  calibrated and a display clips).

- **relMSE** (relative mean squared error, as in Rousselle et al. 2011 and the denoising
  literature): ``mean((a - b)^2 / (b^2 + eps))`` over unmasked pixels and channels, with
  ``eps = 1e-2`` on the exposure-normalised images (so eps is 1 % of display white squared).
- **SMAPE** (symmetric mean absolute percentage error): ``mean(2 |a - b| / (|a| + |b|))``, with
  0/0 counted as 0; range [0, 2].
- **Mean luminance ratio**: ``mean(Y(a)) / mean(Y(b))`` over the unmasked pixels (the same pixels
  as every other image metric), and the **luminance error** ``|ratio - 1|`` that a tolerance
  bounds. Unlike CIEDE2000 it has a sign and averages the reference's per-pixel noise away (by
  1/sqrt(pixels)), so it measures how much light reaches what the sensor sees: a solution that
  loses the light coming through a small opening shows as a ratio below 1.
- **Element error**: relative luminance error ``|Y(a) - Y(b)| / max(Y(b), f)`` per element, with
  f = 1 % of the reference's area-weighted mean luminance, summarised as the area-weighted mean
  and the area-weighted 95th percentile.
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Rec. 709 / sRGB luminance weights of linear RGB (IEC 61966-2-1).
LUMINANCE_WEIGHTS = np.array([0.2126, 0.7152, 0.0722])
#: Percentile of the reference's luminance (unmasked pixels) that sets the white level.
WHITE_PERCENTILE = 99.0
#: Luminance that the white level maps to after normalisation (L* = 91.6).
WHITE_LUMINANCE = 0.8
#: Normalised reference luminance above which a pixel is "saturated" and masked (L* > 100).
SATURATION = 1.0
#: Floor of the element error's denominator, as a fraction of the mean reference luminance.
ELEMENT_FLOOR = 0.01
#: The eps of relMSE, in units of normalised (display-white = 1) radiance squared.
RELMSE_EPS = 1e-2


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Relative luminance Y = 0.2126 R + 0.7152 G + 0.0722 B of linear sRGB, over the last axis."""
    return np.asarray(rgb, dtype=np.float64) @ LUMINANCE_WEIGHTS


def linear_srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """CIELAB (D65) of linear sRGB values (last axis RGB), via colour-science."""
    import colour

    xyz = colour.RGB_to_XYZ(np.asarray(rgb, dtype=np.float64), "sRGB")
    return colour.XYZ_to_Lab(xyz, colour.RGB_COLOURSPACES["sRGB"].whitepoint)


def delta_e_2000(lab_a: np.ndarray, lab_b: np.ndarray) -> np.ndarray:
    """CIEDE2000 colour difference of CIELAB values (last axis L*, a*, b*), Sharma et al. 2005.

    kL = kC = kH = 1 (reference conditions).
    """
    import colour

    return np.asarray(colour.delta_E(lab_a, lab_b, method="CIE 2000"), dtype=np.float64)


def relmse(a: np.ndarray, b: np.ndarray, *, eps: float = RELMSE_EPS) -> float:
    """Relative MSE of ``a`` against the reference ``b``: mean((a - b)^2 / (b^2 + eps))."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    return float(np.mean((a - b) ** 2 / (b**2 + eps)))


def smape(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric MAPE: mean(2 |a - b| / (|a| + |b|)), 0/0 counted as 0; in [0, 2]."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    denominator = np.abs(a) + np.abs(b)
    ratio = np.divide(2.0 * np.abs(a - b), denominator, out=np.zeros_like(denominator),
                      where=denominator > 0)
    return float(np.mean(ratio))


def weighted_percentile(values: np.ndarray, weights: np.ndarray, q: float) -> float:
    """The q-th percentile (0..100) of ``values`` under ``weights``: the smallest value whose
    cumulative weight reaches q % of the total (inverse of the weighted empirical CDF)."""
    values = np.asarray(values, dtype=np.float64).ravel()
    weights = np.asarray(weights, dtype=np.float64).ravel()
    order = np.argsort(values)
    cumulative = np.cumsum(weights[order])
    index = np.searchsorted(cumulative, q / 100.0 * cumulative[-1], side="left")
    return float(values[order][min(index, values.size - 1)])


@dataclasses.dataclass
class ImageMetrics:
    """Image comparison of ``image`` against ``reference`` (see the module docstring)."""

    delta_e_mean: float
    delta_e_median: float
    delta_e_p95: float
    relmse: float
    smape: float
    #: mean Y(image) / mean Y(reference) over the unmasked pixels.
    luminance_ratio: float
    #: |luminance_ratio - 1|.
    luminance_error: float
    #: The white level both images were divided by [W/(m^2 sr)].
    white_level: float
    #: Fraction of pixels excluded (emitters and saturated).
    masked_fraction: float
    #: (H, W) CIEDE2000 per pixel, NaN where masked.
    delta_e_map: np.ndarray = dataclasses.field(repr=False)

    def summary(self) -> dict:
        """The scalar fields, for JSON."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if f.name != "delta_e_map"}


def image_metrics(image: np.ndarray, reference: np.ndarray, *,
                  emitter_mask: np.ndarray | None = None) -> ImageMetrics:
    """CIEDE2000 (mean, median, p95), relMSE, SMAPE and the mean luminance ratio of ``image``
    against ``reference``.

    Parameters
    ----------
    image, reference : (H, W, 3) linear RGB radiance [W/(m^2 sr)]
    emitter_mask : (H, W) bool, optional
        True where a directly visible emitter reaches the pixel; excluded. Default: none.

    Both images are divided by one white level from the reference and the saturated pixels of
    the reference are excluded too (module docstring). Raises ``ValueError`` on shape mismatch
    or when nothing is left to compare.
    """
    image = np.asarray(image, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if image.shape != reference.shape or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image_metrics needs two (H, W, 3) images of one size; got "
                         f"{image.shape} and {reference.shape}.")
    keep = np.ones(reference.shape[:2], dtype=bool)
    if emitter_mask is not None:
        keep &= ~np.asarray(emitter_mask, dtype=bool)
    if not keep.any():
        raise ValueError("image_metrics: every pixel is masked as an emitter; nothing to compare.")
    y_white = np.percentile(luminance(reference[keep]), WHITE_PERCENTILE)
    if not y_white > 0:
        raise ValueError("image_metrics: the reference is black outside emitters; no exposure "
                         "can be set.")
    white_level = float(y_white / WHITE_LUMINANCE)
    a = image / white_level
    b = reference / white_level
    keep &= ~(luminance(b) > SATURATION)
    delta_e = np.full(keep.shape, np.nan)
    delta_e[keep] = delta_e_2000(linear_srgb_to_lab(a[keep]), linear_srgb_to_lab(b[keep]))
    values = delta_e[keep]
    ratio = float(luminance(a[keep]).mean() / luminance(b[keep]).mean())
    return ImageMetrics(
        delta_e_mean=float(values.mean()),
        delta_e_median=float(np.median(values)),
        delta_e_p95=float(np.percentile(values, 95)),
        relmse=relmse(a[keep], b[keep]),
        smape=smape(a[keep], b[keep]),
        luminance_ratio=ratio,
        luminance_error=abs(ratio - 1.0),
        white_level=white_level,
        masked_fraction=float(1.0 - keep.mean()),
        delta_e_map=delta_e,
    )


@dataclasses.dataclass
class ElementMetrics:
    """Per-element relative luminance error, area weighted (see :func:`element_metrics`)."""

    mean: float
    p95: float
    max: float
    #: (n_elements,) relative errors.
    errors: np.ndarray = dataclasses.field(repr=False)

    def summary(self) -> dict:
        return {"mean": self.mean, "p95": self.p95, "max": self.max}


def element_metrics(radiosity: np.ndarray, reference: np.ndarray, areas: np.ndarray, *,
                    floor: float = ELEMENT_FLOOR) -> ElementMetrics:
    """Relative luminance error per element, e_i = |Y(B_i) - Y(B_ref,i)| / max(Y(B_ref,i), f).

    ``radiosity`` and ``reference`` are (n, 3) RGB (or (n,) already luminance); ``areas`` the
    element areas. The floor f = ``floor`` x the area-weighted mean reference luminance keeps
    nearly black elements (hidden under a block, behind a light that touches the ceiling) from
    dominating with huge relative errors of tiny absolute ones: below 1 % of the scene's mean an
    element's error counts relative to that 1 %. Returns the area-weighted mean
    sum(A_i e_i) / sum(A_i), the area-weighted 95th percentile (:func:`weighted_percentile`) and
    the maximum. ValueError if the reference is black everywhere.
    """
    y = np.asarray(radiosity, dtype=np.float64)
    y_ref = np.asarray(reference, dtype=np.float64)
    if y.ndim == 2:
        y, y_ref = luminance(y), luminance(y_ref)
    areas = np.asarray(areas, dtype=np.float64)
    if not (y.shape == y_ref.shape == areas.shape):
        raise ValueError(f"element_metrics: shapes differ: {y.shape}, {y_ref.shape}, "
                         f"{areas.shape}.")
    level = floor * float(np.sum(areas * y_ref) / np.sum(areas))
    if not (y_ref.max() > 0 and level >= 0):
        raise ValueError("element_metrics: the reference is black on every element.")
    denominator = np.maximum(y_ref, level)
    lit = denominator > 0
    errors = np.abs(y[lit] - y_ref[lit]) / denominator[lit]
    w = areas[lit]
    return ElementMetrics(
        mean=float(np.sum(w * errors) / np.sum(w)),
        p95=weighted_percentile(errors, w, 95.0),
        max=float(errors.max()),
        errors=errors,
    )


def area_weighted_mean(values: np.ndarray, areas: np.ndarray, groups: np.ndarray,
                       n_groups: int) -> np.ndarray:
    """Area-weighted average of ``values`` ((n,) or (n, c)) per group id in [0, n_groups);
    NaN for an empty group."""
    values = np.asarray(values, dtype=np.float64)
    areas = np.asarray(areas, dtype=np.float64)
    weighted = values * (areas if values.ndim == 1 else areas[:, None])
    total = np.zeros((n_groups,) + values.shape[1:])
    np.add.at(total, groups, weighted)
    area = np.bincount(groups, weights=areas, minlength=n_groups)
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / (area if values.ndim == 1 else area[:, None])
