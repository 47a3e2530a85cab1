"""The per-pixel final gather (``mode="gather"``, hradio.render) and textured images.

L(x) = E / pi + rho(x) / pi (D + I): D the direct irradiance by light sampling with shadow rays,
I the indirect irradiance from the solution (``indirect="solution"``) or from cosine-sampled
rays that read the solution (``indirect="rays"``, MIS with the light samples).
"""

from __future__ import annotations

import numpy as np
import pytest

import hradio

from builders import SCENES


@pytest.mark.parametrize("indirect", ["solution", "rays"])
def test_furnace_gather_is_unbiased(indirect):
    """Furnace (scenes/furnace-box.xml header): B = 2 everywhere, so L = 2 / pi = 0.63662 in every
    pixel. The gather's direct light from every face (E = 1, one light sample per camera sample)
    is noisy but unbiased: D = 1 in the mean, I = 1 (solution) or B - E = 1 at every ray's hit.
    The image mean over 64 x 64 pixels at 64 spp must be within 0.5% of 2 / pi (the light
    samples' noise: about 30% relative per sample, over 262k samples ~0.06%, with the solution's
    own error of 1e-6), and no pixel may be off by more than 25% (the noise of 64 samples per
    pixel, about 4% per pixel, stays far below it)."""
    furnace = hradio.solve(hradio.load_scene(SCENES / "furnace-box.xml"), max_edge=0.25, rtol=1e-9)
    img = furnace.render(0, mode="gather", spp=64, indirect=indirect)
    assert np.isfinite(img).all()
    assert abs(img.mean() / (2.0 / np.pi) - 1.0) < 5e-3, img.mean()
    assert np.abs(img / (2.0 / np.pi) - 1.0).max() < 0.25


def test_gather_direct_light_is_the_solution_s_direct_light():
    """Occluder scene (scenes/occluder.xml): the solver's own direct irradiance
    (Solution.direct_irradiance, its links from the emitters alone) averages, over the lit floor,
    what the gather's light samples give per pixel: the gather image's mean over the floor agrees
    with the smooth image's mean to 2% (the solution's direct light from 8 shadow rays per link
    against per-pixel rays; both exact in the mean up to the link's visibility estimate)."""
    scene = hradio.load_scene(SCENES / "occluder.xml")
    sol = hradio.solve(scene, eps=1e-4)
    assert sol.direct_irradiance is not None and sol.direct_irradiance.shape == sol.radiosity.shape
    assert (sol.direct_irradiance >= 0).all() and (sol.direct_irradiance <= sol.irradiance + 1e-9).all()
    smooth = sol.render(0, mode="smooth", spp=16)
    gather = sol.render(0, mode="gather", spp=64)
    lit = smooth.sum(axis=2) > 0
    assert abs(gather[lit].mean() / smooth[lit].mean() - 1.0) < 0.02


def test_gather_integrator_runs_through_mi_render_with_any_sensor():
    """The gather is a registered Mitsuba integrator: mi.render with the solution's ray scene and
    a sensor of one's own (not the scene's) gives the same image as Solution.render with it (which
    renders the gather through a multi-jittered sampler: the sensor here has one already)."""
    import mitsuba as mi

    scene = hradio.load_scene(SCENES / "cornell-box.xml")
    sol = hradio.solve(scene, eps=1e-3)
    sensor = mi.load_dict({"type": "perspective", "fov": 40,
                           "to_world": mi.ScalarTransform4f().look_at(origin=[278, 273, -600], target=[278, 273, 0],
                                                                      up=[0, 1, 0]),
                           "film": {"type": "hdrfilm", "width": 32, "height": 24},
                           "sampler": {"type": "multijitter", "sample_count": 4}})
    direct = np.array(mi.render(sol.ray_scene(), sensor=sensor, integrator=sol.integrator("gather"), spp=4, seed=3))
    via = sol.render(sensor, mode="gather", spp=4, seed=3)
    assert direct.shape[:2] == (24, 32)
    np.testing.assert_allclose(via, direct[..., :3], rtol=1e-5, atol=1e-7)


