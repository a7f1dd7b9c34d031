<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- Installed to <prefix>/share/exo_nodes/package.xml by `pip install .` (pyproject data-files),
     next to the ament index marker; the executables are the launchers in <prefix>/lib/exo_nodes/. -->
<package format="3">
  <name>exo_nodes</name>
  <version>0.1.0</version>
  <description>ROS 2 nodes controlling the knee brakes of a passive lower-limb exoskeleton.</description>
  <maintainer email="maintainers@users.noreply.exo.example">exo maintainers</maintainer>
  <!-- No licence has been chosen for the project yet. -->
  <license>TBD</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
