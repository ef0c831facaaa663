<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of a graph run reachable from other hosts (`flexjoint run
  --discovery subnet`; flexjoint_ros/ros/transport.py sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file and ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET).
  One UDPv4 transport on every interface of the host, discovery by the default
  multicast announcements plus the static peers of ROS_STATIC_PEERS (`--peer`),
  which rmw_fastrtps adds as initial peers. No shared memory: it stalled loaded
  runs (docs/decisions.md). A cell PC with a ROS install's defaults discovers
  the graph on the same ROS_DOMAIN_ID.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>flexjoint_subnet_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="flexjoint_subnet" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>flexjoint_subnet_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
