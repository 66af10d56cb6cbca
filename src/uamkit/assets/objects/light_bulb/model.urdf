<?xml version="1.0"?>
<!-- A small light bulb standing on its base: 16 mm metal base (r 8 mm), glass bulb (r 16 mm),
     30 g. Frame: origin at the base tip (the contact end), z along the bulb away from the base,
     i.e. up when it stands. Frame "grasp": 10 mm above the glass equator, z pointing down toward the base
     (approach from above). Frame "base_tip": the base tip, z pointing out of the base. -->
<robot name="light_bulb">
  <link name="body">
    <inertial><mass value="0.03"/><origin xyz="0 0 0.03"/><inertia ixx="4e-6" iyy="4e-6" izz="3e-6" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="base"><origin xyz="0 0 0.008"/><geometry><cylinder radius="0.008" length="0.016"/></geometry></collision>
    <collision name="glass"><origin xyz="0 0 0.032"/><geometry><sphere radius="0.016"/></geometry></collision>
    <visual><origin xyz="0 0 0.008"/><geometry><cylinder radius="0.008" length="0.016"/></geometry><material name="metal"><color rgba="0.7 0.7 0.72 1"/></material></visual>
    <visual><origin xyz="0 0 0.032"/><geometry><sphere radius="0.016"/></geometry><material name="glass"><color rgba="1.0 0.95 0.6 0.8"/></material></visual>
  </link>
  <link name="grasp"/>
  <link name="base_tip"/>
  <joint name="grasp_mount" type="fixed"><parent link="body"/><child link="grasp"/><origin xyz="0 0 0.042" rpy="3.141592653589793 0 0"/></joint>
  <joint name="base_tip_mount" type="fixed"><parent link="body"/><child link="base_tip"/><origin rpy="3.141592653589793 0 0"/></joint>
</robot>
