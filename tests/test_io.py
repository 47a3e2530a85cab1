"""Output files: the atomic write every writer goes through."""

from __future__ import annotations

import os
import stat

import pytest

from hradio.io import atomic_path, write_text


@pytest.fixture
def umask_027():
    old = os.umask(0o027)
    yield 0o027
    os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_atomic_path_gives_the_umask_mode_not_0600(tmp_path, umask_027):
    # Expected: mkstemp makes 0600 files; the renamed output has 0666 less the umask, as open()
    # would give it, so other users can read reports where the umask lets them.
    target = tmp_path / "out" / "a.bin"  # the folder is made
    with atomic_path(target) as tmp:
        assert os.path.dirname(tmp) == str(target.parent) and tmp.endswith(".bin")
        with open(tmp, "wb") as f:
            f.write(b"x")
    assert target.read_bytes() == b"x"
    assert _mode(target) == 0o640
    write_text(tmp_path / "b.json", "{}\n")
    assert (tmp_path / "b.json").read_text(encoding="utf-8") == "{}\n"
    assert _mode(tmp_path / "b.json") == 0o640


def test_failed_write_leaves_no_file_and_no_temporary(tmp_path):
    # Expected: a block that raises leaves the folder as it was: no target, no temporary; an
    # existing target keeps its old content.
    target = tmp_path / "c.txt"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            with open(tmp, "w") as f:
                f.write("half")
            raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []
    write_text(target, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(target):
            raise RuntimeError("killed")
    assert [p.name for p in tmp_path.iterdir()] == ["c.txt"]
    assert target.read_text() == "old"
