<?xml version="1.0"?>
<!-- compact: a Jackal-sized 4-wheel skid-steer base for dense worlds (BARN).
     Overall footprint 0.508 m x 0.430 m; wheel radius 0.098 m; track 0.39 m.
     The base_link origin is on the wheel axes. Generated once; edit the numbers by hand. -->
<robot name="compact">
  <material name="yellow"><color rgba="0.95 0.75 0.1 1"/></material>
  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>
  <link name="base_link">
    <inertial><mass value="14.0"/><origin xyz="0 0 0.04"/>
      <inertia ixx="0.131250" ixy="0" ixz="0" iyy="0.327325" iyz="0" izz="0.406075"/></inertial>
    <visual><origin xyz="0 0 0.04"/><geometry><box size="0.508 0.3 0.15"/></geometry><material name="yellow"/></visual>
    <collision><origin xyz="0 0 0.04"/><geometry><box size="0.508 0.3 0.15"/></geometry></collision>
  </link>
  <link name="front_left_wheel_link">
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/><stiffness value="30000"/><damping value="1000"/></contact>
    <inertial><mass value="0.6"/><origin xyz="0 0 0"/>
      <inertia ixx="0.001521" ixy="0" ixz="0" iyy="0.002881" iyz="0" izz="0.001521"/></inertial>
    <visual><origin rpy="1.570796 0 0" xyz="0 0 0"/><geometry><cylinder length="0.04" radius="0.098"/></geometry><material name="black"/></visual>
    <collision><origin rpy="1.570796 0 0" xyz="0 0 0"/><geometry><cylinder length="0.04" radius="0.098"/></geometry></collision>
  </link>
  <joint name="front_left_wheel" type="continuous">
    <parent link="base_link"/><child link="front_left_wheel_link"/>
    <origin rpy="0 0 0" xyz="0.131 0.195 0"/><axis xyz="0 1 0"/>
  </joint>
  <link name="front_right_wheel_link">
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/><stiffness value="30000"/><damping value="1000"/></contact>
    <inertial><mass value="0.6"/><origin xyz="0 0 0"/>
      <inertia ixx="0.001521" ixy="0" ixz="0" iyy="0.002881" iyz="0" izz="0.001521"/></inertial>
    <visual><origin rpy="1.570796 0 0" xyz="0 0 0"/><geometry><cylinder length="0.04" radius="0.098"/></geometry><material name="black"/></visual>
    <collision><origin rpy="1.570796 0 0" xyz="0 0 0"/><geometry><cylinder length="0.04" radius="0.098"/></geometry></collision>
  </link>
  <joint name="front_right_wheel" type="continuous">
    <parent link="base_link"/><child link="front_right_wheel_link"/>
    <origin rpy="0 0 0" xyz="0.131 -0.195 0"/><axis xyz="0 1 0"/>
  </joint>
  <link name="rear_left_wheel_link">
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/><stiffness value="30000"/><damping value="1000"/></contact>
    <inertial><mass value="0.6"/><origin xyz="0 0 0"/>
      <inertia ixx="0.001521" ixy="0" ixz="0" iyy="0.002881" iyz="0" izz="0.001521"/></inertial>
    <visual><origin rpy="1.570796 0 0" xyz="0 0 0"/><geometry><cylinder length="0.04" radius="0.098"/></geometry><material name="black"/></visual>
    <collision><origin rpy="1.570796 0 0" xyz="0 0 0"/><geometry><cylinder length="0.04" radius="0.098"/></geometry></collision>
  </link>
  <joint name="rear_left_wheel" type="continuous">
    <parent link="base_link"/><child link="rear_left_wheel_link"/>
    <origin rpy="0 0 0" xyz="-0.131 0.195 0"/><axis xyz="0 1 0"/>
  </joint>
  <link name="rear_right_wheel_link">
    <contact><lateral_friction value="1.0"/><rolling_friction value="0.0"/><stiffness value="30000"/><damping value="1000"/></contact>
    <inertial><mass value="0.6"/><origin xyz="0 0 0"/>
      <inertia ixx="0.001521" ixy="0" ixz="0" iyy="0.002881" iyz="0" izz="0.001521"/></inertial>
    <visual><origin rpy="1.570796 0 0" xyz="0 0 0"/><geometry><cylinder length="0.04" radius="0.098"/></geometry><material name="black"/></visual>
    <collision><origin rpy="1.570796 0 0" xyz="0 0 0"/><geometry><cylinder length="0.04" radius="0.098"/></geometry></collision>
  </link>
  <joint name="rear_right_wheel" type="continuous">
    <parent link="base_link"/><child link="rear_right_wheel_link"/>
    <origin rpy="0 0 0" xyz="-0.131 -0.195 0"/><axis xyz="0 1 0"/>
  </joint>
</robot>
