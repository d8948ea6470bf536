"""Sim, controller and recorder of the PPC demo, configured by one preset of the package.

    ros2 launch ppc_sim_pkg ppc_demo.launch.py [preset:=paper_t1_1khz] [mode:=realtime] \
        [bag:=ppc_demo_bag] [params_file:=/path/to/own.yaml]

``preset`` names a YAML of the package's ``config/`` (``ppc_sim_pkg/config``, installed into
``share/ppc_sim_pkg/config/<preset>.yaml``): ``paper_t1``, ``paper_t2``, ``paper_t1_1khz``,
``paper_t2_1khz`` (the paper's arm, position task), ``panda_pose_1khz``, ``ur5_pose_1khz``
(the Franka Panda and the UR5, pose task; their URDFs come from ``example-robot-data``, see
``ppc_msgs_notes/install.md``); ``params_file`` replaces it with a file of your own. The same
file configures both nodes. ``mode`` is the sim's: ``realtime`` (the default, what a user
runs: a wall-clock tick at the preset's rate, commands applied on arrival) or ``lockstep``
(each step waits for its command: deterministic, the same samples as ``ppc-simulate``).

Launch starts the three at once. The sim publishes its first state only when the controller
and the recorder both subscribe to its joint states (``wait_for_subscribers: 2``), and the
recorder subscribes to them last (``--subscribe-last /joint_states``), once it has matched
every other topic it records: the bag holds every topic from t = 0. Until a goal arrives the
controller holds the position it first sees; a goal published then is admitted at the next
state and the funnel starts there, e.g.::

    ros2 topic pub --once -w 2 /goal_pose geometry_msgs/msg/PoseStamped \
        "{header: {frame_id: base_link}, pose: {position: {x: 0.2, y: 0.25, z: 0.2}}}"

``-w 2`` waits for both subscribers of ``/goal_pose``, the controller and the recorder
(``--once`` alone may publish before they matched, and the goal is lost). With a pose preset
the goal is in that preset's ``base_frame`` (``panda_link0``, ``world``) and carries the
goal orientation (its ``goal_position`` and ``goal_orientation`` are an example).

Ctrl-C stops the three cleanly and closes the bag; analyse it with ``ppc-analyze BAG --plots
DIR``. For the paper's scenario from t = 0 use ``scripts/demo.py``: it publishes the goal
before it starts the sim, and analyses the bag. Topics, QoS and layouts:
``ppc_msgs_notes/topics.md``.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

PACKAGE = "ppc_sim_pkg"
DEFAULT_PRESET = "paper_t1_1khz"


def generate_launch_description() -> LaunchDescription:
    """The three processes; ``params_file`` (default: the preset's file) goes to both PPC nodes."""
    # share/ppc_sim_pkg/config/<preset>.yaml, looked up by package name when launch runs.
    preset_file = [FindPackageShare(PACKAGE), "/config/", LaunchConfiguration("preset"), ".yaml"]
    params_file = LaunchConfiguration("params_file")
    mode = LaunchConfiguration("mode")
    bag = LaunchConfiguration("bag")
    return LaunchDescription([
        DeclareLaunchArgument("preset", default_value=DEFAULT_PRESET,
                              description="a preset of the package's config/ (file name without .yaml)"),
        DeclareLaunchArgument("params_file", default_value=preset_file,
                              description="params YAML (ppc_sim and ppc_controller sections); "
                                          "default: the preset's"),
        DeclareLaunchArgument("mode", default_value="realtime",
                              description="sim mode: realtime (default) or lockstep"),
        DeclareLaunchArgument("bag", default_value="ppc_demo_bag",
                              description="bag directory the recorder creates (must not exist)"),
        Node(package=PACKAGE, executable="recorder", name="ppc_recorder", output="screen",
             arguments=["-o", bag, "--subscribe-last", "/joint_states"]),
        Node(package="ppc_controller_pkg", executable="controller_node", name="ppc_controller",
             output="screen", parameters=[params_file]),
        Node(package=PACKAGE, executable="sim_node", name="ppc_sim", output="screen",
             parameters=[params_file, {"mode": mode, "wait_for_subscribers": 2}]),
    ])
