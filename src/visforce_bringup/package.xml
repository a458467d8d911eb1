<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>visforce_bringup</name>
  <version>0.1.0</version>
  <description>Experiments and bringup of both papers: the launch files and config/, the in-process episodes, demos, comparisons, reports, metrics and benches.</description>
  <maintainer email="dev@visforce.invalid">visforce developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>visforce_msgs</exec_depend>
  <exec_depend>visforce_runtime</exec_depend>
  <exec_depend>visforce_models</exec_depend>
  <exec_depend>visforce_sim</exec_depend>
  <exec_depend>visforce_vision</exec_depend>
  <exec_depend>visforce_control</exec_depend>
  <exec_depend>visforce_cli</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
