<scene version="3.0.0">

<shape type="obj"><string name="filename" value="quad.obj"/>
<bsdf type="diffuse">
<rgb name="reflectance" value="0.5 0.5"/></bsdf>
</shape>
</scene>
