"""The ROS 2 glue every process of the product shares: the only code here that imports rclpy.

=========================  ==================================================================
module                     what
=========================  ==================================================================
``node_runner``            the Jazzy main loop: transport, init, spin, clean shutdown
``ros_parameters``         parameters declared from the core's specs, one set per request
``qos``                    the QoS profile of every topic
``realtime_scheduling``    SCHED_FIFO for a loop thread, timer slack, CPU latency, sleep_until
``dds_transport``          the Fast DDS profile (UDP, no shared memory; ``dds/``)
``node_log``               logging through rcutils without rclpy's per-call inspection
=========================  ==================================================================

The controller node, the sim node and the recorder use it; the core (``core/``) never does.
"""
