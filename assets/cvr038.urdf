<?xml version="1.0"?>
<!--
  DENSO COBOTTA (CVR038A1-NV6-NNN) with an MD1200-like micro drill, for trepan.

  Written from the facts in shared/reference/specimen-and-hardware.md §1 (no meshes, no code
  copied from anywhere):
  - joint origins, axes and position limits: the joint table of §1.1 (every rpy = 0);
  - velocity limits: the conservative set A of §1.2 (rad/s); the real controller enforces its own
    through ExtSpeed. Effort is a placeholder (the arm is driven by joint velocity);
  - masses, centres of mass and inertias: §1.3 ("roughly estimated" values), inertia from the
    cylinder rule ixx = iyy = m r^2/4 + m h^2/12, izz = m r^2/2 about the centre of mass;
  - visual and collision geometry: those same cylinders, at the centres of mass.

  The drill (no dimensions in the corpora, all [U]): a handpiece coaxial with the flange, a
  cylinder of radius 10.5 mm and length 95 mm (0.12 kg), then a 20 mm bit shank of 1.2 mm
  diameter ending in a 0.5 mm round burr. The `drill_tip` link sits at the centre of the burr,
  on the flange z axis, 115 mm from the flange (the tool length). Its z axis is the drill axis,
  pointing out of the burr.
-->
<robot name="cvr038">
  <material name="cobotta_white"><color rgba="0.93 0.93 0.91 1"/></material>
  <material name="drill_grey"><color rgba="0.45 0.47 0.5 1"/></material>
  <material name="burr_steel"><color rgba="0.8 0.8 0.82 1"/></material>
  <link name="base_link">
    <inertial>
      <origin xyz="-0.02131 2e-06 0.044011" rpy="0 0 0"/>
      <mass value="1.4"/>
      <inertia ixx="0.00266" ixy="0" ixz="0" iyy="0.00266" iyz="0" izz="0.00448"/>
    </inertial>
    <visual>
      <origin xyz="-0.02131 2e-06 0.044011" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.06"/></geometry>
      <material name="cobotta_white"/>
    </visual>
    <collision>
      <origin xyz="-0.02131 2e-06 0.044011" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.06"/></geometry>
    </collision>
  </link>
  <link name="J1">
    <inertial>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <mass value="1.29"/>
      <inertia ixx="0.002236" ixy="0" ixz="0" iyy="0.002236" iyz="0" izz="0.002322"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
      <material name="cobotta_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.15" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.1"/></geometry>
    </collision>
  </link>
  <link name="J2">
    <inertial>
      <origin xyz="-0.02 0.1 0.07" rpy="0 0 0"/>
      <mass value="0.39"/>
      <inertia ixx="0.00055575" ixy="0" ixz="0" iyy="0.00055575" iyz="0" izz="0.0001755"/>
    </inertial>
    <visual>
      <origin xyz="-0.02 0.1 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.12"/></geometry>
      <material name="cobotta_white"/>
    </visual>
    <collision>
      <origin xyz="-0.02 0.1 0.07" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="J3">
    <inertial>
      <origin xyz="-0.01 0.02 0.03" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000431666667" ixy="0" ixz="0" iyy="0.000431666667" iyz="0" izz="0.0001575"/>
    </inertial>
    <visual>
      <origin xyz="-0.01 0.02 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.11"/></geometry>
      <material name="cobotta_white"/>
    </visual>
    <collision>
      <origin xyz="-0.01 0.02 0.03" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.11"/></geometry>
    </collision>
  </link>
  <link name="J4">
    <inertial>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <mass value="0.35"/>
      <inertia ixx="0.000431666667" ixy="0" ixz="0" iyy="0.000431666667" iyz="0" izz="0.0001575"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.11"/></geometry>
      <material name="cobotta_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.055" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.11"/></geometry>
    </collision>
  </link>
  <link name="J5">
    <inertial>
      <origin xyz="0 -0.04 0.015" rpy="0 0 0"/>
      <mass value="0.19"/>
      <inertia ixx="9.975e-05" ixy="0" ixz="0" iyy="9.975e-05" iyz="0" izz="8.55e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.04 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
      <material name="cobotta_white"/>
    </visual>
    <collision>
      <origin xyz="0 -0.04 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.06"/></geometry>
    </collision>
  </link>
  <link name="J6">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.03"/>
      <inertia ixx="7e-06" ixy="0" ixz="0" iyy="7e-06" iyz="0" izz="1.35e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.01"/></geometry>
      <material name="cobotta_white"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.03" length="0.01"/></geometry>
    </collision>
  </link>
  <joint name="joint_1" type="revolute">
    <parent link="base_link"/>
    <child link="J1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.617994" upper="2.617994" velocity="0.40317105721069" effort="10"/>
    <dynamics damping="0.001" friction="0.61"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <parent link="J1"/>
    <child link="J2"/>
    <origin xyz="0 0 0.18" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.047198" upper="1.745329" velocity="0.392175482923126" effort="10"/>
    <dynamics damping="0.001" friction="0.61"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <parent link="J2"/>
    <child link="J3"/>
    <origin xyz="0 0 0.165" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0.3141593" upper="2.443461" velocity="0.725707902979242" effort="10"/>
    <dynamics damping="0.001" friction="0.61"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <parent link="J3"/>
    <child link="J4"/>
    <origin xyz="-0.012 0.02 0.088" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="0.739146938219599" effort="10"/>
    <dynamics damping="0.001" friction="0.61"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <parent link="J4"/>
    <child link="J5"/>
    <origin xyz="0 -0.02 0.0895" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-1.658063" upper="2.356194" velocity="0.739146938219599" effort="10"/>
    <dynamics damping="0.001" friction="0.61"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <parent link="J5"/>
    <child link="J6"/>
    <origin xyz="0 -0.0445 0.042" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.96706" upper="2.96706" velocity="1.1093312725676" effort="10"/>
    <dynamics damping="0.001" friction="0.61"/>
  </joint>
  <link name="drill_handpiece">
    <inertial>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <mass value="0.12"/>
      <inertia ixx="9.35575e-05" ixy="0" ixz="0" iyy="9.35575e-05" iyz="0" izz="6.615e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0105" length="0.095"/></geometry>
      <material name="drill_grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.0475" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0105" length="0.095"/></geometry>
    </collision>
    <visual>
      <origin xyz="0 0 0.105" rpy="0 0 0"/>
      <geometry><cylinder radius="0.0006" length="0.02"/></geometry>
      <material name="burr_steel"/>
    </visual>
  </link>
  <joint name="drill_mount" type="fixed">
    <parent link="J6"/>
    <child link="drill_handpiece"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="drill_tip">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.0005"/>
      <inertia ixx="1.25e-11" ixy="0" ixz="0" iyy="1.25e-11" iyz="0" izz="1.25e-11"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.00025"/></geometry>
      <material name="burr_steel"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><sphere radius="0.00025"/></geometry>
    </collision>
  </link>
  <joint name="drill_tip_joint" type="fixed">
    <parent link="drill_handpiece"/>
    <child link="drill_tip"/>
    <origin xyz="0 0 0.115" rpy="0 0 0"/>
  </joint>
</robot>
