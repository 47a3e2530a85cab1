"""The command line's import options, ``--windows`` and ``--non-diffuse``: they reach
:func:`hradio.load_scene` (whose behaviour tests/test_glass.py and tests/test_windows.py check)
and a saved solution refuses them, as it refuses every option of the solve; `hradio illuminance`
with an existing ``--solution`` file refuses them too, and the solve options it was not solved with."""

from __future__ import annotations

import pathlib

import pytest

from hradio.cli import main

SCENES = pathlib.Path(__file__).resolve().parents[1] / "scenes"
GLAZED = SCENES / "lights" / "glass-window-sky.xml"  # a box whose ceiling opening is one thindielectric pane


def test_info_windows_transmit_keeps_the_pane_and_remove_drops_it(capsys):
    assert main(["info", str(GLAZED), "--windows", "transmit"]) == 0
    kept = capsys.readouterr().out
    assert main(["info", str(GLAZED)]) == 0  # default: remove
    removed = capsys.readouterr().out
    # the pane is one rectangle, two triangles (scenes/make_light_scenes.py)
    assert "glass: 2 transmitting triangle(s)" in kept
    assert "transmitting" not in removed


def test_windows_error_refuses_the_glass_naming_it(capsys):
    assert main(["info", str(GLAZED), "--windows", "error"]) == 2
    err = capsys.readouterr().err
    assert "hradio: error:" in err and "thindielectric" in err and "Traceback" not in err


def test_non_diffuse_error_refuses_glass_too(capsys):
    assert main(["info", str(GLAZED), "--non-diffuse", "error"]) == 2
    assert "thindielectric" in capsys.readouterr().err


@pytest.mark.parametrize("option", [["--windows", "transmit"], ["--non-diffuse", "error"]])
def test_a_saved_solution_refuses_import_options(tmp_path, capsys, option):
    saved = tmp_path / "cbox.npz"
    assert main(["render", str(SCENES / "cornell-box.xml"), "-o", str(tmp_path / "a.exr"), "--mode", "flat",
                 "--spp", "1", "--eps", "1e-2", "--save-solution", str(saved), "--quiet"]) == 0
    out = tmp_path / "b.exr"
    assert main(["render", str(saved), "-o", str(out), *option, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert option[0] in err and "saved solution" in err
    assert not out.exists()


ILLUMINANCE = ["--corner", "100", "400", "100", "--edges", "356", "0", "0", "0", "0", "356", "--counts", "2", "2",
               "--normal", "0", "1", "0", "--samples", "16", "--quiet"]


@pytest.fixture(scope="module")
def saved_illuminance_solve(tmp_path_factory):
    """A hierarchical solve of the Cornell box at eps 1e-2 (rtol at its default, 1e-6), saved by
    `hradio illuminance --solution`."""
    folder = tmp_path_factory.mktemp("illuminance")
    saved = folder / "cbox.npz"
    assert main(["illuminance", str(SCENES / "cornell-box.xml"), "-o", str(folder / "first.csv"), *ILLUMINANCE,
                 "--eps", "1e-2", "--solution", str(saved)]) == 0
    return saved


@pytest.mark.parametrize("option, named", [
    (["--windows", "transmit"], "--windows"),  # not recorded in the file: any given value is refused
    (["--windows", "remove"], "--windows"),
    (["--non-diffuse", "error"], "--non-diffuse"),
    (["--eps", "1e-3"], "--eps 0.01"),  # recorded: the value it was solved with is named
    (["--method", "dense"], "--method hierarchical"),
    (["--max-edge", "50"], "without --max-edge"),
    (["--rtol", "1e-4"], "--rtol 1e-06"),
])
def test_illuminance_refuses_options_the_saved_solve_was_not_made_with(saved_illuminance_solve, tmp_path, capsys,
                                                                       option, named):
    """With an existing --solution file nothing is solved, so an option of the solve or the import
    that the file was not made with (or does not record) is refused, naming the option, the
    file and the fix, before any output is written (it used to be ignored silently)."""
    out = tmp_path / "e.csv"
    assert main(["illuminance", str(SCENES / "cornell-box.xml"), "-o", str(out), *ILLUMINANCE, *option,
                 "--solution", str(saved_illuminance_solve)]) == 2
    err = capsys.readouterr().err
    assert "hradio: error:" in err and named in err and str(saved_illuminance_solve) in err
    assert "solve again" in err and "Traceback" not in err
    assert not out.exists()


def test_illuminance_accepts_the_options_the_saved_solve_was_made_with(saved_illuminance_solve, tmp_path):
    """The recorded options, given with the values the file was solved with (eps 1e-2 and the
    default rtol 1e-6, hierarchical), reuse the saved solve: the same CSV as the first run (same
    seed)."""
    out = tmp_path / "e.csv"
    assert main(["illuminance", str(SCENES / "cornell-box.xml"), "-o", str(out), *ILLUMINANCE, "--eps", "1e-2",
                 "--rtol", "1e-6", "--method", "hierarchical", "--solution", str(saved_illuminance_solve)]) == 0
    assert out.read_text() == (saved_illuminance_solve.parent / "first.csv").read_text()
