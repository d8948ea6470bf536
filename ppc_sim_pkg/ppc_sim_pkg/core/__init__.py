"""The pure core of the simulator: the plant integrator and the disturbance profiles (no ROS)."""
