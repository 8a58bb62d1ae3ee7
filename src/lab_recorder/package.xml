<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>lab_recorder</name>
  <version>0.1.0</version>
  <description>Records every topic of the graph into a rosbag2 MCAP bag from serialized messages.</description>
  <maintainer email="labtwin@example.org">labtwin</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>labtwin</exec_depend>
  <exec_depend>lab_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>turntable_node</exec_depend>  <!-- share/turntable_node/urdf/ac3350.urdf -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
