<!-- Scenario 2 (docs/design.md): scenario 1's arena plus four drilling risers of radius
     0.6 m at (+-2, +-2). mjx.ray does not intersect cylinders, so the risers are capsules
     whose hemispherical caps lie below the floor and above the ceiling: inside the flight
     volume (0.2 <= z <= 4.8) each is an exact vertical cylinder.
     python -m mujoco.viewer --mjcf mjcf/scenario_2.xml -->
<mujoco model="uavjax scenario 2">
  <include file="scenario_1.xml"/>
  <asset>
    <material name="riser" rgba="0.75 0.55 0.2 1"/>
  </asset>
  <worldbody>
    <geom name="riser_pp" class="arena" type="capsule" size="0.6" fromto=" 2  2 -0.7  2  2 5.6" material="riser"/>
    <geom name="riser_np" class="arena" type="capsule" size="0.6" fromto="-2  2 -0.7 -2  2 5.6" material="riser"/>
    <geom name="riser_nn" class="arena" type="capsule" size="0.6" fromto="-2 -2 -0.7 -2 -2 5.6" material="riser"/>
    <geom name="riser_pn" class="arena" type="capsule" size="0.6" fromto=" 2 -2 -0.7  2 -2 5.6" material="riser"/>
  </worldbody>
</mujoco>
