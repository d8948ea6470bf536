"""The parameter schema: one spec type, one value check, one parser per params-file section.

May import: ``core.errors``. Every parameter set of the product (the law's, the controller
node's, the sim's, the scenario's) is a :class:`~.parameter_spec.ParameterSet` declared
with these specs; ``params_file`` reads a ROS 2 params file without ROS.
"""
