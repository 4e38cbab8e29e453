<scene version="3.0.0">
<sensor type="perspective">
<float name="fov" value="180"/></sensor>
<shape type="obj"><string name="filename" value="quad.obj"/>

</shape>
</scene>
