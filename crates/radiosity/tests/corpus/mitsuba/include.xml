<scene version="3.0.0">
<include filename="more.xml"/>
<shape type="obj"><string name="filename" value="quad.obj"/>

</shape>
</scene>
