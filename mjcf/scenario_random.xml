<!-- Random worlds (docs/design.md, "Worlds"): scenario 1's arena plus obstacle slots whose
     positions and sizes are per-env state (UAVNavEnv sets geom_pos and geom_size of the
     slots in each env's copy of the model at every reset; one compiled step for every
     layout). 8 pillar slots (vertical capsules whose caps lie below the floor and above the
     ceiling, as scenario 2's risers: exact cylinders inside the flight volume) and 4 box
     slots (full-height axis-aligned boxes). Slots not in use are parked behind the walls,
     where the lidar (which sees the wall first) never reaches them. The sizes here are
     placeholders; the layout sets them.
     python -m mujoco.viewer --mjcf mjcf/scenario_random.xml -->
<mujoco model="uavjax random world">
  <include file="scenario_1.xml"/>
  <asset>
    <material name="pillar" rgba="0.75 0.55 0.2 1"/>
    <material name="box" rgba="0.45 0.6 0.3 1"/>
  </asset>
  <worldbody>
    <geom name="pillar_0" class="arena" type="capsule" size="0.5 3.15" pos="20 20 2.45" material="pillar"/>
    <geom name="pillar_1" class="arena" type="capsule" size="0.5 3.15" pos="22 20 2.45" material="pillar"/>
    <geom name="pillar_2" class="arena" type="capsule" size="0.5 3.15" pos="24 20 2.45" material="pillar"/>
    <geom name="pillar_3" class="arena" type="capsule" size="0.5 3.15" pos="26 20 2.45" material="pillar"/>
    <geom name="pillar_4" class="arena" type="capsule" size="0.5 3.15" pos="28 20 2.45" material="pillar"/>
    <geom name="pillar_5" class="arena" type="capsule" size="0.5 3.15" pos="30 20 2.45" material="pillar"/>
    <geom name="pillar_6" class="arena" type="capsule" size="0.5 3.15" pos="32 20 2.45" material="pillar"/>
    <geom name="pillar_7" class="arena" type="capsule" size="0.5 3.15" pos="34 20 2.45" material="pillar"/>
    <geom name="box_0" class="arena" type="box" size="0.5 0.5 2.5" pos="20 24 2.5" material="box"/>
    <geom name="box_1" class="arena" type="box" size="0.5 0.5 2.5" pos="22 24 2.5" material="box"/>
    <geom name="box_2" class="arena" type="box" size="0.5 0.5 2.5" pos="24 24 2.5" material="box"/>
    <geom name="box_3" class="arena" type="box" size="0.5 0.5 2.5" pos="26 24 2.5" material="box"/>
  </worldbody>
</mujoco>
