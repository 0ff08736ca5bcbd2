<?xml version="1.0"?>
<!-- 1/10-scale all-wheel-drive crawler for ado-gym, written for this project.
     Frame: x forward, y left, z up; origin at the chassis centre.
     Wheelbase 0.32 m, track 0.25 m, wheel radius 0.06 m, overall length ~0.44 m,
     mass ~2.46 kg. Each corner: a prismatic suspension joint (spring/damper applied by
     ado_gym.sim.vehicle), front corners a steering knuckle, then a continuous wheel joint
     driven by a torque-limited DC motor model. -->
<robot name="ado_crawler">
  <material name="body"><color rgba="0.85 0.25 0.1 1"/></material>
  <material name="tyre"><color rgba="0.08 0.08 0.08 1"/></material>
  <material name="metal"><color rgba="0.6 0.6 0.6 1"/></material>
  <link name="chassis">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="1.6"/>
      <inertia ixx="4.653e-03" ixy="0" ixz="0" iyy="2.167e-02" iyz="0" izz="2.565e-02"/>
    </inertial>
    <visual><geometry><box size="0.40 0.18 0.05"/></geometry><material name="body"/></visual>
    <visual><origin xyz="0.02 0 0.05"/><geometry><box size="0.26 0.16 0.05"/></geometry><material name="body"/></visual>
    <collision><geometry><box size="0.40 0.18 0.05"/></geometry></collision>
  </link>
  <joint name="susp_fl" type="prismatic">
    <parent link="chassis"/><child link="hub_fl"/>
    <origin xyz="0.16 0.125 -0.04" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="200" velocity="5"/>
  </joint>
  <link name="hub_fl">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.000e-05" ixy="0" ixz="0" iyy="2.000e-05" iyz="0" izz="2.000e-05"/>
    </inertial>
    <visual><geometry><box size="0.03 0.02 0.03"/></geometry><material name="metal"/></visual>
  </link>
  <joint name="steer_fl" type="revolute">
    <parent link="hub_fl"/><child link="knuckle_fl"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.6" effort="10" velocity="8"/>
  </joint>
  <link name="knuckle_fl">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="1.000e-05" ixy="0" ixz="0" iyy="1.000e-05" iyz="0" izz="1.000e-05"/>
    </inertial>
  </link>
  <joint name="wheel_fl" type="continuous">
    <parent link="knuckle_fl"/><child link="wheel_fl"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_fl">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="1.603e-04" ixy="0" ixz="0" iyy="2.700e-04" iyz="0" izz="1.603e-04"/>
    </inertial>
    <visual><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.045"/></geometry><material name="tyre"/></visual>
    <collision><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.045"/></geometry></collision>
  </link>
  <joint name="susp_fr" type="prismatic">
    <parent link="chassis"/><child link="hub_fr"/>
    <origin xyz="0.16 -0.125 -0.04" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="200" velocity="5"/>
  </joint>
  <link name="hub_fr">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.000e-05" ixy="0" ixz="0" iyy="2.000e-05" iyz="0" izz="2.000e-05"/>
    </inertial>
    <visual><geometry><box size="0.03 0.02 0.03"/></geometry><material name="metal"/></visual>
  </link>
  <joint name="steer_fr" type="revolute">
    <parent link="hub_fr"/><child link="knuckle_fr"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.6" effort="10" velocity="8"/>
  </joint>
  <link name="knuckle_fr">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="1.000e-05" ixy="0" ixz="0" iyy="1.000e-05" iyz="0" izz="1.000e-05"/>
    </inertial>
  </link>
  <joint name="wheel_fr" type="continuous">
    <parent link="knuckle_fr"/><child link="wheel_fr"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_fr">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="1.603e-04" ixy="0" ixz="0" iyy="2.700e-04" iyz="0" izz="1.603e-04"/>
    </inertial>
    <visual><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.045"/></geometry><material name="tyre"/></visual>
    <collision><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.045"/></geometry></collision>
  </link>
  <joint name="susp_rl" type="prismatic">
    <parent link="chassis"/><child link="hub_rl"/>
    <origin xyz="-0.16 0.125 -0.04" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="200" velocity="5"/>
  </joint>
  <link name="hub_rl">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.000e-05" ixy="0" ixz="0" iyy="2.000e-05" iyz="0" izz="2.000e-05"/>
    </inertial>
    <visual><geometry><box size="0.03 0.02 0.03"/></geometry><material name="metal"/></visual>
  </link>
  <joint name="wheel_rl" type="continuous">
    <parent link="hub_rl"/><child link="wheel_rl"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_rl">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="1.603e-04" ixy="0" ixz="0" iyy="2.700e-04" iyz="0" izz="1.603e-04"/>
    </inertial>
    <visual><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.045"/></geometry><material name="tyre"/></visual>
    <collision><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.045"/></geometry></collision>
  </link>
  <joint name="susp_rr" type="prismatic">
    <parent link="chassis"/><child link="hub_rr"/>
    <origin xyz="-0.16 -0.125 -0.04" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.03" upper="0.03" effort="200" velocity="5"/>
  </joint>
  <link name="hub_rr">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.05"/>
      <inertia ixx="2.000e-05" ixy="0" ixz="0" iyy="2.000e-05" iyz="0" izz="2.000e-05"/>
    </inertial>
    <visual><geometry><box size="0.03 0.02 0.03"/></geometry><material name="metal"/></visual>
  </link>
  <joint name="wheel_rr" type="continuous">
    <parent link="hub_rr"/><child link="wheel_rr"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
  </joint>
  <link name="wheel_rr">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.15"/>
      <inertia ixx="1.603e-04" ixy="0" ixz="0" iyy="2.700e-04" iyz="0" izz="1.603e-04"/>
    </inertial>
    <visual><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.045"/></geometry><material name="tyre"/></visual>
    <collision><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.06" length="0.045"/></geometry></collision>
  </link>
</robot>
