<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profiles of the m4m node processes (m4m_ros/dds_profiles.py points
  FASTRTPS_DEFAULT_PROFILES_FILE here unless the user has set it).

  "service" is the profile rmw_fastrtps gives every service's (and action's) response writer.
  Before it sends a response, the server waits up to the writer's reliability max_blocking_time
  for the client's response reader to be matched; Fast DDS's default is 100 ms, after which
  the response is dropped ("failed to send response (timeout): client will not receive
  response"). Right after a client appears on a loaded machine, matching can take longer, so
  the wait here is 5 s. The writer's other QoS stay Fast DDS's defaults, and rmw applies the
  ROS QoS (reliability kind, history, depth, durability) on top.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="service">
      <qos>
        <reliability>
          <max_blocking_time>
            <sec>5</sec>
            <nanosec>0</nanosec>
          </max_blocking_time>
        </reliability>
      </qos>
    </data_writer>
  </profiles>
</dds>
