<?xml version="1.0" encoding="UTF-8" ?>
<!-- The nodes' DDS participant over UDPv4 on every interface (the usual discovery), without
     the shared-memory transport (ppc_controller_pkg.dds_transport selects it unless
     ROS_AUTOMATIC_DISCOVERY_RANGE is LOCALHOST). Why: opening a joining process's
     shared-memory port runs Fast DDS's port health check, which can sleep 333 ms while
     holding the participant's send path: the loop froze for a third of a second whenever a
     `ros2` command started or ended. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>ppc_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ppc_udp" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>ppc_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
