"""Output files: OpenEXR (linear float32 radiance), PNG previews, PLY meshes, text, and the
sanitiser that makes metadata JSON-serialisable (:func:`json_safe`).

Every writer is atomic (:func:`atomic_path`): it writes a temporary file in the target's folder
and renames it into place, so a failed run never leaves a half-written file behind.

PNG previews apply an exposure of 2^``exposure`` to the linear radiance, then the sRGB transfer
function (IEC 61966-2-1), then quantise to 8 bits.
"""

from __future__ import annotations

import contextlib
import math
import os
import pathlib
import tempfile

import numpy as np


@contextlib.contextmanager
def atomic_path(path, suffix: str | None = None):
    """Yield a temporary path beside ``path``; rename it onto ``path`` if the block succeeds.

    The temporary file is made by :func:`tempfile.mkstemp` in ``path``'s folder (created if
    missing), named ``.<name>.<random><suffix>`` (``suffix`` defaults to ``path``'s own). On
    success it gets the mode a plain ``open`` would give (0666 less the umask, not mkstemp's
    0600) and replaces ``path`` in one rename; if the block (or the rename) raises, the temporary
    file is removed and ``path`` is left as it was. Every file hradio and its validation write
    goes through here.
    """
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; give outputs the usual mode
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_path`)."""
    with atomic_path(path, ".tmp") as tmp:
        with open(tmp, "w", encoding="utf-8") as f:
            f.write(text)


def json_safe(value, *, keep_nonfinite: bool = False, other=str):
    """``value`` as plain Python that :func:`json.dumps` takes: dicts (keys made ``str``), lists
    and tuples (as lists) and numpy arrays (as nested lists) walked; numpy scalars to Python
    numbers; str, int, float, bool and None kept; any other object to ``other(obj)``.

    ``keep_nonfinite=False`` maps NaN and the infinities to None, so the JSON is strict (the
    validation outputs); ``True`` keeps them, so metadata that ``json.dumps`` writes as ``NaN`` /
    ``Infinity`` reads back the same (the solution file). ``other``: ``str`` (default) or
    ``repr`` (the solution file keeps an option's repr).
    """

    def walk(x):
        if isinstance(x, dict):
            return {str(k): walk(v) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return [walk(v) for v in x]
        if isinstance(x, np.ndarray):
            return walk(x.tolist())
        if isinstance(x, np.generic):
            return walk(x.item())
        if isinstance(x, float) and not keep_nonfinite and not math.isfinite(x):
            return None
        if isinstance(x, (str, int, float, bool)) or x is None:
            return x
        return other(x)

    return walk(value)


def _check_image(image) -> np.ndarray:
    img = np.asarray(image, dtype=np.float32)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) RGB image, got shape {img.shape}")
    return np.ascontiguousarray(img)


def write_exr(path, image) -> None:
    """Write a linear (H, W, 3) float32 RGB image as OpenEXR (ZIP compression)."""
    import OpenEXR

    img = _check_image(image)
    with atomic_path(path, ".exr") as tmp:
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, {"RGB": img}) as f:
            f.write(tmp)


def read_exr(path) -> np.ndarray:
    """Read an RGB OpenEXR file as (H, W, 3) float32."""
    import OpenEXR

    path = pathlib.Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such EXR file")
    with OpenEXR.File(str(path)) as f:
        ch = f.channels()
        if "RGB" in ch:
            return np.array(ch["RGB"].pixels, dtype=np.float32)
        try:
            return np.stack([np.asarray(ch[c].pixels, dtype=np.float32) for c in "RGB"], axis=-1)
        except KeyError:
            raise ValueError(f"{path}: no R, G, B channels (has {', '.join(ch)})") from None


def srgb_encode(linear) -> np.ndarray:
    """The sRGB transfer function (IEC 61966-2-1) of linear values in [0, 1]."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def write_png(path, image, *, exposure: float = 0.0) -> None:
    """Write an 8-bit sRGB PNG preview of a linear image, scaled by 2^exposure first."""
    import mitsuba as mi

    from .backend import ensure_variant

    ensure_variant()
    img = _check_image(image) * np.float32(2.0**exposure)
    rgb8 = np.round(srgb_encode(img) * 255.0).astype(np.uint8)
    with atomic_path(path, ".png") as tmp:
        mi.Bitmap(rgb8, mi.Bitmap.PixelFormat.RGB).write(tmp)


def write_ply(path, vertices, faces, vertex_values, *, exposure: float = 0.0) -> None:
    """Binary little-endian PLY: float32 x, y, z; float32 radiosity_r/g/b [W/m^2] and uchar
    red/green/blue (sRGB preview of the radiance B / pi, scaled by 2^exposure); int32 faces."""
    v = np.asarray(vertices, dtype=np.float32)
    f = np.asarray(faces, dtype=np.int32)
    b = np.asarray(vertex_values, dtype=np.float32)
    rgb8 = np.round(srgb_encode(b / np.pi * 2.0**exposure) * 255).astype(np.uint8)
    vdt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("radiosity_r", "<f4"), ("radiosity_g", "<f4"),
                    ("radiosity_b", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    vert = np.empty(len(v), dtype=vdt)
    for k, name in enumerate("xyz"):
        vert[name] = v[:, k]
    for k, c in enumerate("rgb"):
        vert[f"radiosity_{c}"] = b[:, k]
    for k, name in enumerate(("red", "green", "blue")):
        vert[name] = rgb8[:, k]
    fdt = np.dtype([("n", "u1"), ("i", "<i4", (3,))])
    face = np.empty(len(f), dtype=fdt)
    face["n"] = 3
    face["i"] = f
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment hradio radiosity solution\n"
        f"element vertex {len(v)}\nproperty float x\nproperty float y\nproperty float z\n"
        "property float radiosity_r\nproperty float radiosity_g\nproperty float radiosity_b\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    with atomic_path(path, ".ply") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(header.encode("ascii"))
            fh.write(vert.tobytes())
            fh.write(face.tobytes())
