<?xml version="1.0"?>
<!-- A toy block to carry: 30 x 30 x 80 mm, 50 g. Frame: origin at the centre of its bottom
     face, z up. Frame "grasp": 15 mm below the top, z pointing down (an approach from above),
     y along the finger motion. Frame "grasp_side": 20 mm below the top, z pointing along -x (an
     approach from the +x side, for putting it on a shelf). -->
<robot name="toy">
  <link name="body">
    <inertial><mass value="0.05"/><origin xyz="0 0 0.04"/><inertia ixx="3.0e-5" iyy="3.0e-5" izz="0.75e-5" ixy="0" ixz="0" iyz="0"/></inertial>
    <collision><origin xyz="0 0 0.04"/><geometry><box size="0.03 0.03 0.08"/></geometry></collision>
    <visual><origin xyz="0 0 0.04"/><geometry><box size="0.03 0.03 0.08"/></geometry><material name="toy"><color rgba="0.90 0.20 0.20 1"/></material></visual>
  </link>
  <link name="grasp"/>
  <link name="grasp_side"/>
  <joint name="grasp_mount" type="fixed"><parent link="body"/><child link="grasp"/><origin xyz="0 0 0.065" rpy="3.141592653589793 0 0"/></joint>
  <joint name="grasp_side_mount" type="fixed"><parent link="body"/><child link="grasp_side"/><origin xyz="0 0 0.06" rpy="0 -1.5707963267948966 0"/></joint>
</robot>
