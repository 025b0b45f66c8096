<!-- hammer lying on the table, handle along the body's y axis.
     Parts (separate named geoms): handle, neck, head. -->
<body name="{name}" pos="{pos}" euler="{euler}" childclass="scene">
  <geom name="{name}/handle" type="capsule" fromto="0 -0.13 0.014 0 0.02 0.014" size="0.014" rgba="{rgba}"{mat}/>
  <geom name="{name}/neck" type="cylinder" fromto="0 0.02 0.014 0 0.075 0.014" size="0.008" rgba="{rgba2}"/>
  <geom name="{name}/head" type="box" pos="0 0.095 0.017" size="0.055 0.02 0.017" rgba="{rgba2}"/>
</body>
