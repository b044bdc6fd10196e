<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_bringup</name>
  <version>0.1.0</version>
  <description>Bringup of the exo stack: the one table of nodes and parameters, exo-bringup and the ROS 2 launch file.</description>
  <maintainer email="maintainers@exo-stack.invalid">exo-stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>exo_dynamics</exec_depend>
  <exec_depend>exo_human</exec_depend>
  <exec_depend>exo_ros_common</exec_depend>
  <exec_depend>exo_control</exec_depend>
  <exec_depend>exo_gait_player</exec_depend>
  <exec_depend>exo_sim</exec_depend>
  <exec_depend>exo_bag</exec_depend>
  <exec_depend>exo_analysis</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
