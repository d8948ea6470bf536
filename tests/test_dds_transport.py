"""dds_transport: the nodes' Fast DDS profile (UDPv4, no shared memory) and when it is left alone."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest
from ppc_controller_pkg.ros_glue.dds_transport import (
    PROFILE_DIR,
    configure_transport,
)

pytestmark = pytest.mark.core


def test_localhost_becomes_the_loopback_profile() -> None:
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    what = configure_transport(env)
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("udp_loopback.xml")
    assert "loopback" in what


def test_other_ranges_get_udp_on_every_interface() -> None:
    env: dict[str, str] = {}
    configure_transport(env)
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"].endswith("udp.xml")
    assert "ROS_AUTOMATIC_DISCOVERY_RANGE" not in env


@pytest.mark.parametrize("env", [
    {"FASTRTPS_DEFAULT_PROFILES_FILE": "/my/profile.xml", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
    {"FASTDDS_DEFAULT_PROFILES_FILE": "/my/profile.xml"},
    {"RMW_IMPLEMENTATION": "rmw_cyclonedds_cpp"},
    {"PPC_DDS_TRANSPORT": "keep", "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"},
])
def test_a_users_configuration_is_left_alone(env: dict[str, str]) -> None:
    before = dict(env)
    configure_transport(env)
    assert env == before


@pytest.mark.parametrize("name", ["udp.xml", "udp_loopback.xml"])
def test_profiles_use_udp_only(name: str) -> None:
    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(PROFILE_DIR / name).getroot()
    kinds = [t.text for t in root.iterfind(".//d:transport_descriptor/d:type", ns)]
    assert kinds == ["UDPv4"]
    builtin = root.find(".//d:useBuiltinTransports", ns)
    assert builtin is not None and builtin.text == "false"


def _nack_suppression_ns(name: str) -> int:
    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(PROFILE_DIR / name).getroot()
    writer = root.find(".//d:data_writer[@is_default_profile='true']", ns)
    assert writer is not None, f"{name} has no default data_writer profile"
    duration = writer.find("d:times/d:nackSupressionDuration", ns)
    assert duration is not None
    return int(duration.findtext("d:sec", "0", ns)) * 10**9 + int(duration.findtext("d:nanosec", "0", ns))


@pytest.mark.parametrize("name", ["udp.xml", "udp_loopback.xml"])
def test_writers_wake_the_event_thread_at_most_every_10_ms(name: str) -> None:
    assert _nack_suppression_ns(name) == 10_000_000




@pytest.mark.parametrize("name", ["udp.xml", "udp_loopback.xml"])
def test_profiles_leave_the_receive_buffer_at_the_os_default(name: str) -> None:
    # an 8 MiB buffer let 8 MB states from another process arrive whole: 15-21 missed periods
    ns = {"d": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    root = ET.parse(PROFILE_DIR / name).getroot()
    assert root.find(".//d:receiveBufferSize", ns) is None
