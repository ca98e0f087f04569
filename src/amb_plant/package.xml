<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>amb_plant</name>
  <version>0.1.0</version>
  <description>The simulated AMB rig: rotor on magnetic bearings with unbalance, runout, amplifiers, ADC and backup bearings (plant_node, the lock-step time master), rig profiles and the scenario runner.</description>
  <maintainer email="amb-toolkit@example.org">AMB toolkit maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>amb_common</exec_depend>
  <exec_depend>amb_interfaces</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- needs numba (pip: numba==0.68.1, requirements.txt; the distro package lags the numpy it needs): its kernels, through amb_common.jit -->
  <!-- imports ross (pip: ross-rotordynamics==2.3.0, requirements.txt; amb_plant.modal only, lazily) -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
