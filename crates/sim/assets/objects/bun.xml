<!-- round bread bun (cream bun / pineapple bun look-alike). Parts: top. -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom type="ellipsoid" pos="0 0 0.028" size="0.05 0.05 0.03" rgba="{rgba}"{mat}/>
  <geom name="{name}/top" type="ellipsoid" pos="0 0 0.046" size="0.03 0.03 0.014" rgba="{rgba2}"/>
</body>
