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

from ismc_controller.launch import scheduling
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


# A node process started by a launcher: on the normal scheduler until its node is built, then
# SCHED_FIFO (all its threads but DDS's retrying ones), as the environment asks.
RAISE = (
    'import os\nimport rclpy\nfrom ismc_controller.ros import node_main\n'
    'rclpy.init()\nnode = rclpy.create_node("raise_probe")\n'
    'print("before", os.sched_getscheduler(0))\n'
    'print("requested", node_main.enter_requested_fifo())\n'
    'for tid in os.listdir("/proc/self/task"):\n'
    '    name = open(f"/proc/self/task/{tid}/comm").read().strip()\n'
    '    print(name if int(tid) != os.getpid() else "main", os.sched_getscheduler(int(tid)),\n'
    '          os.sched_getparam(int(tid)).sched_priority)\n'
    'node.destroy_node()\nrclpy.shutdown()\n')


def test_node_start_asks_for_fifo_through_the_environment_and_not_at_exec(monkeypatch):
    monkeypatch.delenv('ISMC_FIFO_AT_EXEC', raising=False)
    env, preexec = scheduling.node_start({'A': '1'}, 7)
    assert preexec is None and env == {'A': '1', scheduling.FIFO_REQUEST: '7'}
    # The normal scheduler, and the background nice, are applied at exec; no request left
    # over from the launcher's own environment.
    env, preexec = scheduling.node_start({scheduling.FIFO_REQUEST: '9'}, 0)
    assert preexec is None and scheduling.FIFO_REQUEST not in env
    env, preexec = scheduling.node_start({}, -1)
    assert preexec is not None and scheduling.FIFO_REQUEST not in env
    # ISMC_FIFO_AT_EXEC=1: the old way (the process starts under SCHED_FIFO).
    env, preexec = scheduling.node_start({'ISMC_FIFO_AT_EXEC': '1'}, 7)
    assert preexec is not None and scheduling.FIFO_REQUEST not in env


def test_the_node_side_of_the_request_refuses_a_bad_priority(monkeypatch):
    pytest.importorskip('rclpy')
    from ismc_controller.ros import node_main
    assert node_main.FIFO_REQUEST == scheduling.FIFO_REQUEST
    monkeypatch.delenv(node_main.FIFO_REQUEST, raising=False)
    assert node_main.enter_requested_fifo() is None
    for bad in ('high', '-3', '100'):
        monkeypatch.setenv(node_main.FIFO_REQUEST, bad)
        with pytest.raises(ValueError, match='1 … 99'):
            node_main.enter_requested_fifo()


@pytest.mark.ros
@pytest.mark.skipif(scheduling.permitted(5) is not None, reason='SCHED_FIFO not permitted here')
def test_a_node_process_switches_to_fifo_once_built_all_but_the_retrying_threads():
    pytest.importorskip('rclpy')
    env, preexec = scheduling.node_start(None, 5)
    env.pop('ISMC_FIFO_AT_EXEC', None)
    done = subprocess.run([sys.executable, '-c', RAISE], capture_output=True, text=True,
                          timeout=60, env=env, preexec_fn=preexec)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = [line.split() for line in done.stdout.splitlines()]
    assert ['before', str(os.SCHED_OTHER)] in lines   # built on the normal scheduler
    threads = [(name, int(policy), int(prio)) for name, policy, prio in
               (line for line in lines if len(line) == 3 and line[0] != 'requested')]
    retrying = [t for t in threads if t[0].startswith('dds.asyn')]
    others = [t for t in threads if not t[0].startswith('dds.asyn')]
    assert retrying and all(p == os.SCHED_OTHER for _, p, _ in retrying), threads
    assert ('main', os.SCHED_FIFO, 5) in others
    assert any(n.startswith('dds.ev') for n, _, _ in others)
    assert all((p, q) == (os.SCHED_FIFO, 5) for _, p, q in others), threads
