"""Writes scenes/cornell-box.xml and its OBJ meshes from Cornell's published data.

Source: Cornell University Program of Computer Graphics, "Cornell Box Data" (geometry in mm,
camera, reflectance spectra 400-700 nm every 4 nm, light spectrum); copied in
../shared/docs/cornell-box.md.

Spectra to RGB (stated in the XML header too): each reflectance spectrum is integrated against the
CIE 1931 2-degree observer under CIE illuminant D65 (colour-science ``sd_to_XYZ``), normalised so
a perfect white reflector has Y = 1, and converted to linear sRGB (D65 white, so no chromatic
adaptation is needed). The light's relative spectral radiance is integrated against the same
observer to XYZ, converted to linear sRGB, and scaled to luminance Y = LIGHT_LUMINANCE.

The published light quad lies in the ceiling's plane; it is lowered by LIGHT_DROP_MM so the two
do not coincide. Every quad is wound so its front faces the inside of the room (walls) or the
outside of the block (blocks); all BSDFs are one-sided, as in the real box.

Run: ``python scenes/make_cornell_box.py`` (needs colour-science).
"""

from __future__ import annotations

import pathlib

import numpy as np

LIGHT_LUMINANCE = 15.0  # cd/m^2-like units: Mitsuba radiance with luminance Y = 15
LIGHT_DROP_MM = 0.5

WAVELENGTHS = np.arange(400, 701, 4)
SPECTRA = {
    "white": [0.343, 0.445, 0.551, 0.624, 0.665, 0.687, 0.708, 0.723, 0.715, 0.71, 0.745, 0.758, 0.739, 0.767, 0.777, 0.765, 0.751, 0.745, 0.748, 0.729, 0.745, 0.757, 0.753, 0.75, 0.746, 0.747, 0.735, 0.732, 0.739, 0.734, 0.725, 0.721, 0.733, 0.725, 0.732, 0.743, 0.744, 0.748, 0.728, 0.716, 0.733, 0.726, 0.713, 0.74, 0.754, 0.764, 0.752, 0.736, 0.734, 0.741, 0.74, 0.732, 0.745, 0.755, 0.751, 0.744, 0.731, 0.733, 0.744, 0.731, 0.712, 0.708, 0.729, 0.73, 0.727, 0.707, 0.703, 0.729, 0.75, 0.76, 0.751, 0.739, 0.724, 0.73, 0.74, 0.737],
    "green": [0.092, 0.096, 0.098, 0.097, 0.098, 0.095, 0.095, 0.097, 0.095, 0.094, 0.097, 0.098, 0.096, 0.101, 0.103, 0.104, 0.107, 0.109, 0.112, 0.115, 0.125, 0.14, 0.16, 0.187, 0.229, 0.285, 0.343, 0.39, 0.435, 0.464, 0.472, 0.476, 0.481, 0.462, 0.447, 0.441, 0.426, 0.406, 0.373, 0.347, 0.337, 0.314, 0.285, 0.277, 0.266, 0.25, 0.23, 0.207, 0.186, 0.171, 0.16, 0.148, 0.141, 0.136, 0.13, 0.126, 0.123, 0.121, 0.122, 0.119, 0.114, 0.115, 0.117, 0.117, 0.118, 0.12, 0.122, 0.128, 0.132, 0.139, 0.144, 0.146, 0.15, 0.152, 0.157, 0.159],
    "red": [0.04, 0.046, 0.048, 0.053, 0.049, 0.05, 0.053, 0.055, 0.057, 0.056, 0.059, 0.057, 0.061, 0.061, 0.06, 0.062, 0.062, 0.062, 0.061, 0.062, 0.06, 0.059, 0.057, 0.058, 0.058, 0.058, 0.056, 0.055, 0.056, 0.059, 0.057, 0.055, 0.059, 0.059, 0.058, 0.059, 0.061, 0.061, 0.063, 0.063, 0.067, 0.068, 0.072, 0.08, 0.09, 0.099, 0.124, 0.154, 0.192, 0.255, 0.287, 0.349, 0.402, 0.443, 0.487, 0.513, 0.558, 0.584, 0.62, 0.606, 0.609, 0.651, 0.612, 0.61, 0.65, 0.638, 0.627, 0.62, 0.63, 0.628, 0.642, 0.639, 0.657, 0.639, 0.635, 0.642],
}
LIGHT_SPECTRUM = {400: 0.0, 500: 8.0, 600: 15.6, 700: 18.4}

