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

"""Shared pytest configuration for the ismc_controller tests."""

# --------------------------------------------------------------------------------------------
# Test-environment safety (packaging/CI layer). Keep this block first in the file.
#
# Runs when pytest imports this conftest, i.e. before any test module (and so before anything)
# imports rclpy: DDS discovery is confined to loopback, and every test run gets its own
# ROS_DOMAIN_ID (1..101) unless the caller chose one, so concurrent runs do not see each
# other. `make test` sets both already; this covers a bare `python -m pytest`. The session
# refuses to start if the caller set something that would let DDS traffic leave the machine.
# --------------------------------------------------------------------------------------------
import os
import random

import pytest

if not os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE'):
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
if not os.environ.get('ROS_DOMAIN_ID'):
    os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(1, 101))
# The test process's own participants (in-process nodes, the runs' monitors) get the Fast DDS
# profile the runs' node processes get, before anything creates one: with Fast DDS's default
# first announcements a node process found them only 3 s later (launch/environment.adopt_profile).
try:
    from ismc_controller.launch.environment import adopt_profile
except ImportError:   # the package is not importable: the tests say so themselves
    pass
else:
    adopt_profile()


def pytest_configure(config: pytest.Config) -> None:
    """
    Refuse to run unless DDS stays on loopback and a valid ROS_DOMAIN_ID is set.

    :param config: the pytest configuration (unused).
    :raises pytest.UsageError: if the environment would let DDS traffic leave loopback.
    """
    discovery_range = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    if discovery_range != 'LOCALHOST':
        raise pytest.UsageError(
            f'ROS_AUTOMATIC_DISCOVERY_RANGE={discovery_range!r}: the tests must run with '
            'LOCALHOST so that no DDS traffic leaves loopback')
    if os.environ.get('ROS_STATIC_PEERS'):
        raise pytest.UsageError(
            'ROS_STATIC_PEERS is set: the tests must not contact other hosts; unset it')
    domain_id = os.environ.get('ROS_DOMAIN_ID', '')
    if not domain_id.isdigit() or not 0 <= int(domain_id) <= 232:
        raise pytest.UsageError(
            f'ROS_DOMAIN_ID={domain_id!r} is not a DDS domain id (an integer in 0..232)')


def pytest_report_header(config: pytest.Config) -> str:
    """
    Show the DDS settings of this run in pytest's header.

    :param config: the pytest configuration (unused).
    :return: one header line.
    """
    return ('ROS_DOMAIN_ID={} ROS_AUTOMATIC_DISCOVERY_RANGE={}'.format(
        os.environ['ROS_DOMAIN_ID'], os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']))
# ---- end of the test-environment safety block; fixtures go below this line ----------------


@pytest.fixture(scope='session')
def recorded_lockstep_run(tmp_path_factory: pytest.TempPathFactory):
    """
    Case (b) for 2 s in lock-step, node processes plus the recorder: once per session.

    Shared by the files that only read its bag and logs (``shared_runs.py``); skipped
    without rclpy.

    :param tmp_path_factory: pytest's session temporary directories.
    :return: a :class:`shared_runs.RecordedRun`.
    """
    pytest.importorskip('rclpy')
    from shared_runs import record_lockstep_run
    return record_lockstep_run(tmp_path_factory.mktemp('recorded_lockstep'))
