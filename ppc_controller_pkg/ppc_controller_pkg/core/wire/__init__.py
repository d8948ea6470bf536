"""The interface as data: the layouts of the arrays on the wire and the CDR bytes of messages.

May import: ``core.errors``, ``core.clock``, ``core.law`` (a diagnostics row encodes a law
sample). No ROS: the bytes are written and read with numpy and struct.
"""
