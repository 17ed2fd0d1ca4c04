<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS 2.9 QoS profiles of vorloop (docs/transport.md explains every choice).

  Participant profiles, selected by name (TransportConfig::participant_profile):
    shm           processes on one host: user data over shared memory, discovery over UDPv4 on
                  127.0.0.1 (initial peers: participant ids 0..31 of this host). Discovery over
                  shared memory wedged new participants' listeners in Fast DDS 2.9.1 when
                  another participant of the domain exited meanwhile (docs/faults.md).
    udp_loopback  UDPv4 on 127.0.0.1 only: interface white list, unicast discovery through initial
                  peers (participant ids 0..7 of this host), no multicast anywhere.
  Neither uses the builtin transports (they would multicast on every NIC; traffic off loopback is
  forbidden on the development machines). Runs across hosts use a copy of udp_loopback with the
  hosts' addresses (docs/transport.md, "Across hosts").

  Endpoint profiles (every one with data sharing OFF: Fast DDS's default, AUTO, would put plain
  types such as ctl::RunHeld or rt/clock's Clock into fast_datasharing_* segments in /dev/shm,
  which a killed process leaves behind and which the shared-memory transport does not need):
    vl_reliable   the step topics (vl/<server>/input, output) and vl/shutdown: reliable,
                  keep-last 16, heartbeat 10 ms (a lost sample is repaired only after the writer's
                  next heartbeat, and Fast DDS's default period is 3 s), liveliness lease 1 s so
                  that a killed peer is noticed. Keep-last because only the run's participants
                  may hold back the barrier: a keep-last write replaces the oldest sample instead
                  of waiting for readers that have not acknowledged it, so a reliable tool in the
                  run's partition that stops acknowledging never blocks a write. Participants
                  lose nothing: the barrier's lockstep leaves at most one sample per topic that a
                  participant has not yet received. Writers transient-local, participant readers
                  volatile (they never get old samples); a tool that asks for transient-local
                  gets the last 100 samples on matching.
    vl_step.shm   the participants' own readers of the step topics (a server's input reader, the
                  orchestrator's result readers) when the participant profile is `shm`
                  (TransportConfig::step_reader_profile, dds.h: "vl_step.P" for participant
                  profile P if this file defines it, else vl_reliable): best effort. The writers stay
                  vl_reliable, so reliable tools still get every window. A best-effort reader
                  sends no acknowledgements and its writer expects none: fewer messages and
                  thread wake-ups per window, and the barrier's median on 2 cores fell from
                  203-211 to 122 us (docs/transport.md, "best-effort step readers"). On one host over shared memory a sample is lost
                  only if a queue overflows, which the lockstep (one sample per topic in
                  flight) does not allow; should one be lost anyway, the barrier re-sends the
                  step after a delay and the server answers a repeated window with the same
                  result (barrier.h, "Re-sends").
    vl_latched    ServerHello: transient-local keep-last, so that a reader created after the
                  server announced itself still gets the announcement.
    vl_state      vl/<server>/state_request and state_reply (saved state, MBs in chunks of
                  <= 256 KiB): reliable keep-all, volatile, with room for 64 chunks (16 MiB) in
                  flight and history memory allocated per sample and reused (DYNAMIC_REUSABLE),
                  so that the chunk buffers are not preallocated for every endpoint. Keep-all
                  because a state is written as a burst of up to 4096 chunks with no
                  acknowledgement between them: the full history (the writer waits up to
                  max_blocking_time, 1 s, for room) is the only flow control, and keep-last would
                  make a participant lose chunks. Hence a reliable tool on these topics that
                  stops acknowledging can make a checkpoint fail (docs/interop.md): tools read
                  them best effort.
    vl_observer   topics for outside tools (rt/icub/joints, rt/clock, default partition): reliable
                  keep-last 100 (1 s of windows), transient-local, so that a reliable ROS 2 or
                  Cyclone reader that keeps up gets every window (a transient-local one also those
                  written before it matched), while a reader that stops acknowledging only loses
                  the oldest samples: a keep-last write replaces the oldest sample instead of
                  waiting, so it never blocks the loop (docs/interop.md).
    vl_control    vl/control/* (run announcements, control requests and replies, docs/control.md):
                  best effort, volatile, keep-last: a writer never waits for any reader, so no
                  observer (a stuck `orchestrator ps`) can slow a running loop. Requesters repeat
                  a request until its reply arrives.
  The lockstep topics (vl/...) are in the run's partition "vorloop.run.<run_id>" (set in code,
  dds.h RunPartition): a reader outside the run never matches them, so it can neither receive
  their samples nor hold back the keep-all state writers, and runs on one domain ignore each
  other.
  Keep-all histories need max_samples >= max_samples_per_instance * max_instances and
  allocated_samples <= max_samples, or create_datawriter/create_datareader returns null.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>vl_shm</transport_id>
        <type>SHM</type>
        <segment_size>4194304</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>vl_udp_loopback</transport_id>
        <type>UDPv4</type>
        <!-- 4 MiB socket buffers: the kernel's default (~200 KiB) drops the datagrams of bursts
             of large samples (state chunks), which then wait for a repair. The kernel caps them
             at net.core.rmem_max/wmem_max (4 MiB on the development machines). -->
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
        <!-- an initial peer without a port is tried on the ports of participant ids
             0..maxInitialPeersRange-1 (default 4): with several servers, a test runner and
             tools on one host, more than 4 participants share a domain -->
        <maxInitialPeersRange>8</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <!-- discovery of the shm profile: SPDP/SEDP only (the shared-memory transport, first in
           the profile's list, carries the user data to participants on this host) -->
      <transport_descriptor>
        <transport_id>vl_udp_discovery</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="shm">
      <rtps>
        <builtin>
          <discovery_config>
            <!-- a participant that stops announcing itself is dropped after 3 s -->
            <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
            <!-- 100 ms: a tool that joins late is answered within 100 ms (docs/interop.md) -->
            <leaseAnnouncement><sec>0</sec><nanosec>100000000</nanosec></leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>vl_shm</transport_id>
          <transport_id>vl_udp_discovery</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <participant profile_name="udp_loopback">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
            <!-- 100 ms: a tool that joins late is answered within 100 ms (docs/interop.md) -->
            <leaseAnnouncement><sec>0</sec><nanosec>100000000</nanosec></leaseAnnouncement>
          </discovery_config>
          <!-- own unicast metatraffic locator on loopback: no multicast locator is created -->
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <defaultUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </defaultUnicastLocatorList>
        <userTransports>
          <transport_id>vl_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <!-- Discovery Server instead of initial peers (docs/transport.md, "Discovery Server"): a
         CLIENT sends its discovery data only to the server, which tells it of the other
         clients; user data then flows directly between the participants. The server is Fast
         DDS's own tool (Debian fastdds-tools), started before the run, e.g.
           fastdds discovery -i 0 -l 127.0.0.1 -p 11811
         The tool's server N has the GUID prefix 44.53.NN.5f.45.50.52.4f.53.49.4d.41 ("DS", the
         id as one byte, "_EPROSIMA"): id 0 is the one below.
         UDPv4 on 127.0.0.1 only, no multicast, no shared memory. For hosts on a network copy
         it and put the server host's address into the RemoteServer locator and each host's
         own address into the white list and the unicast locators. -->
    <participant profile_name="udp_discovery_client">
      <rtps>
        <builtin>
          <discovery_config>
            <discoveryProtocol>CLIENT</discoveryProtocol>
            <discoveryServersList>
              <RemoteServer prefix="44.53.00.5f.45.50.52.4f.53.49.4d.41">
                <metatrafficUnicastLocatorList>
                  <locator><udpv4><address>127.0.0.1</address><port>11811</port></udpv4></locator>
                </metatrafficUnicastLocatorList>
              </RemoteServer>
            </discoveryServersList>
            <!-- how often a client that has not reached its server yet pings it (default
                 450 ms): a run starts sooner when the server comes up after the client -->
            <clientAnnouncementPeriod><sec>0</sec><nanosec>100000000</nanosec></clientAnnouncementPeriod>
            <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>100000000</nanosec></leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </metatrafficUnicastLocatorList>
        </builtin>
        <defaultUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </defaultUnicastLocatorList>
        <userTransports>
          <transport_id>vl_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>

    <data_writer profile_name="vl_reliable">
      <topic>
        <!-- keep-last, not keep-all: a reliable reader that joins the run's partition but is no
             participant (a tool, possibly frozen) must never make a write wait. The barrier
             writes sample k+1 of a step topic only after every participant has received
             sample k (step k+1 follows result k, result k+1 follows step k+1), so at most one
             sample per topic is ever unreceived by a participant, and the oldest sample that a
             write replaces has long been received by every participant. The depth is for tools:
             100 windows (1 s) are what a transient-local tool gets when it matches late (with 16,
             a Cyclone observer whose discovery of the body took ~180 ms on a loaded machine
             missed windows 0-2). -->
        <historyQos><kind>KEEP_LAST</kind><depth>100</depth></historyQos>
        <resourceLimitsQos>
          <max_samples>100</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>100</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time><sec>1</sec><nanosec>0</nanosec></max_blocking_time>
        </reliability>
        <!-- transient-local writer, volatile participant readers (below): a participant never
             gets an old sample (a volatile reader is sent none), while a tool that asks for
             transient-local gets the last 100 samples when it matches, i.e. also the first
             windows if its discovery completed late -->
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period>
        </liveliness>
      </qos>
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>10000000</nanosec></heartbeatPeriod>
      </times>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="vl_reliable">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
          <allocated_samples>16</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
        </liveliness>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <!-- vl_reliable's reader, best effort (see the header): the step topics' own readers with
         the shm participant profile -->
    <data_reader profile_name="vl_step.shm">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
          <allocated_samples>16</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
        </liveliness>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="vl_observer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>100</depth></historyQos>
        <resourceLimitsQos>
          <max_samples>100</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>100</max_samples_per_instance>
          <allocated_samples>100</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability>
          <kind>RELIABLE</kind>
          <!-- keep-last never waits for room; this only bounds a wait Fast DDS might add -->
          <max_blocking_time><sec>0</sec><nanosec>1000000</nanosec></max_blocking_time>
        </reliability>
        <!-- transient-local: a reader that asks for it gets the last 100 samples when it
             matches, so a tool whose discovery completes after the first windows still gets
             them; volatile readers (ROS 2's default) match as well and get only new samples -->
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      </times>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>

    <!-- what a tool of ours uses to watch those topics (liveliness left at DDS's default, as
         ROS 2 does: a reader that asked for a 1 s lease would not match these writers) -->
    <data_reader profile_name="vl_observer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>100</depth></historyQos>
        <resourceLimitsQos>
          <max_samples>100</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>100</max_samples_per_instance>
          <allocated_samples>16</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_reader>

    <data_writer profile_name="vl_state">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos>
          <max_samples>64</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>64</max_samples_per_instance>
          <allocated_samples>4</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time><sec>1</sec><nanosec>0</nanosec></max_blocking_time>
        </reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period>
        </liveliness>
      </qos>
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>10000000</nanosec></heartbeatPeriod>
      </times>
      <historyMemoryPolicy>DYNAMIC_REUSABLE</historyMemoryPolicy>
    </data_writer>

    <data_reader profile_name="vl_state">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos>
          <max_samples>64</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>64</max_samples_per_instance>
          <allocated_samples>4</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
        </liveliness>
      </qos>
      <historyMemoryPolicy>DYNAMIC_REUSABLE</historyMemoryPolicy>
    </data_reader>

    <data_writer profile_name="vl_latched">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos>
        <resourceLimitsQos>
          <max_samples>4</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>4</max_samples_per_instance>
          <allocated_samples>4</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time><sec>1</sec><nanosec>0</nanosec></max_blocking_time>
        </reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
          <announcement_period><sec>0</sec><nanosec>250000000</nanosec></announcement_period>
        </liveliness>
      </qos>
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>10000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>

    <data_reader profile_name="vl_latched">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>4</depth></historyQos>
        <resourceLimitsQos>
          <max_samples>4</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>4</max_samples_per_instance>
          <allocated_samples>4</allocated_samples>
        </resourceLimitsQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
        <liveliness>
          <kind>AUTOMATIC</kind>
          <lease_duration><sec>1</sec><nanosec>0</nanosec></lease_duration>
        </liveliness>
      </qos>
    </data_reader>

    <data_writer profile_name="vl_control">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>16</depth></historyQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_writer>

    <data_reader profile_name="vl_control">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos>
      </topic>
      <qos>
        <data_sharing><kind>OFF</kind></data_sharing>
        <reliability><kind>BEST_EFFORT</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
    </data_reader>
  </profiles>
</dds>
