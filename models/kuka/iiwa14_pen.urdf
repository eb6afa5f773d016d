<?xml version="1.0"?>
<!-- KUKA LBR iiwa 14, written for cewrite-drake from the kinematic and inertial numbers in
     shared/reference/robot_models.md; primitive geometry (cylinders), visual only.
     A pen (cylinder + sphere tip) is welded to the flange (45 mm beyond joint 7); its tip
     sphere is the only collision geometry, with the pen-on-paper friction coefficient. -->
<robot name="iiwa14" xmlns:drake="http://drake.mit.edu">
  <link name="iiwa_link_0">
    <inertial><origin xyz="-0.1 0 0.07" rpy="0 0 0"/><mass value="5"/>
      <inertia ixx="0.05" iyy="0.06" izz="0.03" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.07875" rpy="0 0 0"/><geometry><cylinder radius="0.09" length="0.1575"/></geometry>
      <material name="iiwa_link_0_color"><color rgba="0.4 0.4 0.4 1"/></material></visual>
    <visual><geometry><sphere radius="0.09"/></geometry><material name="iiwa_link_0_joint"><color rgba="0.4 0.4 0.4 1"/></material></visual>
  </link>
  <link name="iiwa_link_1">
    <inertial><origin xyz="0 -0.03 0.12" rpy="0 0 0"/><mass value="5.76"/>
      <inertia ixx="0.033" iyy="0.0333" izz="0.0123" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.10125" rpy="0 0 0"/><geometry><cylinder radius="0.075" length="0.2025"/></geometry>
      <material name="iiwa_link_1_color"><color rgba="0.92 0.92 0.92 1"/></material></visual>
    <visual><geometry><sphere radius="0.075"/></geometry><material name="iiwa_link_1_joint"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <link name="iiwa_link_2">
    <inertial><origin xyz="0.0003 0.059 0.042" rpy="0 0 0"/><mass value="6.35"/>
      <inertia ixx="0.0305" iyy="0.011" izz="0.0304" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.10225 0" rpy="1.570796326794897 0 0"/><geometry><cylinder radius="0.07" length="0.2045"/></geometry>
      <material name="iiwa_link_2_color"><color rgba="1.0 0.45 0.05 1"/></material></visual>
    <visual><geometry><sphere radius="0.07"/></geometry><material name="iiwa_link_2_joint"><color rgba="1.0 0.45 0.05 1"/></material></visual>
  </link>
  <link name="iiwa_link_3">
    <inertial><origin xyz="0 0.03 0.13" rpy="0 0 0"/><mass value="3.5"/>
      <inertia ixx="0.025" iyy="0.0238" izz="0.0076" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.10775" rpy="0 0 0"/><geometry><cylinder radius="0.065" length="0.2155"/></geometry>
      <material name="iiwa_link_3_color"><color rgba="0.92 0.92 0.92 1"/></material></visual>
    <visual><geometry><sphere radius="0.065"/></geometry><material name="iiwa_link_3_joint"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <link name="iiwa_link_4">
    <inertial><origin xyz="0 0.067 0.034" rpy="0 0 0"/><mass value="3.5"/>
      <inertia ixx="0.017" iyy="0.006" izz="0.0164" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.09225 0" rpy="1.570796326794897 0 0"/><geometry><cylinder radius="0.065" length="0.1845"/></geometry>
      <material name="iiwa_link_4_color"><color rgba="1.0 0.45 0.05 1"/></material></visual>
    <visual><geometry><sphere radius="0.065"/></geometry><material name="iiwa_link_4_joint"><color rgba="1.0 0.45 0.05 1"/></material></visual>
  </link>
  <link name="iiwa_link_5">
    <inertial><origin xyz="0.0001 0.021 0.076" rpy="0 0 0"/><mass value="3.5"/>
      <inertia ixx="0.01" iyy="0.0087" izz="0.00449" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.10775" rpy="0 0 0"/><geometry><cylinder radius="0.06" length="0.2155"/></geometry>
      <material name="iiwa_link_5_color"><color rgba="0.92 0.92 0.92 1"/></material></visual>
    <visual><geometry><sphere radius="0.06"/></geometry><material name="iiwa_link_5_joint"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <link name="iiwa_link_6">
    <inertial><origin xyz="0 0.0006 0.0004" rpy="0 0 0"/><mass value="1.8"/>
      <inertia ixx="0.0049" iyy="0.0047" izz="0.0036" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0.04050 0" rpy="1.570796326794897 0 0"/><geometry><cylinder radius="0.06" length="0.081"/></geometry>
      <material name="iiwa_link_6_color"><color rgba="1.0 0.45 0.05 1"/></material></visual>
    <visual><geometry><sphere radius="0.06"/></geometry><material name="iiwa_link_6_joint"><color rgba="1.0 0.45 0.05 1"/></material></visual>
  </link>
  <link name="iiwa_link_7">
    <inertial><origin xyz="0 0 0.02" rpy="0 0 0"/><mass value="1.2"/>
      <inertia ixx="0.001" iyy="0.001" izz="0.001" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.02250" rpy="0 0 0"/><geometry><cylinder radius="0.045" length="0.045"/></geometry>
      <material name="iiwa_link_7_color"><color rgba="0.92 0.92 0.92 1"/></material></visual>
    <visual><geometry><sphere radius="0.045"/></geometry><material name="iiwa_link_7_joint"><color rgba="0.92 0.92 0.92 1"/></material></visual>
  </link>
  <joint name="iiwa_joint_1" type="revolute">
    <parent link="iiwa_link_0"/><child link="iiwa_link_1"/>
    <origin xyz="0 0 0.1575" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="320" velocity="1.4835298641951802"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="iiwa_joint_2" type="revolute">
    <parent link="iiwa_link_1"/><child link="iiwa_link_2"/>
    <origin xyz="0 0 0.2025" rpy="1.570796326794897 0 3.141592653589793"/><axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="320" velocity="1.4835298641951802"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="iiwa_joint_3" type="revolute">
    <parent link="iiwa_link_2"/><child link="iiwa_link_3"/>
    <origin xyz="0 0.2045 0" rpy="1.570796326794897 0 3.141592653589793"/><axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="176" velocity="1.7453292519943295"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="iiwa_joint_4" type="revolute">
    <parent link="iiwa_link_3"/><child link="iiwa_link_4"/>
    <origin xyz="0 0 0.2155" rpy="1.570796326794897 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="176" velocity="1.3089969389957472"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="iiwa_joint_5" type="revolute">
    <parent link="iiwa_link_4"/><child link="iiwa_link_5"/>
    <origin xyz="0 0.1845 0" rpy="-1.570796326794897 3.141592653589793 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.96705972839" upper="2.96705972839" effort="110" velocity="2.2689280275926285"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="iiwa_joint_6" type="revolute">
    <parent link="iiwa_link_5"/><child link="iiwa_link_6"/>
    <origin xyz="0 0 0.2155" rpy="1.570796326794897 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-2.09439510239" upper="2.09439510239" effort="40" velocity="2.356194490192345"/>
    <dynamics damping="0.5"/>
  </joint>
  <joint name="iiwa_joint_7" type="revolute">
    <parent link="iiwa_link_6"/><child link="iiwa_link_7"/>
    <origin xyz="0 0.081 0" rpy="-1.570796326794897 3.141592653589793 0"/><axis xyz="0 0 1"/>
    <limit lower="-3.05432619099" upper="3.05432619099" effort="40" velocity="2.356194490192345"/>
    <dynamics damping="0.5"/>
  </joint>
  <transmission type="SimpleTransmission" name="iiwa_joint_1_tran">
    <robotNamespace>/iiwa</robotNamespace>
    <joint name="iiwa_joint_1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_joint_1_motor"><hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission type="SimpleTransmission" name="iiwa_joint_2_tran">
    <robotNamespace>/iiwa</robotNamespace>
    <joint name="iiwa_joint_2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_joint_2_motor"><hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission type="SimpleTransmission" name="iiwa_joint_3_tran">
    <robotNamespace>/iiwa</robotNamespace>
    <joint name="iiwa_joint_3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_joint_3_motor"><hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission type="SimpleTransmission" name="iiwa_joint_4_tran">
    <robotNamespace>/iiwa</robotNamespace>
    <joint name="iiwa_joint_4"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_joint_4_motor"><hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission type="SimpleTransmission" name="iiwa_joint_5_tran">
    <robotNamespace>/iiwa</robotNamespace>
    <joint name="iiwa_joint_5"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_joint_5_motor"><hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission type="SimpleTransmission" name="iiwa_joint_6_tran">
    <robotNamespace>/iiwa</robotNamespace>
    <joint name="iiwa_joint_6"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_joint_6_motor"><hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <transmission type="SimpleTransmission" name="iiwa_joint_7_tran">
    <robotNamespace>/iiwa</robotNamespace>
    <joint name="iiwa_joint_7"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="iiwa_joint_7_motor"><hardwareInterface>EffortJointInterface</hardwareInterface>
      <mechanicalReduction>1</mechanicalReduction></actuator>
  </transmission>
  <!-- Pen: 120 mm cylinder (radius 5 mm) along the flange z axis, a 3 mm sphere at its end.
       The pen tip frame is the lowest point of the sphere, 123 mm from the flange. -->
  <link name="pen">
    <inertial><origin xyz="0 0 0.06" rpy="0 0 0"/><mass value="0.05"/>
      <inertia ixx="6.3e-5" iyy="6.3e-5" izz="6.3e-7" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 0.06" rpy="0 0 0"/><geometry><cylinder radius="0.005" length="0.12"/></geometry>
      <material name="pen_body"><color rgba="0.1 0.2 0.7 1"/></material></visual>
    <visual><origin xyz="0 0 0.12" rpy="0 0 0"/><geometry><sphere radius="0.003"/></geometry>
      <material name="pen_ink"><color rgba="0.05 0.05 0.05 1"/></material></visual>
    <collision name="pen_tip"><origin xyz="0 0 0.12" rpy="0 0 0"/><geometry><sphere radius="0.003"/></geometry>
      <drake:proximity_properties>
        <drake:mu_dynamic value="0.3"/><drake:mu_static value="0.3"/>
        <drake:point_contact_stiffness value="20000"/>
        <drake:hunt_crossley_dissipation value="20"/>
      </drake:proximity_properties>
    </collision>
  </link>
  <joint name="pen_mount" type="fixed"><parent link="iiwa_link_7"/><child link="pen"/>
    <origin xyz="0 0 0.045" rpy="0 0 0"/></joint>
  <link name="pen_tip"/>
  <joint name="pen_tip_joint" type="fixed"><parent link="pen"/><child link="pen_tip"/>
    <origin xyz="0 0 0.123" rpy="0 0 0"/></joint>
</robot>
