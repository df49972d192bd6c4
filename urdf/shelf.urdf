<?xml version="1.0" encoding="utf-8"?>
<robot name="shelf">
  <!-- The five static boxes of the reference shelf ("fridge", tabletop.env; reference notes 1.2),
       in the robot's base_footprint frame. Same numbers as m4m_core/scene/shelf.py (ids 1-5 in
       link order). Load with useFixedBase; lateral friction 0.8 (reference notes 2.2). -->
  <material name="Wood">
    <color rgba="0.76 0.6 0.42 1.0"/>
  </material>
  <link name="shelf_base">
    <inertial>
      <mass value="0"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="shelf_floor_joint" type="fixed">
    <origin xyz="0.78 -0.5 0.75" rpy="0 0 0"/>
    <parent link="shelf_base"/>
    <child link="shelf_floor"/>
  </joint>
  <link name="shelf_floor">
    <contact>
      <lateral_friction value="0.8"/>
    </contact>
    <inertial>
      <mass value="0"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.6 0.8 0.04"/>
      </geometry>
      <material name="Wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.6 0.8 0.04"/>
      </geometry>
    </collision>
  </link>
  <joint name="shelf_back_joint" type="fixed">
    <origin xyz="1.1 -0.5 0.93" rpy="0 0 0"/>
    <parent link="shelf_base"/>
    <child link="shelf_back"/>
  </joint>
  <link name="shelf_back">
    <contact>
      <lateral_friction value="0.8"/>
    </contact>
    <inertial>
      <mass value="0"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.04 0.8 0.4"/>
      </geometry>
      <material name="Wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.04 0.8 0.4"/>
      </geometry>
    </collision>
  </link>
  <joint name="shelf_top_joint" type="fixed">
    <origin xyz="0.78 -0.5 1.11" rpy="0 0 0"/>
    <parent link="shelf_base"/>
    <child link="shelf_top"/>
  </joint>
  <link name="shelf_top">
    <contact>
      <lateral_friction value="0.8"/>
    </contact>
    <inertial>
      <mass value="0"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.6 0.8 0.04"/>
      </geometry>
      <material name="Wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.6 0.8 0.04"/>
      </geometry>
    </collision>
  </link>
  <joint name="shelf_right_joint" type="fixed">
    <origin xyz="0.8 -0.92 0.93" rpy="0 0 0"/>
    <parent link="shelf_base"/>
    <child link="shelf_right"/>
  </joint>
  <link name="shelf_right">
    <contact>
      <lateral_friction value="0.8"/>
    </contact>
    <inertial>
      <mass value="0"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.64 0.04 0.4"/>
      </geometry>
      <material name="Wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.64 0.04 0.4"/>
      </geometry>
    </collision>
  </link>
  <joint name="shelf_left_joint" type="fixed">
    <origin xyz="0.8 -0.08 0.93" rpy="0 0 0"/>
    <parent link="shelf_base"/>
    <child link="shelf_left"/>
  </joint>
  <link name="shelf_left">
    <contact>
      <lateral_friction value="0.8"/>
    </contact>
    <inertial>
      <mass value="0"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.64 0.04 0.4"/>
      </geometry>
      <material name="Wood"/>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry>
        <box size="0.64 0.04 0.4"/>
      </geometry>
    </collision>
  </link>
</robot>
