"""dds_transport with a real Fast DDS participant: the shipped profiles are parsed, not ignored."""

from __future__ import annotations

import subprocess
import sys

import pytest
from ppc_controller_pkg.ros_glue.dds_transport import PROFILE_VARS, configure_transport
from ros_processes import next_domain_id, process_env

pytestmark = pytest.mark.integration

LOAD_PROFILE = """
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("ppc_profile_check")
node.create_publisher(String, "ppc_profile_check", 10).publish(String())
node.destroy_node()
rclpy.shutdown()
print("done")
"""


@pytest.mark.parametrize("range_", ["LOCALHOST", "SUBNET"])
def test_fast_dds_parses_the_profile_it_is_given(range_: str) -> None:
    """A real participant with each shipped profile prints no XMLPARSER error.

    Fast DDS reports a profile it cannot parse and then ignores all of it (SHM comes back).
    """
    env = process_env(next_domain_id(), {"ROS_AUTOMATIC_DISCOVERY_RANGE": range_})
    for var in ("PPC_DDS_TRANSPORT", *PROFILE_VARS):  # the profile of configure_transport only
        env.pop(var, None)
    configure_transport(env)
    done = subprocess.run([sys.executable, "-c", LOAD_PROFILE], env=env, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert "done" in done.stdout
    assert "XMLPARSER" not in done.stderr + done.stdout, done.stderr
