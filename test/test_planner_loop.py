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
A planner that is not ours drives the whole loop: its latched ``nav_msgs/Path`` is tracked.

``test/independent_planner.py`` (a separate process, written from the public interface
only: topic ``path``, nav_msgs/Path, reliable + transient-local, frame ``odom``, untimed)
publishes an L-shaped plan; ``ismc_run`` runs the three nodes on a scenario with the
reference publisher's ``path_topic`` and the controller's ``path_following``, recorded.  The
run exits 0 (the goal reached, the bag passes ``ismc_check``), the controller reports the
goal reached on ``ismc/path_progress`` and in ``/diagnostics``, and the robot ends at rest at
the plan's goal — in real time (make test) and in lock-step (make test-extended).
"""

import json
import math
import os
from pathlib import Path
import subprocess
import sys

from ismc_controller.core.path_supervisor import PathState
from ismc_controller.system.scenarios import dump_scenario, undisturbed_base
import pytest
from timing_retry import retry_once  # noqa: I100 (the suite's helper, test/timing_retry.py)

REPO_ROOT = Path(__file__).resolve().parents[1]
PLANNER = Path(__file__).resolve().parent / 'independent_planner.py'
PLAN = [(0.0, 0.0), (1.2, 0.0), (1.2, 0.8)]   # an L: 1.2 m east, 0.8 m north
# The plan (2 m at ≤ 0.5 m/s from rest to rest: 5.3 s) is taken when the reference
# publisher's reader has discovered the planner's writer: measured 0.3–2.5 s of wall time
# after the nodes' start.  Until then the reference rests at the origin (a line of speed
# 0).  In real time (make test's run) the run is long enough for a plan taken within 10 s.
# In lock-step the sim runs ahead of the wall clock while the planner is discovered (at
# 100 Hz, 6-7x: a plan taken 14 s into a 16-s run was seen), so that run lasts 40 s of sim
# time (make test-extended's: still a race with discovery, though one with 5x the margin).
DURATION = 16.0
LOCKSTEP_DURATION = 40.0
# The robot at rest near the goal, within the goal checker's 0.25 m: the zero command is
# sent from the step it arrives, and takes effect a tick later in real time; the command
# before it may be as large as the switching term makes it (|v| up to 1.25 m/s on this
# 0.5 m/s plan): 1.25 m/s × 2 periods of 10 ms = 25 mm beyond the few mm of tracking error
# (measured: 11 mm past the goal once in real time; 2 mm in lock-step).
AT_GOAL = 0.03
# Before the plan is taken the reference is the table's line at rest at the origin.
WAITING_SPEED = 0.0


def scenario_file(directory: Path, real_time: bool) -> Path:
    scenario = undisturbed_base().replace(
        name='planned_route', description='A plan from a planner that is not ours.',
        trajectory={'kind': 'line', 'speed': WAITING_SPEED},
        reference_node={'path_topic': True}, path_following={'enabled': True},
        plant={'duration': DURATION if real_time else LOCKSTEP_DURATION, 'odom_rate': 100.0,
               'initial_x': 0.0, 'initial_y': 0.0, 'initial_theta': 0.0})   # at the plan
    path = directory / 'planned_route.yaml'
    dump_scenario(scenario, path)
    return path


def read_topic(bag: Path, topic: str):
    from mcap_ros2.reader import read_ros2_messages
    return [m.ros_msg for m in read_ros2_messages(str(bag), topics=[topic])]


@pytest.mark.ros
@pytest.mark.timeout(600)
@pytest.mark.parametrize('real_time', [pytest.param(False, marks=pytest.mark.extended), True],
                         ids=['lockstep', 'real_time'])   # lock-step: make test-extended's
def test_a_plan_from_a_planner_that_is_not_ours_is_tracked_to_its_goal(tmp_path, real_time):
    pytest.importorskip('rclpy')
    if real_time:
        # A stall of this 2-core machine breaks a real-time run, a regression every run
        # (timing_retry.py): measured once in a loaded suite, the plant held a switching
        # command of the controller through a 1.2-s stall of both and left the path.
        retry_once(lambda directory: tracked_to_the_goal(directory, True), tmp_path,
                   "a planner's path in real time")
    else:
        tracked_to_the_goal(tmp_path, False)


def tracked_to_the_goal(directory: Path, real_time: bool) -> None:
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    # The planner runs as a user's would (rmw's defaults, not this package's profile), over
    # UDP only: with shared memory it leaves its ports in this domain's range of /dev/shm,
    # which test_dds_profile's probe then counts as its own.  (With the package's profile it
    # was discovered seconds late: the plan taken 4 s into the run.)
    planner = subprocess.Popen([sys.executable, str(PLANNER),
                                *(f'{x},{y}' for x, y in PLAN)],
                               env=dict(env, FASTDDS_BUILTIN_TRANSPORTS='UDPv4'),
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert planner.stdout.readline().strip() == 'planner ready'
        out = directory / 'run'
        args = [str(scenario_file(directory, real_time)), '--out', str(out)]
        done = subprocess.run([sys.executable, '-m', 'ismc_controller.tools.run', *args,
                               *(['--real-time'] if real_time else [])],
                              env=env, cwd=REPO_ROOT, capture_output=True, text=True,
                              timeout=240)
    finally:
        planner.terminate()
        planner.wait(timeout=10)
    assert done.returncode == 0, done.stdout + done.stderr
    assert 'verdict: PASS' in done.stdout and 'Traceback' not in done.stderr
    report = json.loads((out / 'metrics.json').read_text())
    assert report['failures'] == []
    bag = out / 'planned_route.mcap'
    # The plan was taken: reference_path is the planned L (from its splice to its goal).
    paths = read_topic(bag, '/reference_path')
    assert len(paths) == 1
    goal = paths[0].poses[-1].pose.position
    assert math.hypot(goal.x - PLAN[-1][0], goal.y - PLAN[-1][1]) < 1e-6
    # The controller said so, per step, and in /diagnostics.
    progress = read_topic(bag, '/ismc/path_progress')
    states = [round(m.vector.z) for m in progress]
    assert states[-1] == PathState.GOAL_REACHED and PathState.ABORTED not in states
    assert progress[-1].vector.y == pytest.approx(1.0, abs=0.01)
    statuses = [s for m in read_topic(bag, '/diagnostics') for s in m.status
                if 'ismc_controller' in s.name]
    last = {kv.key: kv.value for kv in statuses[-1].values}
    assert last['path_state'] == 'goal_reached', last
    # The robot at rest at the goal: the last odometry, and zero commands at the end.
    odom = read_topic(bag, '/odom')[-1].pose.pose.position
    assert math.hypot(odom.x - PLAN[-1][0], odom.y - PLAN[-1][1]) < AT_GOAL
    commands = read_topic(bag, '/cmd_vel')[-20:]
    assert all(c.linear.x == 0.0 and c.angular.z == 0.0 for c in commands)
