<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile of the aphi graph (docs/GRAPH_COST.md, "Fast DDS").  The launcher hands it
  to every process it starts (FASTRTPS_DEFAULT_PROFILES_FILE, aphi/tools/ros_env.py) unless the
  user gives a profile of their own.  It sets no QoS policy: rmw_fastrtps overrides history,
  depth, reliability and durability with each endpoint's ROS QoS (aphi_msgs_doc/topics.yaml), and
  only the reliable protocol's timing below is taken from here.

  nackSupressionDuration: after sending a sample to a reliable reader, the writer ignores that
  reader's NACKs of it for this long.  Fast DDS's default (0 s) arms a timer on the writer's
  event thread with every sample sent to every reliable reader (ReaderProxy::from_unsent_to_status),
  so that thread wakes, takes the writer's mutex and fires once per sample and reader: some
  3,900 wake-ups per second in the simulator at 1x.  With 20 ms the armed timer absorbs the
  samples sent meanwhile (a restart of an armed timer is a no-op) and fires once per 20 ms per
  reader.  Nothing is delivered differently: a sample a reader misses (a full shared-memory port)
  is still repaired, at most 20 ms later.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="aphi_default_writer" is_default_profile="true">
    <times>
      <nackSupressionDuration>
        <sec>0</sec>
        <nanosec>20000000</nanosec>
      </nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
