"""What a parameter set can hold: the paper's gain conditions and the sampled-data check.

May import: ``core.errors``, ``core.schema``, ``core.law``, ``core.model``. The gain
conditions are continuous-time and sufficient; the sampled-data verdict is a local
stability test of the loop linearised at frozen rho (``sampled_feasibility``).
"""
