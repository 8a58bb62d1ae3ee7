<?xml version="1.0" encoding="UTF-8" ?>
<!-- labtwin: Fast DDS transports for the node graph. The default shared-memory port queue
     overflows under the twin's bursts of per-sample messages (each overflow costs a NACK
     repair), so the queue and the segment are made larger; UDPv4 stays for discovery,
     on the loopback interface only (the graph never talks beyond the machine, whatever
     ROS_AUTOMATIC_DISCOVERY_RANGE makes of a user-transport profile). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>labtwin_shm</transport_id>
      <type>SHM</type>
      <segment_size>8388608</segment_size>
      <port_queue_capacity>8192</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>labtwin_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="labtwin_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>labtwin_shm</transport_id>
        <transport_id>labtwin_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
