<!-- bowl (placement target): outer wall and a darker inside. Parts: inside. -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom type="cylinder" pos="0 0 0.006" size="0.055 0.006" rgba="{rgba}"{mat}/>
  <geom type="cylinder" pos="0 0 0.03" size="0.085 0.02" rgba="{rgba}"{mat}/>
  <geom name="{name}/inside" type="cylinder" pos="0 0 0.0505" size="0.075 0.0008" rgba="{rgba2}"/>
</body>
