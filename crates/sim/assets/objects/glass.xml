<!-- translucent drinking glass (set alpha < 1 in rgba). Parts: body, base. -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom name="{name}/body" type="cylinder" pos="0 0 0.062" size="0.034 0.055" rgba="{rgba}"{mat}/>
  <geom name="{name}/base" type="cylinder" pos="0 0 0.0035" size="0.036 0.0035" rgba="{rgba2}"/>
</body>
