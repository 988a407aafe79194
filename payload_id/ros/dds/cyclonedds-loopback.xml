<?xml version="1.0" encoding="UTF-8"?>
<!--
  CycloneDDS configuration that keeps all DDS traffic on the loopback interface of this machine.

  - one network interface, the loopback (127.0.0.1), with multicast disabled on it;
  - AllowMulticast=false: no multicast for discovery (SPDP) nor data, no multicast sockets;
  - discovery by unicast to 127.0.0.1 only: the SPDP messages go to the unicast discovery ports
    of participant indices 0..MaxAutoParticipantIndex on 127.0.0.1;
  - ParticipantIndex=auto with MaxAutoParticipantIndex=31: up to 32 processes per domain on this
    machine (each process takes one index, whatever its number of participants).

  Used by payload_id.ros.dds.runtime.DdsRuntime(loopback=True) or PAYLOAD_ID_DDS_LOOPBACK=1,
  and by ROS 2 processes given it as CYCLONEDDS_URI. Only options that both CycloneDDS 11
  (cyclonedds from PyPI) and 0.10 (what ROS 2 Humble's rmw_cyclonedds_cpp links) parse: 0.10
  rejects a configuration with an unknown attribute (NetworkInterface/@allow_multicast and
  Peers/@AddLocalhost are 11-only), and the ROS node then fails to create its domain.
  Option reference: eclipse-cyclonedds/cyclonedds docs/manual/options.md (releases 0.10.x, 11.0.1).
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1" multicast="false"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
      <MulticastRecvNetworkInterfaceAddresses>none</MulticastRecvNetworkInterfaceAddresses>
      <EnableMulticastLoopback>false</EnableMulticastLoopback>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>31</MaxAutoParticipantIndex>
      <Peers>
        <Peer Address="127.0.0.1"/>
      </Peers>
    </Discovery>
    <Internal>
      <HeartbeatInterval min="1ms" minsched="5ms">10ms</HeartbeatInterval>
    </Internal>
  </Domain>
</CycloneDDS>
