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
Bag directories: ``ismc_record -o DIR`` makes one as ``ros2 bag record -s mcap -o DIR`` does.

``DIR/DIR_0.mcap`` and ``DIR/metadata.yaml`` (top key ``rosbag2_bagfile_information``, the
version-9 metadata that is also inside the file); ``ismc_check``, ``ismc_play`` and
``ismc_check --recover`` accept the directory as they accept the file.
"""

import os
import pathlib
import shutil
import signal
import subprocess
import sys
import time

from ismc_controller.bag.check import check_bag
from ismc_controller.bag.reader import BagError, open_bag, storage_file
from ismc_controller.bag.writer import bag_directory_paths, write_metadata_file
import pytest
import yaml

BAGS = pathlib.Path(__file__).resolve().parent.parent / 'bags'


def _directory_from(bag: pathlib.Path, directory: pathlib.Path) -> pathlib.Path:
    """Lay out a committed bag as a bag directory, metadata.yaml from its rosbag2 record."""
    directory.mkdir()
    mcap, _ = bag_directory_paths(directory)
    shutil.copyfile(bag, mcap)
    with open_bag(mcap) as contents:
        metadata = contents.rosbag2_metadata()
    metadata['relative_file_paths'] = [mcap.name]
    metadata['files'][0]['path'] = mcap.name
    write_metadata_file(directory, metadata)
    return directory


def test_a_bag_directory_reads_and_checks_like_its_file(tmp_path):
    directory = _directory_from(BAGS / 'paper_b.mcap', tmp_path / 'run')
    assert storage_file(directory) == directory / 'run_0.mcap'
    data = yaml.safe_load((directory / 'metadata.yaml').read_text())
    info = data['rosbag2_bagfile_information']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['run_0.mcap']
    by_directory, by_file = check_bag(directory), check_bag(BAGS / 'paper_b.mcap')
    assert by_directory.verdict == by_file.verdict
    assert by_directory.metrics == by_file.metrics


def test_metadata_yaml_names_the_file_even_beside_another(tmp_path):
    directory = _directory_from(BAGS / 'paper_b.mcap', tmp_path / 'run')
    shutil.copyfile(BAGS / 'paper_a.mcap', directory / 'other.mcap')
    assert storage_file(directory) == directory / 'run_0.mcap'


@pytest.mark.parametrize('damage, message', [
    ('two files, no metadata', 'holds 2 .mcap files'),
    ('no file', 'holds 0 .mcap files'),
    ('bad yaml', 'unreadable bag metadata'),
    ('split bag', 'names 2 storage files'),
])
def test_a_bad_bag_directory_is_refused_with_one_clear_line(tmp_path, damage, message):
    directory = tmp_path / 'bag'
    directory.mkdir()
    if damage == 'two files, no metadata':
        for name in ('a.mcap', 'b.mcap'):
            shutil.copyfile(BAGS / 'paper_b.mcap', directory / name)
    elif damage == 'bad yaml':
        (directory / 'metadata.yaml').write_text('rosbag2_bagfile_information: [')
    elif damage == 'split bag':
        write_metadata_file(directory, {'relative_file_paths': ['bag_0.mcap', 'bag_1.mcap']})
    with pytest.raises(BagError, match=message):
        open_bag(directory)


@pytest.mark.ros
@pytest.mark.timeout(180)
def test_ismc_record_makes_a_bag_directory_that_every_tool_accepts(tmp_path):
    """Record a played bag with ``ismc_record -o DIR``; check and play the directory."""
    pytest.importorskip('rclpy')
    directory = tmp_path / 'recorded'
    topics = ['/odom', '/reference', '/cmd_vel', '/ismc/sliding_surface',
              '/ismc/tracking_error']
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    recorder = subprocess.Popen(
        [sys.executable, '-m', 'ismc_controller.ros.recorder_node', '-o', str(directory),
         '--topics', *topics], env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        start_new_session=True, text=True)
    try:
        first = ''
        deadline = time.monotonic() + 60
        while 'recording' not in first and time.monotonic() < deadline:
            first = recorder.stdout.readline()
        # It says where it records and how to stop.
        assert f'the bag directory {directory}' in first and 'Ctrl-C' in first, first
        played = subprocess.run(
            [sys.executable, '-m', 'ismc_controller.ros.player', str(BAGS / 'paper_b.mcap'),
             '--rate', '4', '--topics', *topics, '--wait-for-subscribers'],
            env=env, capture_output=True, text=True, timeout=120)
        assert played.returncode == 0, played.stderr
    finally:
        os.killpg(recorder.pid, signal.SIGINT)
        rest = recorder.communicate(timeout=30)[0]
    assert recorder.returncode == 0, rest
    mcap, metadata_file = bag_directory_paths(directory)
    assert sorted(p.name for p in directory.iterdir()) == ['metadata.yaml', 'recorded_0.mcap']
    info = yaml.safe_load(metadata_file.read_text())['rosbag2_bagfile_information']
    with open_bag(directory) as bag:
        counts = {name: t.message_count for name, t in bag.topics().items()}
        inside = bag.rosbag2_metadata()
    assert info == inside   # the same metadata as the file's own rosbag2 record
    assert {t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']} == counts
    assert counts['/odom'] > 1000   # 2001 played; best effort on a loaded machine is not asked
    checked = subprocess.run([sys.executable, '-m', 'ismc_controller.bag.check',
                              str(directory)], capture_output=True, text=True, timeout=120)
    assert checked.returncode in (0, 1), checked.stderr   # read and checked, not refused
    assert f'ismc_check {directory}' in checked.stdout
    replay = subprocess.run([sys.executable, '-m', 'ismc_controller.ros.player',
                             str(directory), '--rate', '50'],
                            env=env, capture_output=True, text=True, timeout=120)
    assert replay.returncode == 0, replay.stderr
    assert f'published {sum(counts.values())} messages' in replay.stdout
    assert '\r' not in replay.stdout + replay.stderr   # no progress line when piped
