<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>et_isolation_nodes</name>
  <version>0.1.0</version>
  <description>et-isolation ROS 2 nodes: ground playback, sensor emulation (HoQI, OmniSens, T360, BRS), the blending-plus-feedback controller, the ISI plant simulator, the MCAP recorder and bag replay.</description>
  <maintainer email="et-isolation@example.org">et-isolation developers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>msgs_schema</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
