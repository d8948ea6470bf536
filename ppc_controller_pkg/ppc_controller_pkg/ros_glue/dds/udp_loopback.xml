<?xml version="1.0" encoding="UTF-8" ?>
<!-- The nodes' DDS participant on this host only, over UDPv4 loopback, without the
     shared-memory transport (ppc_controller_pkg.ros_glue.dds_transport selects it for
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, under which rmw_fastrtps would add SHM itself).
     Why: opening a joining process's shared-memory port runs Fast DDS's port health check,
     which can sleep 333 ms while holding the participant's send path: the loop froze for
     a third of a second whenever a `ros2` command started or ended. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>ppc_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <!-- No receiveBufferSize: the socket keeps the OS default (net.core.rmem_default,
             208 KiB on Linux). Measured with 8 MB joint states from another process, the
             loop's readers best effort: at the default the kernel drops most of such a
             burst's 123 datagrams (states among them), the sample never completes: the
             longest run of missed periods went from 3-8 to 5-15; with 8 MiB asked for it
             arrives whole, and its reassembly and copies cost any reader 15-26 ms (15-21
             missed periods). ppc_msgs_notes/install.md, section 4. -->
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ppc_udp_loopback" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>ppc_udp_loopback</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
    <!-- Every writer of the process (rmw_fastrtps takes the default profile): a reliable
         writer restarts its NACK-suppression timer for each reader at each sample; at the
         default duration (0) the timer has always expired, so every sample woke Fast DDS's
         event thread once per reader (a futex wake and a context switch at 1 kHz per
         reader). At 10 ms the timer is still running for the next samples and the thread
         wakes at most every 10 ms: measured 6-8 points less CPU in the sim. The cost: a NACK
         that asks again for a sample sent less than 10 ms ago is ignored (the reader asks
         again after the next heartbeat, as it does for any lost sample), so a repair may
         come one heartbeat later; nothing else changes. -->
    <data_writer profile_name="ppc_writer" is_default_profile="true">
      <times>
        <nackSupressionDuration><sec>0</sec><nanosec>10000000</nanosec></nackSupressionDuration>
      </times>
    </data_writer>
  </profiles>
</dds>
