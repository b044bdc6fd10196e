<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_gait_player</name>
  <version>0.1.0</version>
  <description>Gait pipeline from motion capture to a smooth periodic reference, and the desired-trajectory player node.</description>
  <maintainer email="maintainers@exo-stack.invalid">exo-stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>exo_dynamics</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>exo_ros_common</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- ezc3d (C3D reading) is pip-only: pip install ezc3d -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
