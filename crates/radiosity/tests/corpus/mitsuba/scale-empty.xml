<scene version="3.0.0">

<shape type="obj"><string name="filename" value="quad.obj"/>
<transform name="to_world">
<scale value=""/>
</transform>
</shape>
</scene>
