"""Tests of the validation suite: the reference builder sees hradio's Scene, and the quick suite
runs end to end with its furnace and cube cases inside their tolerances."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
CORNELL = REPO_ROOT / "scenes" / "cornell-box.xml"


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    directory = tmp_path / "cache"
    monkeypatch.setenv("HRADIO_CACHE", str(directory))
    return directory


def test_reference_scene_is_the_scene_hradio_solves():
    # Expected: re-importing the exported dict gives back the same triangles, areas,
    # reflectances and emission (to float32 precision of Mitsuba's vertex buffers), so the
    # reference renders exactly what hradio solved (architecture.md, "Data flow").
    import mitsuba as mi

    import hradio

    scene = hradio.load_scene(str(CORNELL))
    again = hradio.load_scene(mi.load_dict(scene.to_mitsuba_dict()))
    assert again.n_triangles == scene.n_triangles
    np.testing.assert_allclose(np.sort(again.areas), np.sort(scene.areas), rtol=1e-5)
    order_a = np.lexsort(scene.vertices.mean(axis=1).T)
    order_b = np.lexsort(again.vertices.mean(axis=1).T)
    np.testing.assert_allclose(again.areas[order_b], scene.areas[order_a], rtol=1e-5)
    np.testing.assert_allclose(again.reflectance[order_b], scene.reflectance[order_a], rtol=1e-6)
    np.testing.assert_allclose(again.emission[order_b], scene.emission[order_a], rtol=1e-6)


def test_reference_cache_key_and_atomic_file(cache):
    # Expected: a second call reads the cached file (bit-identical), a different seed is a
    # different entry, and no temporary file is left in the cache directory.
    import hradio

    from validation import reference
    from validation.references import set_film_size

    scene = hradio.load_scene(str(CORNELL))
    set_film_size(scene.sensors[0], 16, 16)
    first = reference(scene, 0, spp=8, seed=3, progress=False)
    files = sorted(p.name for p in cache.iterdir())
    assert len(files) == 1 and files[0].endswith(".npz")
    again = reference(scene, 0, spp=8, seed=3, progress=False)
    assert np.array_equal(first, again)
    other = reference(scene, 0, spp=8, seed=4, progress=False)
    assert not np.array_equal(first, other)
    assert first.shape == (16, 16, 3) and first.dtype == np.float32
    assert len(list(cache.iterdir())) == 2
    assert not any(p.name.endswith(".tmp") for p in cache.iterdir())


def test_element_reference_of_a_furnace_is_e_over_one_minus_rho(cache):
    # Expected: in a closed box of uniform rho = 0.5 and E = 1, B = E / (1 - rho) = 2 on every
    # element (geometric series; every row of F sums to 1). The Mitsuba estimate must agree
    # within 4 of its own standard errors on every element.
    import types

    import mitsuba as mi

    import hradio

    from validation import element_reference

    hradio.ensure_variant()
    description = {
        "type": "scene",
        "box": {"type": "cube", "flip_normals": True,
                "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": 0.5}},
                "emitter": {"type": "area", "radiance": {"type": "rgb", "value": 1 / np.pi}}},
    }
    scene = hradio.load_scene(description)
    n = scene.n_triangles
    front_lit = scene.emission[:, 0, 0] > 0
    side = np.where(front_lit, 0, 1)
    solution = types.SimpleNamespace(
        element_vertices=scene.vertices, element_side=side, element_triangle=np.arange(n),
        element_reflectance=scene.reflectance[np.arange(n), side],
        element_emission=scene.emission[np.arange(n), side])
    assert np.allclose(solution.element_emission, 1.0) and np.allclose(
        solution.element_reflectance, 0.5)
    radiosity, error = element_reference(scene, solution, samples=1024, progress=False)
    assert np.all(np.abs(radiosity - 2.0) <= 4 * error + 1e-9)
    assert np.all(error < 0.02)  # 1024 rays per element: the estimator is tight


@pytest.mark.slow
def test_quick_suite_end_to_end(tmp_path, cache):
    # Expected: exit status 0 only if every case is inside its tolerances; at the least the
    # furnace (exact B = E / (1 - rho)) and the cube (published face averages) must pass.
    output = tmp_path / "report"
    env = dict(os.environ, HRADIO_CACHE=str(cache))
    done = subprocess.run([sys.executable, "-m", "validation", "run", "--suite", "quick",
                           "--no-progress", "-o", str(output)], cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    report = json.loads((output / "metrics.json").read_text())
    by_name = {c["name"]: c for c in report["cases"]}
    for name in ("furnace-box-quick", "cube-emitting-floor-quick"):
        assert by_name[name]["passed"], (name, by_name[name]["checks"], by_name[name]["error"])
    assert (output / "index.html").is_file()
    for record in report["cases"]:
        for image in record["images"].values():
            assert (output / image).is_file()
    assert done.returncode == (0 if report["passed"] else 1), done.stdout + done.stderr


def test_sweep_seconds_to_target_interpolates_in_log_log():
    from validation.sweep import seconds_to_target

    # Expected: the points (1 s, 4) and (10 s, 0.4) lie on error = 4 / seconds, which reaches
    # 1.0 at 4 s (a straight line in log-log, the sweep module's stated interpolation).
    assert seconds_to_target([10.0, 1.0], [0.4, 4.0]) == pytest.approx(4.0, rel=1e-12)
    # Never below the target: None ("not reached"); already below at the first point: its time.
    assert seconds_to_target([1.0, 2.0], [3.0, 2.0]) is None
    assert seconds_to_target([0.5, 2.0], [0.9, 0.1]) == 0.5


def test_clustering_override_reaches_the_solver(cache):
    """``--clustering on`` forces the hierarchical solver's clustering in a case: the furnace
    then starts from one link (root cluster to itself) and still meets its tolerances (exact
    B = E / (1 - rho) to an element mean of 2.5e-5)."""
    from validation import cases, runner

    case = cases.CASES["furnace-box-quick"]
    assert runner.solve_options(case, "hierarchical", clustering=True)["clustering"] is True
    result = runner.run_case(case, cache / "out", progress=False, clustering=True)
    assert result.error is None, result.error
    assert result.solve_options["method"] == "hierarchical"
    assert result.stats["clustering"] and result.stats["n_initial_links"] == 1
    assert result.passed, result.checks
