"""The Jazzy main loop of every process of the product: the two nodes and the recorder.

:func:`run_node` chooses the DDS transport (``dds_transport``: UDP, no shared memory), calls
``rclpy.init``, builds the node, spins it on the EventsExecutor and, whatever ends the spin,
destroys the node and shuts rclpy down. A node whose constructor refuses its parameters (a
:class:`PpcError`) logs one fatal line and exits with status 2 instead of a traceback.

Stopping. SIGINT and SIGTERM are requests to stop (:class:`StopSignals`), never exceptions:

* ``ros2 run`` and Ctrl-C: one SIGINT. ``ros2 launch`` and Ctrl-C: the terminal's SIGINT to
  the whole process group, launch's own SIGINT a moment later, SIGTERM after 5 s to what is
  still running. ``kill``: SIGTERM.
* The first signal ends the spin at the next executor turn (at most :data:`SPIN_TIMEOUT_S`),
  or, for a node that takes in what others still deliver (:class:`Draining`: the recorder,
  whose publishers are stopping too under ``ros2 launch``), once it says it is drained, at
  most :data:`DRAIN_TIMEOUT_S` later. A node with threads of its own that publish stops
  them (:class:`PublishingThreads`); a node that publishes in batches sends what waits
  (:class:`Batching`); a node that must leave a command standing sends it
  (:class:`FinalCommand`: the controller's final command). Then
  the node lets its subscribers have what it published: each reliable publisher waits
  until its matched readers acknowledged every sample (:func:`deliver_published`, at most
  :data:`ACK_TIMEOUT_S` in all), so a recorder that lags behind loses nothing when the node
  goes first. Then the node is destroyed (its own ``destroy_node`` stops its threads and
  closes what it writes) while the context is still valid, and only then is rclpy shut down.
  A second or third signal changes nothing: the shutdown under way finishes (a bag is
  closed, not cut).
* rclpy's own signal handlers are not installed (``SignalHandlerOptions.NO``): they shut the
  context down from the signal, under callbacks and threads that are still publishing
  (``publisher's context is invalid``), and Python's SIGINT handler raised
  ``KeyboardInterrupt`` inside callbacks the C++ executor runs (``terminate called after
  throwing pybind11::error_already_set``).

The exit status is 0 after a stop by signal or by an external ``rclpy.shutdown``.
"""

from __future__ import annotations

import gc
import signal
import time
from collections.abc import Callable
from types import FrameType
from typing import Protocol, runtime_checkable

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..core.errors import PpcError
from .dds_transport import configure_transport

#: Longest wait [s] of one executor turn: how late a stop request is noticed.
SPIN_TIMEOUT_S = 0.1

#: Longest wait [s] at shutdown for the subscribers to acknowledge what was published: a
#: recorder starved of CPU lagged more than 2 s behind a lockstep run; under ``ros2 launch``
#: the SIGKILL comes 10 s after the SIGINT (a reader that exits ends the wait at once).
ACK_TIMEOUT_S = 5.0

#: Longest time [s] a :class:`Draining` node spins on after the stop request: below the 5 s
#: after which ``ros2 launch`` sends SIGTERM (which changes nothing here either).
DRAIN_TIMEOUT_S = 4.0

#: The signals that ask a process to stop.
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@runtime_checkable
class Draining(Protocol):
    """A node that keeps taking messages after the stop request until they stop coming."""

    def drained(self) -> bool:
        """Nothing more is to come (e.g. every publisher it records from has gone)."""


@runtime_checkable
class PublishingThreads(Protocol):
    """A node whose own threads publish (the sim's realtime tick), stopped before the acks."""

    def stop_publishing(self) -> None:
        """Stop the node's threads that publish; nothing is published after this returns."""


@runtime_checkable
class FinalCommand(Protocol):
    """A node that leaves a defined command standing before it goes (the controller's)."""

    def send_final_command(self, why: str) -> None:
        """Publish the last command, once, and let its readers have it."""


@runtime_checkable
class Batching(Protocol):
    """A node that publishes samples in batches (the controller's funnel), flushed before the acks."""

    def flush_published(self) -> None:
        """Publish every sample still waiting for its batch."""


class StopSignals:
    """SIGINT and SIGTERM recorded as a request to stop; the handlers never raise.

    Python runs the handler in the main thread between two bytecodes, possibly inside a
    callback; it only takes note, so the callback finishes and the loop ends after it.
    """

    def __init__(self) -> None:
        """No signal yet."""
        self.first: signal.Signals | None = None
        self.count = 0

    def install(self) -> StopSignals:
        """Handle :data:`STOP_SIGNALS` from now on (call from the main thread)."""
        for sig in STOP_SIGNALS:
            signal.signal(sig, self._on_signal)
        return self

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        self.count += 1
        if self.first is None:
            self.first = signal.Signals(signum)

    @property
    def requested(self) -> bool:
        """A stop signal has arrived."""
        return self.first is not None


def deliver_published(node: Node, timeout_s: float = ACK_TIMEOUT_S) -> bool:
    """Wait until every matched reader acknowledged every sample of the node's publishers.

    Best-effort publishers return at once. The wait ends after ``timeout_s`` [s] in all.

    Returns:
        True when everything was acknowledged in time.
    """
    deadline = time.monotonic() + timeout_s
    for publisher in list(node.publishers):
        remaining_ns = int((deadline - time.monotonic()) * 1e9)
        if remaining_ns <= 0 or not publisher.wait_for_all_acked(Duration(nanoseconds=remaining_ns)):
            return False
    return True


def run_node(make_node: Callable[[], Node], name: str, args: list[str] | None = None) -> None:
    """Create the node with ``make_node`` and spin it until a stop signal or an rclpy shutdown.

    Args:
        make_node: builds the node (after ``rclpy.init``); its ``destroy_node`` releases
            everything the node started.
        name: the logger name of a node that fails to start.
        args: the command line (default ``sys.argv``), ROS arguments included.

    Raises:
        SystemExit: with status 2 when ``make_node`` refuses its parameters (PpcError).
    """
    stop = StopSignals().install()  # first: from here on no signal interrupts anything
    transport = configure_transport()  # before rclpy.init creates the DDS participant
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node: Node | None = None
    executor = None
    try:
        node = make_node()
        node.get_logger().info(transport)
        executor = EventsExecutor()
        executor.add_node(node)
        # Everything built so far lives as long as the process: keep it out of the collector's
        # scans so that a collection during the run stays short.
        gc.collect()
        gc.freeze()
        # EventsExecutor.spin() does not return on a signal in this rclpy (7.1.6); spin_once does.
        while not stop.requested and rclpy.ok():
            executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        if stop.first is not None:
            node.get_logger().info(f"{stop.first.name}: shutting down")
        if isinstance(node, Draining):
            deadline = time.monotonic() + DRAIN_TIMEOUT_S
            while rclpy.ok() and not node.drained() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=SPIN_TIMEOUT_S)
        if isinstance(node, PublishingThreads):
            node.stop_publishing()
        if isinstance(node, Batching):
            node.flush_published()
        if isinstance(node, FinalCommand):
            node.send_final_command(stop.first.name if stop.first is not None else "shutdown")
        if not deliver_published(node):
            node.get_logger().warning(
                f"shutting down with published samples some subscriber had not acknowledged "
                f"within {ACK_TIMEOUT_S:g} s")
    except ExternalShutdownException:
        pass
    except PpcError as exc:
        if node is None:
            rclpy.logging.get_logger(name).fatal(f"cannot start: {exc}")
            raise SystemExit(2) from None
        raise
    finally:
        if executor is not None and node is not None:
            executor.remove_node(node)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
