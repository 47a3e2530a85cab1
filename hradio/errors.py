"""Exceptions and warnings that hradio raises.

Every error that reaches a user names the file, the object and the fix. One type per class of
fault: the scene (:class:`SceneError`, :class:`UnsupportedError`), an option
(:class:`OptionError`; a wrong *type* is Python's TypeError), an output path
(:class:`OutputError`), a solution file (:class:`SolutionFileError`), a checkpoint
(:class:`CheckpointError`), memory (:class:`MemoryBudgetError`), the backend
(:class:`BackendError`), and a failure during an accepted run (:class:`RunError`). The command line exits 2 for the input faults, 1 for a failed run. Nothing
here computes physics; it only names the ways input can be wrong.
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


class OptionError(HradioError, ValueError):
    """An option or argument has a value hradio cannot use (``eps=-1``, ``n_rays=0``, ``spp=0``);
    the message names the option, the value and the range it must be in."""


class OutputError(HradioError, ValueError):
    """An output file cannot be written: wrong extension, a name too long for the file system, a
    folder that cannot be written. Checked before any work starts."""


class SolutionFileError(HradioError, ValueError):
    """A file is not a readable hradio solution: truncated, corrupt, another format, or holding
    values no solve can produce (NaN radiosity, indices out of range)."""


class CheckpointError(HradioError, ValueError):
    """A checkpoint cannot be resumed: written for another scene or other options, or not a
    readable hradio checkpoint (:mod:`hradio.solvers.checkpoint`)."""


class RunError(HradioError, RuntimeError):
    """A run failed after its input was accepted (a non-finite image, say): a fault of hradio or
    of the machine, not of the input; the command line exits with status 1."""


class MemoryBudgetError(HradioError, MemoryError):
    """A requested solve would need more memory than allowed; the message says how much."""


class HradioWarning(UserWarning):
    """A lossy but recoverable mapping (a non-diffuse BSDF mapped to an albedo, a clamped value)."""
