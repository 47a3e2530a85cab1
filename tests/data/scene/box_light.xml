<!-- A one-sided diffuse floor (rectangle, 2 x 2, reflectance 0.5) lit by a small area emitter
     (radiance 2, so emitted radiosity E = pi * 2) facing down onto it. -->
<scene version="3.0.0">
    <shape type="rectangle" id="floor">
        <bsdf type="diffuse"><rgb name="reflectance" value="0.5, 0.5, 0.5"/></bsdf>
    </shape>
    <shape type="rectangle" id="light">
        <transform name="to_world">
            <scale value="0.25"/>
            <rotate x="1" angle="180"/>
            <translate z="1"/>
        </transform>
        <emitter type="area"><rgb name="radiance" value="2, 2, 2"/></emitter>
    </shape>
    <shape type="obj" id="quad">
        <string name="filename" value="quad.obj"/>
        <transform name="to_world"><translate z="0.5"/></transform>
        <bsdf type="twosided"><bsdf type="diffuse"><rgb name="reflectance" value="0.2, 0.4, 0.6"/></bsdf></bsdf>
    </shape>
    <sensor type="perspective">
        <transform name="to_world"><lookat origin="0, 0, 3" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/></film>
    </sensor>
</scene>
