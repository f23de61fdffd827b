<mujoco model="vacuum_gripper">
  <!--
    A vacuum cup on a short stem. The pad is the only geom of the robot that
    collides; the hold comes from MuJoCo's adhesion actuator (suction force along
    the contact normals) plus friction at the pad, so a part that is accelerated
    harder than the pad can hold really slips. See README.md for the numbers.

    Sources: this is a generic cup, not a catalogue part, so every number is the
    project's own choice or an assumption [OWN]; the reason is given next to it.
    Geom sizes and colours other than the pad's are visual only.
  -->
  <compiler angle="radian" autolimits="true"/>
  <default>
    <default class="vacuum_gripper">
      <geom contype="0" conaffinity="0" group="2"/>
      <!-- The pad. [OWN] friction 1.0: assumption for a rubber cup on a plastic part;
           condim 4 adds torsional friction, so a held part does not spin about the
           cup; solref 0.0044 s: stiff contact, as the fixtures (workcell.xml's option). -->
      <default class="pad">
        <geom type="box" contype="2" conaffinity="1" group="3" friction="1.0 0.01 0.0001"
              condim="4" solref="0.0044 1" rgba="0.1 0.1 0.1 1"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="vacuum_gripper" childclass="vacuum_gripper" gravcomp="1">
      <!-- [OWN] assumption: 250 g for the cup's body, stem and valve. -->
      <inertial pos="0 0 0.03" mass="0.25" diaginertia="0.0002 0.0002 0.0001"/>
      <geom type="cylinder" size="0.03 0.01" pos="0 0 0.01" rgba="0.3 0.3 0.32 1"/>
      <geom type="cylinder" size="0.008 0.02" pos="0 0 0.035" rgba="0.7 0.7 0.7 1"/>
      <!-- [OWN] the pad's centre 54 mm from the flange. -->
      <body name="cup" pos="0 0 0.054" gravcomp="1">
        <!-- [OWN] assumption: 20 g pad. -->
        <inertial pos="0 0 0" mass="0.02" diaginertia="1e-6 1e-6 1e-6"/>
        <!-- [OWN] a 28 x 28 x 6 mm pad, about a 28 mm cup. -->
        <geom name="cup_pad" class="pad" size="0.014 0.014 0.003"/>
        <!-- Tool centre point: the pad's contact face. -->
        <site name="tcp" pos="0 0 0.003" size="0.004" rgba="0 1 0 1" group="4"/>
      </body>
    </body>
  </worldbody>
  <!-- gain 40 N at full suction: [OWN] assumption, a little below what the pad's
       7.8 cm^2 gives at -0.6 bar (7.8 cm^2 x 60 kPa = 47 N). -->
  <actuator>
    <adhesion name="suction" body="cup" ctrlrange="0 1" gain="40"/>
  </actuator>
</mujoco>
