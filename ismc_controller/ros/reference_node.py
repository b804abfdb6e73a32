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
The reference-trajectory publisher: qr(t) and ur(t) of :mod:`ismc_controller.core.trajectories`.

Publishes
  ``reference`` (nav_msgs/Odometry): pose = qr(t) in ``frame_id``, twist = (vr, wr);
  ``reference_path`` (nav_msgs/Path, transient-local; each pose stamped on the run's clock
  at the time the reference passes it): an analytic curve over ``path_duration``,
  re-published every quarter ``path_duration`` from a quarter behind the present (the path
  ahead of the laws that look ahead); a ``kind: path`` once, over the whole timed path, its
  first pose to its goal, the last pose the goal also off the ``path_resolution`` grid; with
  ``path_topic``, each path taken (and, with an analytic table, nothing before the first:
  the table's curve has no goal).
Subscribes
  ``/clock`` (rosgraph_msgs/Clock; lock-step): one reference per tick, for the tick's time;
  ``odom`` (nav_msgs/Odometry; real time): its first message only, reliable;
  with ``path_topic`` and ``anchor: robot`` also every message (the robot's pose);
  ``path`` (nav_msgs/Path; only with ``path_topic``; reliable, depth 1, by two readers:
  transient-local, so a latched plan is received, and volatile, which a volatile publisher
  matches; a message that comes through both is taken once.  DDS reports the pair that
  cannot match, the transient-local reader and a volatile writer: rclpy logs one
  "incompatible QoS" warning per such writer, which is expected): paths that replace the
  reference (:class:`~ismc_controller.system.references.TopicReference`).

The trajectory is :func:`ismc_controller.system.references.build_trajectory`'s, as in the
ROS-free simulation: a ``kind: path`` reads and times ``path_file`` at start-up (a file that
cannot be read or timed stops the node with the file's error).

A path from ``path`` must be in ``frame_id`` (no tf: another frame is refused with a log
naming both); its stamps relative to its header stamp are its times (all equal: untimed,
timed under the node's ``path.*`` limits).  It is checked on arrival
(:func:`~ismc_controller.core.path_input.points_from_poses`) and taken at the next tick t_k:
untimed, spliced in from the reference at t_k (continuous); timed, its header stamp is t_k
(before its first pose's time the reference holds that pose at rest).
In lock-step t_k is the sim time of the first /clock tick after its arrival, so the path's
t = 0 is that tick.  A refused path logs one error and keeps the current one.  With
``anchor: robot`` its coordinates are relative to the pose of the last odometry the node had
on arrival (none yet: refused).

Time: in lock-step, t is the tick's sim time (the plant's clock starts at 0).  In real time,
the reference is published at ``publish_rate`` on the node clock and t = 0 at the stamp of the
first odometry.  Before that, once the ``odom`` reader has matched a writer on this side, qr(0)
*at rest* (twist zero) stamped 0 — "ready, not started", which the controller does not track.
``ismc_run`` counts this reader among the ``odom`` readers the real-time plant waits for, so
the plant's first odometry, t = 0, reaches it (matching is per side: uncounted, the reader
matched 2–3 s after the plant's start in some real-time fleet runs, and the trajectory
started late).
"""

from __future__ import annotations

import dataclasses
import hashlib
from typing import Optional

from geometry_msgs.msg import PoseStamped
from ismc_controller.core.geometry import planar_yaw, yaw_to_quaternion
from ismc_controller.core.node_params import ReferenceNodeParams
from ismc_controller.core.path_input import (check_pose_count, PathError, place_at,
                                             points_from_poses)
from ismc_controller.core.path_supervisor import reference_path_times
from ismc_controller.core.timing import period_nanoseconds, seconds
from ismc_controller.core.trajectories import TrajectoryParams
from ismc_controller.ros import wire
from ismc_controller.ros.conversions import clock_reader, ns_to_stamp
from ismc_controller.ros.node_main import collect_due, exit_process, node_help, run_node
from ismc_controller.ros.own_bag import OwnBagNode
from ismc_controller.ros.parameters import ParameterTables
from ismc_controller.ros.qos import clock_subscription_qos, to_rclpy, topic_qos
from ismc_controller.ros.time_source import read_clock_raw
from ismc_controller.ros.viewer_tap import ViewerTap
from ismc_controller.system import contract
from ismc_controller.system.references import build_trajectory, TopicReference
from ismc_controller.system.registry import node_tables
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock as RclpyClock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock


class ReferencePublisher(OwnBagNode, Node):
    """Publishes the reference trajectory; thin adapter over ``build_trajectory``'s."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, build the trajectory, start publishing."""
        super().__init__('reference_publisher', **kwargs)
        read_clock_raw(self)  # /clock read from its bytes (ros/time_source.py)
        self._now_ns = clock_reader(self.get_clock())  # [ns] this node's clock now
        self._parameter_tables = ParameterTables(self, node_tables('reference_publisher'))
        self._options: ReferenceNodeParams = self._parameter_tables.get(ReferenceNodeParams)
        self.open_own_bag(self._options.own_bag)
        trajectory_params = self._parameter_tables.get(TrajectoryParams)
        self._trajectory = build_trajectory(trajectory_params)
        self._topic_reference = None     # with path_topic: the paths from `path`
        self._robot_pose = None          # anchor robot: (x, y, θ) of the last odometry
        if self._options.path_topic:
            self._topic_reference = TopicReference(self._trajectory,
                                                   trajectory_params.path_timing())
            # Two readers: a transient-local one receives a latched plan, but DDS does not
            # match it with a volatile writer (a transient-local request is not met by a
            # volatile offer), so a volatile reader takes those.  A transient-local writer
            # matches both: its message arrives twice and the second copy is dropped (the
            # same bytes as the last path received).
            self._last_path_digest = None
            for durability in ('transient_local', 'volatile'):
                self.create_subscription(
                    Path, contract.PLAN, self._on_path_bytes,
                    to_rclpy(dataclasses.replace(contract.PATH_QOS, durability=durability)),
                    raw=True)
            if self._options.anchor == 'robot':
                self.create_subscription(Odometry, contract.ODOM, self._on_odom_pose,
                                         to_rclpy(contract.STATE_QOS), raw=True)
        self._reference_pub = self.create_publisher(Odometry, contract.REFERENCE,
                                                    topic_qos(contract.REFERENCE))
        self._path_pub = self.create_publisher(Path, contract.REFERENCE_PATH,
                                               topic_qos(contract.REFERENCE_PATH))
        # Published as CDR bytes (ros/wire.py: a fifth of the CPU of an rclpy message).
        self._writer = wire.OdometryWriter(self._options.frame_id, self._options.child_frame_id)
        self._tap = ViewerTap(self, Odometry, contract.REFERENCE)  # for viewers, decimated
        self._origin_ns = None
        self._last_tick_ns = None
        self.published = 0
        # The reference time of the preview last published (an analytic curve's preview is
        # re-published every quarter path_duration: the path ahead of a law that looks ahead
        # never runs out).  In real time the first one's stamps cannot be
        # on the run's clock yet (t = 0 is the first odometry): it is re-published then.
        self._preview_t: Optional[float] = 0.0 if self._options.lockstep else None
        if self._trajectory.path is not None or not self._options.path_topic:
            # (With path_topic and an analytic table, nothing until a path is taken: a
            # controller with path_following takes reference_path for the path to its goal,
            # which a preview of the table's curve is not.)
            self._publish_path()
        self._clock_subscription = None
        self._odom_subscription = None
        if self._options.lockstep:
            # Subscribe /clock as its publisher offers it, once one is seen (a simulator
            # bridge offers reliable + volatile, `ros2 bag play --clock` best effort, the
            # plant reliable + transient-local): a fixed request would match none of some.
            # (A wall-clock timer: on sim time it would wait for the /clock it looks for.)
            self._clock_probe = self.create_timer(
                0.02, self._subscribe_clock, clock=RclpyClock(clock_type=ClockType.STEADY_TIME))
        else:
            # t = 0 at the stamp of the first odometry: the plant's start, as in lock-step.
            # (Counting from this node's own first tick started the trajectory 3–7 s before
            # the robot, so each run began from another, often large, initial error.)
            # Reliable, depth 1 (the loop's readers of odom are best effort in real time: this
            # one wants the *first* sample, not the newest).
            self._odom_subscription = self.create_subscription(
                Odometry, contract.ODOM, self._on_first_odom,
                to_rclpy(dataclasses.replace(contract.STATE_QOS, depth=1)), raw=True)
            self.create_timer(1.0 / self._options.publish_rate, self._on_timer)
        timing = ('lock-step on /clock' if self._options.lockstep
                  else f'{self._options.publish_rate:g} Hz')
        timed_path = self._trajectory.path
        kind = self._trajectory.params.kind if timed_path is None else (
            f'path {self._trajectory.params.path_file} ({timed_path.length:.2f} m in '
            f'{timed_path.duration:.2f} s)')
        self.get_logger().info(f'reference {kind}, {timing}')

    def _publish_at(self, stamp_ns: int, t: float, at_rest: bool = False) -> None:
        if self._topic_reference is None:
            sample = self._trajectory.sample(t)
        else:
            if not at_rest and self._topic_reference.pending:
                self._switch_path(stamp_ns, t)
            sample = self._topic_reference.sample(t)
        v, w = (0.0, 0.0) if at_rest else (sample.v, sample.w)
        data = self._writer.pack(stamp_ns, sample.x, sample.y, sample.theta, v, w)
        self._reference_pub.publish(data)
        self._tap.offer(data)
        self.published += 1
        if not at_rest:
            self._refresh_preview(stamp_ns, t)
        collect_due()   # the step's output is out: a due collection delays nothing of it

    def _on_clock(self, data: bytes) -> None:
        try:
            stamp_ns = wire.read_clock(data)
        except ValueError as exc:
            self.get_logger().warning(f'/clock message refused: {exc}',
                                      throttle_duration_sec=1.0)
            return
        if self._last_tick_ns is not None and stamp_ns < self._last_tick_ns:
            self.get_logger().warning('clock jumped back: reference restarts at that time')
        if stamp_ns == self._last_tick_ns:
            return  # a repeated tick needs no second reference
        self._last_tick_ns = stamp_ns
        self._publish_at(stamp_ns, seconds(stamp_ns))

    def _subscribe_clock(self) -> None:
        offered = [info.qos_profile for info in
                   self.get_publishers_info_by_topic(self.resolve_topic_name(contract.CLOCK))]
        if not offered:
            return
        self._clock_probe.cancel()
        self.destroy_timer(self._clock_probe)
        qos = clock_subscription_qos(offered)
        self._clock_subscription = self.create_subscription(Clock, contract.CLOCK,
                                                            self._on_clock, qos, raw=True)
        self.get_logger().info(f'/clock subscribed {qos.reliability.name.lower()}, '
                               f'{qos.durability.name.lower()} (as its publisher offers)')

    def _on_first_odom(self, data: bytes) -> None:
        if self._origin_ns is not None:
            return
        try:
            stamp_ns = wire.read_odometry(data).stamp
        except ValueError as exc:
            self.get_logger().warning(f'odometry refused: {exc}', throttle_duration_sec=1.0)
            return
        self._origin_ns = stamp_ns
        self.get_logger().info('odometry started: reference t = 0 at its first stamp')
        self._publish_at(stamp_ns, 0.0)
        # One message was all it needed: do not pay for odometry at the control rate.
        self.destroy_subscription(self._odom_subscription)
        self._odom_subscription = None

    def _on_timer(self) -> None:
        if self._origin_ns is None:
            # No odometry yet: the trajectory has not started.  Once this node's odometry
            # reader has matched a writer (on its own side), say so with qr(0) at rest,
            # stamped 0 ("ready, not started": a real-time stamp is never 0; the controller
            # does not track it): the controller sends its first command only after one came,
            # and a simulated plant starts on that command, so the plant's first odometry
            # (t = 0) reaches this reader.  Before, the match on this side came 2-3 s after
            # the plant's start in some real-time fleet runs, and the trajectory with it.
            if self._odom_subscription is not None \
                    and self._odom_subscription.get_publisher_count() >= 1:
                self._publish_at(0, 0.0, at_rest=True)
            return
        now_ns = self._now_ns()
        if now_ns < self._origin_ns:
            self.get_logger().warning('clock jumped back: reference restarts at that time')
            self._origin_ns = now_ns
        self._publish_at(now_ns, seconds(now_ns - self._origin_ns))

    def _publish_path(self) -> None:
        timed_path = self._trajectory.path
        step_ns = period_nanoseconds(1.0 / self._options.path_resolution)
        if timed_path is None:   # an analytic curve: a preview over path_duration
            count = int(self._options.path_duration * 1e9 // step_ns) + 1
            times_ns = [k * step_ns for k in range(count)]
        else:                    # a path: to its goal, the last pose
            times_ns = reference_path_times(timed_path.duration, step_ns).tolist()
        self._path_pub.publish(self._path_message(
            self.get_clock().now().nanoseconds, 0, times_ns,
            lambda t_ns: self._trajectory.sample(seconds(t_ns))))

    def _refresh_preview(self, stamp_ns: int, t: float) -> None:
        """
        Re-publish an analytic curve's preview once a quarter of ``path_duration`` has passed.

        Each preview covers [t − D/4, t + 3D/4] (D = ``path_duration``, from t = 0 at most)
        on the grid of ``path_resolution`` counted from the trajectory's t = 0, the first
        preview's grid: where two previews overlap their poses are the same samples, so a
        law reading the path within D/4 behind and D/2 ahead sees the same path whichever of
        the two it has (the ROS-free loop reads that grid: system/simulation.py).
        """
        duration = self._options.path_duration
        if self._trajectory.path is not None or self._topic_reference is not None \
                or duration <= 0.0:
            return      # a path (from a file or the topic) is published whole, once
        if self._preview_t is not None and t < self._preview_t + duration / 4:
            return
        self._preview_t = t
        step_ns = period_nanoseconds(1.0 / self._options.path_resolution)
        t_ns = round(t * 1e9)
        first_ns = max(0, (t_ns - round(duration * 1e9 / 4)) // step_ns * step_ns)
        count = int(duration * 1e9 // step_ns) + 1
        self._path_pub.publish(self._path_message(
            stamp_ns, stamp_ns - t_ns + first_ns, [k * step_ns for k in range(count)],
            lambda offset_ns: self._trajectory.sample(seconds(first_ns + offset_ns))))

    def _path_message(self, header_ns: int, start_ns: int, times_ns, sample) -> Path:
        """Return a ``reference_path``: a pose at each time from ``start_ns``, its sample."""
        message = Path()
        message.header.frame_id = self._options.frame_id
        message.header.stamp = ns_to_stamp(header_ns)
        for t_ns in times_ns:
            point = sample(t_ns)
            pose = PoseStamped()
            pose.header.frame_id = self._options.frame_id
            pose.header.stamp = ns_to_stamp(start_ns + t_ns)
            pose.pose.position.x, pose.pose.position.y = point.x, point.y
            q = pose.pose.orientation
            q.x, q.y, q.z, q.w = yaw_to_quaternion(point.theta)
            message.poses.append(pose)
        return message

    def _on_path_bytes(self, data: bytes) -> None:
        digest = hashlib.blake2b(data, digest_size=16).digest()
        if digest == self._last_path_digest:
            return          # the same message through the other reader (see __init__)
        self._last_path_digest = digest
        try:
            message = deserialize_message(data, Path)
        except Exception as exc:   # noqa: B902 (rclpy raises its own error types)
            self.get_logger().error(f'path refused, the current one kept: not a '
                                    f'nav_msgs/Path ({exc})')
            return
        self._on_path(message)

    def _on_path(self, message: Path) -> None:
        header_ns = message.header.stamp.sec * 1_000_000_000 + message.header.stamp.nanosec
        source = f'path on {self.resolve_topic_name(contract.PLAN)}'
        try:
            check_pose_count(len(message.poses), source=source)
            poses = message.poses
            stamps = [seconds(p.header.stamp.sec * 1_000_000_000 + p.header.stamp.nanosec
                              - header_ns) for p in poses]
            xs = [p.pose.position.x for p in poses]
            ys = [p.pose.position.y for p in poses]
            yaws = [planar_yaw(p.pose.orientation.x, p.pose.orientation.y,
                               p.pose.orientation.z, p.pose.orientation.w) for p in poses]
            points = points_from_poses(xs, ys, stamps, yaws, frame_id=message.header.frame_id,
                                       expected_frame=self._options.frame_id, source=source)
            if self._options.anchor == 'robot':
                if self._robot_pose is None:
                    raise PathError(f'{source}: anchor robot, but no odometry has arrived '
                                    'yet: the robot pose is unknown')
                points = place_at(points, *self._robot_pose)
            self._topic_reference.offer(points)
        except PathError as exc:
            self.get_logger().error(f'path refused, the current one kept: {exc}')
            return
        self.get_logger().info(f'{source}: {len(points.x)} poses, '
                               f'{"timed" if points.timed else "untimed"}; taken at the next '
                               'tick')

    def _on_odom_pose(self, data: bytes) -> None:
        try:
            odometry = wire.read_odometry(data)
        except ValueError as exc:
            self.get_logger().warning(f'odometry refused: {exc}', throttle_duration_sec=1.0)
            return
        self._robot_pose = (odometry.x, odometry.y,
                            planar_yaw(odometry.qx, odometry.qy, odometry.qz, odometry.qw))

    def _switch_path(self, stamp_ns: int, t: float) -> None:
        try:
            path = self._topic_reference.switch(t)
        except PathError as exc:
            self.get_logger().error(f'path refused, the current one kept: {exc}')
            return
        self.get_logger().info(f'following the path from t = {t:.6g} s: {path.length:.2f} m '
                               f'in {path.duration:.2f} s')
        self._publish_topic_path(stamp_ns, path)

    def _publish_topic_path(self, stamp_ns: int, path) -> None:
        """Publish ``reference_path`` of an accepted topic path, stamped from its tick."""
        step_ns = period_nanoseconds(1.0 / self._options.path_resolution)
        start_ns = stamp_ns + round(path.start_time * 1e9)   # its first pose (timed: ≥ t_k)
        self._path_pub.publish(self._path_message(
            stamp_ns, start_ns, reference_path_times(path.duration, step_ns).tolist(),
            lambda t_ns: path.sample(path.start_time + seconds(t_ns))))

    def on_shutdown(self) -> None:
        """Nothing to stop: the reference carries no command."""


HELP = ('Publishes the reference trajectory qr(t), ur(t) (circle (45), figure-eight, line, or '
        "a path file timed under the base's limits) "
        'on reference, and the path on reference_path; in lock-step one reference per /clock '
        'tick.')


def main(args=None) -> int:
    """Entry point of ``ros2 run ismc_controller reference_publisher``."""
    return run_node(ReferencePublisher, args,
                    help_text=lambda: node_help('reference_publisher', HELP))


if __name__ == '__main__':
    exit_process(main())
