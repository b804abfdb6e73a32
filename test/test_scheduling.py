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

"""Real-time scheduling of a run's processes (``ismc_run --rt-priority``)."""

import os
import subprocess
import sys

from ismc_controller.tools import scheduling
import pytest


def test_the_loop_gets_the_base_priority_and_the_observers_stay_off_it():
    assert scheduling.priority_for('sim_plant', 20) == 20
    assert scheduling.priority_for('ismc_controller', 20) == 20
    assert scheduling.priority_for('reference_publisher', 20) == 19
    assert scheduling.priority_for('monitor', 20) == -1
    assert scheduling.priority_for('recorder', 20) == -1
    assert scheduling.priority_for('sim_plant', 0) == 0
    assert scheduling.priority_for('reference_publisher', 1) == 1


@pytest.mark.parametrize('request_', ['off', '0', 'auto', '20'])
def test_lockstep_never_uses_real_time_scheduling(request_):
    assert scheduling.resolve(request_, real_time=False)[0] == 0


def test_off_is_the_normal_scheduler():
    base, line = scheduling.resolve('off', True)
    assert base == 0 and 'normal' in line


@pytest.mark.parametrize('request_', ['high', '-3', '99', '1.5'])
def test_a_bad_priority_is_refused_with_the_accepted_values(request_):
    with pytest.raises(ValueError, match='auto, off or 1'):
        scheduling.resolve(request_, True)


def test_auto_uses_fifo_when_permitted_and_says_why_not_otherwise():
    reason = scheduling.permitted(scheduling.DEFAULT_PRIORITY)
    base, line = scheduling.resolve('auto', True)
    if reason is None:
        assert base == scheduling.DEFAULT_PRIORITY and 'SCHED_FIFO' in line
    else:
        assert base == 0 and reason in line


def test_permitted_does_not_change_the_calling_thread():
    before = os.sched_getscheduler(0)
    scheduling.permitted(1)
    assert os.sched_getscheduler(0) == before


@pytest.mark.skipif(scheduling.permitted(5) is not None, reason='SCHED_FIFO not permitted here')
def test_a_child_started_with_the_preexec_runs_under_fifo():
    out = subprocess.run([sys.executable, '-c', 'import os; print(os.sched_getscheduler(0), '
                          'os.sched_getparam(0).sched_priority)'],
                         preexec_fn=scheduling.preexec(5), capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == [str(os.SCHED_FIFO), '5']
    with scheduling.this_thread(5):
        assert os.sched_getscheduler(0) == os.SCHED_FIFO
    assert os.sched_getscheduler(0) == os.SCHED_OTHER


def test_an_explicit_priority_that_is_not_permitted_is_an_error(monkeypatch):
    monkeypatch.setattr(scheduling, 'permitted', lambda priority: 'not permitted (test)')
    with pytest.raises(ValueError, match='not permitted'):
        scheduling.resolve('30', True)
    assert scheduling.resolve('auto', True)[0] == 0


# A node's process under SCHED_FIFO: the policy of each of its threads after node_main's
# demotion of DDS's retrying threads (``demote`` 0 leaves them, as ISMC_DEMOTE_DDS_RETRY=0).
THREADS = (
    'import os, sys\nimport rclpy\nfrom ismc_controller.ros import node_main\n'
    'rclpy.init()\nnode = rclpy.create_node("demote_probe")\n'
    'moved = node_main.demote_retry_threads() if sys.argv[1] == "1" else []\n'
    'print("moved", *moved)\n'
    'for tid in os.listdir("/proc/self/task"):\n'
    '    name = open(f"/proc/self/task/{tid}/comm").read().strip()\n'
    '    print(name if int(tid) != os.getpid() else "main", os.sched_getscheduler(int(tid)))\n'
    'node.destroy_node()\nrclpy.shutdown()\n')


def _thread_policies(demote: str, priority: int):
    done = subprocess.run([sys.executable, '-c', THREADS, demote], capture_output=True,
                          text=True, timeout=60, preexec_fn=scheduling.preexec(priority))
    assert done.returncode == 0, done.stdout + done.stderr
    lines = [line.split() for line in done.stdout.splitlines()]
    moved = next(line[1:] for line in lines if line[0] == 'moved')
    threads = [line for line in lines if len(line) == 2 and line[0] != 'moved']
    return moved, [(name, int(policy)) for name, policy in threads]


@pytest.mark.ros
@pytest.mark.skipif(scheduling.permitted(5) is not None, reason='SCHED_FIFO not permitted here')
def test_under_fifo_only_dds_retrying_threads_go_to_the_normal_scheduler():
    pytest.importorskip('rclpy')
    moved, policies = _thread_policies('1', 5)
    retrying = [(n, p) for n, p in policies if n.startswith('dds.asyn')]
    assert retrying and moved == [n for n, _ in retrying]
    assert all(p == os.SCHED_OTHER for _, p in retrying), policies
    others = [(n, p) for n, p in policies if not n.startswith('dds.asyn')]
    assert ('main', os.SCHED_FIFO) in others
    # The loop's DDS threads (events: heartbeats; receive: shared memory, UDP) keep FIFO.
    assert any(n.startswith('dds.ev') for n, _ in others)
    assert all(p == os.SCHED_FIFO for _, p in others), others
    # Left alone (ISMC_DEMOTE_DDS_RETRY=0): every thread inherits FIFO — what was changed.
    kept, untouched = _thread_policies('0', 5)
    assert kept == [] and all(p == os.SCHED_FIFO for _, p in untouched), untouched


@pytest.mark.ros
def test_on_the_normal_scheduler_no_thread_is_touched():
    pytest.importorskip('rclpy')
    moved, policies = _thread_policies('1', 0)
    assert moved == [] and all(p == os.SCHED_OTHER for _, p in policies), policies
