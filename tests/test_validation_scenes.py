"""Validation cases beyond the repository's own scenes: the portal path tracer the door-gap
references use, the shape mask, scenes built into a cache, and cases whose scene is absent."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import hradio
from validation import cases, reference, runner
from validation.references import emitter_mask, set_film_size

FURNACE = cases.REPO_ROOT / "scenes" / "furnace-box.xml"


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    directory = tmp_path / "cache"
    monkeypatch.setenv("HRADIO_CACHE", str(directory))
    return directory


@pytest.mark.parametrize("portal", [
    {"corner": [0.2, 0.5, 0.1], "edge_u": [0.6, 0.0, 0.0], "edge_v": [0.0, 0.0, 0.5]},
    {"corner": [0.3, 0.2, 0.999], "edge_u": [0.0, 0.1, 0.0], "edge_v": [0.1, 0.0, 0.0], "alpha": 0.5},
], ids=["mid-plane", "small-near-wall"])
def test_portal_path_tracer_is_unbiased_in_the_furnace(cache, portal):
    # Expected: the furnace's radiance is L = B / pi = 2 / pi in every pixel (B = E / (1 - rho)
    # = 2, scene header) whatever the sampling; the portal only changes the noise. Its image
    # mean must be within 5 standard errors (per-pixel spread / sqrt(pixels)) of 2 / pi.
    scene = hradio.load_scene(str(FURNACE))
    set_film_size(scene.sensors[0], 16, 16)
    image = reference(scene, 0, spp=1024, seed=2, portal=portal, progress=False)
    luminance = image.mean(axis=2)
    standard_error = luminance.std() / np.sqrt(luminance.size)
    assert abs(luminance.mean() - 2 / np.pi) < 5 * standard_error + 1e-4
    # the portal is part of the cache key: plain path is another entry
    plain = reference(scene, 0, spp=1024, seed=2, progress=False)
    assert not np.array_equal(plain, image) and len(list(cache.glob("image-*.npz"))) == 2


def test_shape_mask_covers_the_named_shapes_only():
    # The Cornell box seen from its camera: masking the shapes named like the light's holder
    # adds pixels to the emitter mask; a pattern that names nothing adds none.
    scene = hradio.load_scene(str(cases.REPO_ROOT / "scenes" / "cornell-box.xml"))
    set_film_size(scene.sensors[0], 32, 32)
    names = [s.name for s in scene.shapes if s.name]
    emitters = emitter_mask(scene, 0)
    assert np.array_equal(emitter_mask(scene, 0, shapes=("no-such-shape",)), emitters)
    floor = next(n for n in names if "floor" in n.lower())
    with_floor = emitter_mask(scene, 0, shapes=(floor,))
    assert with_floor.sum() > emitters.sum() + 32 and np.all(with_floor[emitters])
    assert not emitter_mask(scene, 0, emitters=False).any()


def test_built_scene_is_made_once_and_rebuilt_when_stale(cache):
    from validation.scenes import STAMP, build_scene

    case = cases.CASES["door-gap-quick"]
    assert case.missing() is None and not case.scene_path.exists()
    path = build_scene(case.build, case.source_path)
    assert path == case.scene_path and path.is_file() and (path.parent / STAMP).is_file()
    stamp = (path.parent / STAMP).read_text()
    mtime = path.stat().st_mtime_ns
    assert build_scene(case.build, case.source_path) == path and path.stat().st_mtime_ns == mtime
    (path.parent / STAMP).write_text("stale\n")  # as if scenes/generate.py had changed
    build_scene(case.build, case.source_path)
    assert (path.parent / STAMP).read_text() == stamp
    assert hradio.load_scene(str(path)).n_triangles > 2000


def test_case_with_an_absent_scene_is_skipped_not_failed(tmp_path, cache):
    from validation import report

    case = dataclasses.replace(cases.CASES["modern-hall-quick"], name="absent",
                               scene="../shared/scenes/no-such-scene/scene.xml")
    message = case.missing()
    assert "absent" in message and "no-such-scene/scene.xml" in message and "../shared" in message
    result = runner.run_case(case, tmp_path / "out", progress=False)
    assert result.skipped == message and result.error is None and result.passed
    assert result.checks == {} and result.metrics == {}
    assert runner.regenerate_references(case, progress=False) == message
    report.write_metrics_json(tmp_path / "metrics.json", [result])
    report.write_index_html(tmp_path / "index.html", [result])
    record = json.loads((tmp_path / "metrics.json").read_text())
    assert record["passed"] and record["cases"][0]["skipped"] == message
    assert "SKIP" in (tmp_path / "index.html").read_text()
