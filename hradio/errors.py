"""Exceptions and warnings that hradio raises.

Every error that reaches a user names the file, the object and the fix. Nothing here computes
physics; it only names the ways input can be wrong.
"""

from __future__ import annotations


class HradioError(Exception):
    """Base class of every error hradio raises on purpose."""


class BackendError(HradioError):
    """drjit/Mitsuba cannot run here (no usable LLVM or CUDA backend)."""


class SceneError(HradioError, ValueError):
    """The scene cannot be imported: missing file, malformed XML, bad geometry or material."""


class UnsupportedError(SceneError):
    """The scene uses a feature radiosity cannot represent (a non-area emitter, a non-diffuse BSDF
    under ``non_diffuse="error"``)."""


class MemoryBudgetError(HradioError, MemoryError):
    """A requested solve would need more memory than allowed; the message says how much."""


class HradioWarning(UserWarning):
    """A lossy but recoverable mapping (a non-diffuse BSDF mapped to an albedo, a clamped value)."""
