<scene version="3.0.0">
<sensor type="perspective">
<film type="hdrfilm"><integer name="width" value="0"/><integer name="height" value="100"/></film></sensor>
<shape type="obj"><string name="filename" value="quad.obj"/>

</shape>
</scene>
