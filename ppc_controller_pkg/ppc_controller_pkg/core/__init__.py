"""The pure core: funnel, error transformations, control law, robot model, parameters.

Nothing below this package imports ``rclpy`` or ROS message types, so every computation a
node performs can be run, and tested, without DDS.
"""
