<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of the processes that ismc_run (ismc_controller.tools.launch) starts with
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (its default), unless the caller set
  FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE itself. With any other
  range the launcher gives fastdds_profiles.xml, which is this file without the participant.

  1. The participant: a UDPv4 transport that sends the first discovery announcements to 120
     participants of this host, not 32. Under LOCALHOST, rmw_fastrtps (Jazzy) replaces the
     transports with shared memory plus a UDPv4 transport whose maxInitialPeersRange is 32:
     a participant announces itself to the ports of participant IDs 0-31 only, so two
     participants whose IDs are both 32 or more never discover each other. Measured here
     (tools' probe, one process per participant): with 32 participants up, a publisher and a
     subscription started next were still unmatched after 15 s; with this profile they
     matched at once beside 60. A fleet of 16 robots is 49 participants (three node processes
     per robot, and ismc_run's monitors): some of its robots never started before this.
     rmw_fastrtps still adds its own two transports after this one (it does not look at the
     profile's in Jazzy), so a participant has two UDPv4 transports: the initial peers are
     the union of both ranges. 120 is the most one domain has room for: participant i's
     discovery port is 7410 + 250 domain + 2 i, and participant 120 would take the next
     domain's first port. Domain IDs up to 231 keep every port below 65536.

  2. Reliable writers send a heartbeat every 100 ms (default 3 s). A reader acknowledges
     samples when a heartbeat asks, so a node that waits on shutdown until its last samples
     are acknowledged (node_main.wait_for_acknowledgements: a recorder must get the plant's
     last odometry) waited 1.4-2.0 s per process with the default, measured on loopback;
     0.01 s with this period. The QoS of every topic still comes from ROS
     (RMW_FASTRTPS_USE_QOS_FROM_XML is not set).
  3. The first discovery announcements: 10, 200 ms apart (Fast DDS's default: 5, 100 ms
     apart). Measured here (a subscriber's process, then three publishers' processes started
     at once): with the default two of the three were matched only after 3.4-3.8 s, by the
     participants' periodic announcement (every 3 s); with this, all three within 0.6-0.8 s,
     in each of two runs. A run starts its processes together, so every run waited on it
     (ismc_run: 3 s from its peers' start to its monitor matching them, and again for the
     plant).
  4. The topics' data over UDPv4 on loopback (defaultUnicastLocatorList 127.0.0.1), not
     shared memory. Over shared memory a writer delivers into each reader's port in
     /dev/shm under an interprocess lock (sem.fastrtps_port<N>_mutex), and a port left
     inconsistent by a dead reader is given up after a timeout (1 s): what a SIGKILL at the
     wrong moment would do to every writer to that reader, and what was seen (not traced
     inside Fast DDS: the figures are the evidence). Measured (make kill-gaps: each of the
     controller, the reference publisher, the recorder, the Foxglove bridge and an unrelated
     subscriber SIGKILLed 20 times in a 100-Hz real-time loop): the plant's and the reference
     publisher's timers both stood still 1.00 s at one controller kill, the reference 0.33 s
     at a recorder kill, the controller 0.55 s at a subscriber kill, and a restarted
     subscriber never received again (3 of 99 kills; 2.0 s once before). With this list the
     endpoints announce UDPv4 loopback locators only, so the participant opens no
     shared-memory port for the topics (test_dds_profile): 100 kills, largest gaps 28 ms
     (plant), 33 ms (reference), 90 ms (controller, once). rmw_fastrtps (Jazzy) adds its
     shared-memory transport under LOCALHOST unconditionally, so a transport list cannot
     remove it; discovery is unchanged. Nothing leaves loopback, so the launcher gives
     this file only to processes of one host: with ROS_STATIC_PEERS (another host) it
     gives fastdds_profiles.xml.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ismc_udpv4_host</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>120</maxInitialPeersRange>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ismc_default_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ismc_udpv4_host</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <!-- The topics' data over UDPv4 on loopback, not shared memory: see 4 above. -->
      <defaultUnicastLocatorList>
        <locator>
          <udpv4>
            <address>127.0.0.1</address>
          </udpv4>
        </locator>
      </defaultUnicastLocatorList>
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
