"""The README works as written: every code block runs, every module path it names imports.

A user copies the README's examples first; a renamed option or module must fail here, not in
their hands. Python blocks are executed in a scratch folder that links the repository's
``scenes/``; the command-line examples run through ``hradio.cli.main`` (the same entry point as
the ``hradio`` script); the validation and benchmark commands, which take minutes, are parsed by
their own argument parsers (an unknown flag or case fails); the quick start's test command must
be what ``.ci/run`` runs.
"""

from __future__ import annotations

import importlib
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text(encoding="utf-8")
BLOCKS = re.findall(r"^```(\w*)\n(.*?)^```", README, flags=re.M | re.S)


def _commands(lang: str) -> list[str]:
    """Command lines of the README's blocks in ``lang`` (comments and blank lines dropped)."""
    lines = []
    for kind, body in BLOCKS:
        if kind == lang:
            for line in body.splitlines():
                line = line.split(" #")[0].strip()
                if line and not line.startswith("#"):
                    lines.append(line)
    return lines


@pytest.fixture
def scratch(tmp_path, monkeypatch):
    (tmp_path / "scenes").symlink_to(ROOT / "scenes")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_readme_has_the_blocks_it_promises():
    kinds = [kind for kind, _ in BLOCKS]
    assert kinds.count("python") >= 1 and kinds.count("sh") >= 4, kinds


def test_python_blocks_run_as_written(scratch):
    namespace = {"__name__": "readme"}  # one session: later blocks use what earlier ones made
    for kind, body in BLOCKS:
        if kind == "python":
            exec(compile(body, "README.md", "exec"), namespace)
    assert (scratch / "cbox.exr").stat().st_size > 0 and (scratch / "cbox.npz").is_file()


def test_command_line_examples_run_as_written(scratch):
    from hradio.cli import main

    lines = [line for line in _commands("sh") if line.startswith("hradio ")]
    assert len(lines) >= 4, lines
    for line in lines:
        assert main(shlex.split(line)[1:]) == 0, line
    assert (scratch / "cbox.png").is_file() and (scratch / "again_0.exr").is_file()


def test_validation_and_benchmark_commands_parse():
    from validation.__main__ import parser

    lines = [line for line in _commands("sh") if line.startswith("python ")]
    validation = [shlex.split(line)[3:] for line in lines if line.startswith("python -m validation")]
    benchmarks = [shlex.split(line)[1] for line in lines if " benchmarks/" in line]
    assert validation and benchmarks, lines
    for args in validation:
        parser().parse_args(args)  # exits (SystemExit) on an unknown command, flag or case
    for script in benchmarks:  # as the README runs them, from the repository root
        done = subprocess.run([sys.executable, script, "--help"], cwd=ROOT, capture_output=True, text=True)
        assert done.returncode == 0, (script, done.stderr[-2000:])


def test_quick_start_test_command_is_what_ci_runs():
    quick = [line for line in _commands("sh") if line.startswith("apt-get")]
    assert len(quick) == 2, quick
    ci = (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    assert quick[1] in ci
    assert quick[0].endswith("hradio render scenes/cornell-box.xml -o cbox.exr --png")


def _resolve(dotted: str):
    """``dotted`` as a user reaches it: attributes from ``import hradio`` down, importing a
    submodule only where the attribute is not there yet."""
    parts = dotted.split(".")
    obj = importlib.import_module(parts[0])
    for k, name in enumerate(parts[1:], start=1):
        if not hasattr(obj, name):
            importlib.import_module(".".join(parts[:k + 1]))
        obj = getattr(obj, name)
    return obj


@pytest.mark.parametrize("dotted", sorted(set(re.findall(r"\bhradio(?:\.[A-Za-z_]\w*)+", README))))
def test_every_module_path_in_the_readme_imports(dotted):
    if dotted.endswith((".py", ".xml")):
        pytest.skip("a file name, not a module path")
    assert _resolve(dotted) is not None


@pytest.mark.parametrize("path", sorted(set(re.findall(r"(?<![\w./])((?:hradio|validation|benchmarks|scenes|docs|tests)/[\w./-]*)", README))))
def test_every_repository_path_in_the_readme_exists(path):
    assert (ROOT / path.rstrip(".,")).exists(), path
