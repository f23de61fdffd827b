<mujoco model="ur5e">
  <!--
    UR5e-class arm built from Universal Robots' published DH table (see README.md).
    Body i sits at DH frame i-1 and turns about its local z; the fixed part of the
    DH transform (Tz(d) Tx(a) Rx(alpha)) is the child body's pos/quat.
  -->
  <compiler angle="radian" autolimits="true"/>

  <default>
    <default class="ur5e">
      <joint axis="0 0 1" armature="0.1" damping="0.5" actuatorgravcomp="true"/>
      <site size="0.005" rgba="1 0 0 1" group="4"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" rgba="0.62 0.66 0.72 1"/>
        <default class="visual_joint">
          <geom type="cylinder" rgba="0.25 0.45 0.75 1"/>
        </default>
      </default>
      <default class="size3">
        <joint range="-6.283185 6.283185"/>
        <position kp="2000" dampratio="1" forcerange="-150 150" ctrlrange="-6.283185 6.283185"/>
        <default class="size3_limited">
          <joint range="-3.141593 3.141593"/>
          <position ctrlrange="-3.141593 3.141593"/>
        </default>
      </default>
      <default class="size1">
        <joint range="-6.283185 6.283185" armature="0.05"/>
        <position kp="500" dampratio="1" forcerange="-28 28" ctrlrange="-6.283185 6.283185"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base_link" childclass="ur5e">
      <inertial pos="0 0 0.04" mass="4.0" diaginertia="0.0044 0.0044 0.0072"/>
      <geom class="visual_joint" size="0.075 0.045" pos="0 0 0.045"/>
      <!-- DH frame 0. UR's Base frame is this frame turned half a turn about z. -->
      <site name="base"/>
      <body name="shoulder_link" gravcomp="1">
        <inertial pos="0 -0.00193 0.13689" mass="3.761" diaginertia="0.0104 0.0104 0.0068"/>
        <joint name="shoulder_pan" class="size3"/>
        <geom class="visual_joint" size="0.06 0.07" pos="0 0 0.09"/>
        <body name="upper_arm_link" pos="0 0 0.1625" quat="0.70710678 0.70710678 0 0" gravcomp="1">
          <inertial pos="-0.2125 0 0.11336" mass="8.058" diaginertia="0.0122 0.1274 0.1274"/>
          <joint name="shoulder_lift" class="size3"/>
          <geom class="visual_joint" size="0.06 0.06"/>
          <geom class="visual" type="capsule" size="0.05" fromto="0 0 0 -0.425 0 0"/>
          <body name="forearm_link" pos="-0.425 0 0" gravcomp="1">
            <inertial pos="-0.2422 0 0.0265" mass="2.846" diaginertia="0.00228 0.0376 0.0376"/>
            <joint name="elbow" class="size3_limited"/>
            <geom class="visual_joint" size="0.05 0.05"/>
            <geom class="visual" type="capsule" size="0.04" fromto="0 0 0 -0.3922 0 0"/>
            <body name="wrist_1_link" pos="-0.3922 0 0" gravcomp="1">
              <inertial pos="0 -0.01634 0.1315" mass="1.37" diaginertia="0.0022 0.0022 0.0011"/>
              <joint name="wrist_1" class="size1"/>
              <geom class="visual_joint" size="0.04 0.04"/>
              <geom class="visual" type="capsule" size="0.035" fromto="0 0 0 0 0 0.1333"/>
              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.70710678 0.70710678 0 0" gravcomp="1">
                <inertial pos="0 0.01634 0.0979" mass="1.3" diaginertia="0.0021 0.0021 0.00104"/>
                <joint name="wrist_2" class="size1"/>
                <geom class="visual" type="capsule" size="0.035" fromto="0 0 0 0 0 0.0997"/>
                <body name="wrist_3_link" pos="0 0 0.0997" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
                  <inertial pos="0 0 0.098441" mass="0.365" diaginertia="0.000195 0.000195 0.00029"/>
                  <joint name="wrist_3" class="size1"/>
                  <geom class="visual_joint" size="0.035 0.04" pos="0 0 0.06" rgba="0.2 0.2 0.22 1"/>
                  <!-- DH frame 6: the tool flange. -->
                  <site name="flange" pos="0 0 0.0996"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <actuator>
    <position name="shoulder_pan" joint="shoulder_pan" class="size3"/>
    <position name="shoulder_lift" joint="shoulder_lift" class="size3"/>
    <position name="elbow" joint="elbow" class="size3_limited"/>
    <position name="wrist_1" joint="wrist_1" class="size1"/>
    <position name="wrist_2" joint="wrist_2" class="size1"/>
    <position name="wrist_3" joint="wrist_3" class="size1"/>
  </actuator>

  <keyframe>
    <key name="home" qpos="0 -1.5708 1.5708 -1.5708 -1.5708 0" ctrl="0 -1.5708 1.5708 -1.5708 -1.5708 0"/>
  </keyframe>
</mujoco>
