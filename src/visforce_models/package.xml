<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>visforce_models</name>
  <version>0.1.0</version>
  <description>Models the plant and the controller share: the arms' MJCF descriptions and the constrained arm's Pinocchio model, the 2R arm's nominal kinematics, the camera model of eq. (7), the Butterworth filter.</description>
  <maintainer email="dev@visforce.invalid">visforce developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>visforce_runtime</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
