"""The pure core of the controller: no ``rclpy``, no message types, every time an argument.

Rooms, each a sub-package that may import only the rooms above it in this table (and
numpy, scipy, pinocchio); ``tests/test_core_purity.py`` keeps the arrows pointing one way:

===============  ==========================================================================
room             what it holds
===============  ==========================================================================
(this package)   ``errors`` (the error hierarchy) and ``clock`` (integer-ns time): any room
``schema``       the parameter schema: specs, sections, reading ROS 2 params files
``law``          the law of eq. (8)-(14): funnel, transformations, its parameter set, goal,
                 per-sample terms, torque limits, answers
``model``        the robot (Pinocchio) and the task spaces: position, pose, null space
``check``        what a parameter set can hold: the paper's gain conditions, the sampled
                 loop linearised and discretised, one check request
``wire``         the interface as data: topics, layouts, CDR bytes of the messages
``supervision``  what the controller does with each event: the state machine, goals,
                 faults, the safe hold, the check's bookkeeping, the node's own parameters
===============  ==========================================================================

Nothing here imports ``rclpy`` or ROS message types, so every computation a node performs
can be run, and tested, without DDS.
"""
