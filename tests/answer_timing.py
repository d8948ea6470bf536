"""When each joint state of a realtime run was answered: DDS source timestamps, not the probe's.

:class:`AnswerProbe` is a node in its own context whose thread takes ``/joint_states`` and
``/torque_command`` raw, with their DDS source timestamps (the publisher's wall clock when
it wrote the message, ``time.time_ns`` here), so the probe's own delays do not enter.
:func:`late_answers` lists the states whose answer (the first command written after them)
came more than one period late: written more than two periods after the state. That is the
"no period answered more than one period late" of the live-loop claims; whether the machine
itself ran a plain thread late at that time is :class:`host_freezes.MachineWatch`'s to say.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from ppc_controller_pkg.core.wire import interface as wire
from rclpy.context import Context
from ros_processes import RELIABLE
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

TOPICS = {"states": (wire.JOINT_STATES.absolute, JointState),
          "commands": (wire.TORQUE_COMMAND.absolute, Float64MultiArray)}


@dataclass(frozen=True)
class LateAnswer:
    """A state answered more than one period late."""

    state_ns: int  # the state's source timestamp [ns, wall]
    wait_ms: float  # to the first command written after it [ms]; inf: none came


class AnswerProbe:
    """Source timestamps of the states and commands on ``domain_id``, taken by a thread."""

    def __init__(self, domain_id: int):
        """Subscribe and start taking messages."""
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node("ppc_test_answer_probe", context=self.context)
        self._lock = threading.Lock()
        self._stamps: dict[str, list[int]] = {key: [] for key in TOPICS}
        self._subs = {key: self.node.create_subscription(msg_type, topic, lambda _m: None, RELIABLE)
                      for key, (topic, msg_type) in TOPICS.items()}
        self._running = True
        self._thread = threading.Thread(target=self._take, daemon=True)
        self._thread.start()

    def _take(self) -> None:
        while self._running:
            for key, sub in self._subs.items():
                while (got := sub.handle.take_message(sub.msg_type, True)) is not None:
                    with self._lock:
                        self._stamps[key].append(int(got[1]["source_timestamp"]))
            time.sleep(0.005)

    def stamps(self, key: str) -> np.ndarray:
        """The source timestamps of ``states`` or ``commands`` so far [ns, wall]."""
        with self._lock:
            return np.array(self._stamps[key], dtype=np.int64)

    def close(self) -> None:
        """Stop the thread, destroy the node, shut the context down."""
        self._running = False
        self._thread.join(timeout=5)
        try:
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)


def late_answers(states: np.ndarray, commands: np.ndarray, period_ns: int, *,
                 window: tuple[int, int]) -> list[LateAnswer]:
    """The states of ``window`` (wall [ns]) whose answer was written more than 2 periods after."""
    t0, t1 = window
    states = np.unique(states[(states >= t0) & (states <= t1)])
    commands = np.sort(commands)
    nxt = np.searchsorted(commands, states, side="right")
    out = []
    for stamp, i in zip(states.tolist(), nxt.tolist(), strict=True):
        wait = (commands[i] - stamp) if i < commands.size else None
        if wait is None or wait > 2 * period_ns:
            out.append(LateAnswer(stamp, float("inf") if wait is None else wait * 1e-6))
    return out
