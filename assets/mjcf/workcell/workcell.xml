<mujoco model="workcell">
  <!--
    The static cell of the case study: floor, robot table, the fixtures of cell 1
    (infeed, component stockpile, joining jig, glue dispenser, cure station), the
    10-slot buffer and the manual station (cell 2) beyond it. Everything the code
    uses is a named site; positions are the centre of a resting housing (or cap)
    at that fixture. Table top z = 0.75 m, fixture plates end at z = 0.77 m.

    Sources: every position and size here is the project's own layout of the
    case-study cell [OWN]. The *_seat sites and the buffer slots sit at their
    plate's top (0.77 m) plus half the resting part (housing 25 mm, cap 10 mm;
    assets/mjcf/parts). Contact and solver settings are [OWN] choices, with their
    reason next to them.
  -->
  <compiler angle="radian" autolimits="true"/>

  <!-- [OWN] 2.5 ms step (4 per 10 ms control row); implicitfast treats the servos'
       velocity damping implicitly; sleeping lets parked and buffered parts cost little.
       The contacts' 4.4 ms time constant is below MuJoCo's safe 2 x step, so refsafe
       is off: the held part's soft-contact creep grows as timeconst^2 / step, and
       4.4 ms at 2.5 ms keeps the creep, the bead and the cycle times of the former
       4 ms at 2 ms (README, "A cheaper step"). Contacts go wrong near 1.3 x step. -->
  <option timestep="0.0025" integrator="implicitfast">
    <flag sleep="enable" refsafe="disable"/>
  </option>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048" offsamples="4"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
  </visual>

  <default>
    <!-- Every site of the cell: visual only (group 4, hidden by default). -->
    <site group="4" size="0.006" rgba="1 0.5 0 1"/>
    <default class="workcell">
      <!-- [OWN] friction 0.8: assumption for a part on a painted or plastic fixture;
           solref 0.0044 s: stiff contact (see the option's comment). -->
      <geom contype="1" conaffinity="1" friction="0.8 0.005 0.0001" condim="3" solref="0.0044 1"/>
      <!-- Decor: visual only, never collides. -->
      <default class="decor">
        <geom contype="0" conaffinity="0" group="2"/>
      </default>
    </default>
  </default>

  <asset>
    <texture name="floor" type="2d" builtin="checker" rgb1="0.32 0.34 0.36" rgb2="0.28 0.3 0.32" width="256" height="256"/>
    <material name="floor" texture="floor" texrepeat="6 6" reflectance="0"/>
    <material name="table" rgba="0.55 0.5 0.44 1"/>
    <material name="steel" rgba="0.6 0.62 0.64 1"/>
    <material name="fixture" rgba="0.35 0.38 0.42 1"/>
    <material name="belt" rgba="0.12 0.12 0.12 1"/>
    <material name="uv" rgba="0.45 0.25 0.85 0.6"/>
    <material name="slot" rgba="0.25 0.6 0.3 1"/>
    <material name="reject" rgba="0.75 0.2 0.15 1"/>
    <material name="skin" rgba="0.85 0.67 0.55 1"/>
    <material name="overall" rgba="0.15 0.3 0.55 1"/>
  </asset>

  <worldbody>
    <light name="key" pos="1.5 -1.5 3.5" dir="-0.4 0.4 -1" directional="true" castshadow="true" diffuse="0.6 0.6 0.6"/>
    <light name="fill" pos="-1.5 1.5 3" dir="0.4 -0.4 -1" directional="true" castshadow="false" diffuse="0.3 0.3 0.3"/>
    <geom name="floor" type="plane" size="4 4 0.1" material="floor" class="workcell"/>

    <!-- Robot table (cell 1), top at z = 0.75. -->
    <geom name="robot_table" type="box" size="0.8 0.75 0.02" pos="0.1 0 0.73" material="table" class="workcell"/>
    <geom type="box" size="0.03 0.03 0.355" pos="0.85 0.7 0.355" material="steel" class="decor"/>
    <geom type="box" size="0.03 0.03 0.355" pos="-0.65 0.7 0.355" material="steel" class="decor"/>
    <geom type="box" size="0.03 0.03 0.355" pos="0.85 -0.7 0.355" material="steel" class="decor"/>
    <geom type="box" size="0.03 0.03 0.355" pos="-0.65 -0.7 0.355" material="steel" class="decor"/>
    <!-- Turned half a turn about z: DH frame 0 faces -x, so UR's Base frame (and its home pose) faces +x. -->
    <site name="robot_mount" pos="0 0 0.75" quat="0 0 0 1"/>
    <site name="home" pos="0.3 0 1.0"/>

    <!-- Infeed: the end of the upstream conveyor. -->
    <geom name="infeed_belt" type="box" size="0.32 0.045 0.01" pos="0.75 -0.22 0.76" material="belt" class="workcell"/>
    <geom type="box" size="0.32 0.004 0.012" pos="0.75 -0.27 0.782" material="steel" class="decor"/>
    <geom type="box" size="0.32 0.004 0.012" pos="0.75 -0.17 0.782" material="steel" class="decor"/>
    <site name="infeed_seat" pos="0.45 -0.22 0.795"/>

    <!-- Component stockpile: a tray of caps; the pick position is stockpile_seat. -->
    <geom name="stockpile_tray" type="box" size="0.09 0.06 0.01" pos="0.33 0.40 0.76" material="fixture" class="workcell"/>
    <geom type="box" size="0.015 0.015 0.01" pos="0.36 0.38 0.78" rgba="0.2 0.55 0.95 1" class="decor"/>
    <geom type="box" size="0.015 0.015 0.01" pos="0.36 0.42 0.78" rgba="0.2 0.55 0.95 1" class="decor"/>
    <geom type="box" size="0.015 0.015 0.01" pos="0.39 0.38 0.78" rgba="0.2 0.55 0.95 1" class="decor"/>
    <geom type="box" size="0.015 0.015 0.01" pos="0.39 0.42 0.78" rgba="0.2 0.55 0.95 1" class="decor"/>
    <site name="stockpile_seat" pos="0.28 0.40 0.78"/>

    <!-- Joining jig: a plate with four locating walls, 4 mm clearance per side. -->
    <geom name="jig_plate" type="box" size="0.06 0.06 0.01" pos="0.50 0.12 0.76" material="fixture" class="workcell"/>
    <geom name="jig_wall_px" type="box" size="0.004 0.03 0.008" pos="0.533 0.12 0.778" material="steel" class="workcell"/>
    <geom name="jig_wall_nx" type="box" size="0.004 0.03 0.008" pos="0.467 0.12 0.778" material="steel" class="workcell"/>
    <geom name="jig_wall_py" type="box" size="0.03 0.004 0.008" pos="0.50 0.153 0.778" material="steel" class="workcell"/>
    <geom name="jig_wall_ny" type="box" size="0.03 0.004 0.008" pos="0.50 0.087 0.778" material="steel" class="workcell"/>
    <site name="jig_seat" pos="0.50 0.12 0.795"/>

    <!-- Glue dispenser: the seam passes the nozzle along the bead path glue_start -> glue_end. -->
    <geom type="box" size="0.03 0.03 0.09" pos="0.0 0.56 0.84" material="fixture" class="decor"/>
    <geom type="cylinder" size="0.006 0.02" pos="0.0 0.51 0.925" quat="0.7071068 0.7071068 0 0" material="steel" class="decor"/>
    <site name="glue_nozzle" pos="0.0 0.49 0.925"/>
    <site name="glue_start" pos="0.09 0.46 0.90"/>
    <site name="glue_end" pos="-0.09 0.46 0.90"/>

    <!-- Cure station: a plate under a UV lamp. -->
    <geom name="cure_plate" type="box" size="0.06 0.06 0.01" pos="-0.35 0.30 0.76" material="fixture" class="workcell"/>
    <geom type="box" size="0.07 0.004 0.08" pos="-0.35 0.37 0.85" material="fixture" class="decor"/>
    <geom type="box" size="0.07 0.03 0.006" pos="-0.35 0.34 0.93" material="uv" class="decor"/>
    <site name="cure_seat" pos="-0.35 0.30 0.795"/>

    <!-- Reject bin: an open box on the table, inner 14 x 14 cm, walls 8 cm high.
         A defective product (glue bead, cracked housing) is dropped into it from
         reject_drop, the housing's centre at release, 6 cm above the rim. -->
    <geom name="reject_floor" type="box" size="0.08 0.08 0.005" pos="-0.42 0.0 0.755" material="fixture" class="workcell"/>
    <geom name="reject_wall_px" type="box" size="0.005 0.08 0.04" pos="-0.345 0.0 0.79" material="reject" class="workcell"/>
    <geom name="reject_wall_nx" type="box" size="0.005 0.08 0.04" pos="-0.495 0.0 0.79" material="reject" class="workcell"/>
    <geom name="reject_wall_py" type="box" size="0.07 0.005 0.04" pos="-0.42 0.075 0.79" material="reject" class="workcell"/>
    <geom name="reject_wall_ny" type="box" size="0.07 0.005 0.04" pos="-0.42 -0.075 0.79" material="reject" class="workcell"/>
    <site name="reject_drop" pos="-0.42 0.0 0.915"/>
    <site name="reject_floor" pos="-0.42 0.0 0.785"/>

    <!-- Buffer between cell 1 and cell 2: two rows of five slots. -->
    <geom name="buffer_tray" type="box" size="0.25 0.11 0.01" pos="-0.05 -0.50 0.76" material="fixture" class="workcell"/>
    <!-- The ten slots (a site and a 70 mm marker each) are generated here by
         twin/cell/compose.py from one definition (BUFFER_*); this file alone has the tray only. -->
    <!-- @buffer_slots -->

    <!-- The shared zone: the volume over the buffer that both the arm and the operator's
         hands enter. Drawn translucent; a renderer recolours it by the safety mode. -->
    <geom name="shared_zone" type="box" size="0.32 0.17 0.16" pos="-0.05 -0.5 0.92" rgba="0.2 0.8 0.3 0.12" class="decor"/>

    <!-- Cell 2: the manual assembly station and its operator, beyond the buffer. -->
    <geom name="human_table" type="box" size="0.4 0.25 0.02" pos="-0.05 -1.05 0.73" material="table" class="workcell"/>
    <geom type="box" size="0.03 0.03 0.355" pos="0.3 -0.85 0.355" material="steel" class="decor"/>
    <geom type="box" size="0.03 0.03 0.355" pos="-0.4 -0.85 0.355" material="steel" class="decor"/>
    <geom type="box" size="0.03 0.03 0.355" pos="0.3 -1.25 0.355" material="steel" class="decor"/>
    <geom type="box" size="0.03 0.03 0.355" pos="-0.4 -1.25 0.355" material="steel" class="decor"/>
    <site name="human_work" pos="-0.05 -1.0 0.795"/>
    <!-- The operator: a kinematic human of capsules, moved through each cycle's phases by
         twin/human/motion.py (mocap bodies; no contacts, distances are measured). Its rest
         pose is this one: standing at the station, hands at the work spot. Sizes [OWN],
         close to a 50th-percentile adult (DIN 33402): shoulders 1.40 m high, 0.40 m apart,
         upper arm 0.30 m, forearm 0.28 m, hand 5 cm. -->
    <body name="operator_body" mocap="true" pos="-0.05 -1.45 0">
      <geom name="operator_leg_l" type="capsule" size="0.07" fromto="-0.1 0 0.05 -0.1 0 0.85" material="overall" class="decor"/>
      <geom name="operator_leg_r" type="capsule" size="0.07" fromto="0.1 0 0.05 0.1 0 0.85" material="overall" class="decor"/>
    </body>
    <!-- The upper body pivots forward about the hips (its frame, 0.9 m up) to reach into the buffer. -->
    <body name="operator_torso" mocap="true" pos="-0.05 -1.45 0.9">
      <geom name="operator_torso" type="capsule" size="0.17" fromto="0 0 0.05 0 0 0.45" material="overall" class="decor"/>
      <geom name="operator_head" type="sphere" size="0.11" pos="0 0.02 0.75" material="skin" class="decor"/>
    </body>
    <body name="operator_upper_arm_l" mocap="true" pos="-0.25 -1.45 1.4">
      <geom name="operator_upper_arm_l" type="capsule" size="0.045" fromto="0 0 0 0 0 0.30" material="overall" class="decor"/>
    </body>
    <body name="operator_forearm_l" mocap="true" pos="-0.25 -1.45 1.1">
      <geom name="operator_forearm_l" type="capsule" size="0.04" fromto="0 0 0 0 0 0.28" material="overall" class="decor"/>
      <geom name="operator_hand_l" type="sphere" size="0.05" pos="0 0 0.31" material="skin" class="decor"/>
    </body>
    <body name="operator_upper_arm_r" mocap="true" pos="0.15 -1.45 1.4">
      <geom name="operator_upper_arm_r" type="capsule" size="0.045" fromto="0 0 0 0 0 0.30" material="overall" class="decor"/>
    </body>
    <body name="operator_forearm_r" mocap="true" pos="0.15 -1.45 1.1">
      <geom name="operator_forearm_r" type="capsule" size="0.04" fromto="0 0 0 0 0 0.28" material="overall" class="decor"/>
      <geom name="operator_hand_r" type="sphere" size="0.05" pos="0 0 0.31" material="skin" class="decor"/>
    </body>
    <!-- Where the operator puts a finished product: the station's outfeed. -->
    <geom name="outfeed_tray" type="box" size="0.06 0.06 0.005" pos="0.22 -1.05 0.755" material="fixture" class="workcell"/>
    <site name="outfeed" pos="0.22 -1.05 0.785"/>

    <!-- Cameras for renders. -->
    <body name="overview_target" pos="-0.05 -0.4 0.75"/>
    <body name="closeup_target" pos="0.3 0.05 0.8"/>
    <camera name="overview" pos="1.55 1.45 1.95" mode="targetbody" target="overview_target" fovy="50"/>
    <camera name="closeup" pos="1.0 0.75 1.3" mode="targetbody" target="closeup_target" fovy="45"/>
  </worldbody>
</mujoco>
