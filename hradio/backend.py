"""Selecting the Mitsuba variant (and so the drjit backend) that hradio computes with.

hradio never hard-codes a backend. ``ensure_variant()`` picks, in order:

1. the variant named by the environment variable ``HRADIO_VARIANT`` (for instance ``cuda_ad_rgb``),
2. ``cuda_ad_rgb`` when drjit finds a CUDA device,
3. ``llvm_ad_rgb`` when drjit's LLVM backend loads a usable libLLVM.

drjit's LLVM backend aborts the whole process ("LLVM ERROR: Cannot select: fmaximum") inside the
first kernel that uses ``dr.maximum``/``dr.minimum`` when it is given libLLVM 15 or 16. The check
here reads the loaded LLVM version *before* any kernel runs and raises :class:`BackendError`
saying exactly what to install, instead of letting the process die far from the cause.
"""

from __future__ import annotations

import os

from .errors import BackendError

#: Oldest libLLVM major version accepted. 15 and 16 abort on ``fmaximum``; 19 is verified.
MIN_LLVM_MAJOR = 17

_FIX = (
    "Install a newer LLVM, e.g. on Debian/Ubuntu `apt-get install -y libllvm19`, "
    "or point drjit at one with DRJIT_LIBLLVM_PATH=/usr/lib/x86_64-linux-gnu/libLLVM.so.19.1 "
    "(set HRADIO_VARIANT=cuda_ad_rgb to use a GPU instead)."
)

_checked: str | None = None


def _llvm_usable() -> tuple[bool, str]:
    import drjit as dr

    if not dr.has_backend(dr.JitBackend.LLVM):
        return False, "drjit found no libLLVM at all."
    version = tuple(dr.detail.llvm_version())
    if version[0] < MIN_LLVM_MAJOR:
        return False, (
            f"drjit loaded libLLVM {'.'.join(map(str, version))}, which aborts inside kernels "
            f"('LLVM ERROR: Cannot select: fmaximum'); hradio needs libLLVM >= {MIN_LLVM_MAJOR}."
        )
    return True, ""


def ensure_variant(variant: str | None = None) -> str:
    """Set (once) and return the Mitsuba variant hradio uses; see the module docstring.

    Raises
    ------
    BackendError
        No JIT backend is usable; the message says what to install or set.
    """
    global _checked
    import mitsuba as mi

    wanted = variant or os.environ.get("HRADIO_VARIANT")
    if _checked is not None and (wanted is None or wanted == _checked):
        if mi.variant() != _checked:
            mi.set_variant(_checked)
        return _checked
    import drjit as dr

    if wanted is None:
        if dr.has_backend(dr.JitBackend.CUDA):
            wanted = "cuda_ad_rgb"
        else:
            ok, why = _llvm_usable()
            if not ok:
                raise BackendError(f"hradio cannot run drjit on this CPU: {why} {_FIX}")
            wanted = "llvm_ad_rgb"
    if wanted not in mi.variants():
        raise BackendError(
            f"Mitsuba variant {wanted!r} (from HRADIO_VARIANT or the caller) is not available; "
            f"this Mitsuba build has {', '.join(mi.variants())}."
        )
    if wanted.startswith("llvm_"):
        ok, why = _llvm_usable()
        if not ok:
            raise BackendError(f"Mitsuba variant {wanted!r} cannot run: {why} {_FIX}")
    elif wanted.startswith("cuda_") and not dr.has_backend(dr.JitBackend.CUDA):
        raise BackendError(f"Mitsuba variant {wanted!r} needs a CUDA GPU, and drjit found none.")
    elif wanted.startswith("scalar_"):
        raise BackendError(
            f"Mitsuba variant {wanted!r} has no array backend; hradio's kernels need a JIT variant "
            "(llvm_ad_rgb or cuda_ad_rgb)."
        )
    mi.set_variant(wanted)
    _checked = wanted
    return wanted
