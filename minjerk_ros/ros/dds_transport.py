"""
The publishing process's DDS transport: UDP, without Fast DDS's shared memory.

Why. Fast DDS 2.14 (Jazzy's) opens a reader's shared-memory port the first
time it sends to it, and first checks that the port's listener is alive
(``SharedMemGlobal::Port::healthy_check``). Right after a watchdog (of any
process that has the port open) has verified the listener, the check fails
until the listener's next timed wake-up, and the opening thread sleeps
``port_wait_timeout_ms``: a third of ``healthy_check_timeout_ms``, 333 ms by
default, set by the process that created the port (the reader's). That
thread is a DDS thread of the writer's process matching a new reader, and it
holds the writer's lock, which ``publish()`` waits for: the reference stream
stops for a third of a second (docs/design.md, "Transport"; traced
with strace: the 333 000 000 ns sleep after ``fastrtps_port<N>`` is opened,
during the blocked ``publish()``). Over UDP nothing sleeps.

How. rmw_fastrtps sets the transports itself for
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (shared memory and UDP with 32
initial peers, no multicast, peer 127.0.0.1), ignoring
``FASTDDS_BUILTIN_TRANSPORTS`` and XML profiles; for the default range
(``SUBNET``) it keeps Fast DDS's defaults, which ``FASTDDS_BUILTIN_TRANSPORTS``
selects. So the publishing process gets, before its first participant:

* ``SUBNET`` (or unset, or ``SYSTEM_DEFAULT``): ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``;
* ``LOCALHOST``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT`` (rmw leaves
  the participant alone) and a default XML profile that sets up what
  rmw_fastrtps does for ``LOCALHOST`` (``rmw_fastrtps_shared_cpp``,
  ``participant.cpp``), less the shared memory;
* nothing, where the user chose the transports (``FASTDDS_BUILTIN_TRANSPORTS``
  or an XML profiles file in the environment), the middleware is not Fast DDS,
  or discovery is off.

Only the publishing process changes: every other process, the node's own
included, keeps its transports, and talks to it over UDP.
"""

import ipaddress
from xml.sax.saxutils import escape

FAST_DDS_RMWS = ('rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp')
USER_CHOICES = ('FASTDDS_BUILTIN_TRANSPORTS', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                'FASTDDS_DEFAULT_PROFILES_FILE')
MAX_INITIAL_PEERS_RANGE = 32  # what rmw_fastrtps sets for LOCALHOST


def discovery_range(environ):
    """Return the discovery range rcl reads from ``environ`` (Jazzy's rules), upper case."""
    value = environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', '').strip().upper()
    if value:
        return value
    if environ.get('ROS_LOCALHOST_ONLY', '').strip() == '1':  # deprecated, still read
        return 'LOCALHOST'
    return 'SUBNET'


def stream_environment(environ, rmw=None):
    """
    Return ``(updates, profile, how)`` for the publishing process's environment.

    ``updates`` are the variables to set, ``profile`` the text of an XML
    profiles file to write and name in ``FASTRTPS_DEFAULT_PROFILES_FILE``
    (or None), ``how`` the transport in words, for the node's log. ``rmw`` is
    the middleware the process will use (default: as ``RMW_IMPLEMENTATION``
    in ``environ`` names it, else Jazzy's default).
    """
    rmw = rmw or environ.get('RMW_IMPLEMENTATION', '').strip() or 'rmw_fastrtps_cpp'
    if rmw not in FAST_DDS_RMWS:
        return {}, None, f'the transports of {rmw}'
    chosen = [name for name in USER_CHOICES if environ.get(name, '').strip()]
    if chosen:
        return {}, None, f'the transports the environment sets ({", ".join(chosen)})'
    scope = discovery_range(environ)
    if scope in ('SUBNET', 'SYSTEM_DEFAULT'):
        return {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}, None, 'UDP (no shared memory)'
    if scope != 'LOCALHOST':  # OFF, or a value rcl refuses itself
        return {}, None, f'the default transports (ROS_AUTOMATIC_DISCOVERY_RANGE={scope})'
    peers = [peer.strip() for peer in environ.get('ROS_STATIC_PEERS', '').split(';')
             if peer.strip()]
    try:
        peers = [str(ipaddress.IPv4Address(peer)) for peer in peers]
    except ipaddress.AddressValueError:
        return {}, None, ('the default transports, shared memory included: ROS_STATIC_PEERS '
                          'names a host, and only IPv4 addresses go into the UDP profile')
    return ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}, localhost_udp_profile(peers),
            'UDP (no shared memory), localhost discovery')


def localhost_udp_profile(static_peers=()):
    """
    Return a Fast DDS XML profile: rmw_fastrtps's ``LOCALHOST`` set-up over UDP only.

    No multicast (a unicast metatraffic locator of any address keeps Fast DDS
    from adding its default multicast one), initial peers 127.0.0.1 and
    ``static_peers`` (IPv4 addresses), ``maxInitialPeersRange`` 32.
    """
    peers = ''.join(
        f'<locator><udpv4><address>{escape(peer)}</address></udpv4></locator>'
        for peer in [*static_peers, '127.0.0.1'])
    return f"""<?xml version="1.0" encoding="UTF-8" ?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>minjerk_stream_udp</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>{MAX_INITIAL_PEERS_RANGE}</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="minjerk_stream" is_default_profile="true">
      <rtps>
        <builtin>
          <metatrafficUnicastLocatorList><locator><udpv4/></locator></metatrafficUnicastLocatorList>
          <initialPeersList>{peers}</initialPeersList>
        </builtin>
        <userTransports><transport_id>minjerk_stream_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def use_udp(env):
    """
    Set ``env`` (a dict) for a process's DDS over UDP only; return ``(how, profile_path)``.

    ``profile_path`` is the XML profile written for it (the caller removes it
    once the process has created its participant), or None.
    """
    import os
    import tempfile
    from rclpy.utilities import get_rmw_implementation_identifier
    # The middleware this process runs: the process started with env inherits it.
    updates, profile, how = stream_environment(env, get_rmw_implementation_identifier())
    env.update(updates)
    if profile is None:
        return how, None
    handle, path = tempfile.mkstemp(prefix='minjerk_stream_', suffix='.xml')
    with os.fdopen(handle, 'w') as file:
        file.write(profile)
    env['FASTRTPS_DEFAULT_PROFILES_FILE'] = path
    return how, path
