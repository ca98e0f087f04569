<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>amb_common</name>
  <version>0.1.0</version>
  <description>Shared layer of the AMB toolkit: rig description and nominal rotor model, conventions, channel and field tables, ROS node helpers, bag reading and writing, the graph harness.</description>
  <maintainer email="amb-toolkit@example.org">AMB toolkit maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>amb_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- imports numba (pip: numba==0.68.1, requirements.txt; the distro package lags the numpy it needs) -->
  <exec_depend>python3-matplotlib</exec_depend>  <!-- cli.pyplot: imported only when a tool draws plots -->
  <!-- imports rosbags (pip: rosbags==0.11.9, requirements.txt; no rosdep key) -->
  <!-- imports mcap (pip: mcap==1.6.0, requirements.txt; no rosdep key) -->
  <!-- imports numba (pip: numba==0.68.1, requirements.txt; amb_common.jit, the cached-kernel decorator; the distro package lags the numpy it needs) -->
  <!-- tests import mcap_ros2 (pip: mcap-ros2-support==0.6.0, requirements.txt; no rosdep key) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
