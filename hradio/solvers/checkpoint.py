"""Checkpoints of a hierarchical solve: the whole refinement state after a round, written
atomically, and read back to resume a solve that was killed.

A long solve (hours on a building) should not be lost to ``kill -9``, a full machine or a
reboot. With ``checkpoint=FILE`` (:class:`~hradio.solvers.options.HierarchicalOptions`) the
driver (:mod:`hradio.solvers.hierarchical`) writes, after every refinement round and its
sweeps, everything later rounds, the final gather and the solution's stats read: the node
arrays (:meth:`hradio.hierarchy.Hierarchy.state`), the links and their counters
(:meth:`hradio.hierarchy.refinement.Refinement.state`), the clustering with its random
generator (:meth:`hradio.clusters.Clustering.state`), the sweeps' counters, the ray counters and
the driver's own (rounds, initial links, seconds). The file is replaced in one rename
(:func:`hradio.io.atomic_path`), so a kill leaves the last complete checkpoint; the
temporary of a killed write is removed by the next write.

What is not kept is rebuilt on resume: the Mitsuba ray scene (:class:`hradio.visibility.Visibility`),
the exposure sampler (:class:`hradio.exposure.Exposure`) and the oracle. They hold no state
that changes later results: every shadow and exposure ray draws from a PCG32 stream indexed by
the link's (``Refinement.streams``) or the node's id and the seed, never from a running
generator; only their ray counters run on, and those are saved. So a resumed solve ends with
the radiosity of an uninterrupted one bit for bit, and the same stats but the timings.

A checkpoint is keyed by the scene's :meth:`~hradio.scene.Scene.content_hash` and every option
that can change the result (all of them but the checkpoint's own); resuming with another scene
or other options is refused with :class:`~hradio.errors.CheckpointError`, as is a file that is
not a checkpoint. The file is a pickle of plain numpy arrays and dataclasses of them: read only
checkpoints your own runs wrote (unpickling runs code named in the file).
"""

from __future__ import annotations

import dataclasses
import os
import pickle

from ..errors import CheckpointError

#: First entry of every checkpoint file, and the version of its layout.
MAGIC = "hradio-checkpoint"
VERSION = 5  # 2: links carry tested_visibility and redrawn, nodes the lights' direct irradiance;
# 3: links store int32 node ids and float32 error estimates, no form_factor column, and the
# refinement a byte budget; 4: cluster links carry their kernel factor (older files are refused
# with the hint to delete them); 5: the refinement counts its direct-light splits (direct_splits)
#: Options that do not change the result, left out of the key.
NOT_IN_KEY = ("checkpoint", "resume", "checkpoint_seconds")


def key(scene, options) -> dict:
    """What a checkpoint must match to be resumed: the scene's content hash and the options
    that change the result (``eps`` resolved to the oracle's default)."""
    opts = {f.name: getattr(options, f.name) for f in dataclasses.fields(options) if f.name not in NOT_IN_KEY}
    return {"scene": scene.content_hash(), "options": opts}


def write(path, state: dict, scene, options) -> None:
    """Write ``state`` (plain numpy, see the module docstring) to ``path`` atomically."""
    from ..io import atomic_path

    payload = {"magic": MAGIC, "version": VERSION, "key": key(scene, options), "state": state}
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            pickle.dump(payload, f, protocol=pickle.HIGHEST_PROTOCOL)
            f.flush()
            os.fsync(f.fileno())


def read(path, scene, options) -> dict | None:
    """The state saved in ``path`` for this scene and these options; None when there is no
    file yet (the solve then starts from the beginning). Anything else that does not match is
    :class:`~hradio.errors.CheckpointError`, one line naming the file and what differs."""
    if not os.path.exists(path):
        return None
    try:
        with open(path, "rb") as f:
            payload = pickle.load(f)
    except Exception as exc:  # truncated, corrupt, or not a pickle at all
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be read ({type(exc).__name__}: {exc}); "
                              "delete it to start the solve again") from None
    if not isinstance(payload, dict) or payload.get("magic") != MAGIC:
        raise CheckpointError(f"checkpoint {str(path)!r} is not an hradio checkpoint")
    if payload.get("version") != VERSION:
        raise CheckpointError(f"checkpoint {str(path)!r} has layout version {payload.get('version')!r}, this "
                              f"hradio reads {VERSION}; delete it to start the solve again")
    saved, want = payload["key"], key(scene, options)
    if saved["scene"] != want["scene"]:
        raise CheckpointError(f"checkpoint {str(path)!r} was written for another scene (content hash "
                              f"{saved['scene'][:12]}, this one {want['scene'][:12]}); use another checkpoint "
                              "file, or delete it to start again")
    differ = sorted(k for k in set(saved["options"]) | set(want["options"])
                    if saved["options"].get(k) != want["options"].get(k))
    if differ:
        text = ", ".join(f"{k} {saved['options'].get(k)!r} there, {want['options'].get(k)!r} here" for k in differ)
        raise CheckpointError(f"checkpoint {str(path)!r} was written with other options ({text}); resume with "
                              "the same options, or delete it to start again")
    return payload["state"]
