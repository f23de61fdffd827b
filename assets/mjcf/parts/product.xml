<mujoco model="product">
  <!--
    One product of the case study, as two free bodies: the housing (the upstream
    part) and the cap (the component from the stockpile). The cap seats on the
    housing's top face; `join` is the snap-fit, a weld that the join operation
    switches on only once the physics has seated the cap (see README.md).
  -->
  <default>
    <default class="product">
      <geom type="box" friction="0.9 0.005 0.0001" condim="4" solref="0.004 1"/>
    </default>
  </default>
  <worldbody>
    <body name="housing" childclass="product">
      <freejoint name="housing"/>
      <geom name="housing" size="0.025 0.025 0.025" mass="0.12" rgba="0.85 0.85 0.9 1"/>
    </body>
    <body name="cap" pos="0 0 0.2" childclass="product">
      <freejoint name="cap"/>
      <geom name="cap" size="0.015 0.015 0.01" mass="0.02" rgba="0.2 0.55 0.95 1"/>
    </body>
  </worldbody>
  <equality>
    <weld name="join" body1="housing" body2="cap" relpose="0 0 0.035 1 0 0 0" active="false" solref="0.01 1"/>
  </equality>
</mujoco>
