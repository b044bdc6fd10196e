<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_human</name>
  <version>0.1.0</version>
  <description>The human in the loop: human leg and exoskeleton as separate planar chains coupled by visco-elastic cuffs, with joint-axis misalignment, passive joint moments (Riener &amp; Edrich 1999) and the wearer's own effort; its offline closed-loop simulation and interaction metrics (no ROS).</description>
  <maintainer email="maintainers@exo-stack.invalid">exo-stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>exo_dynamics</exec_depend>
  <exec_depend>exo_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-scipy</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
