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

  <!-- ROS packages the code imports (rosdep keys; on a full install they come from the distribution) -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- message definitions the recorder writes (the schema text of /tf and the markers) -->
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <!-- Python packages with rosdep keys -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- pip-only dependencies (no rosdep key in Jazzy): casadi, mujoco, mcap, mcap-ros2-support,
       and for the optional live view and video foxglove-sdk and imageio-ffmpeg.
       Install them with pip at the versions pinned in requirements.txt before `colcon build`:
         python3 -m pip install casadi==3.8.2 mujoco==4.0.1 mcap==1.6.0 mcap-ros2-support==0.6.0
         python3 -m pip install foxglove-sdk==0.30.3 imageio-ffmpeg==0.8.1
       (in the venv, `pip install -r requirements.txt` installs them with the ROS 2 wheels). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>rosidl_adapter</test_depend>  <!-- test/test_type_hash.py checks the hashes with rosidl's generator -->
  <test_depend>rosidl_generator_type_description</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
