<!-- croissant look-alike: a curved chain of ellipsoids. -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom type="ellipsoid" pos="0 0 0.025" size="0.03 0.035 0.026" rgba="{rgba}"{mat}/>
  <geom type="ellipsoid" pos="0.012 0.045 0.02" euler="0 0 -0.5" size="0.02 0.03 0.02" rgba="{rgba}"{mat}/>
  <geom type="ellipsoid" pos="0.012 -0.045 0.02" euler="0 0 0.5" size="0.02 0.03 0.02" rgba="{rgba}"{mat}/>
  <geom type="ellipsoid" pos="0.03 0.07 0.014" euler="0 0 -0.9" size="0.012 0.02 0.012" rgba="{rgba2}"/>
  <geom type="ellipsoid" pos="0.03 -0.07 0.014" euler="0 0 0.9" size="0.012 0.02 0.012" rgba="{rgba2}"/>
</body>
