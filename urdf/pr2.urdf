<?xml version='1.0' encoding='utf-8'?>
<robot name="pr2">
  <!-- Simplified PR2 for planning and simulation (m4m). Derived from pr2_description (BSD, Willow Garage): joints and inertials copied from the reference URDF; every mesh replaced by primitives that cover its axis-aligned bounding box. See urdf/README.md. -->
  <material name="Blue">
    <color rgba="0.0 0.0 0.8 1.0"/>
  </material>
  <material name="Green">
    <color rgba="0.0 0.8 0.0 1.0"/>
  </material>
  <material name="Grey">
    <color rgba="0.7 0.7 0.7 1.0"/>
  </material>
  <material name="Grey2">
    <color rgba="0.9 0.9 0.9 1.0"/>
  </material>
  <material name="Red">
    <color rgba="0.8 0.0 0.0 1.0"/>
  </material>
  <material name="RollLinks">
    <color rgba="0.5 0.5 0.5 1.0"/>
  </material>
  <link name="base_footprint">
    <inertial>
      <mass value="0.001"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="base_footprint_joint" type="fixed">
    <origin xyz="0 0 0.051" rpy="0 0 0"/>
    <parent link="base_footprint"/>
    <child link="base_link"/>
  </joint>
  <link name="base_link">
    <inertial>
      <mass value="116.0"/>
      <origin xyz="-0.061 0.0 0.1465" rpy="0 0 0"/>
      <inertia ixx="5.652232699207" ixy="-0.009719934438" ixz="1.293988226423" iyy="5.669473158652" iyz="-0.007379583694" izz="3.683196351726"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.328" rpy="0 0 0"/>
      <geometry>
        <box size="0.668 0.668 0.656"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.328" rpy="0 0 0"/>
      <geometry>
        <box size="0.668 0.668 0.656"/>
      </geometry>
    </collision>
  </link>
  <joint name="torso_lift_joint" type="prismatic">
    <origin xyz="-0.05 0 0.739675" rpy="0 0 0"/>
    <parent link="base_link"/>
    <child link="torso_lift_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="10000" lower="0.0" upper="0.33" velocity="0.013"/>
    <safety_controller k_position="100" k_velocity="2000000" soft_lower_limit="0.0115" soft_upper_limit="0.325"/>
    <dynamics damping="20000.0"/>
  </joint>
  <link name="torso_lift_link">
    <inertial>
      <mass value="36.248046"/>
      <origin xyz="-0.1 0 -0.0885" rpy="0 0 0"/>
      <inertia ixx="2.771653750257" ixy="0.004284522609" ixz="-0.160418504506" iyy="2.510019507959" iyz="0.029664468704" izz="0.526432355569"/>
    </inertial>
    <visual>
      <origin xyz="-0.088 0 -0.096" rpy="0 0 0"/>
      <geometry>
        <box size="0.4 0.528 0.82"/>
      </geometry>
      <material name="Grey2"/>
    </visual>
    <collision>
      <origin xyz="-0.088 0 -0.096" rpy="0 0 0"/>
      <geometry>
        <box size="0.4 0.528 0.82"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_shoulder_pan_joint" type="revolute">
    <origin xyz="0.0 -0.188 0.0" rpy="0 0 0"/>
    <parent link="torso_lift_link"/>
    <child link="r_shoulder_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="30" lower="-2.2853981634" upper="0.714601836603" velocity="2.088"/>
    <safety_controller k_position="100" k_velocity="10" soft_lower_limit="-2.1353981634" soft_upper_limit="0.564601836603"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="r_shoulder_pan_link">
    <inertial>
      <mass value="25.799322"/>
      <origin xyz="-0.001201 0.024513 -0.098231" rpy="0 0 0"/>
      <inertia ixx="0.866179142480" ixy="-0.06086507933" ixz="-0.12118061183" iyy="0.87421714893" iyz="-0.05886609911" izz="0.27353821674"/>
    </inertial>
    <visual>
      <origin xyz="0.051 0 -0.1745" rpy="0 0 0"/>
      <geometry>
        <box size="0.356 0.254 0.633"/>
      </geometry>
      <material name="Blue"/>
    </visual>
    <collision>
      <origin xyz="0.051 0 -0.1745" rpy="0 0 0"/>
      <geometry>
        <box size="0.356 0.254 0.633"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_shoulder_lift_joint" type="revolute">
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <parent link="r_shoulder_pan_link"/>
    <child link="r_shoulder_lift_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="30" lower="-0.5236" upper="1.3963" velocity="2.082"/>
    <safety_controller k_position="100" k_velocity="10" soft_lower_limit="-0.3536" soft_upper_limit="1.2963"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="r_shoulder_lift_link">
    <inertial>
      <mass value="2.74988"/>
      <origin xyz="0.02195 -0.02664 -0.03127" rpy="0 0 0"/>
      <inertia ixx="0.02105584615" ixy="0.00496704022" ixz="-0.00194808955" iyy="0.02127223737" iyz="0.00110425490" izz="0.01975753814"/>
    </inertial>
    <visual>
      <origin xyz="-0.0025 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.249 0.154 0.254"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="-0.0025 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.249 0.154 0.254"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_upper_arm_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_shoulder_lift_link"/>
    <child link="r_upper_arm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" lower="-3.9" upper="0.8" velocity="3.27"/>
    <safety_controller k_position="100" k_velocity="2" soft_lower_limit="-3.75" soft_upper_limit="0.65"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="r_upper_arm_roll_link">
    <inertial>
      <mass value="0.1"/>
      <origin xyz="0.0 0 0" rpy="0 0 0"/>
      <inertia ixx="0.01" ixy="0.00" ixz="0.00" iyy="0.01" iyz="0.00" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.1295 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.072" length="0.021"/>
      </geometry>
      <material name="RollLinks"/>
    </visual>
    <collision>
      <origin xyz="0.1295 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.072" length="0.021"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_upper_arm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_upper_arm_roll_link"/>
    <child link="r_upper_arm_link"/>
  </joint>
  <link name="r_upper_arm_link">
    <inertial>
      <mass value="6.01769"/>
      <origin xyz="0.21398 -0.01621 -0.0002" rpy="0 0 0"/>
      <inertia ixx="0.01537748957" ixy="0.00375711247" ixz="-0.00070852914" iyy="0.0747367044" iyz="-0.0001793645" izz="0.07608763307"/>
    </inertial>
    <visual>
      <origin xyz="0.216 0 -0.0015" rpy="0 0 0"/>
      <geometry>
        <box size="0.536 0.154 0.169"/>
      </geometry>
      <material name="Green"/>
    </visual>
    <collision>
      <origin xyz="0.216 0 -0.0015" rpy="0 0 0"/>
      <geometry>
        <box size="0.536 0.154 0.169"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_elbow_flex_joint" type="revolute">
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <parent link="r_upper_arm_link"/>
    <child link="r_elbow_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="30" lower="-2.3213" upper="0.00" velocity="3.3"/>
    <safety_controller k_position="100" k_velocity="3" soft_lower_limit="-2.1213" soft_upper_limit="-0.15"/>
    <dynamics damping="1.0"/>
  </joint>
  <link name="r_elbow_flex_link">
    <inertial>
      <mass value="1.90327"/>
      <origin xyz="0.01014 0.00032 -0.01211" rpy="0 0 0"/>
      <inertia ixx="0.00346541989" ixy="0.00004066825" ixz="0.00043171614" iyy="0.00441606455" iyz="-0.00003968914" izz="0.00359156824"/>
    </inertial>
    <visual>
      <origin xyz="0.0065 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.173 0.094 0.16"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0.0065 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.173 0.094 0.16"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_forearm_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_elbow_flex_link"/>
    <child link="r_forearm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="r_forearm_roll_link">
    <inertial>
      <mass value="0.1"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0.01" ixy="0.00" ixz="0.00" iyy="0.01" iyz="0.00" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.041 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.041" length="0.131"/>
      </geometry>
      <material name="RollLinks"/>
    </visual>
    <collision>
      <origin xyz="0.041 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.041" length="0.131"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_forearm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_forearm_roll_link"/>
    <child link="r_forearm_link"/>
  </joint>
  <link name="r_forearm_link">
    <inertial>
      <mass value="2.57968"/>
      <origin xyz="0.18791 -0.00017 -0.00912" rpy="0 0 0"/>
      <inertia ixx="0.00364857222" ixy="0.00005215877" ixz="0.00071534842" iyy="0.01507736897" iyz="-0.00001310770" izz="0.01659310749"/>
    </inertial>
    <visual>
      <origin xyz="0.22575 0 0.006" rpy="0 0 0"/>
      <geometry>
        <box size="0.2625 0.12 0.12"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0.22575 0 0.006" rpy="0 0 0"/>
      <geometry>
        <box size="0.2625 0.12 0.12"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_wrist_flex_joint" type="revolute">
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <parent link="r_forearm_link"/>
    <child link="r_wrist_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" lower="-2.18" upper="0.0" velocity="3.078"/>
    <safety_controller k_position="20" k_velocity="4" soft_lower_limit="-2.0" soft_upper_limit="-0.1"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="r_wrist_flex_link">
    <inertial>
      <mass value="0.61402"/>
      <origin xyz="-0.00157 0.0 -0.00075" rpy="0 0 0"/>
      <inertia ixx="0.00065165722" ixy="0.00000028864" ixz="0.00000303477" iyy="0.00019824443" iyz="-0.00000022645" izz="0.00064450498"/>
    </inertial>
    <visual>
      <origin xyz="-0.00475 0 -0.00155" rpy="0 0 0"/>
      <geometry>
        <box size="0.0645 0.042 0.0779"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="-0.00475 0 -0.00155" rpy="0 0 0"/>
      <geometry>
        <box size="0.0645 0.042 0.0779"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_wrist_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_wrist_flex_link"/>
    <child link="r_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="r_wrist_roll_link">
    <inertial>
      <mass value="0.1"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.03325 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.019" length="0.0169"/>
      </geometry>
      <material name="RollLinks"/>
    </visual>
    <collision>
      <origin xyz="0.03325 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.019" length="0.0169"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_gripper_palm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="r_wrist_roll_link"/>
    <child link="r_gripper_palm_link"/>
  </joint>
  <link name="r_gripper_palm_link">
    <inertial>
      <mass value="0.58007"/>
      <origin xyz="0.06623 0.00053 -0.00119" rpy="0 0 0"/>
      <inertia ixx="0.00035223921" ixy="-0.00001580476" ixz="-0.00000091750" iyy="0.00067741312" iyz="-0.00000059554" izz="0.00086563316"/>
    </inertial>
    <visual>
      <origin xyz="0.077 0.0005 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.096 0.101 0.049"/>
      </geometry>
      <material name="Red"/>
    </visual>
    <collision>
      <origin xyz="0.077 0.0005 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.096 0.101 0.049"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_gripper_tool_joint" type="fixed">
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_tool_frame"/>
  </joint>
  <link name="r_gripper_tool_frame">
    <inertial>
      <mass value="0.001"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="r_gripper_palm_joint_dummy" type="fixed">
    <origin xyz="0.2 -0.0 0" rpy="0 0 0"/>
    <parent link="r_wrist_roll_link"/>
    <child link="r_gripper_finger_dummy_planning_link"/>
  </joint>
  <link name="r_gripper_finger_dummy_planning_link">
    <inertial>
      <mass value="0.001"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="r_gripper_l_finger_joint" type="revolute">
    <origin xyz="0.07691 0.01 0" rpy="0 0 0"/>
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_l_finger_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000.0" lower="0.0" upper="0.548" velocity="0.5"/>
    <dynamics damping="0.02"/>
  </joint>
  <link name="r_gripper_l_finger_link">
    <inertial>
      <mass value="0.17126"/>
      <origin xyz="0.03598 0.01730 -0.00164" rpy="0 0 0"/>
      <inertia ixx="0.00007756198" ixy="0.00000149095" ixz="-0.00000983385" iyy="0.00019708305" iyz="-0.00000306125" izz="0.00018105446"/>
    </inertial>
    <visual>
      <origin xyz="0.043 0.0185 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.104 0.055 0.055"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0.043 0.0185 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.104 0.055 0.055"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_gripper_r_finger_joint" type="revolute">
    <origin xyz="0.07691 -0.01 0" rpy="0 0 0"/>
    <parent link="r_gripper_palm_link"/>
    <child link="r_gripper_r_finger_link"/>
    <axis xyz="0 0 -1"/>
    <limit effort="1000.0" lower="0.0" upper="0.548" velocity="0.5"/>
    <dynamics damping="0.02"/>
    <mimic joint="r_gripper_l_finger_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="r_gripper_r_finger_link">
    <inertial>
      <mass value="0.17389"/>
      <origin xyz="0.03576 -0.01736 -0.00095" rpy="0 0 0"/>
      <inertia ixx="0.00007738410" ixy="-0.00000209309" ixz="-0.00000836228" iyy="0.00019847383" iyz="0.00000246110" izz="0.00018106988"/>
    </inertial>
    <visual>
      <origin xyz="0.043 -0.0185 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.104 0.055 0.055"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0.043 -0.0185 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.104 0.055 0.055"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_gripper_l_finger_tip_joint" type="revolute">
    <origin xyz="0.09137 0.00495 0" rpy="0 0 0"/>
    <parent link="r_gripper_l_finger_link"/>
    <child link="r_gripper_l_finger_tip_link"/>
    <axis xyz="0 0 -1"/>
    <limit effort="1000.0" lower="0.0" upper="0.548" velocity="0.5"/>
    <dynamics damping="0.001"/>
    <mimic joint="r_gripper_l_finger_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="r_gripper_l_finger_tip_link">
    <inertial>
      <mass value="0.04419"/>
      <origin xyz="0.00423 0.00284 0.0" rpy="0 0 0"/>
      <inertia ixx="0.00000837047" ixy="0.00000583632" ixz="0.0" iyy="0.00000987067" iyz="0.0" izz="0.00001541768"/>
    </inertial>
    <visual>
      <origin xyz="0.0025 0.0065 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.057 0.045 0.022"/>
      </geometry>
      <material name="Green"/>
    </visual>
    <collision>
      <origin xyz="0.0025 0.0065 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.057 0.045 0.022"/>
      </geometry>
    </collision>
  </link>
  <joint name="r_gripper_r_finger_tip_joint" type="revolute">
    <origin xyz="0.09137 -0.00495 0" rpy="0 0 0"/>
    <parent link="r_gripper_r_finger_link"/>
    <child link="r_gripper_r_finger_tip_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000.0" lower="0.0" upper="0.548" velocity="0.5"/>
    <dynamics damping="0.001"/>
    <mimic joint="r_gripper_l_finger_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="r_gripper_r_finger_tip_link">
    <inertial>
      <mass value="0.04419"/>
      <origin xyz="0.00423 -0.00284 0.0" rpy="0 0 0"/>
      <inertia ixx="0.00000837047" ixy="-0.00000583632" ixz="0.0" iyy="0.00000987067" iyz="0.0" izz="0.00001541768"/>
    </inertial>
    <visual>
      <origin xyz="0.0025 -0.0065 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.057 0.045 0.022"/>
      </geometry>
      <material name="Green"/>
    </visual>
    <collision>
      <origin xyz="0.0025 -0.0065 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.057 0.045 0.022"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_shoulder_pan_joint" type="revolute">
    <origin xyz="0.0 0.188 0.0" rpy="0 0 0"/>
    <parent link="torso_lift_link"/>
    <child link="l_shoulder_pan_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="30" lower="-0.714601836603" upper="2.2853981634" velocity="2.088"/>
    <safety_controller k_position="100" k_velocity="10" soft_lower_limit="-0.564601836603" soft_upper_limit="2.1353981634"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="l_shoulder_pan_link">
    <inertial>
      <mass value="25.799322"/>
      <origin xyz="-0.001201 0.024513 -0.098231" rpy="0 0 0"/>
      <inertia ixx="0.866179142480" ixy="-0.06086507933" ixz="-0.12118061183" iyy="0.87421714893" iyz="-0.05886609911" izz="0.27353821674"/>
    </inertial>
    <visual>
      <origin xyz="0.051 0 -0.1745" rpy="0 0 0"/>
      <geometry>
        <box size="0.356 0.254 0.633"/>
      </geometry>
      <material name="Blue"/>
    </visual>
    <collision>
      <origin xyz="0.051 0 -0.1745" rpy="0 0 0"/>
      <geometry>
        <box size="0.356 0.254 0.633"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_shoulder_lift_joint" type="revolute">
    <origin xyz="0.1 0 0" rpy="0 0 0"/>
    <parent link="l_shoulder_pan_link"/>
    <child link="l_shoulder_lift_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="30" lower="-0.5236" upper="1.3963" velocity="2.082"/>
    <safety_controller k_position="100" k_velocity="10" soft_lower_limit="-0.3536" soft_upper_limit="1.2963"/>
    <dynamics damping="10.0"/>
  </joint>
  <link name="l_shoulder_lift_link">
    <inertial>
      <mass value="2.74988"/>
      <origin xyz="0.02195 -0.02664 -0.03127" rpy="0 0 0"/>
      <inertia ixx="0.02105584615" ixy="0.00496704022" ixz="-0.00194808955" iyy="0.02127223737" iyz="0.00110425490" izz="0.01975753814"/>
    </inertial>
    <visual>
      <origin xyz="-0.0025 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.249 0.154 0.254"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="-0.0025 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.249 0.154 0.254"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_upper_arm_roll_joint" type="revolute">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_shoulder_lift_link"/>
    <child link="l_upper_arm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" lower="-0.8" upper="3.9" velocity="3.27"/>
    <safety_controller k_position="100" k_velocity="2" soft_lower_limit="-0.65" soft_upper_limit="3.75"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="l_upper_arm_roll_link">
    <inertial>
      <mass value="0.1"/>
      <origin xyz="0.0 0 0" rpy="0 0 0"/>
      <inertia ixx="0.01" ixy="0.00" ixz="0.00" iyy="0.01" iyz="0.00" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.1295 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.072" length="0.021"/>
      </geometry>
      <material name="RollLinks"/>
    </visual>
    <collision>
      <origin xyz="0.1295 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.072" length="0.021"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_upper_arm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_upper_arm_roll_link"/>
    <child link="l_upper_arm_link"/>
  </joint>
  <link name="l_upper_arm_link">
    <inertial>
      <mass value="6.01769"/>
      <origin xyz="0.21405 0.01658 -0.00057" rpy="0 0 0"/>
      <inertia ixx="0.01530603856" ixy="-0.00339324862" ixz="0.00060765455" iyy="0.07473694455" iyz="-0.00019953729" izz="0.07601594191"/>
    </inertial>
    <visual>
      <origin xyz="0.216 0 -0.0015" rpy="0 0 0"/>
      <geometry>
        <box size="0.536 0.154 0.169"/>
      </geometry>
      <material name="Green"/>
    </visual>
    <collision>
      <origin xyz="0.216 0 -0.0015" rpy="0 0 0"/>
      <geometry>
        <box size="0.536 0.154 0.169"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_elbow_flex_joint" type="revolute">
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <parent link="l_upper_arm_link"/>
    <child link="l_elbow_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="30" lower="-2.3213" upper="0.00" velocity="3.3"/>
    <safety_controller k_position="100" k_velocity="3" soft_lower_limit="-2.1213" soft_upper_limit="-0.15"/>
    <dynamics damping="1.0"/>
  </joint>
  <link name="l_elbow_flex_link">
    <inertial>
      <mass value="1.90327"/>
      <origin xyz="0.01014 0.00032 -0.01211" rpy="0 0 0"/>
      <inertia ixx="0.00346541989" ixy="0.00004066825" ixz="0.00043171614" iyy="0.00441606455" iyz="-0.00003968914" izz="0.00359156824"/>
    </inertial>
    <visual>
      <origin xyz="0.0065 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.173 0.094 0.16"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0.0065 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.173 0.094 0.16"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_forearm_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_elbow_flex_link"/>
    <child link="l_forearm_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="30" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="l_forearm_roll_link">
    <inertial>
      <mass value="0.1"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0.01" ixy="0.00" ixz="0.00" iyy="0.01" iyz="0.00" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.041 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.041" length="0.131"/>
      </geometry>
      <material name="RollLinks"/>
    </visual>
    <collision>
      <origin xyz="0.041 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.041" length="0.131"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_forearm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_forearm_roll_link"/>
    <child link="l_forearm_link"/>
  </joint>
  <link name="l_forearm_link">
    <inertial>
      <mass value="2.57968"/>
      <origin xyz="0.18791 -0.00017 -0.00912" rpy="0 0 0"/>
      <inertia ixx="0.00364857222" ixy="0.00005215877" ixz="0.00071534842" iyy="0.01507736897" iyz="-0.00001310770" izz="0.01659310749"/>
    </inertial>
    <visual>
      <origin xyz="0.22575 0 0.006" rpy="0 0 0"/>
      <geometry>
        <box size="0.2625 0.12 0.12"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0.22575 0 0.006" rpy="0 0 0"/>
      <geometry>
        <box size="0.2625 0.12 0.12"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_wrist_flex_joint" type="revolute">
    <origin xyz="0.321 0 0" rpy="0 0 0"/>
    <parent link="l_forearm_link"/>
    <child link="l_wrist_flex_link"/>
    <axis xyz="0 1 0"/>
    <limit effort="10" lower="-2.18" upper="0.0" velocity="3.078"/>
    <safety_controller k_position="20" k_velocity="4" soft_lower_limit="-2.0" soft_upper_limit="-0.1"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="l_wrist_flex_link">
    <inertial>
      <mass value="0.61402"/>
      <origin xyz="-0.00157 0.0 -0.00075" rpy="0 0 0"/>
      <inertia ixx="0.00065165722" ixy="0.00000028864" ixz="0.00000303477" iyy="0.00019824443" iyz="-0.00000022645" izz="0.00064450498"/>
    </inertial>
    <visual>
      <origin xyz="-0.00475 0 -0.00155" rpy="0 0 0"/>
      <geometry>
        <box size="0.0645 0.042 0.0779"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="-0.00475 0 -0.00155" rpy="0 0 0"/>
      <geometry>
        <box size="0.0645 0.042 0.0779"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_wrist_roll_joint" type="continuous">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_wrist_flex_link"/>
    <child link="l_wrist_roll_link"/>
    <axis xyz="1 0 0"/>
    <limit effort="10" velocity="3.6"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="l_wrist_roll_link">
    <inertial>
      <mass value="0.1"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/>
    </inertial>
    <visual>
      <origin xyz="0.03325 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.019" length="0.0169"/>
      </geometry>
      <material name="RollLinks"/>
    </visual>
    <collision>
      <origin xyz="0.03325 0 0" rpy="0 1.5707963267949 0"/>
      <geometry>
        <cylinder radius="0.019" length="0.0169"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_gripper_palm_joint" type="fixed">
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <parent link="l_wrist_roll_link"/>
    <child link="l_gripper_palm_link"/>
  </joint>
  <link name="l_gripper_palm_link">
    <inertial>
      <mass value="0.58007"/>
      <origin xyz="0.06623 0.00053 -0.00119" rpy="0 0 0"/>
      <inertia ixx="0.00035223921" ixy="-0.00001580476" ixz="-0.00000091750" iyy="0.00067741312" iyz="-0.00000059554" izz="0.00086563316"/>
    </inertial>
    <visual>
      <origin xyz="0.077 0.0005 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.096 0.101 0.049"/>
      </geometry>
      <material name="Red"/>
    </visual>
    <collision>
      <origin xyz="0.077 0.0005 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.096 0.101 0.049"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_gripper_tool_joint" type="fixed">
    <origin xyz="0.18 0 0" rpy="0 0 0"/>
    <parent link="l_gripper_palm_link"/>
    <child link="l_gripper_tool_frame"/>
  </joint>
  <link name="l_gripper_tool_frame">
    <inertial>
      <mass value="0.001"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="l_gripper_palm_joint_dummy" type="fixed">
    <origin xyz="0.2 -0.0 0" rpy="0 0 0"/>
    <parent link="l_wrist_roll_link"/>
    <child link="l_gripper_finger_dummy_planning_link"/>
  </joint>
  <link name="l_gripper_finger_dummy_planning_link">
    <inertial>
      <mass value="0.001"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="1e-06" ixy="0" ixz="0" iyy="1e-06" iyz="0" izz="1e-06"/>
    </inertial>
  </link>
  <joint name="l_gripper_l_finger_joint" type="revolute">
    <origin xyz="0.07691 0.01 0" rpy="0 0 0"/>
    <parent link="l_gripper_palm_link"/>
    <child link="l_gripper_l_finger_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000.0" lower="0.0" upper="0.548" velocity="0.5"/>
    <dynamics damping="0.02"/>
  </joint>
  <link name="l_gripper_l_finger_link">
    <inertial>
      <mass value="0.17126"/>
      <origin xyz="0.03598 0.01730 -0.00164" rpy="0 0 0"/>
      <inertia ixx="0.00007756198" ixy="0.00000149095" ixz="-0.00000983385" iyy="0.00019708305" iyz="-0.00000306125" izz="0.00018105446"/>
    </inertial>
    <visual>
      <origin xyz="0.043 0.0185 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.104 0.055 0.055"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0.043 0.0185 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.104 0.055 0.055"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_gripper_r_finger_joint" type="revolute">
    <origin xyz="0.07691 -0.01 0" rpy="0 0 0"/>
    <parent link="l_gripper_palm_link"/>
    <child link="l_gripper_r_finger_link"/>
    <axis xyz="0 0 -1"/>
    <limit effort="1000.0" lower="0.0" upper="0.548" velocity="0.5"/>
    <dynamics damping="0.02"/>
    <mimic joint="l_gripper_l_finger_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="l_gripper_r_finger_link">
    <inertial>
      <mass value="0.17389"/>
      <origin xyz="0.03576 -0.01736 -0.00095" rpy="0 0 0"/>
      <inertia ixx="0.00007738410" ixy="-0.00000209309" ixz="-0.00000836228" iyy="0.00019847383" iyz="0.00000246110" izz="0.00018106988"/>
    </inertial>
    <visual>
      <origin xyz="0.043 -0.0185 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.104 0.055 0.055"/>
      </geometry>
      <material name="Grey"/>
    </visual>
    <collision>
      <origin xyz="0.043 -0.0185 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.104 0.055 0.055"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_gripper_l_finger_tip_joint" type="revolute">
    <origin xyz="0.09137 0.00495 0" rpy="0 0 0"/>
    <parent link="l_gripper_l_finger_link"/>
    <child link="l_gripper_l_finger_tip_link"/>
    <axis xyz="0 0 -1"/>
    <limit effort="1000.0" lower="0.0" upper="0.548" velocity="0.5"/>
    <dynamics damping="0.001"/>
    <mimic joint="l_gripper_l_finger_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="l_gripper_l_finger_tip_link">
    <inertial>
      <mass value="0.04419"/>
      <origin xyz="0.00423 0.00284 0.0" rpy="0 0 0"/>
      <inertia ixx="0.00000837047" ixy="0.00000583632" ixz="0.0" iyy="0.00000987067" iyz="0.0" izz="0.00001541768"/>
    </inertial>
    <visual>
      <origin xyz="0.0025 0.0065 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.057 0.045 0.022"/>
      </geometry>
      <material name="Green"/>
    </visual>
    <collision>
      <origin xyz="0.0025 0.0065 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.057 0.045 0.022"/>
      </geometry>
    </collision>
  </link>
  <joint name="l_gripper_r_finger_tip_joint" type="revolute">
    <origin xyz="0.09137 -0.00495 0" rpy="0 0 0"/>
    <parent link="l_gripper_r_finger_link"/>
    <child link="l_gripper_r_finger_tip_link"/>
    <axis xyz="0 0 1"/>
    <limit effort="1000.0" lower="0.0" upper="0.548" velocity="0.5"/>
    <dynamics damping="0.001"/>
    <mimic joint="l_gripper_l_finger_joint" multiplier="1" offset="0"/>
  </joint>
  <link name="l_gripper_r_finger_tip_link">
    <inertial>
      <mass value="0.04419"/>
      <origin xyz="0.00423 -0.00284 0.0" rpy="0 0 0"/>
      <inertia ixx="0.00000837047" ixy="-0.00000583632" ixz="0.0" iyy="0.00000987067" iyz="0.0" izz="0.00001541768"/>
    </inertial>
    <visual>
      <origin xyz="0.0025 -0.0065 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.057 0.045 0.022"/>
      </geometry>
      <material name="Green"/>
    </visual>
    <collision>
      <origin xyz="0.0025 -0.0065 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.057 0.045 0.022"/>
      </geometry>
    </collision>
  </link>
</robot>
