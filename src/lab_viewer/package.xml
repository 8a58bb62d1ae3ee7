<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lab_viewer</name>
  <version>0.1.0</version>
  <description>Live view of a run in Foxglove: the graph's topics over Foxglove's WebSocket protocol (foxglove-sdk), decimated to a viewer's rate.</description>
  <maintainer email="labtwin@example.org">labtwin</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>labtwin</exec_depend>
  <exec_depend>lab_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lab_recorder</exec_depend>  <!-- the UUT mount parameters (lab_recorder.schema) -->
  <exec_depend>turntable_node</exec_depend>  <!-- share/turntable_node/urdf/ac3350.urdf -->
  <!-- foxglove-sdk and rosbags come from PyPI (requirements.txt) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
