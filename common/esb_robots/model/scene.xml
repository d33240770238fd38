<!--
  esb-stack scene: the iiwa 7 (iiwa7.xml) at the origin, a floor, a light and an AprilTag tag36h11 id 0 on a
  vertical board about 1 m in front of the robot, facing it (-x). The tag texture (tag36h11_0.png, regenerate with
  `python -m esb_simulator.tag_texture`) has a one-cell white margin, so the textured face is 0.15 m for the
  0.12 m black square of esb_common.scene.TAG_SIZE_M. Site "tag": tag centre, z out of the face, x to the
  right and y up as seen from the front.
-->
<mujoco model="esb_scene">
  <include file="iiwa7.xml"/>

  <visual>
    <global offwidth="1280" offheight="960"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.5 0.5 0.5" specular="0 0 0"/>
    <!-- offsamples 0: no multisampling, which doubles the CPU renderer's time per frame and does not change where
         vision finds the tag (README, Benchmarks: "Lockstep") -->
    <quality shadowsize="0" offsamples="0"/>
  </visual>

  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.30 0.32 0.35" rgb2="0.22 0.24 0.27"
             width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="8 8" reflectance="0"/>
    <texture name="tag" type="2d" file="tag36h11_0.png"/>
    <material name="tag" texture="tag" emission="0.6" specular="0" shininess="0"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0.5 0 3" dir="0 0 -1" directional="true" castshadow="false" diffuse="0.6 0.6 0.6"/>
    <geom name="floor" type="plane" size="3 3 0.05" material="floor" contype="0" conaffinity="0"/>
    <body name="tag_board" pos="1.0 0 0">
      <geom name="board_post" type="cylinder" fromto="0.03 0 0 0.03 0 0.2" size="0.02" rgba="0.3 0.3 0.3 1"
            contype="0" conaffinity="0"/>
      <geom name="board" type="box" pos="0.03 0 0.5" size="0.01 0.3 0.3" rgba="0.85 0.85 0.8 1"
            contype="0" conaffinity="0"/>
      <!-- tag face at x = 1.018 m; turned by pi about z so that MuJoCo's box-face texture mapping is not mirrored -->
      <geom name="tag" type="box" pos="0.019 0 0.5" size="0.001 0.075 0.075" euler="0 0 3.14159265"
            material="tag"
            contype="0" conaffinity="0"/>
      <site name="tag" pos="0.018 0 0.5" xyaxes="0 -1 0 0 0 1" group="4"/>
    </body>
  </worldbody>
</mujoco>
