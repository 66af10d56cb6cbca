<?xml version="1.0"?>
<!-- A cabinet with one prismatic drawer. Dimensions: README.md. Frame: origin at the carcass's
     bottom-centre, x out of the front face, z up. -->
<robot name="drawer_cabinet">
  <link name="carcass">
    <inertial><mass value="5.0"/><origin xyz="0 0 0.11"/><inertia ixx="0.15" iyy="0.15" izz="0.15" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="bottom"><origin xyz="0 0 0.01"/><geometry><box size="0.40 0.50 0.02"/></geometry></collision>
    <collision name="top"><origin xyz="0 0 0.21"/><geometry><box size="0.40 0.50 0.02"/></geometry></collision>
    <collision name="left"><origin xyz="0 0.24 0.11"/><geometry><box size="0.40 0.02 0.22"/></geometry></collision>
    <collision name="right"><origin xyz="0 -0.24 0.11"/><geometry><box size="0.40 0.02 0.22"/></geometry></collision>
    <collision name="back"><origin xyz="-0.19 0 0.11"/><geometry><box size="0.02 0.50 0.22"/></geometry></collision>
    <visual><origin xyz="0 0 0.01"/><geometry><box size="0.40 0.50 0.02"/></geometry><material name="wood"><color rgba="0.62 0.45 0.30 1"/></material></visual>
    <visual><origin xyz="0 0 0.21"/><geometry><box size="0.40 0.50 0.02"/></geometry><material name="wood"><color rgba="0.62 0.45 0.30 1"/></material></visual>
    <visual><origin xyz="0 0.24 0.11"/><geometry><box size="0.40 0.02 0.22"/></geometry><material name="wood"><color rgba="0.62 0.45 0.30 1"/></material></visual>
    <visual><origin xyz="0 -0.24 0.11"/><geometry><box size="0.40 0.02 0.22"/></geometry><material name="wood"><color rgba="0.62 0.45 0.30 1"/></material></visual>
    <visual><origin xyz="-0.19 0 0.11"/><geometry><box size="0.02 0.50 0.22"/></geometry><material name="wood"><color rgba="0.62 0.45 0.30 1"/></material></visual>
  </link>
  <link name="drawer">
    <inertial><mass value="0.4"/><origin xyz="-0.17 0 0.0"/><inertia ixx="0.006" iyy="0.005" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="front"><origin xyz="0.01 0 0.0"/><geometry><box size="0.02 0.46 0.18"/></geometry></collision>
    <collision name="floor"><origin xyz="-0.17 0 -0.075"/><geometry><box size="0.34 0.42 0.01"/></geometry></collision>
    <collision name="left"><origin xyz="-0.17 0.205 -0.03"/><geometry><box size="0.34 0.01 0.10"/></geometry></collision>
    <collision name="right"><origin xyz="-0.17 -0.205 -0.03"/><geometry><box size="0.34 0.01 0.10"/></geometry></collision>
    <collision name="back"><origin xyz="-0.335 0 -0.03"/><geometry><box size="0.01 0.42 0.10"/></geometry></collision>
    <visual><origin xyz="0.01 0 0.0"/><geometry><box size="0.02 0.46 0.18"/></geometry><material name="front"><color rgba="0.80 0.70 0.55 1"/></material></visual>
    <visual><origin xyz="-0.17 0 -0.075"/><geometry><box size="0.34 0.42 0.01"/></geometry><material name="inner"><color rgba="0.75 0.62 0.45 1"/></material></visual>
    <visual><origin xyz="-0.17 0.205 -0.03"/><geometry><box size="0.34 0.01 0.10"/></geometry><material name="inner"><color rgba="0.75 0.62 0.45 1"/></material></visual>
    <visual><origin xyz="-0.17 -0.205 -0.03"/><geometry><box size="0.34 0.01 0.10"/></geometry><material name="inner"><color rgba="0.75 0.62 0.45 1"/></material></visual>
    <visual><origin xyz="-0.335 0 -0.03"/><geometry><box size="0.01 0.42 0.10"/></geometry><material name="inner"><color rgba="0.75 0.62 0.45 1"/></material></visual>
  </link>
  <link name="handle">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="bar"><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.008" length="0.12"/></geometry></collision>
    <collision name="post_left"><origin xyz="-0.02 0.055 0"/><geometry><box size="0.04 0.01 0.01"/></geometry></collision>
    <collision name="post_right"><origin xyz="-0.02 -0.055 0"/><geometry><box size="0.04 0.01 0.01"/></geometry></collision>
    <visual><origin rpy="1.5707963 0 0"/><geometry><cylinder radius="0.008" length="0.12"/></geometry><material name="metal"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="-0.02 0.055 0"/><geometry><box size="0.04 0.01 0.01"/></geometry><material name="metal"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="-0.02 -0.055 0"/><geometry><box size="0.04 0.01 0.01"/></geometry><material name="metal"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <!-- grasp frame: z into the handle (approach), y along the finger motion (vertical) -->
  <link name="handle_grasp"/>
  <joint name="drawer_joint" type="prismatic">
    <parent link="carcass"/><child link="drawer"/>
    <origin xyz="0.20 0 0.11"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.32" effort="20" velocity="0.5"/>
    <dynamics damping="2.0" friction="0.3"/>
  </joint>
  <joint name="handle_mount" type="fixed">
    <parent link="drawer"/><child link="handle"/><origin xyz="0.06 0 0.03"/>
  </joint>
  <joint name="handle_grasp_mount" type="fixed">
    <parent link="handle"/><child link="handle_grasp"/><origin rpy="1.5707963267948966 0 -1.5707963267948966"/>
  </joint>
</robot>
