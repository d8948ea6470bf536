<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ppc_controller_pkg</name>
  <version>0.1.0</version>
  <description>
    Task-space PID regulation with prescribed performance (T1/T2 error transformations):
    the pure control core, the robot model of the paper's 3-DOF arm, the controller node and
    the sampled-data feasibility check.
  </description>
  <maintainer email="ppc@example.com">PPC founding engineers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every package imported here, by its rosdep key (every key exists in rosdistro, so rosdep
       install resolves them all, see ppc_msgs_notes/install.md; the venv pins the same in
       requirements.lock). The presets' Panda and UR5 URDFs come from example-robot-data, which
       has no rosdep key: a pip step, ppc_msgs_notes/install.md. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- lifecycle_msgs is not imported (rclpy's lifecycle node serves its services); the feedback topics import the two after it. -->
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <!-- the bring-up launch file (launch/controller.launch.py) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
