"""The robot and its task spaces: the Pinocchio model, the position and pose tasks, the null space.

May import: ``core.errors``, ``core.schema``, ``core.law`` (the null-space term reads the
law's gains). Every rigid-body quantity comes from Pinocchio (``robot_model``).
"""
