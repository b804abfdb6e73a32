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
The Fast DDS profile the run launcher gives its processes (``ros/fastdds_profiles.xml``).

It sets one thing, the reliable writers' heartbeat period (100 ms, default 3 s), so that a
node's wait on shutdown for its last samples' acknowledgements ends at once instead of after
1.4–2 s per process (the figure is the bench's ``run_overhead``, not a timed test).  Here:
the launcher sets it unless the caller chose a profiles file or another RMW; the file is
what it says; Fast DDS loads it without a parse error (a broken file does give one: the
check can fail); the installed package carries it.
"""

import pathlib
import subprocess
import sys
import xml.etree.ElementTree as ET

from ismc_controller.tools import launch
import pytest

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
CHILD = ('import rclpy\nfrom rclpy.node import Node\nfrom std_msgs.msg import String\n'
         'rclpy.init()\nnode = Node("profile_probe")\n'
         'node.create_publisher(String, "profile_probe", 10)\n'
         'node.destroy_node()\nrclpy.shutdown()\nprint("done")\n')


@pytest.fixture
def clean_env(monkeypatch):
    for name in launch.PROFILE_VARIABLES + ('RMW_IMPLEMENTATION',):
        monkeypatch.delenv(name, raising=False)
    return monkeypatch


def test_the_launcher_gives_its_processes_the_profile(clean_env):
    env = launch.ros_environment()
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(launch.FASTDDS_PROFILES)
    assert launch.FASTDDS_PROFILES.is_file()


@pytest.mark.parametrize('variable, value', [
    ('FASTRTPS_DEFAULT_PROFILES_FILE', '/etc/mine.xml'),
    ('FASTDDS_DEFAULT_PROFILES_FILE', '/etc/mine.xml'),
    ('RMW_IMPLEMENTATION', 'rmw_cyclonedds_cpp')])
def test_a_callers_own_dds_choice_is_left_alone(clean_env, variable, value):
    clean_env.setenv(variable, value)
    env = launch.ros_environment()
    assert env.get(variable) == value
    others = [name for name in launch.PROFILE_VARIABLES if name != variable]
    assert not any(env.get(name) for name in others), env


def test_the_profile_sets_only_a_100_ms_heartbeat_as_the_default_writer():
    root = ET.parse(launch.FASTDDS_PROFILES).getroot()
    writers = root.findall('p:data_writer', NS)
    assert len(writers) == 1 and writers[0].get('is_default_profile') == 'true'
    assert len(list(root)) == 1, 'the profile sets writers only'
    period = writers[0].find('p:times/p:heartbeatPeriod', NS)
    seconds = int(period.find('p:sec', NS).text) + int(period.find('p:nanosec', NS).text) * 1e-9
    assert seconds == pytest.approx(0.1)


def _child_output(env) -> str:
    done = subprocess.run([sys.executable, '-c', CHILD], env=env, capture_output=True,
                          text=True, timeout=60)
    assert 'done' in done.stdout, done.stdout + done.stderr
    return done.stdout + done.stderr


@pytest.mark.ros
def test_fast_dds_loads_the_profile_and_reports_a_broken_one(clean_env, tmp_path):
    pytest.importorskip('rclpy')
    output = _child_output(launch.ros_environment())
    assert 'XMLPARSER' not in output and 'Error' not in output, output
    broken = tmp_path / 'broken.xml'
    broken.write_text(launch.FASTDDS_PROFILES.read_text().replace(
        '<sec>0</sec>', '<sec>zero</sec>'))
    clean_env.setenv('FASTRTPS_DEFAULT_PROFILES_FILE', str(broken))
    assert 'XMLPARSER' in _child_output(launch.ros_environment())


def test_the_installed_package_carries_the_profile():
    prefix = pathlib.Path(sys.prefix)
    installed = list(prefix.glob('lib/python3*/site-packages/ismc_controller/ros/'
                                 'fastdds_profiles.xml'))
    if not installed:
        pytest.skip(f'ismc_controller is not installed in {prefix} (make venv installs it)')
    assert installed[0].read_bytes() == launch.FASTDDS_PROFILES.read_bytes()
