<?xml version="1.0" encoding="UTF-8"?>
<!--
  Reliable writers that learn within 50 ms what their readers have:
  FASTRTPS_DEFAULT_PROFILES_FILE=config/dds/fast_acks.xml (furuta-ros run and its sessions set
  it when the variable is unset).

  A reader acknowledges on a writer's heartbeat, and Fast DDS's periodic heartbeat is 3 s
  (WriterTimes::heartbeat_period). A node that ends a stream waits for its readers'
  acknowledgements (runtime.wait_for_acks: the plant at the end of its run), so without this
  profile a realtime run ended 2-2.5 s after its last state; with it, 13-31 ms (3000 states
  at 1 kHz to a reader in another process, docs/benchmarks.md). A heartbeat is a few dozen
  bytes and its answer as many; at 20 Hz a writer and reader they cost nothing beside a 1 kHz
  stream.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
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
