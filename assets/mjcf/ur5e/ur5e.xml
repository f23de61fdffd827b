<mujoco model="ur5e">
  <!--
    UR5e-class arm built from Universal Robots' published DH table (see README.md).
    Body i sits at DH frame i-1 and turns about its local z; the fixed part of the
    DH transform (Tz(d) Tx(a) Rx(alpha)) is the child body's pos/quat.

    Sources of the numbers below, cited as [n] next to each:
      [DH]   Universal Robots, "DH parameters for calculations of kinematics and
             dynamics", UR5e table (d, a, alpha; link masses; centres of mass):
             https://www.universal-robots.com/articles/ur/application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/
      [DS]   UR5e datasheet / user manual, technical specifications: working range
             +-360 deg and maximum speed 180 deg/s on every joint.
      [TQ]   Universal Robots, "Max. joint torques": e-Series size-3 joints
             (base, shoulder, elbow) 150 N m, size-1 joints (wrists) 28 N m:
             https://www.universal-robots.com/articles/ur/robot-care-maintenance/max-joint-torques/
      [URDF] UR's ROS description (ur_description) and MuJoCo Menagerie's
             universal_robots_ur5e limit the elbow to +-180 deg (self-collision);
             this cell does the same.
      [OWN]  the project's own choice or an assumption (the reason is given).
    Everything not cited is visual only (geom sizes, colours, site sizes).
    The 180 deg/s speed limit [DS] is enforced by the trajectory timing
    (twin.motion.routine.MotionParams.v_max), not by the model.
  -->
  <compiler angle="radian" autolimits="true"/>

  <default>
    <!-- What all six joints and servos share; size3 and size1 hold only what differs by UR joint size. -->
    <default class="ur5e">
      <!--
        range +-2 pi: +-360 deg [DS].
        armature 0.1 kg m^2: [OWN] assumption for the reflected rotor inertia of a
          size-3 joint (UR does not publish it; Menagerie's UR5e uses 0.1 too);
          size1 overrides it.
        damping 0.5 N m s/rad: [OWN] assumption, a little joint friction; the
          servos supply the real damping.
        actuatorgravcomp: [OWN] the servos carry the gravity compensation (with
          gravcomp="1" on the links), as a real arm's controller does.
      -->
      <joint axis="0 0 1" range="-6.283185 6.283185" armature="0.1" damping="0.5" actuatorgravcomp="true"/>
      <!-- dampratio 1: [OWN] critically damped servos. ctrlrange = the joint range [DS]. -->
      <position dampratio="1" ctrlrange="-6.283185 6.283185"/>
      <site size="0.005" rgba="1 0 0 1" group="4"/>
      <default class="visual">
        <geom contype="0" conaffinity="0" group="2" rgba="0.62 0.66 0.72 1"/>
        <default class="visual_joint">
          <geom type="cylinder" rgba="0.25 0.45 0.75 1"/>
        </default>
      </default>
      <!-- Base, shoulder, elbow. kp 2000 N m/rad: [OWN] the stiffest gain that stays
           stable at the 2 ms step with these inertias. forcerange 150 N m [TQ]. -->
      <default class="size3">
        <position kp="2000" forcerange="-150 150"/>
        <!-- Elbow: +-pi [URDF]. -->
        <default class="size3_limited">
          <joint range="-3.141593 3.141593"/>
          <position ctrlrange="-3.141593 3.141593"/>
        </default>
      </default>
      <!-- Wrists. armature 0.05 kg m^2: [OWN] assumption, half the size-3 value for the
           smaller drive. kp 500 N m/rad: [OWN] chosen likewise for the wrists'
           smaller inertia. forcerange 28 N m [TQ]. -->
      <default class="size1">
        <joint armature="0.05"/>
        <position kp="500" forcerange="-28 28"/>
      </default>
    </default>
  </default>

  <!--
    Inertials: mass and centre of mass from [DH] (the centre of mass, given there in
    DH frame i, is mapped into body i, which sits at DH frame i-1); the rotational
    inertias are [OWN] cylinder approximations of each link, since UR does not
    publish them with the DH table.
  -->
  <worldbody>
    <body name="base_link" childclass="ur5e">
      <!-- [OWN] assumption: mass and inertia of the base; it is fixed to the table, so they do not enter the dynamics. -->
      <inertial pos="0 0 0.04" mass="4.0" diaginertia="0.0044 0.0044 0.0072"/>
      <geom class="visual_joint" size="0.075 0.045" pos="0 0 0.045"/>
      <!-- DH frame 0. UR's Base frame is this frame turned half a turn about z. -->
      <site name="base"/>
      <body name="shoulder_link" gravcomp="1">
        <!-- [DH] m1 3.761 kg, CoM (0, -0.02561, 0.00193) m in DH frame 1. -->
        <inertial pos="0 -0.00193 0.13689" mass="3.761" diaginertia="0.0104 0.0104 0.0068"/>
        <joint name="shoulder_pan_joint" class="size3"/>
        <geom class="visual_joint" size="0.06 0.07" pos="0 0 0.09"/>
        <!-- [DH] d1 0.1625 m, alpha1 pi/2. -->
        <body name="upper_arm_link" pos="0 0 0.1625" quat="0.70710678 0.70710678 0 0" gravcomp="1">
          <!-- [DH] m2 8.058 kg, CoM (0.2125, 0, 0.11336) m in DH frame 2. -->
          <inertial pos="-0.2125 0 0.11336" mass="8.058" diaginertia="0.0122 0.1274 0.1274"/>
          <joint name="shoulder_lift_joint" class="size3"/>
          <geom class="visual_joint" size="0.06 0.06"/>
          <geom class="visual" type="capsule" size="0.05" fromto="0 0 0 -0.425 0 0"/>
          <!-- [DH] a2 -0.425 m. -->
          <body name="forearm_link" pos="-0.425 0 0" gravcomp="1">
            <!-- [DH] m3 2.846 kg, CoM (0.15, 0, 0.0265) m in DH frame 3. -->
            <inertial pos="-0.2422 0 0.0265" mass="2.846" diaginertia="0.00228 0.0376 0.0376"/>
            <joint name="elbow_joint" class="size3_limited"/>
            <geom class="visual_joint" size="0.05 0.05"/>
            <geom class="visual" type="capsule" size="0.04" fromto="0 0 0 -0.3922 0 0"/>
            <!-- [DH] a3 -0.3922 m. -->
            <body name="wrist_1_link" pos="-0.3922 0 0" gravcomp="1">
              <!-- [DH] m4 1.37 kg, CoM (0, -0.0018, 0.01634) m in DH frame 4. -->
              <inertial pos="0 -0.01634 0.1315" mass="1.37" diaginertia="0.0022 0.0022 0.0011"/>
              <joint name="wrist_1_joint" class="size1"/>
              <geom class="visual_joint" size="0.04 0.04"/>
              <geom class="visual" type="capsule" size="0.035" fromto="0 0 0 0 0 0.1333"/>
              <!-- [DH] d4 0.1333 m, alpha4 pi/2. -->
              <body name="wrist_2_link" pos="0 0 0.1333" quat="0.70710678 0.70710678 0 0" gravcomp="1">
                <!-- [DH] m5 1.3 kg, CoM (0, 0.0018, 0.01634) m in DH frame 5. -->
                <inertial pos="0 0.01634 0.0979" mass="1.3" diaginertia="0.0021 0.0021 0.00104"/>
                <joint name="wrist_2_joint" class="size1"/>
                <geom class="visual" type="capsule" size="0.035" fromto="0 0 0 0 0 0.0997"/>
                <!-- [DH] d5 0.0997 m, alpha5 -pi/2. -->
                <body name="wrist_3_link" pos="0 0 0.0997" quat="0.70710678 -0.70710678 0 0" gravcomp="1">
                  <!-- [DH] m6 0.365 kg, CoM (0, 0, -0.001159) m in DH frame 6. -->
                  <inertial pos="0 0 0.098441" mass="0.365" diaginertia="0.000195 0.000195 0.00029"/>
                  <joint name="wrist_3_joint" class="size1"/>
                  <geom class="visual_joint" size="0.035 0.04" pos="0 0 0.06" rgba="0.2 0.2 0.22 1"/>
                  <!-- DH frame 6, the tool flange: [DH] d6 0.0996 m. -->
                  <site name="flange" pos="0 0 0.0996"/>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <!-- Joints are named <name>_joint and their servos <name>, as in MuJoCo Menagerie. -->
  <actuator>
    <position name="shoulder_pan" joint="shoulder_pan_joint" class="size3"/>
    <position name="shoulder_lift" joint="shoulder_lift_joint" class="size3"/>
    <position name="elbow" joint="elbow_joint" class="size3_limited"/>
    <position name="wrist_1" joint="wrist_1_joint" class="size1"/>
    <position name="wrist_2" joint="wrist_2_joint" class="size1"/>
    <position name="wrist_3" joint="wrist_3_joint" class="size1"/>
  </actuator>

  <keyframe>
    <!-- UR's home posture (0, -90, 90, -90, -90, 0 deg). -->
    <key name="home" qpos="0 -1.5708 1.5708 -1.5708 -1.5708 0" ctrl="0 -1.5708 1.5708 -1.5708 -1.5708 0"/>
  </keyframe>
</mujoco>
