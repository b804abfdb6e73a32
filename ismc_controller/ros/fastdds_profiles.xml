<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the processes that ismc_run (ismc_controller.tools.launch) starts, unless
  the caller set FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE itself.

  Two changes from Fast DDS's defaults. 1. Reliable writers send a heartbeat every 100 ms
  (default 3 s). A reader acknowledges samples when a heartbeat asks, so a node that waits on shutdown
  until its last samples are acknowledged (node_main.wait_for_acknowledgements: a recorder
  must get the plant's last odometry) waited 1.4-2.0 s per process with the default, measured
  on loopback; 0.01 s with this period. The QoS of every topic still comes from ROS
  (RMW_FASTRTPS_USE_QOS_FROM_XML is not set). 2. The first discovery announcements: 10,
  200 ms apart (default 5, 100 ms apart), as in fastdds_localhost.xml, which says why.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ismc_default_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <!-- 10 first announcements 200 ms apart (default: 5, 100 ms apart): see above. -->
          <initialAnnouncements>
            <count>10</count>
            <period><sec>0</sec><nanosec>200000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="ismc_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
