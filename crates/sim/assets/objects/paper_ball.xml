<!-- crumpled paper ball look-alike (use a dots pattern). -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom type="sphere" pos="0 0 0.03" size="0.03" rgba="{rgba}"{mat}/>
  <geom type="ellipsoid" pos="0.008 0.006 0.034" euler="0.4 0.3 0" size="0.028 0.025 0.029" rgba="{rgba2}"/>
</body>