ROOM = {
    "floor": [(552.8, 0, 0), (0, 0, 0), (0, 0, 559.2), (549.6, 0, 559.2)],
    "ceiling": [(556, 548.8, 0), (556, 548.8, 559.2), (0, 548.8, 559.2), (0, 548.8, 0)],
    "back_wall": [(549.6, 0, 559.2), (0, 0, 559.2), (0, 548.8, 559.2), (556, 548.8, 559.2)],
    "right_wall_green": [(0, 0, 559.2), (0, 0, 0), (0, 548.8, 0), (0, 548.8, 559.2)],
    "left_wall_red": [(552.8, 0, 0), (549.6, 0, 559.2), (556, 548.8, 559.2), (556, 548.8, 0)],
}
LIGHT = [(343, 548.8, 227), (343, 548.8, 332), (213, 548.8, 332), (213, 548.8, 227)]
SHORT_BLOCK = [
    [(130, 165, 65), (82, 165, 225), (240, 165, 272), (290, 165, 114)],
    [(290, 0, 114), (290, 165, 114), (240, 165, 272), (240, 0, 272)],
    [(130, 0, 65), (130, 165, 65), (290, 165, 114), (290, 0, 114)],
    [(82, 0, 225), (82, 165, 225), (130, 165, 65), (130, 0, 65)],
    [(240, 0, 272), (240, 165, 272), (82, 165, 225), (82, 0, 225)],
]
TALL_BLOCK = [
    [(423, 330, 247), (265, 330, 296), (314, 330, 456), (472, 330, 406)],
    [(423, 0, 247), (423, 330, 247), (472, 330, 406), (472, 0, 406)],
    [(472, 0, 406), (472, 330, 406), (314, 330, 456), (314, 0, 456)],
    [(314, 0, 456), (314, 330, 456), (265, 330, 296), (265, 0, 296)],
    [(265, 0, 296), (265, 330, 296), (423, 330, 247), (423, 0, 247)],
]


def rgb_values():
    import colour

    cmfs = colour.MSDS_CMFS["CIE 1931 2 Degree Standard Observer"]
    d65 = colour.SDS_ILLUMINANTS["D65"]
    shape = colour.SpectralShape(400, 700, 4)
    out = {}
    for name, values in SPECTRA.items():
        sd = colour.SpectralDistribution(dict(zip(WAVELENGTHS.tolist(), values)), name=name)
        XYZ = colour.sd_to_XYZ(sd, cmfs.copy().align(shape), d65.copy().align(shape), method="Integration") / 100.0
        out[name] = colour.XYZ_to_RGB(XYZ, "sRGB")
    light = colour.SpectralDistribution(LIGHT_SPECTRUM, name="light").interpolate(shape, interpolator=colour.LinearInterpolator)
    XYZ = colour.sd_to_XYZ(light, cmfs.copy().align(shape), method="Integration")  # emissive: k = 1 scale
    XYZ = XYZ / XYZ[1] * LIGHT_LUMINANCE
    out["light"] = colour.XYZ_to_RGB(XYZ, "sRGB")
    return out


def oriented(quad, inside):
    q = np.array(quad, dtype=float)
    n = np.cross(q[1] - q[0], q[2] - q[0])
    if np.dot(n, np.asarray(inside) - q.mean(axis=0)) < 0:
        q = q[::-1]
    return q


def write_obj(path, quads):
    lines = ["# generated by scenes/make_cornell_box.py from Cornell's published data (mm)"]
    for q in quads:
        for v in q:
            lines.append("v %.4f %.4f %.4f" % tuple(v))
    for k in range(len(quads)):
        b = 4 * k
        lines.append(f"f {b + 1} {b + 2} {b + 3}")
        lines.append(f"f {b + 1} {b + 3} {b + 4}")
    pathlib.Path(path).write_text("\n".join(lines) + "\n")


