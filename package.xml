<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aphi</name>
  <version>0.1.0</version>
  <description>
    Contact-based aerial physical interaction with a fully-actuated hexarotor (FiberThex):
    cascaded NMPC + admittance, NMPC impedance and NMPC hybrid position/force control,
    solved by real-time iteration, in a ROS 2 node graph around a MuJoCo simulator.
  </description>
  <maintainer email="dev@aphi.invalid">aphi developers</maintainer>
  <license>BSD-3-Clause</license>

  <build_depend>python3-yaml</build_depend>  <!-- setup.py reads the node list from aphi_msgs_doc/topics.yaml -->

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
