<!-- cup: patterned body, a rim of the secondary colour, a handle on the +y side.
     Parts: body, rim, handle. -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom name="{name}/body" type="cylinder" pos="0 0 0.05" size="0.038 0.05" rgba="{rgba}"{mat}/>
  <geom name="{name}/rim" type="cylinder" pos="0 0 0.1" size="0.040 0.004" rgba="{rgba2}"/>
  <geom name="{name}/handle#1" type="capsule" fromto="0 0.036 0.078 0 0.062 0.072" size="0.007" rgba="{rgba}"/>
  <geom name="{name}/handle#2" type="capsule" fromto="0 0.062 0.072 0 0.066 0.034" size="0.007" rgba="{rgba}"/>
  <geom name="{name}/handle#3" type="capsule" fromto="0 0.066 0.034 0 0.036 0.026" size="0.007" rgba="{rgba}"/>
</body>
