<!-- The closed arena of docs/design.md: interior x, y in [-4.9, 4.9] m, walls 0.2 m thick
     centred at +-5 m, floor at z = 0, a see-through ceiling at 5 m. Static geoms with
     materials (mjx.ray needs one) that the lidar sees. Included by scenario_*.xml. -->
<mujoco model="arena">
  <default>
    <default class="arena">
      <geom contype="0" conaffinity="0" group="0"/>
    </default>
  </default>

  <asset>
    <texture name="grid" type="2d" builtin="checker" width="512" height="512"
             rgb1="0.32 0.34 0.36" rgb2="0.26 0.28 0.30"/>
    <material name="floor" texture="grid" texrepeat="10 10" reflectance="0.05"/>
    <material name="wall" rgba="0.62 0.66 0.70 1"/>
    <material name="ceiling" rgba="0.7 0.8 0.9 0.08"/>
  </asset>

  <worldbody>
    <light name="sun" pos="0 0 12" dir="0 0 -1" directional="true"/>
    <geom name="floor" class="arena" type="plane" size="5 5 0.1" material="floor"/>
    <geom name="wall_px" class="arena" type="box" pos=" 5 0 2.5" size="0.1 5.1 2.5" material="wall"/>
    <geom name="wall_nx" class="arena" type="box" pos="-5 0 2.5" size="0.1 5.1 2.5" material="wall"/>
    <geom name="wall_py" class="arena" type="box" pos="0  5 2.5" size="5.1 0.1 2.5" material="wall"/>
    <geom name="wall_ny" class="arena" type="box" pos="0 -5 2.5" size="5.1 0.1 2.5" material="wall"/>
    <geom name="ceiling" class="arena" type="box" pos="0 0 5.1" size="5.1 5.1 0.1" material="ceiling"/>
  </worldbody>
</mujoco>
