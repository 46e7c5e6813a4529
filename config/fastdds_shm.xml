<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for cropweed_ros: a larger shared-memory segment for big camera images, and
  readers that give a sample's memory back once it is taken.

  The default SHM segment (512 KiB per participant) cannot hold one 4-channel camera frame
  (e.g. 1296 x 966 x 4 = 5 MB); writers then stall waiting for free buffers. This profile gives
  every participant a 64 MiB segment (about a dozen frames in flight) and keeps a UDPv4
  transport restricted to the loopback interface for discovery and as fall-back.

  Readers allocate each sample's payload when it arrives and free it when it is taken (DYNAMIC):
  with rmw_fastrtps's default (PREALLOCATED_WITH_REALLOC) the reader keeps its largest sample's
  buffer for good, so one oversized image (e.g. 6000 x 4000 rgba8, 96 MB, which the segmenter
  rejects) left the node about 90 MB larger. Writers keep rmw_fastrtps's own defaults
  (PREALLOCATED_WITH_REALLOC, synchronous), and both keep its data sharing off. Fast DDS
  reads these two policies from XML only with RMW_FASTRTPS_USE_QOS_FROM_XML=1, which cropweed_ros's
  processes set together with this file (cropweed_ros.ros.launcher.use_shipped_dds_profile).

  Use:  export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix cropweed_ros)/share/cropweed_ros/config/fastdds_shm.xml
  (FASTDDS_DEFAULT_PROFILES_FILE is read as well). Pair it with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST on a single machine, and export
  RMW_FASTRTPS_USE_QOS_FROM_XML=1 for the reader policy below.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemaProfiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>cropweed_shm</transport_id>
      <type>SHM</type>
      <!-- 64 MiB; must be >= maxMessageSize -->
      <segment_size>67108864</segment_size>
      <port_queue_capacity>512</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>cropweed_udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>

  <participant profile_name="cropweed_participant" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>cropweed_shm</transport_id>
        <transport_id>cropweed_udp_loopback</transport_id>
      </userTransports>
    </rtps>
  </participant>

  <data_writer profile_name="cropweed_writer" is_default_profile="true">
    <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    <qos>
      <publishMode><kind>SYNCHRONOUS</kind></publishMode>
      <data_sharing><kind>OFF</kind></data_sharing>
    </qos>
  </data_writer>

  <data_reader profile_name="cropweed_reader" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    <qos><data_sharing><kind>OFF</kind></data_sharing></qos>
  </data_reader>
</profiles>
