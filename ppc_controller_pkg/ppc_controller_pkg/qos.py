"""The QoS profile of every topic of the PPC system, in one place (the nodes, the benchmarks).

=====================  =======================================================================
profile                who, and why
=====================  =======================================================================
STATE_PUB_QOS          the sim's ``joint_states``: reliable, keep-last 100, so that a recorder
                       lagging by up to 100 ms at 1 kHz loses nothing
STATE_SUB_QOS          the controller's ``joint_states``: reliable, keep-last 10
COMMAND_QOS            ``torque_command`` both ways: reliable, keep-last 10 (the sim consumes
                       each command at once)
FUNNEL_QOS             the controller's ``ppc/funnel``: reliable, keep-last 100 (as the states)
GOAL_QOS               the controller's ``goal_pose``: reliable, volatile, keep-last 1, so that
                       every publisher matches it (RViz's goal tool and default-QoS nodes
                       publish volatile; a transient-local subscription would refuse them)
STATUS_QOS             the sim's ``ppc/sim_status``: reliable, keep-last 10
CLOCK_QOS              the sim's ``clock``: reliable keep-last 1; a reliable writer matches both
                       reliable readers (ros2 bag, the recorder) and the best-effort clock
                       subscriptions of rclcpp/rclpy, a best-effort writer only the latter
=====================  =======================================================================

All are volatile (a late joiner gets the next sample, not an old one).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def reliable(depth: int) -> QoSProfile:
    """Reliable, volatile, keep-last ``depth``."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


STATE_PUB_QOS = reliable(100)
STATE_SUB_QOS = reliable(10)
COMMAND_QOS = reliable(10)
FUNNEL_QOS = reliable(100)
GOAL_QOS = reliable(1)
STATUS_QOS = reliable(10)
CLOCK_QOS = reliable(1)