def test_unknown_modes_are_refused():
    scene = hradio.load_scene(SCENES / "occluder.xml")
    sol = hradio.solve(scene, eps=1e-3)
    with pytest.raises(ValueError, match="unknown render mode 'photon'; choose one of"):
        sol.render(0, mode="photon")
    with pytest.raises(ValueError, match="unknown gather indirect light 'nope'"):
        sol.render(0, mode="gather", indirect="nope")
    with pytest.raises(ValueError, match="light_samples"):
        sol.render(0, mode="gather", light_samples=0)


def _textured_quad(tmp_path):
    """An OBJ quad (faces 1 2 3 and 1 3 4, face_normals, twosided bitmap) lit by a small area
    light: the case where textures used to be blended across elements."""
    u = (np.arange(32) + 0.5) / 32
    tex = np.zeros((32, 32, 3), np.float32)
    tex[..., 0] = 0.1 + 0.8 * u[None, :]
    tex[..., 1] = 0.1 + 0.8 * u[::-1, None]
    tex[..., 2] = 0.15 + 0.7 * ((np.arange(32)[None, :] // 4 + np.arange(32)[:, None] // 4) % 2)
    hradio.write_exr(tmp_path / "tex.exr", tex)
    (tmp_path / "quad.obj").write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\n"
                                       "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n")
    (tmp_path / "quad.xml").write_text("""<scene version="3.0.0">
  <sensor type="perspective">
    <transform name="to_world"><lookat origin="0.3, -0.2, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
    <float name="fov" value="35"/>
    <film type="hdrfilm"><integer name="width" value="48"/><integer name="height" value="48"/></film>
  </sensor>
  <shape type="obj">
    <string name="filename" value="quad.obj"/>
    <boolean name="face_normals" value="true"/>
    <bsdf type="twosided"><bsdf type="diffuse"><texture type="bitmap" name="reflectance">
      <string name="filename" value="tex.exr"/><string name="filter_type" value="nearest"/></texture></bsdf></bsdf>
  </shape>
  <shape type="rectangle">
    <transform name="to_world"><scale value="0.1"/><rotate x="1" angle="180"/><translate value="0.2, 0.1, 0.6"/></transform>
    <emitter type="area"><rgb name="radiance" value="20"/></emitter>
  </shape>
</scene>""")
    return tmp_path / "quad.xml"


def test_textured_quad_agrees_with_mitsuba(tmp_path):
    """The textured quad under a small light, against Mitsuba's path tracer of the same file
    (1024 spp; a single diffuse bounce off a plane, so the path tracer's image is direct light
    only and its noise is about 1% per pixel, 0.1% over the quad). Mean relative L1 over the
    quad's pixels: the smooth image multiplies the texture rho(x) into a smooth irradiance and
    must be within 3% (measured 1.6%: the irradiance's linear interpolation under a light whose
    falloff is not linear); the gather, exact up to its light-sampling noise, within 2.5%
    (measured 1.2%). Before the texture multiplied the irradiance, the smooth image blended the
    neighbouring elements' reflectances into each element's and was 6.2% off."""
    import mitsuba as mi

    path = _textured_quad(tmp_path)
    scene = hradio.load_scene(path)
    sol = hradio.solve(scene)
    ref = np.array(mi.render(mi.load_file(str(path)), integrator=mi.load_dict({"type": "path"}), spp=1024, seed=1))[..., :3]
    quad = (ref.sum(axis=2) > 0) & (ref.sum(axis=2) < 10)  # the light's back is black
    for mode, spp, limit in (("smooth", 16, 0.03), ("gather", 64, 0.025)):
        img = sol.render(0, mode=mode, spp=spp)
        err = np.abs(img - ref)[quad].sum() / ref[quad].sum()
        assert err < limit, (mode, err)
