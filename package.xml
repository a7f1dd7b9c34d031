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

  <!-- ROS 2 (every package whose messages, services or API exo_nodes and exo imports) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <!-- Python (pyproject.toml [project] dependencies): rosdistro's keys where they resolve on Ubuntu noble,
       else the -pip keys of rosdep/exo_nodes.yaml (installed under share/exo_nodes/rosdep/) -->
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-mcap-ros2-support-pip</exec_depend>
  <exec_depend>python3-numba-pip</exec_depend>
  <exec_depend>python3-threadpoolctl-pip</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
