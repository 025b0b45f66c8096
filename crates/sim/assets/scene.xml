<!-- gaze2act simulated tabletop scene (the project's own MJCF).

     The sim crate fills the @NAME@ markers from the scene YAML before compiling:
       MESHDIR      compiler meshdir (the G1's absolute mesh folder when the G1 is attached)
       OFFSAMPLES   multisampling of the offscreen buffer (0 = off)
       OFFWIDTH / OFFHEIGHT  offscreen buffer size (the larger of the two cameras)
       SHADOWS      castshadow of the lights ("true" / "false")
       EGO_FOVY     vertical field of view of the ego camera, degrees
       ROBOT_CAMERA pos / xyaxes / fovy attributes of the robot camera
       MODEL_ASSETS <model> assets (the G1 file) and one material per object
       OBJECTS      the scene objects, from assets/objects/<kind>.xml
       ROBOT        the G1 (attached) or a fixed camera mount

     Geom naming: an object is a body named after it; its geoms are named "<object>/<part>"
     (optionally "#k" for several geoms of one part); unnamed geoms belong to the object itself.
     Geoms of the room (floor, walls) and the mount are background for the masks. -->
<mujoco model="gaze2act_tabletop">
  <compiler angle="radian" meshdir="@MESHDIR@" autolimits="true"/>
  <option timestep="0.002" gravity="0 0 -9.81"/>

  <visual>
    <global offwidth="@OFFWIDTH@" offheight="@OFFHEIGHT@" fovy="45"/>
    <quality offsamples="@OFFSAMPLES@" shadowsize="2048"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.1 0.1 0.1"/>
    <map znear="0.01" zfar="50"/>
  </visual>

  <default>
    <default class="scene">
      <geom group="2" contype="0" conaffinity="0"/>
    </default>
  </default>

  <asset>
    <texture name="floor_tex" type="2d" builtin="checker" rgb1="0.55 0.52 0.48" rgb2="0.45 0.42 0.39"
      width="256" height="256"/>
    <material name="floor_mat" texture="floor_tex" texrepeat="8 8" reflectance="0"/>
    <texture name="wood_tex" type="2d" builtin="gradient" rgb1="0.62 0.45 0.30" rgb2="0.50 0.35 0.22"
      width="128" height="128"/>
    <material name="table_mat" texture="wood_tex" texrepeat="1 1" specular="0.2"/>
    <material name="wall_mat" rgba="0.86 0.86 0.82 1" specular="0"/>
    @MODEL_ASSETS@
  </asset>

  <worldbody>
    <light name="key" pos="0.6 -0.8 2.6" dir="0 0.3 -1" diffuse="0.55 0.55 0.55" specular="0.2 0.2 0.2"
      castshadow="@SHADOWS@"/>
    <light name="fill" pos="1.6 1.0 2.2" dir="-0.5 -0.3 -1" diffuse="0.25 0.25 0.25" specular="0 0 0"
      castshadow="false"/>

    <!-- room -->
    <geom name="floor" class="scene" type="plane" size="4 4 0.1" material="floor_mat"/>
    <geom name="wall_front" class="scene" type="box" pos="3.2 0 1.5" size="0.05 4 1.5" material="wall_mat"/>
    <geom name="wall_back" class="scene" type="box" pos="-2.2 0 1.5" size="0.05 4 1.5" material="wall_mat"/>
    <geom name="wall_left" class="scene" type="box" pos="0.5 2.6 1.5" size="4 0.05 1.5" material="wall_mat"/>
    <geom name="wall_right" class="scene" type="box" pos="0.5 -2.6 1.5" size="4 0.05 1.5" material="wall_mat"/>

    <!-- table: top surface at z = 0.74, x in [0.25, 0.95], y in [-0.6, 0.6] -->
    <body name="table" pos="0.6 0 0" childclass="scene">
      <geom name="table/top" type="box" pos="0 0 0.72" size="0.35 0.6 0.02" material="table_mat"/>
      <geom name="table/leg#1" type="cylinder" pos="0.3 0.55 0.35" size="0.025 0.35" rgba="0.3 0.3 0.32 1"/>
      <geom name="table/leg#2" type="cylinder" pos="0.3 -0.55 0.35" size="0.025 0.35" rgba="0.3 0.3 0.32 1"/>
      <geom name="table/leg#3" type="cylinder" pos="-0.3 0.55 0.35" size="0.025 0.35" rgba="0.3 0.3 0.32 1"/>
      <geom name="table/leg#4" type="cylinder" pos="-0.3 -0.55 0.35" size="0.025 0.35" rgba="0.3 0.3 0.32 1"/>
    </body>

    <!-- ego head: a mocap body the simulation moves every step; the camera looks along +x of
         the body (MuJoCo cameras look along their -z). -->
    <body name="ego_head" mocap="true" pos="1.45 0 1.55">
      <camera name="ego_camera" pos="0 0 0" xyaxes="0 -1 0 0 0 1" fovy="@EGO_FOVY@"/>
    </body>

    <!-- robot head camera (RealSense-like), at the G1's head pose -->
    <camera name="robot_camera" @ROBOT_CAMERA@/>

    @OBJECTS@

    @ROBOT@
  </worldbody>
</mujoco>
