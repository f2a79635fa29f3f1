<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS over UDPv4 alone: FASTRTPS_DEFAULT_PROFILES_FILE=config/dds/udp_only.xml.
  Fast DDS's default transports are shared memory and UDPv4, and it takes shared memory only
  between participants on one computer, so two computers need nothing. This profile is for
  one computer whose processes must not share memory (containers with separate /dev/shm),
  and for measuring the UDP path on one host (docs/ros2.md, "Two computers"). Its writers
  send heartbeats every 50 ms, as fast_acks.xml's do (one profiles file is read).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="furuta_udp_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <data_writer profile_name="furuta_fast_acks" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
