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
A ``nav_msgs/Path`` topic as the reference's source (the reference publisher's ``path_topic``).

Tiers: ROS-free (the poses checked into a path, the refusals, the robot anchor, the
replacement at a tick: continuity of the spliced reference, a timed path at its stamps), and
one lock-step run over DDS in one process where a planner written from the public interface
only (a plain rclpy node: ``/clock``, ``path`` with transient-local and with volatile QoS,
``reference``; nothing of this package) drives the reference publisher: a latched path is
followed to its goal, a replacement mid-run is spliced in continuously, a path in another
frame is refused and the current one kept.
"""

import math

from ismc_controller.core.path_input import (MAX_POSES, PathError, place_at,
                                             points_from_poses)
from ismc_controller.core.path_profile import PathTimingParams
from ismc_controller.core.trajectories import Trajectory, TrajectoryParams
from ismc_controller.system.references import TopicReference
import numpy as np
import pytest

LIMITS = PathTimingParams()
LINE = TrajectoryParams(kind='line', speed=0.4)
DT = 0.01                                   # [s] the tick
# Continuity of a splice at the tick t_k: the new reference at t_k *is* the old one's state
# there (position, heading and speed equal to rounding), so from the last old sample at
# t_k − DT to the first new one the reference moves as the old one does over one tick:
# |Δp| ≤ v·DT, |Δθ| ≤ |w|·DT, |Δv| ≤ a·DT (plus rounding).
SPLICE_AT_TICK = {'position': 1e-9, 'theta': 1e-9, 'v': 1e-9}          # m, rad, m/s


def poses(x, y, t=None, theta=None, frame='odom'):
    t = [0.0] * len(x) if t is None else t
    return points_from_poses(x, y, t, theta, frame_id=frame, expected_frame='odom')


def test_equal_stamps_make_an_untimed_path_and_increasing_ones_a_timed_path():
    untimed = poses([0.0, 1.0, 2.0], [0.0, 0.0, 1.0])
    timed = poses([0.0, 1.0, 2.0], [0.0, 0.0, 1.0], t=[0.0, 2.0, 4.0])
    assert not untimed.timed and timed.timed
    np.testing.assert_array_equal(timed.t, [0.0, 2.0, 4.0])


@pytest.mark.parametrize('x, y, t, frame, reason', [
    ([], [], [], 'odom', 'empty'),
    ([1.0], [2.0], [0.0], 'odom', 'single pose'),
    ([0.0, math.nan], [0.0, 1.0], [0.0, 0.0], 'odom', r'x\[1\] = nan is not finite'),
    ([0.0, 1.0], [0.0, math.inf], [0.0, 0.0], 'odom', r'y\[1\] = inf is not finite'),
    ([1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [0.0, 0.0, 0.0], 'odom', 'at one point'),
    ([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], [0.0, 2.0, 1.0], 'odom', 'increase strictly'),
    ([0.0, 1.0], [0.0, 0.0], [0.0, 0.0], 'map', "frame 'map', the reference in 'odom'"),
    ([0.0, 1.0], [0.0, 0.0], [0.0, 0.0], '', "frame '', the reference in 'odom'"),
], ids=['empty', 'single', 'nan', 'inf', 'repeated', 'non_monotonic', 'frame', 'no_frame'])
def test_a_bad_path_from_the_topic_is_refused_saying_why(x, y, t, frame, reason):
    with pytest.raises(PathError, match=reason):
        poses(x, y, t, frame=frame)


def test_a_path_longer_than_the_cap_is_refused_before_its_poses_are_read():
    class Endless:                      # len() only: nothing per pose may be touched
        def __len__(self):
            return MAX_POSES + 1

        def __iter__(self):
            raise AssertionError('the poses were read')
    with pytest.raises(PathError, match=f'cap of {MAX_POSES}'):
        points_from_poses(Endless(), Endless(), Endless(), frame_id='odom',
                          expected_frame='odom')


def test_a_robot_anchored_path_is_moved_to_the_robots_pose():
    relative = poses([0.0, 1.0], [0.0, 0.0], theta=[0.0, 0.0])
    placed = place_at(relative, 2.0, 1.0, math.pi / 2)
    np.testing.assert_allclose(placed.x, [2.0, 2.0], atol=1e-15)
    np.testing.assert_allclose(placed.y, [1.0, 2.0], atol=1e-15)
    np.testing.assert_allclose(placed.theta, [math.pi / 2] * 2)
    with pytest.raises(PathError, match='not finite'):
        place_at(relative, math.nan, 0.0, 0.0)


def test_the_table_trajectory_runs_until_a_path_is_taken_at_a_tick():
    line = Trajectory(LINE)
    reference = TopicReference(line, LIMITS)
    assert reference.sample(0.7) == line.sample(0.7)
    reference.offer(poses([0.0, 3.0], [1.0, 1.0]))
    assert reference.pending and reference.sample(0.7) == line.sample(0.7)
    assert reference.switch(0.7) is not None and not reference.pending
    assert reference.switched_at == 0.7 and reference.switch(0.8) is None


@pytest.mark.parametrize('switch_at', [0.5, 2.0])
def test_an_untimed_replacement_is_spliced_in_continuously(switch_at):
    """Mid-motion at 0.4 m/s (and after braking) the reference keeps its state at t_k."""
    first = TopicReference(Trajectory(LINE), LIMITS)
    first.offer(poses([0.0, 1.5, 1.5], [0.0, 0.0, 1.5]))
    first.switch(0.0)
    old = first.sample(switch_at)
    first.offer(poses([old.x + 1.0, old.x + 1.0, old.x + 3.0],
                      [old.y, old.y - 2.0, old.y - 2.0]))
    first.switch(switch_at)
    new = first.sample(switch_at)
    assert math.hypot(new.x - old.x, new.y - old.y) <= SPLICE_AT_TICK['position']
    assert abs(new.theta - old.theta) <= SPLICE_AT_TICK['theta']
    assert abs(new.v - old.v) <= SPLICE_AT_TICK['v']
    assert old.v > 0.05                     # it was moving: the case the splice is for
    before = first.path.sample(0.0)         # ... and the trajectory went on to the new goal
    goal = first.sample(switch_at + first.path.duration + 1.0)
    assert before.v == pytest.approx(old.v) and (goal.x, goal.y) == pytest.approx(
        (old.x + 3.0, old.y - 2.0), abs=1e-9)


def test_a_timed_path_is_passed_at_its_stamps_from_the_tick_that_took_it():
    reference = TopicReference(Trajectory(LINE), LIMITS)
    reference.offer(poses([0.0, 1.0, 2.0, 3.0], [0.0, 0.5, 0.5, 0.0],
                          t=[0.0, 2.0, 4.0, 6.0]))
    reference.switch(1.25)
    for stamp, x in ((0.0, 0.0), (2.0, 1.0), (4.0, 2.0), (6.0, 3.0)):
        assert reference.sample(1.25 + stamp).x == pytest.approx(x, abs=1e-12)


def test_a_timed_path_that_stops_is_refused_on_arrival_and_the_current_one_kept():
    line = Trajectory(LINE)
    reference = TopicReference(line, LIMITS)
    with pytest.raises(PathError):
        reference.offer(poses([0.0, 1.0, 1.0 + 1e-9], [0.0, 0.0, 0.0], t=[0.0, 1.0, 2.0]))
    assert not reference.pending and reference.sample(3.0) == line.sample(3.0)


def test_a_refused_splice_keeps_the_current_path():
    line = Trajectory(LINE)
    reference = TopicReference(line, LIMITS)
    here = line.sample(1.0)
    reference.offer(poses([here.x, here.x + 0.01], [here.y, here.y]))    # inside the lead-in
    with pytest.raises(PathError, match='lead-in'):
        reference.switch(1.0)
    assert reference.path is None and reference.sample(1.5) == line.sample(1.5)


# --------------------------------------------------------------------------- over DDS
class Planner:
    """
    A planner and a sim clock written from the public interface only: topics, types, QoS.

    In its namespace: ``clock`` (reliable, transient-local; the node's ``/clock`` remapped to
    it), ``path`` (nav_msgs/Path: one transient-local publisher for the latched plan, one
    volatile, both reliable), ``odom`` (nav_msgs/Odometry, a pose for ``anchor: robot``),
    ``reference`` (nav_msgs/Odometry, read reliable).
    """

    def __init__(self, context, namespace):
        from nav_msgs.msg import Odometry, Path
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        import rclpy
        self.node = rclpy.create_node('test_planner', context=context, namespace=namespace)

        def qos(durability, depth):
            return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                              durability=durability)
        self.clock_pub = self.node.create_publisher(Clock, 'clock',
                                                    qos(DurabilityPolicy.TRANSIENT_LOCAL, 1))
        self.latched_pub = self.node.create_publisher(
            Path, 'path', qos(DurabilityPolicy.TRANSIENT_LOCAL, 1))
        self.volatile_pub = self.node.create_publisher(Path, 'path',
                                                       qos(DurabilityPolicy.VOLATILE, 1))
        self.odom_pub = self.node.create_publisher(Odometry, 'odom',
                                                   qos(DurabilityPolicy.VOLATILE, 10))
        self.references = {}          # stamp [ns] -> (x, y, θ, v, w)
        self.node.create_subscription(Odometry, 'reference', self._on_reference,
                                      qos(DurabilityPolicy.VOLATILE, 1000))

    def _on_reference(self, msg):
        q = msg.pose.pose.orientation
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        self.references[stamp] = (msg.pose.pose.position.x, msg.pose.pose.position.y,
                                  math.atan2(2.0 * (q.w * q.z + q.x * q.y),
                                             1.0 - 2.0 * (q.y * q.y + q.z * q.z)),
                                  msg.twist.twist.linear.x, msg.twist.twist.angular.z)

    def path(self, points, frame='odom', header_sec=0, times=None):
        from builtin_interfaces.msg import Time
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Path
        message = Path()
        message.header.frame_id = frame          # poses stamped zero: untimed, a planner's
        message.header.stamp = Time(sec=header_sec)
        for k, (x, y) in enumerate(points):
            pose = PoseStamped()
            pose.header.frame_id = frame
            if times is not None:                # timed: the header's stamp + times[k]
                pose.header.stamp = Time(sec=header_sec + times[k])
            pose.pose.position.x, pose.pose.position.y = x, y
            pose.pose.orientation.w = 1.0
            message.poses.append(pose)
        return message

    def odometry(self, x, y, yaw):
        from nav_msgs.msg import Odometry
        message = Odometry()
        message.header.frame_id, message.child_frame_id = 'odom', 'base_link'
        message.pose.pose.position.x, message.pose.pose.position.y = x, y
        message.pose.pose.orientation.z = math.sin(yaw / 2.0)
        message.pose.pose.orientation.w = math.cos(yaw / 2.0)
        return message

    def tick(self, executor, stamp_ns, timeout=5.0):
        """Publish one /clock and spin until the reference of that stamp arrived."""
        import time
        from builtin_interfaces.msg import Time
        from rosgraph_msgs.msg import Clock
        sec, nanosec = divmod(stamp_ns, 10**9)
        self.clock_pub.publish(Clock(clock=Time(sec=sec, nanosec=nanosec)))
        deadline = time.monotonic() + timeout
        while stamp_ns not in self.references:
            assert time.monotonic() < deadline, f'no reference for the tick {stamp_ns} ns'
            executor.spin_once(timeout_sec=0.01)


TICK_NS = 20_000_000                 # [ns] 50 Hz
FIRST = [(0.0, 0.0), (1.5, 0.0), (1.5, 1.0)]           # latched before the node starts
SECOND = [(1.5, 2.0), (0.0, 2.0)]                       # replaces it mid-run (volatile)
ELSEWHERE = [(5.0, 5.0), (6.0, 6.0)]                   # in frame 'map': refused
TIMED = [(0.0, 2.0), (-1.0, 2.0), (-2.0, 1.5)]          # a timed path at the end ...
TIMED_AT = [1, 2, 4]                     # ... its poses' stamps after the header's [s]
# The published reference is continuous: between ticks (20 ms) its position moves at most
# v_max·dt (+ rounding), its heading at most w_max·dt, its speed at most a_max·dt.
STEP_BOUND = {'position': LIMITS.v_max * 0.02 + 1e-9, 'theta': LIMITS.w_max * 0.02 + 1e-9,
              'v': LIMITS.a_max * 0.02 + 1e-9}


class Session:
    """The planner and one reference publisher in one process, on a private Context."""

    def __init__(self, namespace, **overrides):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from ismc_controller.ros.reference_node import ReferencePublisher
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.nodes = []
        self.planner = Planner(self.context, namespace)
        self.nodes.append(self.planner.node)
        self.first_path = overrides.pop('first_path', None)
        if self.first_path is not None:
            self.planner.latched_pub.publish(self.planner.path(self.first_path))
        overrides = dict({'kind': 'line', 'speed': 0.4, 'path_topic': True,
                          'lockstep': True, 'use_sim_time': True}, **overrides)
        # Each session has its own sim time: /clock remapped into its namespace (a latched
        # /clock of another session would otherwise be a tick of this one).
        self.nodes.append(ReferencePublisher(
            context=self.context, namespace=namespace,
            cli_args=['--ros-args', '-r', f'/clock:={namespace}/clock'],
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()]))
        self.executor = SingleThreadedExecutor(context=self.context)
        for node in self.nodes:
            self.executor.add_node(node)
        import time
        deadline = time.monotonic() + 10.0
        while self.planner.node.count_subscribers('clock') < 1 \
                or self.planner.node.count_subscribers('path') < 2:
            assert time.monotonic() < deadline, 'the reference publisher never subscribed'
            self.executor.spin_once(timeout_sec=0.01)
        self.stamp = 0

    def run_until(self, seconds):
        while self.stamp < seconds * 10**9:
            self.planner.tick(self.executor, self.stamp)
            self.stamp += TICK_NS

    def publish(self, publisher, message):
        publisher.publish(message)
        for _ in range(5):                # let it arrive before the next tick
            self.executor.spin_once(timeout_sec=0.01)

    def result(self):
        stamps = sorted(self.planner.references)
        return (np.array(stamps) * 1e-9,
                np.array([self.planner.references[s] for s in stamps]))

    def close(self):
        for node in self.nodes:
            node.destroy_node()
        self.context.try_shutdown()


@pytest.fixture(scope='module')
def topic_run():
    """One lock-step run: the latched path, a replacement at 3 s, a wrong frame at the end."""
    pytest.importorskip('rclpy')
    session = Session('/planned', first_path=FIRST)         # latched before the node exists
    try:
        planner, events = session.planner, {}
        session.run_until(3.0)                  # the latched path, taken at an early tick
        events['replaced'] = session.stamp
        session.publish(planner.volatile_pub, planner.path(SECOND))
        session.run_until(16.0)
        events['refused'] = session.stamp
        session.publish(planner.latched_pub, planner.path(ELSEWHERE, frame='map'))
        session.run_until(17.0)
        events['timed'] = session.stamp
        session.publish(planner.volatile_pub, planner.path(TIMED, header_sec=1000,
                                                           times=TIMED_AT))
        session.run_until(22.0)
        stamps, reference = session.result()
        yield {'stamps': stamps, 'reference': reference,
               'events': {k: v * 1e-9 for k, v in events.items()}}
    finally:
        session.close()


def polyline_distance(points, x, y):
    """Distance of (x, y) from a polyline."""
    best = math.inf
    for (ax, ay), (bx, by) in zip(points[:-1], points[1:]):
        dx, dy = bx - ax, by - ay
        f = min(max(((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy), 0.0), 1.0)
        best = min(best, math.hypot(ax + f * dx - x, ay + f * dy - y))
    return best


@pytest.mark.ros
def test_a_planners_latched_path_and_its_replacement_are_followed_to_the_goal(topic_run):
    t, reference = topic_run['stamps'], topic_run['reference']
    replaced = topic_run['events']['replaced']
    on_first = (t > 0.5) & (t < replaced)
    # the rounded corner (ρ = 0.5 m) leaves the polyline by ρ(√2 − 1) = 0.21 m at most
    assert max(polyline_distance(FIRST, x, y) for x, y in reference[on_first, :2]) < 0.22
    assert np.hypot(*reference[t < replaced][-1, :2]) > 1.0      # it went some way along
    at_goal = reference[np.searchsorted(t, topic_run['events']['refused']) - 1]
    np.testing.assert_allclose(at_goal[:2], SECOND[-1], atol=1e-6)
    assert at_goal[3] == 0.0


@pytest.mark.ros
def test_the_reference_stays_continuous_through_each_replacement(topic_run):
    reference = topic_run['reference']
    steps = {'position': np.hypot(*np.diff(reference[:, :2], axis=0).T),
             'theta': np.abs(np.diff(reference[:, 2])),
             'v': np.abs(np.diff(reference[:, 3]))}
    steps['theta'] = np.minimum(steps['theta'], 2 * math.pi - steps['theta'])
    untimed = topic_run['stamps'][1:] < topic_run['events']['timed']   # the timed: as given
    for key, bound in STEP_BOUND.items():
        steps[key] = steps[key][untimed]
        assert steps[key].max() <= bound, f'{key}: {steps[key].max():.3g} > {bound:g}'
    t = topic_run['stamps']
    k = int(np.searchsorted(t, topic_run['events']['replaced']))
    assert reference[k - 1, 3] > 0.1, 'the replacement must come mid-motion'


@pytest.mark.ros
def test_a_path_in_another_frame_is_refused_over_dds_and_the_current_one_kept(topic_run):
    t, reference = topic_run['stamps'], topic_run['reference']
    events = topic_run['events']
    after = reference[(t >= events['refused']) & (t < events['timed'])]
    assert after.shape[0] >= 40
    np.testing.assert_allclose(after[:, :2], np.tile(SECOND[-1], (after.shape[0], 1)),
                               atol=1e-6)


@pytest.mark.ros
def test_a_timed_path_is_passed_at_its_stamps_from_the_tick_after_it_came(topic_run):
    t, reference = topic_run['stamps'], topic_run['reference']
    k = int(np.searchsorted(t, topic_run['events']['timed']))   # the first tick after it
    for (x, y), at in zip(TIMED, TIMED_AT):
        np.testing.assert_allclose(reference[k + round(at / 0.02), :2], (x, y), atol=1e-9)


@pytest.mark.ros
def test_a_robot_anchored_path_starts_from_the_last_odometry_and_waits_for_one():
    pytest.importorskip('rclpy')
    session = Session('/anchored', anchor='robot')
    try:
        planner = session.planner
        session.publish(planner.latched_pub, planner.path([(0.0, 0.0), (3.0, 0.0)]))
        session.run_until(3.0)                  # no odometry yet: refused, the line goes on
        line = Trajectory(LINE)                 # (taken, it would speed up to v_max)
        _, before = session.result()
        np.testing.assert_allclose(before[-1, :2], line.sample(2.98)[:2], atol=1e-12)
        session.publish(planner.odom_pub, planner.odometry(1.0, 2.0, math.pi / 2))
        session.publish(planner.volatile_pub, planner.path([(0.0, 0.0), (2.0, 0.0)]))
        session.run_until(24.0)
        _, reference = session.result()
        # the path's (2, 0), ahead of the robot at (1, 2) heading +y, is (1, 4) in odom
        np.testing.assert_allclose(reference[-1, :2], (1.0, 4.0), atol=1e-6)
    finally:
        session.close()
