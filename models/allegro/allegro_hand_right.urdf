<?xml version="1.0"?>
<!-- Allegro right hand (16 DOF), written for cewrite-drake from the joint and inertia table in
     shared/reference/robot_models.md (public Allegro kinematics). Primitive geometry only: boxes
     and cylinders sized to the links, spheres at the fingertips. Joint and link names follow the
     public model (joint_0..joint_15, palm_link, link_*_tip). Fingers: index 0-3, middle 4-7,
     ring 8-11, thumb 12-15. The *_tip frame origin is the fingertip point. Collision geometry: the
     thumb, index and middle fingertip spheres only (compliant hydroelastic pads, modulus 1e6 Pa,
     Hunt-Crossley 10 s/m, friction 1.0; point-contact stiffness 3000 N/m for the point-contact
     option), the fingers that hold the pen; links and the ring finger have visual geometry only. Every revolute joint has its limits,
     effort 0.7 N m, velocity 7 rad/s, damping 0.015 N m s/rad, and an actuator. -->
<robot name="allegro_hand_right" xmlns:drake="http://drake.mit.edu">
  <material name="black"><color rgba="0.15 0.15 0.15 1"/></material>
  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>
  <link name="hand_root"/>
  <link name="palm_link">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.4154"/><inertia ixx="0.00208916" iyy="0.00182848" izz="0.000482459" ixy="-3.63457e-06" ixz="0.000223277" iyz="-1.75634e-05"/></inertial>
    <visual><origin xyz="-0.0093 0 -0.0475" rpy="0 0 0"/><geometry><box size="0.0408 0.1130 0.0950"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_0">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0119"/><inertia ixx="1.95377e-06" iyy="1.17908e-06" izz="1.49673e-06" ixy="3.03372e-09" ixz="8.92323e-08" iyz="-3.7069e-08"/></inertial>
    <visual><origin xyz="0 0 0.00820" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0164"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_1">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.065"/><inertia ixx="7.19218e-05" iyy="7.4377e-05" izz="5.40622e-06" ixy="0.0" ixz="0.0" iyz="7.32186e-07"/></inertial>
    <visual><origin xyz="0 0 0.02700" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0540"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_2">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0355"/><inertia ixx="3.16925e-05" iyy="3.10516e-05" izz="3.20319e-06" ixy="1.07094e-09" ixz="-4.91273e-09" iyz="3.87549e-08"/></inertial>
    <visual><origin xyz="0 0 0.01920" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0384"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_3">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0096"/><inertia ixx="2.13975e-06" iyy="1.52036e-06" izz="1.20271e-06" ixy="1.59554e-09" ixz="-7.47528e-09" iyz="-9.89336e-09"/></inertial>
    <visual><origin xyz="0 0 0.01335" rpy="0 0 0"/><geometry><cylinder radius="0.0098" length="0.0267"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_3_tip">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0168"/><inertia ixx="1.19599e-05" iyy="1.19598e-05" izz="1.10345e-06" ixy="0.0" ixz="0.0" iyz="0.0"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.0120"/></geometry><material name="white"/></visual>
    <collision name="link_3_tip_pad"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.0120"/></geometry>
      <drake:proximity_properties><drake:compliant_hydroelastic/><drake:mesh_resolution_hint value="0.004"/><drake:hydroelastic_modulus value="1.0e6"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/><drake:point_contact_stiffness value="3000"/></drake:proximity_properties></collision>
  </link>
  <link name="link_4">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0119"/><inertia ixx="1.95377e-06" iyy="1.17908e-06" izz="1.49673e-06" ixy="3.03372e-09" ixz="8.92323e-08" iyz="-3.7069e-08"/></inertial>
    <visual><origin xyz="0 0 0.00820" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0164"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_5">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.065"/><inertia ixx="7.19218e-05" iyy="7.4377e-05" izz="5.40622e-06" ixy="0.0" ixz="0.0" iyz="7.32186e-07"/></inertial>
    <visual><origin xyz="0 0 0.02700" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0540"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_6">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0355"/><inertia ixx="3.16925e-05" iyy="3.10516e-05" izz="3.20319e-06" ixy="1.07094e-09" ixz="-4.91273e-09" iyz="3.87549e-08"/></inertial>
    <visual><origin xyz="0 0 0.01920" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0384"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_7">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0096"/><inertia ixx="2.13975e-06" iyy="1.52036e-06" izz="1.20271e-06" ixy="1.59554e-09" ixz="-7.47528e-09" iyz="-9.89336e-09"/></inertial>
    <visual><origin xyz="0 0 0.01335" rpy="0 0 0"/><geometry><cylinder radius="0.0098" length="0.0267"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_7_tip">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0168"/><inertia ixx="1.19599e-05" iyy="1.19598e-05" izz="1.10345e-06" ixy="0.0" ixz="0.0" iyz="0.0"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.0120"/></geometry><material name="white"/></visual>
    <collision name="link_7_tip_pad"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.0120"/></geometry>
      <drake:proximity_properties><drake:compliant_hydroelastic/><drake:mesh_resolution_hint value="0.004"/><drake:hydroelastic_modulus value="1.0e6"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/><drake:point_contact_stiffness value="3000"/></drake:proximity_properties></collision>
  </link>
  <link name="link_8">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0119"/><inertia ixx="1.95377e-06" iyy="1.17908e-06" izz="1.49673e-06" ixy="3.03372e-09" ixz="8.92323e-08" iyz="-3.7069e-08"/></inertial>
    <visual><origin xyz="0 0 0.00820" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0164"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_9">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.065"/><inertia ixx="7.19218e-05" iyy="7.4377e-05" izz="5.40622e-06" ixy="0.0" ixz="0.0" iyz="7.32186e-07"/></inertial>
    <visual><origin xyz="0 0 0.02700" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0540"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_10">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0355"/><inertia ixx="3.16925e-05" iyy="3.10516e-05" izz="3.20319e-06" ixy="1.07094e-09" ixz="-4.91273e-09" iyz="3.87549e-08"/></inertial>
    <visual><origin xyz="0 0 0.01920" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0384"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_11">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0096"/><inertia ixx="2.13975e-06" iyy="1.52036e-06" izz="1.20271e-06" ixy="1.59554e-09" ixz="-7.47528e-09" iyz="-9.89336e-09"/></inertial>
    <visual><origin xyz="0 0 0.01335" rpy="0 0 0"/><geometry><cylinder radius="0.0098" length="0.0267"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_11_tip">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0168"/><inertia ixx="1.19599e-05" iyy="1.19598e-05" izz="1.10345e-06" ixy="0.0" ixz="0.0" iyz="0.0"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.0120"/></geometry><material name="white"/></visual>
  </link>
  <link name="link_12">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0176"/><inertia ixx="8.13883e-06" iyy="1.31421e-05" izz="1.00171e-05" ixy="2.55226e-06" ixz="3.89933e-06" iyz="-1.46267e-06"/></inertial>
    <visual><origin xyz="-0.0135 0.0025 0.01995" rpy="0 0 0"/><geometry><box size="0.0358 0.0200 0.0399"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_13">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0119"/><inertia ixx="1.9263e-06" iyy="1.15276e-06" izz="1.4957e-06" ixy="3.05433e-09" ixz="8.86582e-08" iyz="-3.64521e-08"/></inertial>
    <visual><origin xyz="0 0 0.00885" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0177"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_14">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.038"/><inertia ixx="3.67044e-05" iyy="3.54042e-05" izz="3.63275e-06" ixy="1.02277e-09" ixz="1.4854e-07" iyz="-3.67203e-08"/></inertial>
    <visual><origin xyz="0 0 0.02570" rpy="0 0 0"/><geometry><box size="0.0196 0.0196 0.0514"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_15">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0388"/><inertia ixx="4.30919e-05" iyy="3.85425e-05" izz="1.72974e-05" ixy="0.0" ixz="0.0" iyz="-3.0146e-08"/></inertial>
    <visual><origin xyz="0 0 0.02115" rpy="0 0 0"/><geometry><cylinder radius="0.0098" length="0.0423"/></geometry><material name="black"/></visual>
  </link>
  <link name="link_15_tip">
    <inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.0168"/><inertia ixx="1.19599e-05" iyy="1.19598e-05" izz="1.10345e-06" ixy="0.0" ixz="0.0" iyz="0.0"/></inertial>
    <visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.0120"/></geometry><material name="white"/></visual>
    <collision name="link_15_tip_pad"><origin xyz="0 0 0" rpy="0 0 0"/><geometry><sphere radius="0.0120"/></geometry>
      <drake:proximity_properties><drake:compliant_hydroelastic/><drake:mesh_resolution_hint value="0.004"/><drake:hydroelastic_modulus value="1.0e6"/><drake:hunt_crossley_dissipation value="10"/><drake:mu_dynamic value="1.0"/><drake:mu_static value="1.0"/><drake:point_contact_stiffness value="3000"/></drake:proximity_properties></collision>
  </link>
  <joint name="root_to_base" type="fixed">
    <parent link="hand_root"/><child link="palm_link"/>
    <origin xyz="0.0 0.0 0.095" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="joint_0" type="revolute">
    <parent link="palm_link"/><child link="link_0"/>
    <origin xyz="0.0 0.0435 -0.001542" rpy="-0.08726646255 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.47" upper="0.47" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_1" type="revolute">
    <parent link="link_0"/><child link="link_1"/>
    <origin xyz="0.0 0.0 0.0164" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.196" upper="1.61" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="link_1"/><child link="link_2"/>
    <origin xyz="0.0 0.0 0.054" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.174" upper="1.709" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="link_2"/><child link="link_3"/>
    <origin xyz="0.0 0.0 0.0384" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.227" upper="1.618" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_3_tip" type="fixed">
    <parent link="link_3"/><child link="link_3_tip"/>
    <origin xyz="0.0 0.0 0.0267" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="palm_link"/><child link="link_4"/>
    <origin xyz="0.0 0.0 0.0007" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.47" upper="0.47" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="link_4"/><child link="link_5"/>
    <origin xyz="0.0 0.0 0.0164" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.196" upper="1.61" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="link_5"/><child link="link_6"/>
    <origin xyz="0.0 0.0 0.054" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.174" upper="1.709" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_7" type="revolute">
    <parent link="link_6"/><child link="link_7"/>
    <origin xyz="0.0 0.0 0.0384" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.227" upper="1.618" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_7_tip" type="fixed">
    <parent link="link_7"/><child link="link_7_tip"/>
    <origin xyz="0.0 0.0 0.0267" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="joint_8" type="revolute">
    <parent link="palm_link"/><child link="link_8"/>
    <origin xyz="0.0 -0.0435 -0.001542" rpy="0.08726646255 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.47" upper="0.47" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_9" type="revolute">
    <parent link="link_8"/><child link="link_9"/>
    <origin xyz="0.0 0.0 0.0164" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.196" upper="1.61" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_10" type="revolute">
    <parent link="link_9"/><child link="link_10"/>
    <origin xyz="0.0 0.0 0.054" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.174" upper="1.709" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_11" type="revolute">
    <parent link="link_10"/><child link="link_11"/>
    <origin xyz="0.0 0.0 0.0384" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.227" upper="1.618" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_11_tip" type="fixed">
    <parent link="link_11"/><child link="link_11_tip"/>
    <origin xyz="0.0 0.0 0.0267" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="joint_12" type="revolute">
    <parent link="palm_link"/><child link="link_12"/>
    <origin xyz="-0.0182 0.019333 -0.045987" rpy="0.0 -1.65806278845 -1.5707963259"/>
    <axis xyz="-1.0 0.0 0.0"/>
    <limit lower="0.263" upper="1.396" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_13" type="revolute">
    <parent link="link_12"/><child link="link_13"/>
    <origin xyz="-0.027 0.005 0.0399" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-0.105" upper="1.163" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_14" type="revolute">
    <parent link="link_13"/><child link="link_14"/>
    <origin xyz="0.0 0.0 0.0177" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.189" upper="1.644" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_15" type="revolute">
    <parent link="link_14"/><child link="link_15"/>
    <origin xyz="0.0 0.0 0.0514" rpy="0.0 0.0 0.0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.162" upper="1.719" effort="0.7" velocity="7"/>
    <dynamics damping="1.5e-2"/>
  </joint>
  <joint name="joint_15_tip" type="fixed">
    <parent link="link_15"/><child link="link_15_tip"/>
    <origin xyz="0.0 0.0 0.0423" rpy="0.0 0.0 0.0"/>
  </joint>
  <transmission name="joint_0_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_0"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_0_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_1_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_1"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_1_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_2_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_2_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_3_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_3"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_3_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_4_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_4"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_4_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_5_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_5"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_5_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_6_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_6"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_6_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_7_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_7"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_7_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_8_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_8"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_8_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_9_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_9"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_9_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_10_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_10"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_10_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_11_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_11"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_11_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_12_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_12"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_12_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_13_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_13"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_13_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_14_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_14"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_14_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
  <transmission name="joint_15_transmission"><type>transmission_interface/SimpleTransmission</type><joint name="joint_15"><hardwareInterface>EffortJointInterface</hardwareInterface></joint><actuator name="joint_15_motor"><mechanicalReduction>1</mechanicalReduction></actuator></transmission>
</robot>
