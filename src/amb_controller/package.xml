<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>amb_controller</name>
  <version>0.1.0</version>
  <description>Real-time control of the AMB rig: PID, CRC/ZORC, notch, LMS, cross-feedback, sensorless speed estimation, root-locus design.</description>
  <maintainer email="amb-toolkit@example.org">AMB toolkit maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>amb_common</exec_depend>
  <exec_depend>amb_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- needs numba (pip: numba==0.68.1, requirements.txt; the distro package lags the numpy it needs): its kernels, through amb_common.jit -->
  <!-- imports control (pip: control==0.10.2, python-control, requirements.txt; no rosdep key) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
