"""Sim, controller and recorder of the PPC demo, configured by one params file.

    ros2 launch ppc_sim_pkg ppc_demo.launch.py params_file:=config/paper_t1_1khz.yaml \
        bag:=runs/launch_bag mode:=lockstep

Launch starts the three at once; the sim publishes its first state only when the controller
and the recorder both subscribe (``wait_for_subscribers: 2``), so the bag starts at t = 0.
Until a goal arrives the controller holds the position it first sees; a goal published then
is admitted at the next state and the funnel starts there, e.g.::

    ros2 topic pub --once /goal_pose geometry_msgs/msg/PoseStamped \
        "{header: {frame_id: base_link}, pose: {position: {x: 0.2, y: 0.25, z: 0.2}}}"

and analyse the bag with ``ppc-analyze BAG --plots DIR`` after stopping (Ctrl-C closes the bag).
For the paper's scenario from t = 0 use ``scripts/demo.py``: it publishes the goal before it
starts the sim, and analyses the bag.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    """The three processes; ``params_file`` is given to both PPC nodes."""
    params_file = LaunchConfiguration("params_file")
    mode = LaunchConfiguration("mode")
    bag = LaunchConfiguration("bag")
    return LaunchDescription([
        DeclareLaunchArgument("params_file", description="params YAML (ppc_sim and ppc_controller sections)"),
        DeclareLaunchArgument("mode", default_value="lockstep", description="sim mode: realtime or lockstep"),
        DeclareLaunchArgument("bag", default_value="ppc_demo_bag",
                              description="bag directory the recorder creates (must not exist)"),
        Node(package="ppc_sim_pkg", executable="recorder", name="ppc_recorder", output="screen",
             arguments=["-o", bag]),
        Node(package="ppc_controller_pkg", executable="controller_node", name="ppc_controller",
             output="screen", parameters=[params_file]),
        Node(package="ppc_sim_pkg", executable="sim_node", name="ppc_sim", output="screen",
             parameters=[params_file, {"mode": mode, "wait_for_subscribers": 2}]),
    ])
