<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>m4m_ros</name>
  <version>0.1.0</version>
  <description>M4M shelf retrieval for the PR2: the ROS 2 Jazzy node suite (scene ingestion, MAPF
    and push planning, retrieval planning, PyBullet validation, execution, a simulated PR2) around
    the m4m_core planner library.</description>
  <maintainer email="m4m@example.com">m4m maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>m4m_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- numpy, scipy, pybullet, python-fcl, yourdfpy, trimesh, rosbags come from pip
       (pyproject.toml, requirements-ros.txt): several have no reliable rosdep keys. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>test_msgs</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
