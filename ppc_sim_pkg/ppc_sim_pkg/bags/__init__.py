"""Everything about bags, each fact in one module.

=======================  =====================================================================
module                   what
=======================  =====================================================================
``topics``               the topics of a run as a bag holds them (from the interface module,
                         ``ppc_controller_pkg.core.wire.interface``): names, types, which come
                         once per state, which carry the state's stamp
``typestore``            the Jazzy message definitions (built once per process)
``qos``                  the offered QoS profiles written into a bag (the interface's for the
                         nodes' publishers) and the recorder's adapted subscription
``output``               where a bag may be created: the overwrite policy
``writer``               :class:`BagWriter` (rosbag2 v9, MCAP) and message builders
``cdr``                  direct CDR encoders of the run's messages (the offline hot path)
``republication``        republished states (same stamp) are written once, and counted
``reader``               raw messages of a closed bag, or of one its recorder left open
``errors``               :class:`BagError` and its write/read kinds
=======================  =====================================================================

Nothing here imports rclpy: the recorder node (:mod:`ppc_sim_pkg.recorder`) and the offline
runner (:mod:`ppc_sim_pkg.simulate`) write through it, the analysis
(:mod:`ppc_sim_pkg.analysis`) reads through it.
"""

from .errors import BagError, BagReadError, BagWriteError
from .reader import BagContents, RawMessage, read_bag
from .topics import PPC_TOPICS, RUN_TOPICS
from .typestore import jazzy_typestore
from .writer import BagWriter

__all__ = [
    "PPC_TOPICS", "RUN_TOPICS", "BagContents", "BagError", "BagReadError", "BagWriteError",
    "BagWriter", "RawMessage", "jazzy_typestore", "read_bag",
]
