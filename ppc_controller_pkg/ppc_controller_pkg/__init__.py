"""Task-space PID regulation with prescribed performance (the controller package).

The pure core lives in :mod:`ppc_controller_pkg.core` and imports no ROS; the node in
:mod:`ppc_controller_pkg.controller_node` is a thin adapter around it.
"""
