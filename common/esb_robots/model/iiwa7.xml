<!--
  KUKA LBR iiwa 7 R800, primitive geoms, robot only (esb-stack).
  Kinematics: joint 2/4/6 at 0.34/0.74/1.14 m at q = 0 (d1 = 0.34, d3 = d5 = 0.40), flange ("ee") 0.126 m
  beyond joint 6. Masses, centres of mass and inertias from Drake's iiwa7 SDF (BSD-3), re-expressed in body
  frames that are all parallel to the base at q = 0 (so every joint axis is +-x/y/z of its body).
  Torque limits: motor ctrlrange = joint actuatorfrcrange. Velocity limits live in esb_robots/iiwa7.py.
  Joint ranges = esb_robots.iiwa7.POSITION_LIMITS (KUKA data sheet). In the simulator they are the mechanical
  end stop: stiff (solreflimit 2 ms, MuJoCo's stiffest stable time constant at the 1 ms step; a joint driven
  into it at full torque gives way by about 0.2 deg, against 1.6 deg with MuJoCo's default 20 ms). The joint
  guard of common/esb_runtime/fri.py stops every joint 1 deg before it, so it is only the last line.
  armature = reflected motor inertia; pinocchio reads it into model.armature (tests/test_sim_model.py).
  Loaded by pinocchio.buildModelFromMJCF (controller) and included by scene.xml (simulator).
-->
<mujoco model="iiwa7">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast"/>

  <default>
    <default class="iiwa">
      <joint type="hinge" damping="0" frictionloss="0" solreflimit="0.002 1" solimplimit="0.95 0.99 0.001"/>
      <geom contype="0" conaffinity="0" density="0"/>
      <site group="4"/>
      <default class="grey">
        <geom rgba="0.55 0.55 0.58 1"/>
      </default>
      <default class="orange">
        <geom rgba="1.0 0.42 0.04 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="link0" childclass="iiwa">
      <inertial pos="-0.013 0 0.07" mass="3.863" diaginertia="0.0141 0.0171 0.0178"/>
      <geom class="grey" type="cylinder" fromto="0 0 0 0 0 0.15" size="0.07"/>
      <body name="link1" pos="0 0 0.1575">
        <joint name="joint1" axis="0 0 1" range="-2.9670597 2.9670597" actuatorfrcrange="-176 176" armature="0.4"/>
        <inertial pos="0 -0.0347 0.113" mass="2.7025" diaginertia="0.0171 0.0163 0.006"/>
        <geom class="grey" type="capsule" fromto="0 0 0.02 0 0 0.17" size="0.065"/>
        <body name="link2" pos="0 0 0.1825">
          <joint name="joint2" axis="0 1 0" range="-2.0943951 2.0943951" actuatorfrcrange="-176 176" armature="0.4"/>
          <inertial pos="0 0.0344 0.0668" mass="2.7258" diaginertia="0.017 0.0061 0.0162"/>
          <geom class="orange" type="capsule" fromto="0 0 0 0 0 0.17" size="0.065"/>
          <body name="link3" pos="0 0 0.1845">
            <joint name="joint3" axis="0 0 1" range="-2.9670597 2.9670597" actuatorfrcrange="-110 110" armature="0.3"/>
            <inertial pos="0 0.0296 0.1265" mass="3.175" diaginertia="0.025 0.0238 0.0076"/>
            <geom class="grey" type="capsule" fromto="0 0 0.02 0 0 0.2" size="0.06"/>
            <body name="link4" pos="0 0 0.2155">
              <joint name="joint4" axis="0 -1 0" range="-2.0943951 2.0943951" actuatorfrcrange="-110 110" armature="0.3"/>
              <inertial pos="0 -0.034 0.067" mass="2.73" diaginertia="0.017 0.0061 0.0162"/>
              <geom class="orange" type="capsule" fromto="0 0 0 0 0 0.17" size="0.06"/>
              <body name="link5" pos="0 0 0.184">
                <joint name="joint5" axis="0 0 1" range="-2.9670597 2.9670597" actuatorfrcrange="-110 110" armature="0.2"/>
                <inertial pos="-0.0001 -0.021 0.076" mass="1.69" diaginertia="0.01 0.0087 0.00449"/>
                <geom class="grey" type="capsule" fromto="0 0 0.02 0 0 0.2" size="0.055"/>
                <body name="link6" pos="0 0 0.216">
                  <joint name="joint6" axis="0 1 0" range="-2.0943951 2.0943951" actuatorfrcrange="-40 40" armature="0.1"/>
                  <inertial pos="0 0.0005 0.0026" mass="1.8" diaginertia="0.0051 0.0035 0.0049"/>
                  <geom class="orange" type="capsule" fromto="0 0 0 0 0 0.06" size="0.055"/>
                  <body name="link7" pos="0 0 0.08">
                    <joint name="joint7" axis="0 0 1" range="-3.0543262 3.0543262" actuatorfrcrange="-40 40" armature="0.1"/>
                    <inertial pos="0 0 0.0294" mass="0.4" diaginertia="0.0004 0.0004 0.0005"/>
                    <geom class="grey" type="cylinder" fromto="0 0 0 0 0 0.046" size="0.04"/>
                    <geom class="grey" type="box" pos="0.07 0 0.035" size="0.013 0.045 0.013" rgba="0.15 0.15 0.15 1"/>
                    <site name="ee" pos="0 0 0.046"/>
                    <!-- optical frame: z forward (along the flange normal), x right (-y7), y down (+x7, so
                         the image is upright when the flange points forward with q7 = 0) -->
                    <site name="camera" pos="0.07 0 0.05" xyaxes="0 -1 0 1 0 0"/>
                    <!-- MuJoCo cameras look along -z with y up: same x, y and z flipped -->
                    <camera name="wrist" pos="0.07 0 0.05" xyaxes="0 -1 0 -1 0 0" fovy="42.5"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <motor name="joint1" joint="joint1" ctrlrange="-176 176"/>
    <motor name="joint2" joint="joint2" ctrlrange="-176 176"/>
    <motor name="joint3" joint="joint3" ctrlrange="-110 110"/>
    <motor name="joint4" joint="joint4" ctrlrange="-110 110"/>
    <motor name="joint5" joint="joint5" ctrlrange="-110 110"/>
    <motor name="joint6" joint="joint6" ctrlrange="-40 40"/>
    <motor name="joint7" joint="joint7" ctrlrange="-40 40"/>
  </actuator>
</mujoco>
