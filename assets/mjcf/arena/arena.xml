<mujoco model="arena">
  <!--
    The bare scene of a cell described in its cell file (cells/<name>/cell.toml without a
    [scene] mjcf): the physics options, the materials, the floor and the lights. Everything
    else, the robot's mount, every station's geoms and frames, the buffer tray and its slots,
    the human station with its operator, the shared zone and the cameras, is generated from
    the cell file by twin/cell/arena.py and goes in where the placeholders below say.

    Sources: the options and contact settings are those of the default cell's scene
    (assets/mjcf/workcell/workcell.xml, where each has its reason) [OWN]; colours are visual only.
  -->
  <compiler angle="radian" autolimits="true"/>

  <!-- [OWN] as workcell.xml: a 2.5 ms step, implicitfast, sleeping, stiff contacts (refsafe off). -->
  <option timestep="0.0025" integrator="implicitfast">
    <flag sleep="enable" refsafe="disable"/>
  </option>

  <visual>
    <global offwidth="1280" offheight="720"/>
    <quality shadowsize="2048" offsamples="4"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0 0 0"/>
  </visual>

  <default>
    <site group="4" size="0.006" rgba="1 0.5 0 1"/>
    <default class="workcell">
      <!-- [OWN] as workcell.xml: friction 0.8 for a part on a fixture, solref 0.0044 s. -->
      <geom contype="1" conaffinity="1" friction="0.8 0.005 0.0001" condim="3" solref="0.0044 1"/>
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
    <material name="machine" rgba="0.82 0.84 0.86 1"/>
    <material name="glass" rgba="0.55 0.75 0.9 0.35"/>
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
    <!-- @cell -->
    <!-- @buffer_slots -->
  </worldbody>
</mujoco>
