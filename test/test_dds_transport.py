"""The publishing process's DDS environment (dds_transport), against rmw_fastrtps's rules."""

import xml.etree.ElementTree as ET

from minjerk_ros.ros.dds_transport import discovery_range, localhost_udp_profile, \
    stream_environment
import pytest

NS = '{http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles}'


@pytest.mark.parametrize('environ, expected', [
    ({}, 'SUBNET'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': ''}, 'SUBNET'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'localhost'}, 'LOCALHOST'),
    ({'ROS_LOCALHOST_ONLY': '1'}, 'LOCALHOST'),
    ({'ROS_LOCALHOST_ONLY': '1', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}, 'SUBNET'),
    ({'ROS_LOCALHOST_ONLY': '0'}, 'SUBNET'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'}, 'OFF'),
])
def test_the_discovery_range_is_read_as_rcl_reads_it(environ, expected):
    assert discovery_range(environ) == expected


@pytest.mark.parametrize('environ', [{}, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'},
                                     {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'},
                                     {'RMW_IMPLEMENTATION': 'rmw_fastrtps_dynamic_cpp'}])
def test_subnet_discovery_keeps_fast_dds_defaults_less_shared_memory(environ):
    assert stream_environment(environ) == (
        {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}, None, 'UDP (no shared memory)')


def _profile(text):
    root = ET.fromstring(text)
    (participant,) = root.iter(f'{NS}participant')
    (transport,) = root.iter(f'{NS}transport_descriptor')
    return participant, transport


def test_localhost_discovery_is_rmw_fastrtps_set_up_over_udp_only():
    updates, profile, how = stream_environment({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'})
    # rmw_fastrtps then leaves the participant to the profile.
    assert updates == {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SYSTEM_DEFAULT'}
    assert how == 'UDP (no shared memory), localhost discovery'
    participant, transport = _profile(profile)
    assert participant.get('is_default_profile') == 'true'
    assert transport.find(f'{NS}type').text == 'UDPv4'
    assert transport.find(f'{NS}maxInitialPeersRange').text == '32'
    rtps = participant.find(f'{NS}rtps')
    assert rtps.find(f'{NS}useBuiltinTransports').text == 'false'
    assert [t.text for t in rtps.find(f'{NS}userTransports')] == [
        transport.find(f'{NS}transport_id').text]
    builtin = rtps.find(f'{NS}builtin')
    # No multicast: one unicast metatraffic locator of any address, and the peer 127.0.0.1.
    assert builtin.find(f'{NS}metatrafficMulticastLocatorList') is None
    (unicast,) = builtin.find(f'{NS}metatrafficUnicastLocatorList')
    assert [child.tag for child in unicast] == [f'{NS}udpv4'] and len(unicast[0]) == 0
    assert [a.text for a in builtin.iter(f'{NS}address')] == ['127.0.0.1']


def test_static_peers_go_into_the_localhost_profile_and_host_names_keep_the_defaults():
    updates, profile, _ = stream_environment({
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': '10.0.0.2; 10.0.0.3;'})
    participant, _ = _profile(profile)
    assert [a.text for a in participant.iter(f'{NS}address')] == [
        '10.0.0.2', '10.0.0.3', '127.0.0.1']
    assert profile == localhost_udp_profile(['10.0.0.2', '10.0.0.3'])
    updates, profile, how = stream_environment({
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_STATIC_PEERS': 'robot.local'})
    assert (updates, profile) == ({}, None)
    assert 'ROS_STATIC_PEERS names a host' in how


@pytest.mark.parametrize('environ, how', [
    ({'FASTDDS_BUILTIN_TRANSPORTS': 'DEFAULT'},
     'the transports the environment sets (FASTDDS_BUILTIN_TRANSPORTS)'),
    ({'FASTRTPS_DEFAULT_PROFILES_FILE': '/x.xml', 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'},
     'the transports the environment sets (FASTRTPS_DEFAULT_PROFILES_FILE)'),
    ({'FASTDDS_DEFAULT_PROFILES_FILE': '/x.xml'},
     'the transports the environment sets (FASTDDS_DEFAULT_PROFILES_FILE)'),
    ({'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}, 'the transports of rmw_cyclonedds_cpp'),
    ({'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF'},
     'the default transports (ROS_AUTOMATIC_DISCOVERY_RANGE=OFF)'),
])
def test_a_users_choice_another_middleware_or_no_discovery_is_left_alone(environ, how):
    assert stream_environment(environ) == ({}, None, how)
