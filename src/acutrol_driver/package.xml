<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>acutrol_driver</name>
  <version>0.1.0</version>
  <description>ROS 2 driver of the AC3350's ACUTROL3000 controller: ACL over pyvisa, a managed (lifecycle) node serving the /turntable/* services and /joint_states.</description>
  <maintainer email="labtwin@example.org">labtwin</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>lab_interfaces</exec_depend>
  <exec_depend>labtwin</exec_depend>
  <!-- pip: pyvisa==1.16.2, pyvisa-py==0.8.1 (requirements.txt) -->
  <exec_depend>python3-pyvisa</exec_depend>
  <exec_depend>python3-pyvisa-py</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
