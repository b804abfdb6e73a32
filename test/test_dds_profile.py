# Copyright 2026 ismc_controller contributors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The Fast DDS profiles the run launcher gives its processes (``ros/fastdds_*.xml``).

Both set the reliable writers' heartbeat period (100 ms, default 3 s), so that a node's wait
on shutdown for its last samples' acknowledgements ends at once instead of after 1.4–2 s per
process (the figure is the bench's ``run_overhead``, not a timed test).  With LOCALHOST
discovery (``fastdds_localhost.xml``) the participant also announces itself to 120
participants of this host, not rmw_fastrtps's 32: two participants whose IDs are both 32 or
more never discovered each other, and a fleet of 16 robots is 49 participants.  Here: the
launcher picks the right file unless the caller chose a profiles file or another RMW; the
files are what they say; Fast DDS loads them without a parse error (a broken file does give
one: the check can fail); a publisher and a subscription started after 33 participants
match; the installed package carries both files.
"""

import os
import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

from ismc_controller.launch.environment import (adopt_profile, FASTDDS_LOCALHOST_PROFILES,
                                                FASTDDS_PROFILES, LOCALHOST_PROFILE_MAX_DOMAIN,
                                                PROFILE_VARIABLES, ros_environment)
import pytest

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
CHILD = ('import rclpy\nfrom rclpy.node import Node\nfrom std_msgs.msg import String\n'
         'rclpy.init()\nnode = Node("profile_probe")\n'
         'node.create_publisher(String, "profile_probe", 10)\n'
         'node.destroy_node()\nrclpy.shutdown()\nprint("done")\n')


@pytest.fixture
def clean_env(monkeypatch):
    for name in PROFILE_VARIABLES + ('RMW_IMPLEMENTATION',):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


PROFILES = (FASTDDS_PROFILES, FASTDDS_LOCALHOST_PROFILES)


@pytest.mark.parametrize('discovery, domain, profile', [
    ('LOCALHOST', '0', FASTDDS_LOCALHOST_PROFILES),
    ('LOCALHOST', '231', FASTDDS_LOCALHOST_PROFILES),
    ('LOCALHOST', '232', FASTDDS_PROFILES),  # 120 participants' ports pass 65535
    ('LOCALHOST', 'seven', FASTDDS_PROFILES),
    ('SUBNET', '0', FASTDDS_PROFILES),
    ('SYSTEM_DEFAULT', '0', FASTDDS_PROFILES)])
def test_the_launcher_gives_its_processes_the_profile_for_their_discovery(
        clean_env, discovery, domain, profile):
    clean_env.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', discovery)
    clean_env.setenv('ROS_DOMAIN_ID', domain)
    env = ros_environment()
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(profile)
    assert profile.is_file()


def test_the_launcher_sets_localhost_discovery_and_its_profile_when_unset(clean_env):
    clean_env.delenv('ROS_AUTOMATIC_DISCOVERY_RANGE', raising=False)
    env = ros_environment(domain_id=17)
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(FASTDDS_LOCALHOST_PROFILES)


@pytest.mark.parametrize('variable, value', [
    ('FASTRTPS_DEFAULT_PROFILES_FILE', '/etc/mine.xml'),
    ('FASTDDS_DEFAULT_PROFILES_FILE', '/etc/mine.xml'),
    ('RMW_IMPLEMENTATION', 'rmw_cyclonedds_cpp')])
def test_a_callers_own_dds_choice_is_left_alone(clean_env, variable, value):
    clean_env.setenv(variable, value)
    env = ros_environment()
    assert env.get(variable) == value
    others = [name for name in PROFILE_VARIABLES if name != variable]
    assert not any(env.get(name) for name in others), env


@pytest.mark.parametrize('path', PROFILES, ids=lambda p: p.name)
def test_each_profile_sets_a_100_ms_heartbeat_as_the_default_writer(path):
    root = ET.parse(path).getroot()
    writers = root.findall('p:data_writer', NS)
    assert len(writers) == 1 and writers[0].get('is_default_profile') == 'true'
    period = writers[0].find('p:times/p:heartbeatPeriod', NS)
    seconds = int(period.find('p:sec', NS).text) + int(period.find('p:nanosec', NS).text) * 1e-9
    assert seconds == pytest.approx(0.1)


def test_the_general_profile_sets_writers_and_discovery_only():
    root = ET.parse(FASTDDS_PROFILES).getroot()
    assert [child.tag.split('}')[1] for child in root] == ['participant', 'data_writer']
    (participant,) = root.findall('p:participant', NS)
    # no transports: those stay rmw_fastrtps's own (the discovery range's)
    assert [c.tag.split('}')[1] for c in participant.find('p:rtps', NS)] == ['builtin']


@pytest.mark.parametrize('path', PROFILES, ids=lambda p: p.name)
def test_each_profile_sends_10_first_announcements_200_ms_apart(path):
    # Fast DDS's 5 × 100 ms let a participant that became ready later find this one only at
    # its periodic announcement, 3 s on (adopt_profile has the figures).
    root = ET.parse(path).getroot()
    (participant,) = root.findall('p:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    first = participant.find('p:rtps/p:builtin/p:discovery_config/p:initialAnnouncements', NS)
    period = first.find('p:period', NS)
    assert int(first.find('p:count', NS).text) == 10
    assert int(period.find('p:sec', NS).text) + int(period.find('p:nanosec', NS).text) * 1e-9 \
        == pytest.approx(0.2)


def test_adopt_profile_gives_this_process_the_runs_profile_and_keeps_a_chosen_one(monkeypatch):
    for name in PROFILE_VARIABLES:
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    monkeypatch.setenv('ROS_DOMAIN_ID', '7')
    assert adopt_profile() == str(FASTDDS_LOCALHOST_PROFILES)
    assert os.environ[PROFILE_VARIABLES[0]] == str(FASTDDS_LOCALHOST_PROFILES)
    monkeypatch.delenv(PROFILE_VARIABLES[0])
    monkeypatch.setenv(PROFILE_VARIABLES[1], '/somewhere/mine.xml')
    assert adopt_profile() == '/somewhere/mine.xml'
    assert not os.environ.get(PROFILE_VARIABLES[0])


def test_the_localhost_profile_adds_one_udp_transport_of_120_initial_peers():
    root = ET.parse(FASTDDS_LOCALHOST_PROFILES).getroot()
    assert sorted(child.tag.split('}')[1] for child in root) == [
        'data_writer', 'participant', 'transport_descriptors']
    (transport,) = root.findall('p:transport_descriptors/p:transport_descriptor', NS)
    assert transport.find('p:type', NS).text == 'UDPv4'
    peers = int(transport.find('p:maxInitialPeersRange', NS).text)
    assert peers == 120
    # The highest participant's discovery port (RTPS 9.6.1.1: 7400 + 250 d + 10 + 2 i) fits.
    assert 7400 + 250 * LOCALHOST_PROFILE_MAX_DOMAIN + 10 + 2 * (peers - 1) <= 65535
    assert 7400 + 250 * (LOCALHOST_PROFILE_MAX_DOMAIN + 1) + 10 + 2 * (peers - 1) > 65535
    (participant,) = root.findall('p:participant', NS)
    assert participant.get('is_default_profile') == 'true'
    used = [t.text for t in participant.findall('p:rtps/p:userTransports/p:transport_id', NS)]
    assert used == [transport.find('p:transport_id', NS).text]
    # rmw_fastrtps adds shared memory under LOCALHOST; the builtin ones would be a second copy.
    assert participant.find('p:rtps/p:useBuiltinTransports', NS).text == 'false'


def _child_output(env) -> str:
    done = subprocess.run([sys.executable, '-c', CHILD], env=env, capture_output=True,
                          text=True, timeout=60)
    assert 'done' in done.stdout, done.stdout + done.stderr
    return done.stdout + done.stderr


@pytest.mark.ros
@pytest.mark.parametrize('path', PROFILES, ids=lambda p: p.name)
def test_fast_dds_loads_the_profile_and_reports_a_broken_one(clean_env, tmp_path, path):
    pytest.importorskip('rclpy')
    clean_env.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(path))
    output = _child_output(ros_environment())
    assert 'XMLPARSER' not in output and 'Error' not in output, output
    broken = tmp_path / 'broken.xml'
    broken.write_text(path.read_text().replace('<sec>0</sec>', '<sec>zero</sec>'))
    clean_env.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(broken))
    assert 'XMLPARSER' in _child_output(ros_environment())


# 33 participants first (one rclpy context each, in one process), then a publisher and a
# subscription in two more: participant IDs 33 and 34, both beyond rmw_fastrtps's 32.
CROWD = (
    'import sys, time\nimport rclpy\nfrom rclpy.context import Context\n'
    'from std_msgs.msg import Int32\n'
    'def context():\n    c = Context()\n    rclpy.init(context=c)\n    return c\n'
    'crowd = [rclpy.create_node(f"crowd_{i}", context=context()) for i in range(33)]\n'
    'pub = rclpy.create_node("late_pub", context=context()).create_publisher('
    'Int32, "late_topic", 10)\n'
    'sub = rclpy.create_node("late_sub", context=context()).create_subscription('
    'Int32, "late_topic", lambda m: None, 10)\n'
    'end = time.monotonic() + float(sys.argv[1])\n'
    'while time.monotonic() < end and not (pub.get_subscription_count() '
    'and sub.get_publisher_count()):\n    time.sleep(0.05)\n'
    'matched = pub.get_subscription_count() and sub.get_publisher_count()\n'
    'if not matched:  # what the graph held: others on the domain take participant IDs\n'
    '    names = crowd[0].get_node_names_and_namespaces()\n'
    '    print(f"{len(names)} nodes seen by crowd_0:", sorted(n for n, _ in names))\n'
    'print("matched" if matched else "unmatched")\n')


@pytest.mark.ros
def test_two_participants_after_33_others_discover_each_other_with_the_localhost_profile(
        clean_env):
    # Without the profile they stay unmatched (measured: still after 15 s, at 32 and 34
    # participants before them); with it they match within a second.  20 s is a bound on a
    # failure, not a timing: a pass returns as soon as they match.
    pytest.importorskip('rclpy')
    clean_env.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env = ros_environment()
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(FASTDDS_LOCALHOST_PROFILES)
    done = subprocess.run([sys.executable, '-c', CROWD, '20'], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.stdout.strip().splitlines()[-1:] == ['matched'], done.stdout + done.stderr


# A participant with the profile, then the shared-memory ports of this domain it listens on.
SHM_PROBE = (
    'import os, pathlib, time\nimport rclpy\nfrom std_msgs.msg import String\n'
    'rclpy.init()\nnode = rclpy.create_node("shm_probe")\n'
    'node.create_subscription(String, "shm_probe", lambda m: None, 10)\n'
    'time.sleep(0.5)\n'
    # the shared-memory ports this participant itself mapped (a port file left in /dev/shm
    # by a process killed earlier in the suite is not this participant's)
    'maps = pathlib.Path("/proc/self/maps").read_text().split()\n'
    'ports = sorted({os.path.basename(w) for w in maps\n'
    '                if os.path.basename(w).startswith("fastrtps_port")})\n'
    'print("ports:", ",".join(ports))\n')


@pytest.mark.ros
def test_with_the_localhost_profile_no_topic_data_goes_through_shared_memory(clean_env,
                                                                             tmp_path):
    # Over shared memory a writer delivers into each reader's port under an interprocess lock;
    # a reader SIGKILLed while it held the lock stalled every writer to it for 1 s (make
    # kill-gaps: the plant and the reference publisher at once, 0.33-1.0 s in 3 of 99 kills).
    # The profile's default unicast locator (UDPv4 127.0.0.1) keeps the topics off it: the
    # participant opens no shared-memory port.  Without it (the general profile under
    # LOCALHOST, where rmw_fastrtps adds shared memory) the port is there: the check can fail.
    pytest.importorskip('rclpy')
    clean_env.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    def shm_ports(profile):
        clean_env.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(profile))
        done = subprocess.run([sys.executable, '-c', SHM_PROBE], env=ros_environment(),
                              capture_output=True, text=True, timeout=60)
        line = [x for x in done.stdout.splitlines() if x.startswith('ports:')]
        assert line, done.stdout + done.stderr
        return [p for p in line[0].split(':', 1)[1].strip().split(',') if p]

    assert shm_ports(FASTDDS_LOCALHOST_PROFILES) == []
    general = tmp_path / 'general.xml'   # a copy: the launcher would choose again for ours
    general.write_text(FASTDDS_PROFILES.read_text())
    assert shm_ports(general) != []


def test_a_profile_adopted_from_a_parent_is_chosen_again_for_other_hosts(clean_env):
    # A process on LOCALHOST (its profile puts the topics on 127.0.0.1) whose child runs on
    # another host by static peers: the child gets the general profile, else its topics
    # would be announced on an address the other host cannot reach (test_hosts hung so).
    clean_env.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    clean_env.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(FASTDDS_LOCALHOST_PROFILES))
    clean_env.setenv('ROS_STATIC_PEERS', '10.213.0.2')
    assert ros_environment()['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(FASTDDS_PROFILES)
    clean_env.setenv('ROS_STATIC_PEERS', '')
    assert ros_environment()['FASTRTPS_DEFAULT_PROFILES_FILE'] == \
        str(FASTDDS_LOCALHOST_PROFILES)
    clean_env.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', '/elsewhere/my_profile.xml')
    assert ros_environment()['FASTRTPS_DEFAULT_PROFILES_FILE'] == '/elsewhere/my_profile.xml'


@pytest.mark.parametrize('path', PROFILES, ids=lambda p: p.name)
def test_the_installed_package_carries_the_profile(path):
    prefix = pathlib.Path(sys.prefix)
    installed = list(prefix.glob(f'lib/python3*/site-packages/ismc_controller/ros/{path.name}'))
    if not installed:
        pytest.skip(f'ismc_controller is not installed in {prefix} (make venv installs it)')
    assert installed[0].read_bytes() == path.read_bytes()
