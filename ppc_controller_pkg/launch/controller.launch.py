"""The controller alone, for a robot that exists: its topics onto the robot's ros2_control.

    ros2 launch ppc_controller_pkg controller.launch.py params_file:=/path/my_robot.yaml \
        [torque_command:=/effort_controller/commands] [joint_states:=/joint_states] \
        [goal_pose:=/goal_pose] [robot_description:=/robot_description] \
        [autostart:=true] [robot_description_file:=]

``params_file`` holds the ``ppc_controller`` section for the robot (joints, frames, the
standing command, the gains and funnel: see ``ppc_msgs_notes/real_robot.md``). The topics are
remapped to the robot's: ``joint_states`` to what joint_state_broadcaster publishes (a
Franka: ``franka/joint_states``), ``torque_command`` to the effort forward controller's
``/<name>/commands``, ``goal_pose`` to where goals come from, ``robot_description`` to the
topic the robot's robot_state_publisher publishes its URDF on (a namespaced robot:
``/<ns>/robot_description``). ``robot_description_file`` empty (the default here) reads the
URDF from that topic; give a path or ``package://`` URI to read a file instead.
``autostart:=false`` leaves the controller unconfigured: bring it up with
``ros2 lifecycle set /ppc_controller configure`` and then ``activate``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.parameter_descriptions import ParameterValue

TOPICS = ("joint_states", "torque_command", "goal_pose", "robot_description")
"""The controller's topics (relative names), each remappable by a launch argument."""


def generate_launch_description() -> LaunchDescription:
    """The controller node with the params file, autostart, the description source, remaps."""
    return LaunchDescription([
        DeclareLaunchArgument("params_file",
                              description="params YAML with the ppc_controller section"),
        DeclareLaunchArgument("autostart", default_value="true",
                              description="configure and activate at start (false: use "
                                          "ros2 lifecycle set)"),
        DeclareLaunchArgument("robot_description_file", default_value="",
                              description="the URDF file; empty: the robot_description topic"),
        *(DeclareLaunchArgument(topic, default_value=topic,
                                description=f"the topic the controller's {topic} is remapped to")
          for topic in TOPICS),
        Node(package="ppc_controller_pkg", executable="controller_node", name="ppc_controller",
             output="screen",
             parameters=[LaunchConfiguration("params_file"),
                         {"autostart": LaunchConfiguration("autostart"),
                          # a string even when empty (launch reads an untyped "" as YAML: null)
                          "robot_description_file": ParameterValue(
                              LaunchConfiguration("robot_description_file"), value_type=str)}],
             remappings=[(topic, LaunchConfiguration(topic)) for topic in TOPICS]),
    ])
