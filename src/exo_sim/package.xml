<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_sim</name>
  <version>0.1.0</version>
  <description>The closed loop of the legs: integrators (numpy reference and numba-compiled), the plant's effects, the plant's stepping and the plant simulator node.</description>
  <maintainer email="maintainers@exo-stack.invalid">exo-stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>exo_dynamics</exec_depend>
  <exec_depend>exo_human</exec_depend>
  <exec_depend>exo_ros_common</exec_depend>
  <exec_depend>exo_control</exec_depend>
  <exec_depend>exo_gait_player</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
