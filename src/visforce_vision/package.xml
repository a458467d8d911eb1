<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>visforce_vision</name>
  <version>0.1.0</version>
  <description>30 Hz image-feature tracking, ROS-free cores with thin rclpy nodes: the tool-tip marker tracker of the fixed camera (tracker: HSV segmentation and a sub-pixel centroid, with its offline tuning tool and benchmark) and the point tracker of the eye-in-hand camera (point_tracker: the 16 corners of the target's four ArUco markers, detected with cv2.aruco, refined from the markers' edges and tracked with pyramidal Lucas-Kanade under forward-backward and planar-motion checks, with its benchmark on synthesised frames).</description>
  <maintainer email="dev@visforce.invalid">visforce developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visforce_msgs</exec_depend>
  <exec_depend>visforce_runtime</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
