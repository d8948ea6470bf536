<?xml version="1.0" encoding="UTF-8" ?>
<!-- The nodes' DDS participant on this host only, over UDPv4 loopback, without the
     shared-memory transport (ppc_controller_pkg.dds_transport selects it for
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
  </profiles>
</dds>
