"""The DDS transport of the node processes: UDPv4 without Fast DDS's shared-memory transport.

Why. With Fast DDS's shared-memory (SHM) transport, a participant that discovers another
process (``ros2 topic echo``, ``ros2 param set``, a recorder) opens that process's SHM port,
and the port's health check can sleep 333 ms on the participant's send path; when a process
leaves, the same happens. Measured with both nodes at 1 kHz and short-lived clients joining:
freezes of 333-336 ms of the sim's tick or the controller's answers at about one join in
three, with any scheduling; with the nodes on UDPv4 only, the longest freeze was 8-11 ms
(ftrace showed the 333 ms sleeps in the SHM transport's health check).

What. Before ``rclpy.init`` each node process (``node_runner.run_node``) points Fast DDS at
one of the profiles shipped in ``dds/``:

* ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: rmw_fastrtps would install its own SHM + UDP
  transports, so the range is set to ``SYSTEM_DEFAULT`` in this process and the profile
  ``udp_loopback.xml`` restricts the participant to 127.0.0.1 (UDPv4, unicast discovery on
  the loopback): the same reach, without SHM;
* any other range: ``udp.xml`` (UDPv4 on every interface, the usual discovery).

Neither profile sets a socket receive buffer: a large one lets a burst of another
participant's oversized samples arrive whole, whose reassembly and copies then cost the loop
(see the profiles' comment).

Processes that keep SHM (the ``ros2`` tools) talk to the nodes over UDP. Nothing is changed
when the user configured Fast DDS already (``FASTRTPS_DEFAULT_PROFILES_FILE`` or
``FASTDDS_DEFAULT_PROFILES_FILE`` set), uses another RMW, or sets ``PPC_DDS_TRANSPORT=keep``.
Nothing here imports ROS.
"""

from __future__ import annotations

import os
from collections.abc import MutableMapping
from pathlib import Path

PROFILE_DIR = Path(__file__).resolve().parent / "dds"
PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def configure_transport(environ: MutableMapping[str, str] | None = None) -> str:
    """Choose the nodes' DDS transport by setting variables of ``environ``.

    Args:
        environ: The environment to change (default: this process's ``os.environ``); it
            must be changed before ``rclpy.init`` reads it.

    Returns:
        What was chosen, one line for the node's log.
    """
    env = os.environ if environ is None else environ
    if env.get("PPC_DDS_TRANSPORT", "") == "keep":
        return "DDS transport as configured (PPC_DDS_TRANSPORT=keep)"
    rmw = env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if not rmw.startswith("rmw_fastrtps"):
        return f"DDS transport of {rmw} as configured"
    for var in PROFILE_VARS:
        if env.get(var):
            return f"DDS transport from {var}={env[var]}"
    if env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").upper() == "LOCALHOST":
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SYSTEM_DEFAULT"
        profile = PROFILE_DIR / "udp_loopback.xml"
        what = "UDPv4 on the loopback (localhost discovery), no shared memory"
    else:
        profile = PROFILE_DIR / "udp.xml"
        what = "UDPv4, no shared memory"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    return f"DDS transport: {what} ({profile.name})"
