<?xml version="1.0"?>
<!-- A table: 0.8 x 0.6 m top, 0.7 m high. Frame: origin on the floor under the centre, z up.
     Frame "top" is the centre of the top surface. -->
<robot name="table">
  <link name="base">
    <inertial><mass value="10.0"/><origin xyz="0 0 0.5"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="top"><origin xyz="0 0 0.685"/><geometry><box size="0.80 0.60 0.03"/></geometry></collision>
    <collision name="leg_1"><origin xyz="0.37 0.27 0.335"/><geometry><box size="0.04 0.04 0.67"/></geometry></collision>
    <collision name="leg_2"><origin xyz="-0.37 0.27 0.335"/><geometry><box size="0.04 0.04 0.67"/></geometry></collision>
    <collision name="leg_3"><origin xyz="0.37 -0.27 0.335"/><geometry><box size="0.04 0.04 0.67"/></geometry></collision>
    <collision name="leg_4"><origin xyz="-0.37 -0.27 0.335"/><geometry><box size="0.04 0.04 0.67"/></geometry></collision>
    <visual><origin xyz="0 0 0.685"/><geometry><box size="0.80 0.60 0.03"/></geometry><material name="top"><color rgba="0.85 0.82 0.75 1"/></material></visual>
    <visual><origin xyz="0.37 0.27 0.335"/><geometry><box size="0.04 0.04 0.67"/></geometry><material name="leg"><color rgba="0.3 0.3 0.3 1"/></material></visual>
    <visual><origin xyz="-0.37 0.27 0.335"/><geometry><box size="0.04 0.04 0.67"/></geometry><material name="leg"><color rgba="0.3 0.3 0.3 1"/></material></visual>
    <visual><origin xyz="0.37 -0.27 0.335"/><geometry><box size="0.04 0.04 0.67"/></geometry><material name="leg"><color rgba="0.3 0.3 0.3 1"/></material></visual>
    <visual><origin xyz="-0.37 -0.27 0.335"/><geometry><box size="0.04 0.04 0.67"/></geometry><material name="leg"><color rgba="0.3 0.3 0.3 1"/></material></visual>
  </link>
  <link name="top"/>
  <joint name="top_mount" type="fixed"><parent link="base"/><child link="top"/><origin xyz="0 0 0.70"/></joint>
</robot>
