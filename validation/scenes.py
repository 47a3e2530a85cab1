"""Scenes that cases build instead of reading in place: generated or converted, into a cache.

A case whose ``build`` is set names a source (its ``scene``, relative to the repository root) and
a builder that makes the Mitsuba 3 file hradio loads from it:

- ``"door-gap"``: ``scenes/generate.py``'s :func:`generate_door_gap` (the source is that script);
- ``"mitsuba06"``: ``scenes/convert_mitsuba06.py``'s :func:`convert` of a Mitsuba 0.6 file
  (the source, e.g. ``../shared/scenes/bathroom/scene.xml``, read in place; the converted file
  refers to its meshes and textures by absolute path).

The built file is ``scene_cache_dir() / NAME / "scene.xml"``; NAME is the builder's name for
generated scenes and the source's folder name for converted ones. Beside it a stamp holds the
SHA-256 of the builder script and of the source file: :func:`build_scene` rebuilds when the
stamp is missing or differs (a changed converter or scene), otherwise it returns the cached
file. Files are written under temporary names and moved into place, so a killed build leaves no
half-written scene.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import sys
import tempfile
from pathlib import Path

#: The repository root: the parent of the ``validation`` package.
REPO_ROOT = Path(__file__).resolve().parent.parent
#: Builder name -> the script under ``scenes/`` that implements it.
BUILDERS = {"door-gap": "generate.py", "mitsuba06": "convert_mitsuba06.py"}
#: File beside a built scene holding the hash of what it was built from.
STAMP = "build-stamp.txt"


def scene_cache_dir() -> Path:
    """Where built scenes go: ``$HRADIO_CACHE/scenes``, default ``~/.cache/hradio/scenes``."""
    env = os.environ.get("HRADIO_CACHE")
    return (Path(env) if env else Path.home() / ".cache" / "hradio") / "scenes"


def load_script(file_name: str):
    """Import ``scenes/<file_name>`` as a module (``scenes/`` holds scripts, not a package)."""
    path = REPO_ROOT / "scenes" / file_name
    name = f"hradio_scenes_{path.stem}"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # dataclasses look their module up there
        spec.loader.exec_module(module)
    return sys.modules[name]


def built_name(build: str, source: Path) -> str:
    """The cache folder name of a scene built by ``build`` from ``source``."""
    return build if build == "door-gap" else source.parent.name


def built_path(build: str, source: Path) -> Path:
    """The Mitsuba 3 file that ``build`` makes from ``source`` (whether or not it exists yet)."""
    if build not in BUILDERS:
        raise ValueError(f"unknown scene builder {build!r}; choose one of {', '.join(BUILDERS)}")
    return scene_cache_dir() / built_name(build, source) / "scene.xml"


def _stamp(build: str, source: Path) -> str:
    h = hashlib.sha256()
    for path in (REPO_ROOT / "scenes" / BUILDERS[build], source):
        h.update(path.read_bytes())
        h.update(b"\0")
    return h.hexdigest()


def build_scene(build: str, source) -> Path:
    """The built scene's path, building it first when the cache lacks it or is stale."""
    source = Path(source).resolve()
    target = built_path(build, source)
    stamp = _stamp(build, source)
    stamp_file = target.parent / STAMP
    if target.is_file() and stamp_file.is_file() and stamp_file.read_text().strip() == stamp:
        return target
    target.parent.parent.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix=f".{target.parent.name}-", dir=target.parent.parent))
    try:
        if build == "door-gap":
            load_script(BUILDERS[build]).generate_door_gap(path=work / "scene.xml")
        else:
            load_script(BUILDERS[build]).convert(source, work / "scene.xml")
        (work / STAMP).write_text(stamp + "\n")
        old = None
        if target.parent.exists():
            old = target.parent.with_name(f".{target.parent.name}-old-{os.getpid()}")
            os.replace(target.parent, old)
        os.replace(work, target.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target
