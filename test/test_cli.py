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
Every executable behaves like a ROS tool: ``--help``, exit codes, progress.

``--help`` describes every option (every parameter, for the nodes) and the exit codes, and
exits 0 without starting ROS; progress shows on a terminal only.
"""

import argparse
import importlib
import io
import sys

from ismc_controller.core.parameters import specs
from ismc_controller.core.progress import format_seconds, Progress
from ismc_controller.system.registry import node_tables
import pytest

from test_packaging import console_scripts  # noqa: I100 - the tests' own helper

rclpy = pytest.importorskip('rclpy')
NODE_EXECUTABLES = ('ismc_controller', 'sim_plant', 'reference_publisher', 'fault_relay',
                    'link_relay')


@pytest.mark.parametrize('script', sorted(console_scripts()))
def test_every_executable_answers_help_without_starting_a_node(script, monkeypatch, capsys):
    module_name, function = console_scripts()[script].split(':')
    main = getattr(importlib.import_module(module_name), function)

    def no_init(*args, **kwargs):
        raise AssertionError(f'{script} --help started ROS (rclpy.init)')
    monkeypatch.setattr(rclpy, 'init', no_init)
    parsers = []
    original = argparse.ArgumentParser.print_help

    def print_help(self, file=None):
        parsers.append(self)
        return original(self, file)
    monkeypatch.setattr(argparse.ArgumentParser, 'print_help', print_help)
    monkeypatch.setattr(sys, 'argv', [script, '--help'])
    try:
        code = main()
    except SystemExit as stop:
        code = stop.code
    out = capsys.readouterr().out
    assert code in (0, None), out
    assert 'usage:' in out and 'exit status:' in out, out
    if script in NODE_EXECUTABLES:
        for role in node_tables(script):
            for field in specs(role.table):
                assert f'  {role.prefix}{field.ros_name} (default' in out, field.ros_name
                assert ' '.join(field.description.split()[:3]) in ' '.join(out.split())
    else:
        (parser,) = parsers
        undocumented = [action.option_strings or action.dest for action in parser._actions
                        if not action.help]
        assert undocumented == [], f'{script}: options without help: {undocumented}'


class _Terminal(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self._tty = tty

    def isatty(self):
        return self._tty


def test_progress_shows_steps_share_and_time_left_on_a_terminal():
    now = [100.0]
    stream = _Terminal(True)
    progress = Progress(400, 'paper_b', stream=stream, min_interval=0.0, clock=lambda: now[0])
    now[0] += 10.0
    progress.update(100)
    assert stream.getvalue() == '\rpaper_b: 100/400 steps (25 %), 10 s, about 30 s left'
    progress.close()
    assert stream.getvalue().endswith('\r')


def test_progress_is_throttled_and_silent_when_piped():
    now = [0.0]
    stream = _Terminal(True)
    progress = Progress(10, 'run', stream=stream, min_interval=1.0, clock=lambda: now[0])
    progress.update(1)
    now[0] += 0.5
    progress.update(2)
    assert stream.getvalue().count('\r') == 1
    piped = _Terminal(False)
    quiet = Progress(10, 'run', stream=piped, min_interval=0.0)
    quiet.update(5)
    quiet.close()
    assert piped.getvalue() == ''


@pytest.mark.parametrize('value, text', [(0.4, '0 s'), (42.0, '42 s'), (185.0, '3 min 05 s'),
                                         (7260.0, '2 h 01 min'), (-3.0, '0 s')])
def test_format_seconds(value, text):
    assert format_seconds(value) == text
