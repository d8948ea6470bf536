"""The Jazzy entry point shared by the nodes: init, spin on the EventsExecutor, clean shutdown.

The DDS transport is chosen first (``dds_transport``: UDP, no shared memory). Then
``rclpy.init(args=args)``; spin inside ``try/except (KeyboardInterrupt,
ExternalShutdownException)``; ``finally: node.destroy_node(); rclpy.try_shutdown()``. A node
whose constructor refuses its parameters (a :class:`PpcError`) logs one fatal line and exits
with status 2 instead of a traceback.
"""

from __future__ import annotations

import gc
from collections.abc import Callable

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from .core.errors import PpcError
from .dds_transport import configure_transport


def run_node(make_node: Callable[[], Node], name: str, args: list[str] | None = None) -> None:
    """Create the node with ``make_node`` and spin it until shutdown (Ctrl-C, SIGTERM)."""
    transport = configure_transport()  # before rclpy.init creates the DDS participant
    rclpy.init(args=args)
    node = None
    try:
        node = make_node()
        node.get_logger().info(transport)
        executor = EventsExecutor()
        executor.add_node(node)
        # Everything built so far lives as long as the process: keep it out of the collector's
        # scans so that a collection during the run stays short.
        gc.collect()
        gc.freeze()
        # EventsExecutor.spin() does not return on SIGINT in this rclpy (7.1.6); spin_once does.
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PpcError as exc:
        if node is None:
            rclpy.logging.get_logger(name).fatal(f"cannot start: {exc}")
            raise SystemExit(2) from None
        raise
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
