<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of a flexjoint graph run (flexjoint_ros/ros/transport.py sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file and ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET).
  One UDPv4 transport bound to 127.0.0.1 and unicast discovery to the local
  participant ports: every packet stays on this machine, and no shared memory,
  which stalled loaded runs (docs/decisions.md). maxInitialPeersRange 32: up to
  32 ROS processes of one domain find each other.
  An external cell controller needs nothing of this: it discovers the graph
  through the graph's announcements to 127.0.0.1.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>flexjoint_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
      <maxInitialPeersRange>32</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="flexjoint_loopback" is_default_profile="true">
    <rtps>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
      <userTransports>
        <transport_id>flexjoint_loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
