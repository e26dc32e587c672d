<!-- The uavjax quadrotor (docs/design.md): a free-joint rigid body of 1.93 kg with
     inertia diag(0.0348, 0.0459, 0.0807) kg m^2, four rotors on 0.279 m arms in X
     configuration, one thrust actuator per rotor site (yaw torque 0.016 x thrust,
     alternating sign, in the style of MuJoCo Menagerie's skydio_x2) and a lidar site on
     top. Its geoms are visual only (contype/conaffinity 0): collisions are judged by the
     lidar and the altitude limits, never by contacts. Included by scenario_*.xml. -->
<mujoco model="quadrotor">
  <default>
    <default class="quadrotor">
      <geom contype="0" conaffinity="0" group="1" mass="0"/>
      <site group="5"/>
      <!-- Thrust-to-weight about 2: 4 x 9.47 N = 2 x 1.93 kg x 9.81 m/s^2. -->
      <motor ctrlrange="0 9.47"/>
    </default>
  </default>

  <asset>
    <material name="quad_frame" rgba="0.15 0.15 0.18 1"/>
    <material name="quad_rotor" rgba="0.85 0.45 0.1 0.6"/>
    <material name="quad_lidar" rgba="0.1 0.5 0.9 1"/>
  </asset>

  <worldbody>
    <body name="quadrotor" pos="0 0 2.5" childclass="quadrotor">
      <freejoint name="root"/>
      <!-- The paper's diag(0.0348, 0.0459, 0.0977) breaks the triangle inequality
           (Ixx + Iyy >= Izz) that every rigid body obeys and MuJoCo enforces; Izz is
           lowered to the largest physical value, Ixx + Iyy = 0.0807. -->
      <inertial pos="0 0 0" mass="1.93" diaginertia="0.0348 0.0459 0.0807"/>
      <geom name="frame" type="box" size="0.08 0.06 0.03" material="quad_frame"/>
      <geom name="arm_13" type="capsule" size="0.012" fromto=" 0.1973  0.1973 0.02 -0.1973 -0.1973 0.02" material="quad_frame"/>
      <geom name="arm_24" type="capsule" size="0.012" fromto="-0.1973  0.1973 0.02  0.1973 -0.1973 0.02" material="quad_frame"/>
      <geom name="rotor_1" type="ellipsoid" size="0.12 0.12 0.005" pos=" 0.1973  0.1973 0.03" material="quad_rotor"/>
      <geom name="rotor_2" type="ellipsoid" size="0.12 0.12 0.005" pos="-0.1973  0.1973 0.03" material="quad_rotor"/>
      <geom name="rotor_3" type="ellipsoid" size="0.12 0.12 0.005" pos="-0.1973 -0.1973 0.03" material="quad_rotor"/>
      <geom name="rotor_4" type="ellipsoid" size="0.12 0.12 0.005" pos=" 0.1973 -0.1973 0.03" material="quad_rotor"/>
      <geom name="lidar" type="sphere" size="0.035" pos="0 0 0.07" material="quad_lidar"/>
      <site name="rotor_1" pos=" 0.1973  0.1973 0.03"/>
      <site name="rotor_2" pos="-0.1973  0.1973 0.03"/>
      <site name="rotor_3" pos="-0.1973 -0.1973 0.03"/>
      <site name="rotor_4" pos=" 0.1973 -0.1973 0.03"/>
      <site name="lidar" pos="0 0 0.07"/>
    </body>
  </worldbody>

  <actuator>
    <!-- Rotors 1 and 3 spin one way, 2 and 4 the other: yaw torque -/+0.016 x thrust. -->
    <motor name="rotor_1" class="quadrotor" site="rotor_1" gear="0 0 1 0 0 -0.016"/>
    <motor name="rotor_2" class="quadrotor" site="rotor_2" gear="0 0 1 0 0  0.016"/>
    <motor name="rotor_3" class="quadrotor" site="rotor_3" gear="0 0 1 0 0 -0.016"/>
    <motor name="rotor_4" class="quadrotor" site="rotor_4" gear="0 0 1 0 0  0.016"/>
  </actuator>
</mujoco>
