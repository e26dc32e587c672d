<!-- Scenario 1 (docs/design.md): the empty arena.
     python -m mujoco.viewer --mjcf mjcf/scenario_1.xml -->
<mujoco model="uavjax scenario 1">
  <compiler angle="radian"/>
  <!-- Physics at 100 Hz (Gazebo's step). Contacts and constraints are off: collisions are
       judged by the lidar and the altitude limits (docs/design.md). The model has no springs
       or dampers, and the controller clips its own rotor commands, so those passes are off. -->
  <option timestep="0.01" gravity="0 0 -9.81">
    <flag contact="disable" constraint="disable" spring="disable" damper="disable" eulerdamp="disable" clampctrl="disable"/>
  </option>
  <visual>
    <global offwidth="1280" offheight="720"/>
  </visual>
  <include file="arena.xml"/>
  <include file="quadrotor.xml"/>
</mujoco>
