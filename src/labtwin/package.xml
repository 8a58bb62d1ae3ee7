<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>labtwin</name>
  <version>0.1.0</version>
  <description>Shared core of labtwin: frames and kinematics (eq (3)/(4)), Earth model, parameters, schedules, estimation, CDR fast paths, bags, ROS helpers.</description>
  <maintainer email="labtwin@example.org">labtwin</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lab_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>  <!-- labtwin.diagnostics -->
  <exec_depend>rcl_interfaces</exec_depend>  <!-- labtwin.ros_params: descriptors -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
