<?xml version="1.0" encoding="UTF-8" ?>
<!-- The exo stack's Fast DDS profile (exo_ros_common.node_main sets FASTRTPS_DEFAULT_PROFILES_FILE
     to this file unless the environment names a profile already).

     Reliable writers announce what they have (heartbeat) every 50 ms instead of Fast DDS's 3 s:
     readers then acknowledge within tens of milliseconds, so a node that stops can wait until
     every reliable subscriber has what it published (Publisher.wait_for_all_acked) without
     waiting seconds, and a lost sample is repaired as quickly. Measured here: a stopping
     publisher's wait for the recorder's acknowledgement went from the full 1 s timeout (3 s
     heartbeat) to about 25 ms. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="exo_stack_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
