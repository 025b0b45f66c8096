<!-- round fruit (apple / tomato / peach look-alike). Parts: body, stem. -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom name="{name}/body" type="sphere" pos="0 0 0.036" size="0.036" rgba="{rgba}"{mat}/>
  <geom name="{name}/stem" type="capsule" fromto="0 0 0.07 0.004 0.002 0.082" size="0.003" rgba="{rgba2}"/>
</body>
