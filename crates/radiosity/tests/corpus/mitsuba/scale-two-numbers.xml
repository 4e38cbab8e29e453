<scene version="3.0.0">

<shape type="obj"><string name="filename" value="quad.obj"/>
<transform name="to_world">
<scale value="1 2"/>
</transform>
</shape>
</scene>
