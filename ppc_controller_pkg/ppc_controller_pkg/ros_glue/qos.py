"""The QoS profile of every topic of the PPC system, in one place (the nodes, the benchmarks).

=====================  =======================================================================
profile                who, and why
=====================  =======================================================================
STATE_PUB_QOS          the sim's ``joint_states``: reliable, keep-last 1000, so that a recorder
                       lagging by up to 1 s at 1 kHz loses nothing (with 100, one descheduled
                       beside a CPU hog lost states)
STATE_SUB_QOS          the controller's ``joint_states``: reliable, keep-last 10
COMMAND_PUB_QOS        the controller's ``torque_command``: reliable, transient local,
                       keep-last 1000: a recorder that the controller matched late (its
                       discovery answered late under load: the first 0.43 s of a launch's bag
                       were missing) is still handed the samples from the first; volatile
                       readers (the sim's) get nothing old
COMMAND_SUB_QOS        the sim's ``torque_command``: reliable, volatile, keep-last 10 (it
                       consumes each command at once)
FUNNEL_QOS             the controller's ``ppc/funnel``: as COMMAND_PUB_QOS
GOAL_QOS               the controller's ``goal_pose``: reliable, volatile, keep-last 1, so that
                       every publisher matches it (RViz's goal tool and default-QoS nodes
                       publish volatile; a transient-local subscription would refuse them)
STATUS_QOS             the sim's ``ppc/sim_status``: reliable, keep-last 10
CLOCK_QOS              the sim's ``clock``: reliable, keep-last 1000 (as the states: with 1, a
                       recorder lagging one period lost clock messages); a reliable writer
                       matches both reliable readers (ros2 bag, the recorder) and the
                       best-effort clock subscriptions of rclcpp/rclpy, a best-effort writer
                       only the latter
=====================  =======================================================================

All but COMMAND_PUB_QOS and FUNNEL_QOS are volatile (a late joiner gets the next sample).
"""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def reliable(depth: int, *, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE) -> QoSProfile:
    """Reliable, keep-last ``depth``, volatile unless ``durability`` says otherwise."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


STATE_PUB_QOS = reliable(1000)
STATE_SUB_QOS = reliable(10)
COMMAND_PUB_QOS = reliable(1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND_SUB_QOS = reliable(10)
FUNNEL_QOS = reliable(1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
GOAL_QOS = reliable(1)
STATUS_QOS = reliable(10)
CLOCK_QOS = reliable(1000)
