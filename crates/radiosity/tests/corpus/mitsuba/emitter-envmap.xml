<scene version="3.0.0">
<emitter type="envmap"><string name="filename" value="sky.exr"/></emitter>
<shape type="obj"><string name="filename" value="quad.obj"/>

</shape>
</scene>
