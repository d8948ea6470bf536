"""The robot description as ROS gives it: the controller configures from the ``robot_description`` topic.

With both ``robot_description`` (the text) and ``robot_description_file`` empty the controller
reads the URDF at configure from ``/robot_description``, reliable and transient local as
robot_state_publisher publishes it, so a description published before the controller started
arrives; with nothing published within ``robot_description_timeout`` configure fails, the
node stays unconfigured and says why, and it publishes nothing.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import rclpy
from ppc_controller_pkg.controller_node import ROBOT_DESCRIPTION_QOS, ControllerNode
from ppc_controller_pkg.core.model.urdf_source import default_urdf_path
from rclpy.context import Context
from rclpy.node import Node
from ros_processes import CONFIG, next_domain_id
from std_msgs.msg import String

pytestmark = pytest.mark.node

PRESET = CONFIG / "paper_t1_1khz.yaml"


@contextmanager
def context_with(args: list[str]) -> Iterator[tuple[Context, Node]]:
    """A new rclpy Context on a fresh domain with these ROS arguments, and a driver node in it."""
    context = Context()
    rclpy.init(context=context, domain_id=next_domain_id(), args=["--ros-args", *args])
    driver = rclpy.create_node("robot_state_publisher_standin", context=context)
    try:
        yield context, driver
    finally:
        driver.destroy_node()
        rclpy.try_shutdown(context=context)


def test_the_urdf_comes_from_the_transient_local_topic_published_before() -> None:
    args = ["--params-file", str(PRESET), "-p", "robot_description_file:=''",
            "-p", "robot_description_timeout:=10.0"]
    with context_with(args) as (context, driver):
        pub = driver.create_publisher(String, "robot_description", ROBOT_DESCRIPTION_QOS)
        pub.publish(String(data=default_urdf_path().read_text()))  # before the controller exists
        node = ControllerNode(context=context)
        try:
            assert node.lifecycle_state == "active"
            assert node.model is not None and node.model.source == "robot_description"
            assert node.model.ik.closed_form  # the paper's arm, known by its text
            assert node.get_parameter("robot_description_file").value == ""
        finally:
            node.destroy_node()


def test_no_description_within_the_timeout_leaves_it_unconfigured(tmp_path: Path) -> None:
    args = ["--params-file", str(PRESET), "-p", "robot_description_file:=''",
            "-p", "robot_description_timeout:=0.5"]
    with context_with(args) as (context, driver):
        node = ControllerNode(context=context)
        try:
            assert node.lifecycle_state == "unconfigured"
            assert node.supervisor is None and node.model is None
            # rclpy's own topics, and /diagnostics, which reports why it is unconfigured
            assert not node.publishers or all(
                p.topic_name.endswith(("rosout", "parameter_events", "transition_event",
                                       "diagnostics"))
                for p in node.publishers)
        finally:
            node.destroy_node()
