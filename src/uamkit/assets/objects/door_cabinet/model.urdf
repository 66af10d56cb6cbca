<?xml version="1.0"?>
<!-- A cabinet with one revolute door and a middle shelf. Dimensions: README.md. Frame: origin at
     the carcass's bottom-centre, x out of the front face, z up. The door opens to negative
     angles (-1.57 rad: fully open). -->
<robot name="door_cabinet">
  <link name="carcass">
    <inertial><mass value="8.0"/><origin xyz="0 0 0.25"/><inertia ixx="0.3" iyy="0.3" izz="0.3" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="bottom"><origin xyz="0 0 0.01"/><geometry><box size="0.40 0.50 0.02"/></geometry></collision>
    <collision name="top"><origin xyz="0 0 0.49"/><geometry><box size="0.40 0.50 0.02"/></geometry></collision>
    <collision name="left"><origin xyz="0 0.24 0.25"/><geometry><box size="0.40 0.02 0.50"/></geometry></collision>
    <collision name="right"><origin xyz="0 -0.24 0.25"/><geometry><box size="0.40 0.02 0.50"/></geometry></collision>
    <collision name="back"><origin xyz="-0.19 0 0.25"/><geometry><box size="0.02 0.50 0.50"/></geometry></collision>
    <collision name="shelf"><origin xyz="0 0 0.25"/><geometry><box size="0.38 0.46 0.02"/></geometry></collision>
    <visual><origin xyz="0 0 0.01"/><geometry><box size="0.40 0.50 0.02"/></geometry><material name="wood"><color rgba="0.55 0.40 0.28 1"/></material></visual>
    <visual><origin xyz="0 0 0.49"/><geometry><box size="0.40 0.50 0.02"/></geometry><material name="wood"><color rgba="0.55 0.40 0.28 1"/></material></visual>
    <visual><origin xyz="0 0.24 0.25"/><geometry><box size="0.40 0.02 0.50"/></geometry><material name="wood"><color rgba="0.55 0.40 0.28 1"/></material></visual>
    <visual><origin xyz="0 -0.24 0.25"/><geometry><box size="0.40 0.02 0.50"/></geometry><material name="wood"><color rgba="0.55 0.40 0.28 1"/></material></visual>
    <visual><origin xyz="-0.19 0 0.25"/><geometry><box size="0.02 0.50 0.50"/></geometry><material name="wood"><color rgba="0.55 0.40 0.28 1"/></material></visual>
    <visual><origin xyz="0 0 0.25"/><geometry><box size="0.38 0.46 0.02"/></geometry><material name="shelf"><color rgba="0.70 0.58 0.42 1"/></material></visual>
  </link>
  <link name="door">
    <inertial><mass value="0.5"/><origin xyz="0.01 -0.25 0"/><inertia ixx="0.02" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="panel"><origin xyz="0.01 -0.25 0"/><geometry><box size="0.02 0.49 0.48"/></geometry></collision>
    <visual><origin xyz="0.01 -0.25 0"/><geometry><box size="0.02 0.49 0.48"/></geometry><material name="door"><color rgba="0.80 0.70 0.55 1"/></material></visual>
  </link>
  <link name="handle">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" iyy="1e-5" izz="1e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="bar"><geometry><cylinder radius="0.008" length="0.12"/></geometry></collision>
    <collision name="post_top"><origin xyz="-0.02 0 0.055"/><geometry><box size="0.04 0.01 0.01"/></geometry></collision>
    <collision name="post_bottom"><origin xyz="-0.02 0 -0.055"/><geometry><box size="0.04 0.01 0.01"/></geometry></collision>
    <visual><geometry><cylinder radius="0.008" length="0.12"/></geometry><material name="metal"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="-0.02 0 0.055"/><geometry><box size="0.04 0.01 0.01"/></geometry><material name="metal"><color rgba="0.75 0.75 0.78 1"/></material></visual>
    <visual><origin xyz="-0.02 0 -0.055"/><geometry><box size="0.04 0.01 0.01"/></geometry><material name="metal"><color rgba="0.75 0.75 0.78 1"/></material></visual>
  </link>
  <!-- grasp frame: z into the handle (approach), y along the finger motion (horizontal) -->
  <link name="handle_grasp"/>
  <joint name="door_joint" type="revolute">
    <parent link="carcass"/><child link="door"/>
    <origin xyz="0.20 0.25 0.25"/><axis xyz="0 0 -1"/>
    <limit lower="-1.57" upper="0" effort="20" velocity="1.0"/>
    <dynamics damping="0.5" friction="0.05"/>
  </joint>
  <joint name="handle_mount" type="fixed">
    <parent link="door"/><child link="handle"/><origin xyz="0.06 -0.44 0"/>
  </joint>
  <joint name="handle_grasp_mount" type="fixed">
    <parent link="handle"/><child link="handle_grasp"/><origin rpy="0 -1.5707963267948966 0"/>
  </joint>
</robot>
