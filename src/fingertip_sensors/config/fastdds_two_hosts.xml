<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for running the suite across machines (README, "Two machines").
  Load it in every process of the rig:
    export FASTDDS_DEFAULT_PROFILES_FILE=<install>/share/fingertip_sensors/config/fastdds_two_hosts.xml
  ROS QoS (reliability, history, depth, durability) still comes from the nodes; this file sets
  only what ROS QoS cannot.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <!-- UDP only. Fast DDS may otherwise use shared memory between processes that share
           /dev/shm, bypassing the network: containers or network namespaces on one machine
           that stand for separate hosts could then not be cut apart. Between real machines it
           costs nothing; on one machine it costs the shared-memory speed-up.
           Non-blocking send: without it a publish to a host that has become unreachable blocked
           the publishing thread for seconds (the drivers publish from the thread that reads the
           serial port, which then lost device frames); with it such datagrams are dropped and
           the reliable protocol resends them. -->
      <transport_descriptor>
        <transport_id>fingertip_udp4</transport_id>
        <type>UDPv4</type>
        <non_blocking_send>true</non_blocking_send>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="fingertip_two_hosts_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>fingertip_udp4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <discovery_config>
            <!-- A peer silent this long is removed from the graph, and with it every match:
                 a reliable writer then forgets what its readers there have not acknowledged.
                 20 s (the Fast DDS default, written out because the history depths rely on it):
                 an outage shorter than this breaks nothing, the writers' histories carry it. -->
            <leaseDuration>
              <sec>20</sec>
              <nanosec>0</nanosec>
            </leaseDuration>
            <!-- Announce every 0.5 s (Fast DDS: 3 s): after an outage longer than the lease the
                 peers find each other again within this period of the link's return. -->
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <data_writer profile_name="fingertip_two_hosts_writer" is_default_profile="true">
      <qos>
        <!-- Data sharing also goes through /dev/shm; see the transport above. -->
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
      <times>
        <!-- A reliable writer asks its readers what they miss this often (Fast DDS: 3 s). After
             an outage the repair starts within 0.1 s of the link's return, so the history a
             writer needs is the outage + 0.1 s, not + 3 s, and a lost warning or event is
             resent within 0.1 s + the round trip. -->
        <heartbeat_period>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeat_period>
      </times>
    </data_writer>

    <data_reader profile_name="fingertip_two_hosts_reader" is_default_profile="true">
      <topic>
        <!-- How many received samples a keep-all reader (bag_record) holds before the
             application takes them (Fast DDS: 5000). A full reader stops acknowledging, and its
             writer, keep-last, then drops the oldest: a recorder that falls behind after an
             outage, or on a loaded machine, would lose samples that had crossed the link. Memory
             is taken only while a reader lags (a driver's history holds about 0.7 KB per
             WrenchStamped; a reader's queue was not measured). -->
        <resourceLimitsQos>
          <max_samples>100000</max_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing>
          <kind>OFF</kind>
        </data_sharing>
      </qos>
    </data_reader>
  </profiles>
</dds>
