<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>amb_balancing</name>
  <version>0.1.0</version>
  <description>Field balancing, commissioning and experiments of the AMB toolkit: balancing node and procedures, MCAP recording, bag analysis, sensitivity sweep, stiffness identification, suppression comparison and speed ramps.</description>
  <maintainer email="amb-toolkit@example.org">AMB toolkit maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>amb_common</exec_depend>
  <exec_depend>amb_plant</exec_depend>
  <exec_depend>amb_controller</exec_depend>
  <exec_depend>amb_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- imports rosbags (pip: rosbags==0.11.9, requirements.txt; no rosdep key) -->
  <!-- needs numba (pip: numba==0.68.1, requirements.txt; the distro package lags the numpy it needs): compiled_loop, through amb_common.jit -->
  <!-- imports dask and distributed (pip: dask==2026.8.0, distributed==2026.8.0) and tqdm (pip: tqdm), campaign -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
