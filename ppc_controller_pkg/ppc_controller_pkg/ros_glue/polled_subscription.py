"""A subscription that one of the node's own threads takes from, never the executor.

The realtime sim integrates each period with the commands that arrived during it. Taken by
the executor, every command woke the executor thread and handed the GIL over to it and back
to the tick thread: two context switches per period, measured at about 9 % of a core (the
executor thread of the sim). Polled by the tick thread at its deadline, the commands cost
one non-blocking take each, and their arrival time is the one DDS stamped at reception
(``received_timestamp`` of the message info), not the moment a callback ran.

rclpy services the subscriptions of every node added to an executor, so this one belongs
to a hidden helper node (name ``_<node>_<purpose>``: ``ros2 node list`` leaves out names
that start with ``_`` unless given ``-a``) in the same context and namespace, which no
executor spins. It subscribes to the topic name the owning node resolves (its remaps
applied), and takes no global arguments (``__node:=`` must not rename it too).
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile


class PolledSubscription:
    """Raw messages of one topic, taken on demand with their DDS reception time."""

    def __init__(self, owner: Node, msg_type: Any, topic: str, qos: QoSProfile, purpose: str):
        """Subscribe to ``topic`` (resolved by ``owner``) from a hidden helper node.

        Args:
            owner: The node the subscription is for (its context, namespace and remaps).
            msg_type: The message type (messages are taken as CDR bytes).
            topic: The topic name as ``owner`` would use it (relative names welcome).
            qos: The subscription's QoS profile.
            purpose: The helper node's name suffix, e.g. ``commands``.
        """
        self.topic = owner.resolve_topic_name(topic)
        self._node = Node(f"_{owner.get_name()}_{purpose}", namespace=owner.get_namespace(),
                          context=owner.context, use_global_arguments=False,
                          start_parameter_services=False, enable_rosout=False)
        self._sub = self._node.create_subscription(msg_type, self.topic, _never_called, qos,
                                                   raw=True)
        self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, owner.context.handle)

    def take(self) -> list[tuple[int, bytes]]:
        """Every message waiting, oldest first: (reception time [ns, monotonic], CDR bytes).

        The reception time is DDS's stamp (system clock) moved onto ``time.monotonic_ns``;
        where the middleware gives none, the time of the take.
        """
        handle, msg_type = self._sub.handle, self._sub.msg_type
        taken: list[tuple[int, bytes]] = []
        offset_ns: int | None = None
        while (got := handle.take_message(msg_type, True)) is not None:
            raw, info = got
            if offset_ns is None:
                offset_ns = time.monotonic_ns() - time.time_ns()
            received = info.get("received_timestamp") or 0
            taken.append((received + offset_ns if received > 0 else time.monotonic_ns(), raw))
        return taken

    def wait(self, timeout_s: float) -> bool:
        """Block until a message is waiting or ``timeout_s`` [s] passed; whether one is."""
        wait_set = self._wait_set
        wait_set.clear_entities()
        wait_set.add_subscription(self._sub.handle)
        wait_set.wait(int(timeout_s * 1e9))
        return bool(wait_set.get_ready_entities("subscription"))

    def destroy(self) -> None:
        """Destroy the helper node and its subscription (after the polling thread stopped)."""
        self._node.destroy_node()


def _never_called(_msg: bytes) -> None:
    """The helper node is never spun: no callback runs."""
