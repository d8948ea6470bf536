"""The ROS 2 Jazzy message definitions every bag of the product is written and read with.

rosbags' ``Stores.LATEST`` is a newer distribution; a Jazzy bag needs Jazzy's definitions and
RIHS01 type hashes. Building the typestore parses every definition (tens of milliseconds), so
it is built once per process.
"""

from __future__ import annotations

from functools import cache

from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.store import Typestore


@cache
def jazzy_typestore() -> Typestore:
    """The ROS 2 Jazzy typestore, built at the first call."""
    return get_typestore(Stores.ROS2_JAZZY)
