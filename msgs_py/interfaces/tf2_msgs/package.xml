<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <!-- The interface definitions are those of ros2/geometry2, branch jazzy, tf2_msgs 0.36.x
       (BSD-3-Clause), copied unchanged: no ros-jazzy wheel provides tf2_msgs. Built by
       ../build.py; only the build files differ from upstream (no linter tests, no
       ros1_bridge mapping rule). -->
  <version>0.36.4</version>
  <description>tf2_msgs (ROS 2 Jazzy), rebuilt from the upstream definitions for the ros-jazzy wheels.</description>
  <maintainer email="skillgraph@example.com">skillgraph developers</maintainer>
  <license>BSD-3-Clause</license>
  <url type="repository">https://github.com/ros2/geometry2</url>
  <author>Eitan Marder-Eppstein</author>
  <author email="tfoote@osrfoundation.org">Tully Foote</author>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
