"""The control law of the paper, eq. (8)-(14): funnel, error transformations, the law itself.

May import: ``core.errors``, ``core.clock``, ``core.schema``. Its parameter set is
``controller_config`` (the paper's rules between the gains are checked there, so every
runner shares them); a sample's answer is ``law_output``.
"""
