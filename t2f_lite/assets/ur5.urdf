<?xml version="1.0"?>
<!-- UR5 built from the official Universal Robots standard DH parameters (t2f_lite, paper section V-A).
     d = [0.089159, 0, 0, 0.10915, 0.09465, 0.0823] m, a = [0, -0.425, -0.39225, 0, 0, 0] m,
     alpha = [pi/2, 0, 0, pi/2, -pi/2, 0]. DH link i: T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
     URDF mapping: base_link = DH frame 0; revolute joint i rotates about z at the origin of DH frame i-1,
     so link_i = DH frame i-1 turned by theta_i; the constant part Tz(d_i) Tx(a_i) Rx(alpha_i) becomes the
     <origin xyz="a_i 0 d_i" rpy="alpha_i 0 0"/> of the next joint. flange = DH frame 6 (the tool flange).
     tool = the gripper TCP, 0.15 m along the flange z axis (a Robotiq 2F-85-like finger length).
     Visuals are plain cylinders: a joint housing along each joint axis and a link along each DH offset. -->
<robot name="ur5">
  <material name="grey"><color rgba="0.75 0.77 0.8 1"/></material>
  <material name="blue"><color rgba="0.25 0.45 0.75 1"/></material>
  <link name="base_link">
    <visual><origin xyz="0 0 0.03" rpy="0 0 0"/><geometry><cylinder radius="0.075" length="0.06"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="shoulder_pan_joint" type="revolute">
    <parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
  </joint>
  <link name="link1">
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.130"/></geometry><material name="blue"/></visual>
    <visual><origin xyz="0 0 0.0445795" rpy="0 0 0"/><geometry><cylinder radius="0.048" length="0.089159"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="shoulder_lift_joint" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.089159" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
  </joint>
  <link name="link2">
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.130"/></geometry><material name="blue"/></visual>
    <visual><origin xyz="-0.2125 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.048" length="0.425"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="elbow_joint" type="revolute">
    <parent link="link2"/><child link="link3"/>
    <origin xyz="-0.425 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
  </joint>
  <link name="link3">
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.05" length="0.110"/></geometry><material name="blue"/></visual>
    <visual><origin xyz="-0.196125 0 0" rpy="0 1.5707963267948966 0"/><geometry><cylinder radius="0.040" length="0.39225"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="wrist_1_joint" type="revolute">
    <parent link="link3"/><child link="link4"/>
    <origin xyz="-0.39225 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
  </joint>
  <link name="link4">
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.100"/></geometry><material name="blue"/></visual>
    <visual><origin xyz="0 0 0.054575" rpy="0 0 0"/><geometry><cylinder radius="0.036" length="0.10915"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="wrist_2_joint" type="revolute">
    <parent link="link4"/><child link="link5"/>
    <origin xyz="0 0 0.10915" rpy="1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
  </joint>
  <link name="link5">
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.100"/></geometry><material name="blue"/></visual>
    <visual><origin xyz="0 0 0.047325" rpy="0 0 0"/><geometry><cylinder radius="0.036" length="0.09465"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="wrist_3_joint" type="revolute">
    <parent link="link5"/><child link="link6"/>
    <origin xyz="0 0 0.09465" rpy="-1.5707963267948966 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="150" velocity="3.15"/>
  </joint>
  <link name="link6">
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.100"/></geometry><material name="blue"/></visual>
    <visual><origin xyz="0 0 0.04115" rpy="0 0 0"/><geometry><cylinder radius="0.036" length="0.0823"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="flange_joint" type="fixed">
    <parent link="link6"/><child link="flange"/>
    <origin xyz="0 0 0.0823" rpy="0 0 0"/>
  </joint>
  <link name="flange">
    <visual><origin xyz="0 0 0.04" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.08"/></geometry><material name="grey"/></visual>
    <visual><origin xyz="0 0.025 0.115" rpy="0 0 0"/><geometry><box size="0.02 0.01 0.07"/></geometry><material name="blue"/></visual>
    <visual><origin xyz="0 -0.025 0.115" rpy="0 0 0"/><geometry><box size="0.02 0.01 0.07"/></geometry><material name="blue"/></visual>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="flange"/><child link="tool"/>
    <origin xyz="0 0 0.15" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
</robot>
