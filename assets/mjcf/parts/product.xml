<mujoco model="product">
  <!--
    One product of the case study, as two free bodies: the housing (the upstream
    part) and the cap (the component from the stockpile). The cap seats on the
    housing's top face; `join` is the snap-fit, a weld that the join operation
    switches on only once the physics has seated the cap (see README.md).

    Sources: the case study's product is reduced to two boxes; their sizes, masses
    and contact settings are the project's own choices [OWN].
  -->
  <default>
    <!-- [OWN] friction 0.9: assumption for moulded plastic parts; condim 4 adds
         torsional friction (a part held at one face does not spin); solref 0.0044 s:
         stiff contact, as the fixtures (workcell.xml's option). -->
    <default class="product">
      <geom type="box" friction="0.9 0.005 0.0001" condim="4" solref="0.0044 1"/>
    </default>
  </default>
  <worldbody>
    <body name="housing" childclass="product">
      <freejoint name="housing"/>
      <!-- [OWN] a 50 mm cube of 120 g. -->
      <geom name="housing" size="0.025 0.025 0.025" mass="0.12" rgba="0.85 0.85 0.9 1"/>
    </body>
    <body name="cap" pos="0 0 0.2" childclass="product">
      <freejoint name="cap"/>
      <!-- [OWN] 30 x 30 x 20 mm, 20 g. -->
      <geom name="cap" size="0.015 0.015 0.01" mass="0.02" rgba="0.2 0.55 0.95 1"/>
    </body>
  </worldbody>
  <!-- relpose: the seated cap, 35 mm (half the housing + half the cap) above the
       housing's centre. solref 0.01 s: [OWN] assumption, the weld's time constant
       (softer than the 4 ms contacts). -->
  <equality>
    <weld name="join" body1="housing" body2="cap" relpose="0 0 0.035 1 0 0 0" active="false" solref="0.01 1"/>
  </equality>
</mujoco>
