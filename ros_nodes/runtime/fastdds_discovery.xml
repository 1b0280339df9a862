<?xml version="1.0" encoding="UTF-8" ?>
<!-- Faster participant announcements (ros_nodes/runtime/domains.py: DISCOVERY_PROFILE). With
     Fast DDS's defaults a participant sometimes matched a later one only at the next periodic
     announcement, ~3 s on: 2 of 8 runs of a subscriber started before its publisher here, and
     short lockstep runs ended before an early viewer or a split graph's other launcher saw
     them. Announcing every 0.5 s (and 20 times at 0.1 s at start) matched 8 of 8 at once. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="skillgraph_fast_discovery" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>20</count>
              <period><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
