<!-- open-top bin (placement target): a floor and four walls. Parts: inside (its floor). -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom name="{name}/inside" type="box" pos="0 0 0.004" size="0.075 0.075 0.004" rgba="{rgba2}"/>
  <geom type="box" pos="0.072 0 0.05" size="0.004 0.076 0.05" rgba="{rgba}"{mat}/>
  <geom type="box" pos="-0.072 0 0.05" size="0.004 0.076 0.05" rgba="{rgba}"{mat}/>
  <geom type="box" pos="0 0.072 0.05" size="0.076 0.004 0.05" rgba="{rgba}"{mat}/>
  <geom type="box" pos="0 -0.072 0.05" size="0.076 0.004 0.05" rgba="{rgba}"{mat}/>
</body>
