<scene version="3.0.0">

<shape type="obj"><string name="filename" value="quad.obj"/>
<transform name="to_world">
<scale value="1e200"/>
</transform>
</shape>
</scene>
