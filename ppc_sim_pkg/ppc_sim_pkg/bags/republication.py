"""Republished states: the same stamp again on a stamped topic, written to a bag once.

The sim republishes a state it waits on with the stamp it had (lockstep: every 100 ms of wall
time while the answer is late; realtime: until the first command), so that a late joiner or
a restarted controller gets it; its ``/clock`` follows. On the wire that is one sample sent
twice. A bag holds each sample once: for the stamped topics of
:data:`~ppc_sim_pkg.bags.topics.STAMPED_TOPICS` a message whose stamp equals the stamp of the
previous message of its topic is not written, and counted, so that the bag says how many it
left out (``custom_data`` of ``metadata.yaml``: :data:`CUSTOM_DATA_KEY`). A stamp that goes
back (a reset sim) is a new sample.
"""

from __future__ import annotations

from collections.abc import Iterable

from .cdr import stamp_of

#: The ``custom_data`` key of ``metadata.yaml`` that lists the republications left out.
CUSTOM_DATA_KEY = "ppc.republications_not_written"


class RepublicationFilter:
    """Tells a republication from a new sample on the stamped topics it was given.

    Args:
        stamped_topics: the topics whose messages start with the stamp of their sample.
    """

    def __init__(self, stamped_topics: Iterable[str]) -> None:
        """No stamp seen yet on any of the topics."""
        self._last: dict[str, bytes | None] = {topic: None for topic in stamped_topics}
        self.dropped: dict[str, int] = {topic: 0 for topic in self._last}

    def is_republication(self, topic: str, data: bytes | memoryview) -> bool:
        """True (and counted) when ``data`` has the stamp of the previous message of ``topic``.

        Always False for a topic that is not stamped.
        """
        if topic not in self._last:
            return False
        stamp = stamp_of(data)
        if stamp == self._last[topic]:
            self.dropped[topic] += 1
            return True
        self._last[topic] = stamp
        return False

    def summary(self) -> str:
        """``topic=count`` of every topic with republications left out, or ``none``."""
        items = [f"{t}={n}" for t, n in sorted(self.dropped.items()) if n]
        return ", ".join(items) if items else "none"
