<!-- bottle (translucent with alpha < 1). Parts: body, neck, cap. -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom name="{name}/body" type="cylinder" pos="0 0 0.07" size="0.032 0.07" rgba="{rgba}"{mat}/>
  <geom name="{name}/neck" type="cylinder" pos="0 0 0.165" size="0.013 0.025" rgba="{rgba}"/>
  <geom name="{name}/cap" type="cylinder" pos="0 0 0.197" size="0.015 0.008" rgba="{rgba2}"/>
</body>
