<scene version="3.0.0">
<emitter type="point"><point name="position" value="0, 1, 0"/></emitter>
<shape type="obj"><string name="filename" value="quad.obj"/>

</shape>
</scene>