def main():
    here = pathlib.Path(__file__).resolve().parent
    folder = here / "cornell-box"
    folder.mkdir(exist_ok=True)
    room_center = (278.0, 274.4, 279.6)
    for name, quad in ROOM.items():
        write_obj(folder / f"cbox_{name}.obj", [oriented(quad, room_center)])
    light = np.array(LIGHT, dtype=float)
    light[:, 1] -= LIGHT_DROP_MM
    write_obj(folder / "cbox_light.obj", [oriented(light, (278.0, 0.0, 279.6))])
    for name, block in (("short_block", SHORT_BLOCK), ("tall_block", TALL_BLOCK)):
        c = np.array(block, dtype=float).reshape(-1, 3).mean(axis=0)
        # faces must point away from the block's centre: orient towards a point mirrored outside
        quads = []
        for quad in block:
            q = np.array(quad, dtype=float)
            outside = q.mean(axis=0) + (q.mean(axis=0) - c)
            quads.append(oriented(q, outside))
        write_obj(folder / f"cbox_{name}.obj", quads)
    rgb = rgb_values()
    fmt = lambda v: ", ".join(f"{x:.6f}" for x in v)  # noqa: E731
    shapes = []
    for name, material in (("floor", "white"), ("ceiling", "white"), ("back_wall", "white"),
                           ("right_wall_green", "green"), ("left_wall_red", "red"),
                           ("short_block", "white"), ("tall_block", "white")):
        shapes.append(f"""    <shape type="obj" id="{name}">
        <string name="filename" value="cornell-box/cbox_{name}.obj"/>
        <ref id="{material}"/>
    </shape>""")
    xml = f"""<?xml version="1.0" encoding="utf-8"?>
<!--
  The Cornell box, from Cornell University Program of Computer Graphics' published "Cornell Box
  Data" (geometry in millimetres, camera, measured spectra): generated by
  scenes/make_cornell_box.py.

  Physics: a closed-on-five-sides room lit by one diffuse area light in the ceiling; all surfaces
  Lambertian and one-sided (fronts face the room / out of the blocks), so the radiosity equation
  B = E + rho F B describes it exactly and a path tracer of the same scene converges to the same
  image. There is no closed-form solution; the validation suite compares hradio with Mitsuba's
  path tracer on this exact file.

  Spectra to RGB: reflectance spectra integrated against the CIE 1931 2-degree observer under
  illuminant D65 (perfect white reflector -> Y = 1), then XYZ -> linear sRGB (D65):
    white = {fmt(rgb['white'])}
    green = {fmt(rgb['green'])}
    red   = {fmt(rgb['red'])}
  Light: the published relative spectral radiance (0 at 400 nm, 8 at 500, 15.6 at 600, 18.4 at
  700, piecewise linear) integrated against the same observer, converted to linear sRGB and scaled
  to luminance Y = {LIGHT_LUMINANCE:g}: radiance = {fmt(rgb['light'])}, so E = pi * L_e.
  The light quad is lowered {LIGHT_DROP_MM} mm below the ceiling so the two do not coincide.
  Camera: position (278, 273, -800), looking along +z, up +y, fov 2 atan(0.0125/0.035) = 39.3076 deg.
-->
<scene version="3.0.0">
    <default name="spp" value="64"/>
    <default name="resx" value="256"/>
    <default name="resy" value="256"/>
    <integrator type="path">
        <integer name="max_depth" value="-1"/>
    </integrator>
    <sensor type="perspective">
        <float name="fov" value="39.3076"/>
        <transform name="to_world">
            <lookat origin="278, 273, -800" target="278, 273, -799" up="0, 1, 0"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$resx"/>
            <integer name="height" value="$resy"/>
            <rfilter type="box"/>
        </film>
    </sensor>
    <bsdf type="diffuse" id="white">
        <rgb name="reflectance" value="{fmt(rgb['white'])}"/>
    </bsdf>
    <bsdf type="diffuse" id="green">
        <rgb name="reflectance" value="{fmt(rgb['green'])}"/>
    </bsdf>
    <bsdf type="diffuse" id="red">
        <rgb name="reflectance" value="{fmt(rgb['red'])}"/>
    </bsdf>
    <bsdf type="diffuse" id="light_bsdf">
        <rgb name="reflectance" value="0.78, 0.78, 0.78"/>
    </bsdf>
{chr(10).join(shapes)}
    <shape type="obj" id="light">
        <string name="filename" value="cornell-box/cbox_light.obj"/>
        <ref id="light_bsdf"/>
        <emitter type="area">
            <rgb name="radiance" value="{fmt(rgb['light'])}"/>
        </emitter>
    </shape>
</scene>
"""
    (here / "cornell-box.xml").write_text(xml)


if __name__ == "__main__":
    main()
