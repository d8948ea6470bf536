"""A node's log for a 1 kHz loop: rclpy's output, without rclpy's per-call source lookup.

``node.get_logger().info(...)`` finds its caller with ``inspect.getframeinfo``, which reads
and stats the caller's source file on every call, throttled or not: 0.4 ms on a quiet
machine, 3-5 ms under load (measured here), spent in the thread that answers the joint
states. A parameter change that logged one line held a control period that long; a funnel
violation logged (throttled) at every clamped sample made the controller fall behind the
states. :class:`NodeLog` writes the same record through the same rcutils call that rclpy
ends in (``rclpy_logging_rcutils_log``: the node's logger name, the severity, the caller's
function, file and line), so the console format, ``--log-level`` and the log files are
unchanged, for about 10 us.

Repeated events are not throttled here: summarise them with
:class:`~ppc_controller_pkg.core.supervision.event_summary.EventSummary` and log the summary line.
"""

from __future__ import annotations

import sys

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.impl.logging_severity import LoggingSeverity
from rclpy.node import Node


class NodeLog:
    """The log of one node (its logger name and level), cheap enough for the control path."""

    def __init__(self, node: Node):
        """Log under ``node``'s logger name, at the level rcutils holds for it."""
        self.name = node.get_logger().name

    def _log(self, severity: LoggingSeverity, message: str) -> None:
        if not _rclpy.rclpy_logging_logger_is_enabled_for(self.name, severity):
            return
        caller = sys._getframe(2)
        _rclpy.rclpy_logging_rcutils_log(severity, self.name, message, caller.f_code.co_name,
                                         caller.f_code.co_filename, caller.f_lineno)

    def debug(self, message: str) -> None:
        """Log ``message`` at DEBUG severity (as ``get_logger().debug()``)."""
        self._log(LoggingSeverity.DEBUG, message)

    def info(self, message: str) -> None:
        """Log ``message`` at INFO severity (as ``get_logger().info()``)."""
        self._log(LoggingSeverity.INFO, message)

    def warning(self, message: str) -> None:
        """Log ``message`` at WARN severity (as ``get_logger().warning()``)."""
        self._log(LoggingSeverity.WARN, message)

    def error(self, message: str) -> None:
        """Log ``message`` at ERROR severity (as ``get_logger().error()``)."""
        self._log(LoggingSeverity.ERROR, message)

    def fatal(self, message: str) -> None:
        """Log ``message`` at FATAL severity (as ``get_logger().fatal()``)."""
        self._log(LoggingSeverity.FATAL, message)
