<scene version="3.0.0">
<bsdf type="twosided" id="a"><ref id="b"/></bsdf><bsdf type="twosided" id="b"><ref id="a"/></bsdf>
<shape type="obj"><string name="filename" value="quad.obj"/>
<ref id="a"/>
</shape>
</scene>
