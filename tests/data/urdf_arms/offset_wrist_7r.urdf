<?xml version="1.0"?>
<!-- A 7R arm written by hand for vpdrake's tests (tests/test_seven_axis.py): primitives only, no meshes.
     tests/data/urdf_arms/offset_wrist_6r.urdf with its upper arm cut in two at 275 mm above the shoulder and a
     seventh revolute joint between the halves (joint_3, about the upper arm's own axis): the redundant axis, in
     the place ABB's YuMi has its joint 7 (the third from the base). With joint_3 at 0 the arm is the 6R
     fixture, link for link. Joint numbering here is chain order (joint_1 .. joint_7). Zero configuration:
     upper arm straight up, forearm level along +x, flange pointing down. Lengths in m, angles in rad. -->
<robot name="offset_wrist_7r">
  <material name="grey"><color rgba="0.75 0.75 0.78 1.0"/></material>
  <material name="teal"><color rgba="0.2 0.55 0.6 1.0"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="6.0"/>
      <inertia ixx="0.017" ixy="0" ixz="0" iyy="0.017" iyz="0" izz="0.024"/>
    </inertial>
    <visual name="base_housing">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.10"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="base_housing">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.10"/></geometry>
    </collision>
  </link>

  <link name="link_1">
    <inertial>
      <origin xyz="0.02 0 0.08" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.02" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.012"/>
    </inertial>
    <visual name="column">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.10"/></geometry>
      <material name="teal"/>
    </visual>
    <visual name="shoulder_housing">
      <origin xyz="0.05 0 0.15" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="teal"/>
    </visual>
    <collision name="column">
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.10"/></geometry>
    </collision>
    <collision name="shoulder_housing">
      <origin xyz="0.05 0 0.15" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
    </collision>
  </link>

  <link name="link_2">
    <inertial>
      <origin xyz="0 0 0.16" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.006"/>
    </inertial>
    <visual name="upper_arm_lower">
      <origin xyz="0 0 0.16" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.22"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="upper_arm_lower">
      <origin xyz="0 0 0.16" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.22"/></geometry>
    </collision>
  </link>

  <!-- The seventh axis: the upper arm's roll about its own length (ABB's YuMi joint 7 sits here, third from the
       base), 275 mm above the shoulder. -->
  <link name="link_3">
    <inertial>
      <origin xyz="0 0 0.115" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.006"/>
    </inertial>
    <visual name="upper_arm_upper">
      <origin xyz="0 0 0.115" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.22"/></geometry>
      <material name="teal"/>
    </visual>
    <collision name="upper_arm_upper">
      <origin xyz="0 0 0.115" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.22"/></geometry>
    </collision>
  </link>

  <link name="link_4">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.06" iyz="0" izz="0.06"/>
    </inertial>
    <visual name="elbow_housing">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
      <material name="teal"/>
    </visual>
    <visual name="forearm">
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.40"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="elbow_housing">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.06" length="0.12"/></geometry>
    </collision>
    <collision name="forearm">
      <origin xyz="0.25 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.045" length="0.40"/></geometry>
    </collision>
  </link>

  <link name="link_5">
    <inertial>
      <origin xyz="0.07 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0015" ixy="0" ixz="0" iyy="0.003" iyz="0" izz="0.003"/>
    </inertial>
    <visual name="wrist_tube">
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.10"/></geometry>
      <material name="teal"/>
    </visual>
    <visual name="wrist_fork">
      <origin xyz="0.12 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.06 0.03 0.05"/></geometry>
      <material name="teal"/>
    </visual>
    <collision name="wrist_tube">
      <origin xyz="0.05 0 0" rpy="0 1.5707963267948966 0"/>
      <geometry><cylinder radius="0.04" length="0.10"/></geometry>
    </collision>
    <collision name="wrist_fork">
      <origin xyz="0.12 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.06 0.03 0.05"/></geometry>
    </collision>
  </link>

  <link name="link_6">
    <inertial>
      <origin xyz="0.02 0 -0.03" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/>
    </inertial>
    <visual name="wrist_2_housing">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
      <material name="grey"/>
    </visual>
    <visual name="wrist_2_drop">
      <origin xyz="0.03 0 -0.045" rpy="0 0 0"/>
      <geometry><box size="0.06 0.05 0.05"/></geometry>
      <material name="grey"/>
    </visual>
    <collision name="wrist_2_housing">
      <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
      <geometry><cylinder radius="0.04" length="0.09"/></geometry>
    </collision>
    <collision name="wrist_2_drop">
      <origin xyz="0.03 0 -0.045" rpy="0 0 0"/>
      <geometry><box size="0.06 0.05 0.05"/></geometry>
    </collision>
  </link>

  <link name="link_7">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.4"/>
      <inertia ixx="0.0002" ixy="0" ixz="0" iyy="0.0002" iyz="0" izz="0.0003"/>
    </inertial>
    <visual name="flange_disc">
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>
      <material name="teal"/>
    </visual>
    <collision name="flange_disc">
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.04"/></geometry>
    </collision>
  </link>

  <!-- REP 199: the flange frame, z out of the flange (the sensor is mounted here). -->
  <link name="tool0"/>

  <joint name="joint_1" type="revolute">
    <origin xyz="0 0 0.10" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="link_1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9670597283903604" upper="2.9670597283903604" velocity="3.0" effort="300"/>
  </joint>
  <joint name="joint_2" type="revolute">
    <origin xyz="0.05 0 0.15" rpy="0 0 0"/>
    <parent link="link_1"/>
    <child link="link_2"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.0" upper="2.0" velocity="3.0" effort="300"/>
  </joint>
  <joint name="joint_3" type="revolute">
    <origin xyz="0 0 0.275" rpy="0 0 0"/>
    <parent link="link_2"/>
    <child link="link_3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" velocity="3.0" effort="150"/>
  </joint>
  <joint name="joint_4" type="revolute">
    <origin xyz="0 0 0.275" rpy="0 0 0"/>
    <parent link="link_3"/>
    <child link="link_4"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.6" upper="2.6" velocity="3.0" effort="150"/>
  </joint>
  <joint name="joint_5" type="revolute">
    <origin xyz="0.45 0 0" rpy="0 0 0"/>
    <parent link="link_4"/>
    <child link="link_5"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.05" upper="3.05" velocity="4.0" effort="50"/>
  </joint>
  <joint name="joint_6" type="revolute">
    <origin xyz="0.14 0 0.03" rpy="0 0 0"/>
    <parent link="link_5"/>
    <child link="link_6"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2.1" upper="2.1" velocity="4.0" effort="50"/>
  </joint>
  <joint name="joint_7" type="revolute">
    <origin xyz="0.04 0 -0.07" rpy="3.141592653589793 0 0"/>
    <parent link="link_6"/>
    <child link="link_7"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.0" upper="6.0" velocity="5.0" effort="30"/>
  </joint>
  <joint name="joint_7-tool0" type="fixed">
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <parent link="link_7"/>
    <child link="tool0"/>
  </joint>
</robot>
