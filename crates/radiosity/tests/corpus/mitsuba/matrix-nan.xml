<scene version="3.0.0">

<shape type="obj"><string name="filename" value="quad.obj"/>
<transform name="to_world">
<matrix value="1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 nan"/>
</transform>
</shape>
</scene>
