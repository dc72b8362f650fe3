<?xml version="1.0" encoding="UTF-8"?>
<!-- The suite's DDS participants (gaze_msgs_py.discovery): a participant that stops announcing
     itself (a SIGKILLed node) leaves the graph after leaseDuration, not Fast DDS's 20 s. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="gaze_suite" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>3</sec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
