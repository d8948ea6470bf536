<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ppc_sim_pkg</name>
  <version>0.1.0</version>
  <description>
    The simulated 3-DOF arm of the paper (Pinocchio forward dynamics, fixed-step RK4) as a
    ROS 2 node at 1 kHz, the offline runner ppc-simulate, the rosbag2 recorder and the
    offline analysis of recorded runs.
  </description>
  <maintainer email="ppc@example.com">PPC founding engineers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every package imported here, by its rosdep key (every key exists in rosdistro, so rosdep
       install resolves them all, see ppc_msgs_notes/install.md; the venv pins the same in
       requirements.lock). The mcap reader of bags/reader.py has no rosdep key: a pip step,
       ppc_msgs_notes/install.md. -->
  <exec_depend>ppc_controller_pkg</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- The suite (tests/, run by `colcon test` of this package): pytest, and the independent
       bag reader its checks compare against (mcap_ros2, pip). -->
  <test_depend>python3-pytest</test_depend>
  <test_depend>mcap-ros2-support</test_depend>
  <test_depend>builtin_interfaces</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
