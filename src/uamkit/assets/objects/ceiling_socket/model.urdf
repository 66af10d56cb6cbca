<?xml version="1.0"?>
<!-- A ceiling-mounted lamp socket: a 140 x 140 x 20 mm mounting plate with a downward receptacle
     (inner 22 x 22 mm, 20 mm deep) for the light bulb's base. Frame: origin at the plate's top
     centre (on the ceiling), z up. Frame "receptacle": the receptacle's opening, z pointing up
     into it (insertion direction). -->
<robot name="ceiling_socket">
  <link name="mount">
    <inertial><mass value="0.3"/><origin xyz="0 0 -0.01"/><inertia ixx="5e-4" iyy="5e-4" izz="9e-4" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision name="plate"><origin xyz="0 0 -0.01"/><geometry><box size="0.14 0.14 0.02"/></geometry></collision>
    <collision name="wall_px"><origin xyz="0.016 0 -0.03"/><geometry><box size="0.01 0.042 0.02"/></geometry></collision>
    <collision name="wall_nx"><origin xyz="-0.016 0 -0.03"/><geometry><box size="0.01 0.042 0.02"/></geometry></collision>
    <collision name="wall_py"><origin xyz="0 0.016 -0.03"/><geometry><box size="0.022 0.01 0.02"/></geometry></collision>
    <collision name="wall_ny"><origin xyz="0 -0.016 -0.03"/><geometry><box size="0.022 0.01 0.02"/></geometry></collision>
    <visual><origin xyz="0 0 -0.01"/><geometry><box size="0.14 0.14 0.02"/></geometry><material name="plate"><color rgba="0.95 0.95 0.95 1"/></material></visual>
    <visual><origin xyz="0.016 0 -0.03"/><geometry><box size="0.01 0.042 0.02"/></geometry><material name="socket"><color rgba="0.2 0.2 0.2 1"/></material></visual>
    <visual><origin xyz="-0.016 0 -0.03"/><geometry><box size="0.01 0.042 0.02"/></geometry><material name="socket"><color rgba="0.2 0.2 0.2 1"/></material></visual>
    <visual><origin xyz="0 0.016 -0.03"/><geometry><box size="0.022 0.01 0.02"/></geometry><material name="socket"><color rgba="0.2 0.2 0.2 1"/></material></visual>
    <visual><origin xyz="0 -0.016 -0.03"/><geometry><box size="0.022 0.01 0.02"/></geometry><material name="socket"><color rgba="0.2 0.2 0.2 1"/></material></visual>
  </link>
  <link name="receptacle"/>
  <joint name="receptacle_mount" type="fixed"><parent link="mount"/><child link="receptacle"/><origin xyz="0 0 -0.04"/></joint>
</robot>
