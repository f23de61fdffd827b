<mujoco model="vacuum_gripper">
  <!--
    A vacuum cup on a short stem. The pad is the only geom of the robot that
    collides; the hold comes from MuJoCo's adhesion actuator (suction force along
    the contact normals) plus friction at the pad, so a part that is accelerated
    harder than the pad can hold really slips. See README.md for the numbers.
  -->
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="vacuum_gripper">
      <geom contype="0" conaffinity="0" group="2"/>
      <default class="pad">
        <geom type="box" contype="2" conaffinity="1" group="3" friction="1.0 0.01 0.0001"
              condim="4" solref="0.004 1" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="vacuum_gripper" childclass="vacuum_gripper" gravcomp="1">
      <inertial pos="0 0 0.03" mass="0.25" diaginertia="0.0002 0.0002 0.0001"/>
      <geom type="cylinder" size="0.03 0.01" pos="0 0 0.01" rgba="0.3 0.3 0.32 1"/>
      <geom type="cylinder" size="0.008 0.02" pos="0 0 0.035" rgba="0.7 0.7 0.7 1"/>
      <body name="cup" pos="0 0 0.054" gravcomp="1">
        <inertial pos="0 0 0" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
        <geom name="cup_pad" class="pad" size="0.014 0.014 0.003"/>
        <!-- Tool centre point: the pad's contact face. -->
        <site name="tcp" pos="0 0 0.003" size="0.004" rgba="0 1 0 1" group="4"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <adhesion name="suction" body="cup" ctrlrange="0 1" gain="40"/>
  </actuator>
</mujoco>
