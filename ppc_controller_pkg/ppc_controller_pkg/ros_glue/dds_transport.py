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

Both profiles ask for an 8 MiB socket receive buffer (one participant reads every topic
through one socket; a burst of other traffic that fills it drops the loop's states);
Linux caps it at ``net.core.rmem_max``, which :func:`receive_buffer_note` reports.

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
RECEIVE_BUFFER_BYTES = 8 * 1024 * 1024
"""The socket receive buffer both profiles ask for (``<receiveBufferSize>``)."""
RMEM_MAX = Path("/proc/sys/net/core/rmem_max")
"""Linux's cap on a socket's receive buffer (a setsockopt above it gets this much, doubled)."""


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


def uses_shipped_profile(environ: MutableMapping[str, str] | None = None) -> bool:
    """Whether :func:`configure_transport` pointed Fast DDS at one of ``dds/``'s profiles."""
    env = os.environ if environ is None else environ
    chosen = env.get("FASTRTPS_DEFAULT_PROFILES_FILE", "")
    return bool(chosen) and Path(chosen).parent == PROFILE_DIR


def receive_buffer_note(rmem_max: Path = RMEM_MAX) -> tuple[bool, str] | None:
    """What Linux grants of the profiles' receive buffer.

    Args:
        rmem_max: the kernel's cap (``/proc/sys/net/core/rmem_max``).

    Returns:
        (enough, one line for the node's log): ``enough`` is False when the kernel grants
        less than the profiles ask for; None where the cap cannot be read (not Linux).
    """
    try:
        cap = int(rmem_max.read_text().split()[0])
    except (OSError, ValueError, IndexError):
        return None
    # setsockopt(SO_RCVBUF, n) gives 2 * min(n, rmem_max): the doubling is the kernel's
    # bookkeeping, so the profile's 8 MiB is granted in full from rmem_max = 4 MiB on
    granted = 2 * min(RECEIVE_BUFFER_BYTES, cap)
    if granted >= RECEIVE_BUFFER_BYTES:
        return True, (f"socket receive buffer {RECEIVE_BUFFER_BYTES / 2**20:.0f} MiB "
                      f"(net.core.rmem_max = {cap})")
    return False, (f"socket receive buffer capped at {granted / 2**20:.2f} MiB of the "
                   f"{RECEIVE_BUFFER_BYTES / 2**20:.0f} MiB asked for by net.core.rmem_max = "
                   f"{cap}: a burst of other traffic to this node (a large message on any "
                   f"topic it reads) can drop its joint states or commands; raise it with "
                   f"'sysctl -w net.core.rmem_max={RECEIVE_BUFFER_BYTES // 2}' "
                   f"(ppc_msgs_notes/install.md)")
