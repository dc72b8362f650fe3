<?xml version="1.0" encoding="UTF-8"?>
<!-- The suite's DDS participants (gaze_msgs_py.discovery): a participant that stops announcing
     itself (a SIGKILLed node) leaves the graph after leaseDuration, not Fast DDS's 20 s.
     Its writers: a sample sent to a reader in another process restarts the writer's NACK
     suppression timer, which at Fast DDS's 0 s expires at once, so every such sample woke the
     process's event thread (dds.ev), and the woken thread preempted the loop's: 6 wake-ups a
     tick in the composed layout's loop process. Held 10 ms, a timer still pending is not
     restarted: one wake-up per writer and 10 ms (measured: 25-33 k wake-ups in 4 s -> 5 k, and
     10 % less CPU per lockstep tick in the composed and isolated layouts). What it delays: a
     NACK within 10 ms of the sample is ignored and answered at the next heartbeat (each sample
     carries one). No QoS that matching compares: every stock tool matches as before. -->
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
    <data_writer profile_name="gaze_writer" is_default_profile="true">
      <times>
        <nackSupressionDuration><sec>0</sec><nanosec>10000000</nanosec></nackSupressionDuration>
      </times>
    </data_writer>
  </profiles>
</dds>
