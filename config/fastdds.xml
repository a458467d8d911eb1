<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults for every visforce process (scripts/env.sh sets
  FASTRTPS_DEFAULT_PROFILES_FILE to this file unless it is already set). ROS QoS (history,
  depth, reliability, durability) still come from each node; this only shortens the reliable
  writers' heartbeat period from Fast DDS's 3 s to 50 ms. A 1 kHz sample that a starved
  subscriber missed (its shared-memory queue full) is repaired after the next heartbeat: with
  3 s, a run's last samples were not repaired before the recorder stopped, and a node's exit
  flush (wait_for_all_acked) waited out its 1.5 s.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="visforce_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
