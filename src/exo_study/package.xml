<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_study</name>
  <version>0.1.0</version>
  <description>The offline study: the paper's protocol and metrics, the experiment runner and its CLI, sweeps (on Dask), the fidelity audit, the stability map, the paper's tables and the reports.</description>
  <maintainer email="maintainers@exo-stack.invalid">exo-stack maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>exo_dynamics</exec_depend>
  <exec_depend>exo_human</exec_depend>
  <exec_depend>exo_control</exec_depend>
  <exec_depend>exo_gait_player</exec_depend>
  <exec_depend>exo_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
