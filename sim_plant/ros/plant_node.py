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
The simulated unicycle node: integrates eq. (33) and publishes odometry (and /clock).

Thin adapter over :mod:`sim_plant.model` and :mod:`sim_plant.disturbances`.

Subscribes ``cmd_vel`` (geometry_msgs/Twist, or TwistStamped when ``use_stamped_cmd_vel``).
Publishes ``odom`` (nav_msgs/Odometry: pose in ``odom_frame_id``, true body twist
(v + p1, p2, w + p3) in ``base_frame_id``, REP 105), ``sim_plant/disturbance``
(Vector3Stamped: p1, p2, p3 as applied at the stamp), ``/clock`` in lock-step, in real time
``sim_plant/applied_cmd`` (TwistStamped: the command in force from the stamp on, published
at each tick — or at each arrival with ``command_latch: arrival``), and ``/diagnostics``.

With the wheel layer on (``wheels.enabled``, :mod:`sim_plant.wheels`) the command drives two
wheels with their limits and slip, ``odom`` carries the encoder odometry (pose and twist as
estimated from the ticks; or the true pose with ``wheels.odometry_source: ground_truth``),
``ground_truth`` (nav_msgs/Odometry) the true pose and body twist, and ``joint_states``
(sensor_msgs/JointState) the wheels' encoder positions [rad] and speeds [rad/s] under the
joint names ``wheels.left_joint_name`` / ``wheels.right_joint_name``; ``sim_plant/disturbance``
is p as applied (slip and skid mapped onto p1, p2, p3).

Lock-step (``lockstep``, default): the plant owns the clock.  Step k publishes ``/clock`` = t_k,
then ``odom`` at t_k, and waits for the command; with it, it integrates to t_{k+1} (RK4
substeps, command held) and publishes step k + 1.  Which command answers step k: with
TwistStamped, the one stamped t_k (late or repeated ones are ignored); with Twist, the first
one received after step k was published.  No command within ``lockstep_timeout`` (wall clock):
the step proceeds with the held (or zero) command and counts as missed.  Before step 0 the
plant waits (up to ``start_timeout``) until something subscribes ``odom`` and ``/clock`` and
publishes ``cmd_vel``, and, if ``start_gate`` names a file, until that file exists (``ismc_run``
starts the plant's process beside its peers, so that its start-up and discovery overlap
theirs, and opens the gate once its monitor and recorder have matched them).  The run ends
after step N = duration·odom_rate has been answered.

Real time (``lockstep: false``): once the same peers are there (or ``start_timeout`` passed),
a timer at ``odom_rate`` on the node clock integrates over the elapsed time and publishes
odometry stamped now.  ``command_latch: tick`` (default): the newest command received takes
effect at the next tick and is held until the one after, as a ros2_control base samples
``cmd_vel`` once per update cycle (the delay is then a whole number of periods, which the
controller predicts, :mod:`ismc_controller.core.latency`); the odometry's twist is the one in
force from its stamp on.  ``arrival``: a command takes effect when it arrives (the state is
integrated up to that moment with the previous one).  A command older than
``cmd_timeout`` (default 0.5 s, as diff_drive_controller's ``cmd_vel_timeout``; 0 = off)
brings the robot to rest: a controller that died without a last zero command (SIGKILL, a
crash) does not leave the robot driving on its last command.

The loop's latency, seen from the robot: in real time the plant counts, for each odometry it
publishes, the time until the first command that arrives after it (:class:`LatencyHistogram`,
10-µs bins, constant memory) and reports p50 / p99 / max in its ``run finished`` line and in
``/diagnostics`` at shutdown.  Measured here, in the plant's own process under ``SCHED_FIFO``,
it is free of an observer's scheduling (the run monitor, on the normal scheduler, sees the
same pairs later).

A command with NaN/Inf is refused and counted; the held command stays in force.
"""

from __future__ import annotations

import math
import os
import re
import time
from typing import Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from ismc_controller.core.timing import (LatencyHistogram, period_nanoseconds, seconds,
                                         step_count)
from ismc_controller.ros import wire
from ismc_controller.ros.conversions import (clock_reader, diagnostic_array, ns_to_stamp, OK,
                                             WARN)
from ismc_controller.ros.node_main import collect_due, exit_process, node_help, run_node
from ismc_controller.ros.own_bag import OwnBagNode
from ismc_controller.ros.parameters import ParameterTables
from ismc_controller.ros.qos import reader_qos, topic_qos
from ismc_controller.ros.time_source import read_clock_raw
from ismc_controller.ros.viewer_tap import ViewerTap
from ismc_controller.system import contract
from ismc_controller.system.registry import node_tables
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RclpyClock, ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from sim_plant import wheels
from sim_plant.disturbances import DisturbanceModel, DisturbanceParams
from sim_plant.model import PlantParams
from sim_plant.params import PlantNodeParams
from sim_plant.wheels import WheelParams


#: The figures of the plant's ``run finished`` line (:func:`run_report`, its one reader).
_FINISHED = re.compile(r'run finished: (?P<steps>\d+) steps, .*? in (?P<wall>[\d.]+) s wall')
_PERIODS = re.compile(r'(?P<within>[\d.]+) % of the odometry periods within 10 %')
_LATENCY = re.compile(r'odometry → command at the plant p50 (?P<p50>[\d.]+) ms, '
                      r'p99 (?P<p99>[\d.]+) ms, max (?P<max>[\d.]+) ms '
                      r'\((?P<count>\d+) commands\)')


def run_report(line: str) -> dict:
    """
    Return the figures of a plant's ``run finished`` log line.

    :return: ``steps`` and ``wall_seconds`` (from step 0 to the last); in real time also
        ``periods_within_10_percent`` (share) and, once a command came, ``latency_p50`` /
        ``latency_p99`` / ``latency_max`` [s] and ``latency_count``; {} if the line is not one.
    """
    finished = _FINISHED.search(line)
    if finished is None:
        return {}
    figures = {'steps': int(finished['steps']), 'wall_seconds': float(finished['wall'])}
    periods = _PERIODS.search(line)
    if periods is not None:
        figures['periods_within_10_percent'] = float(periods['within']) / 100.0
    latency = _LATENCY.search(line)
    if latency is not None:
        figures.update(latency_p50=float(latency['p50']) * 1e-3,
                       latency_p99=float(latency['p99']) * 1e-3,
                       latency_max=float(latency['max']) * 1e-3,
                       latency_count=int(latency['count']))
    return figures


class SimPlantNode(OwnBagNode, Node):
    """ROS adapter of the unicycle model."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, set the initial state, start (or wait to start) the run."""
        super().__init__('sim_plant', **kwargs)
        read_clock_raw(self)  # /clock read from its bytes (ros/time_source.py)
        self._now_ns = clock_reader(self.get_clock())  # [ns] this node's clock now
        self._parameter_tables = ParameterTables(
            self, node_tables('sim_plant'), on_change=self._on_parameters)
        self.params: PlantParams = self._parameter_tables.get(PlantParams)
        self._options: PlantNodeParams = self._parameter_tables.get(PlantNodeParams)
        self.open_own_bag(self._options.own_bag)
        self._disturbance = DisturbanceModel(self._parameter_tables.get(DisturbanceParams))
        self.state: Tuple[float, float, float] = (
            self.params.initial_x, self.params.initial_y, self.params.initial_theta)
        self._period_ns = period_nanoseconds(self.params.odom_rate)
        self._wheels: WheelParams = self._parameter_tables.get(WheelParams)
        self._drive = wheels.initial_state(self.state)
        self._steps = step_count(self.params.duration, self._period_ns) \
            if self.params.duration > 0.0 else None
        self._step = 0
        self._held = (0.0, 0.0)
        self._received = (0.0, 0.0)    # real time, command_latch tick: latched at the next tick
        self._last_cmd_receipt: Optional[int] = None
        # Real time: odometry → the first command after it, at the plant.
        self.latency = LatencyHistogram()
        self._unanswered_odom: Optional[int] = None
        self._resting = False
        self._awaiting = False
        self._waiting_since = 0.0
        self.finished = False
        self.started = False
        self.counters = {'steps': 0, 'missed_steps': 0, 'rejected_commands': 0,
                         'ignored_commands': 0, 'off_rate_periods': 0}
        self.exit_code = 0
        self._wall_start: Optional[float] = None
        self.wall_time: Optional[float] = None

        self._created = time.monotonic()
        stamped = self._options.use_stamped_cmd_vel
        self._cmd_type = TwistStamped if stamped else Twist
        self._odom_pub = self.create_publisher(Odometry, contract.ODOM,
                                               topic_qos(contract.ODOM))
        self._disturbance_pub = self.create_publisher(Vector3Stamped, contract.DISTURBANCE,
                                                      topic_qos(contract.DISTURBANCE))
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                                      topic_qos(contract.DIAGNOSTICS))
        self._cmd_subscription = self.create_subscription(
            self._cmd_type, contract.CMD_VEL, self._on_cmd,
            reader_qos(contract.CMD_VEL, self._options.lockstep), raw=True)
        # The loop's messages as CDR bytes (ros/wire.py: a fifth of the CPU of rclpy's
        # message objects); the types on the wire are the same.
        self._read_cmd = wire.read_twist_stamped if stamped else wire.read_twist
        self._odom_writer = wire.OdometryWriter(self._options.odom_frame_id,
                                                self._options.base_frame_id)
        self._vector_writer = wire.Vector3StampedWriter(self._options.base_frame_id)
        self._stamped_writer = wire.TwistStampedWriter(self._options.base_frame_id)
        # Decimated copies for viewers (ros/viewer_tap.py): a viewer is no reader of the loop.
        self._taps = {name: ViewerTap(self, kind, name) for name, kind in (
            (contract.ODOM, Odometry), (contract.DISTURBANCE, Vector3Stamped))}
        if self._wheels.enabled:
            self._ground_truth_pub = self.create_publisher(
                Odometry, contract.GROUND_TRUTH, topic_qos(contract.GROUND_TRUTH))
            self._joint_states_pub = self.create_publisher(
                JointState, contract.JOINT_STATES, topic_qos(contract.JOINT_STATES))
            self._taps[contract.GROUND_TRUTH] = ViewerTap(self, Odometry,
                                                          contract.GROUND_TRUTH)
            self._joint_states = JointState()
            self._joint_states.name = [self._wheels.left_joint_name,
                                       self._wheels.right_joint_name]
        if self._options.lockstep:
            self._clock_pub = self.create_publisher(Clock, contract.CLOCK,
                                                    topic_qos(contract.CLOCK))
            steady = RclpyClock(clock_type=ClockType.STEADY_TIME)
            poll = min(0.01, self._options.lockstep_timeout / 10.0)
            self.create_timer(poll, self._on_lockstep_timer, clock=steady)
            self.create_timer(1.0, self._publish_diagnostics, clock=steady)
        else:
            self._applied_pub = self.create_publisher(TwistStamped, contract.APPLIED_CMD,
                                                      topic_qos(contract.APPLIED_CMD))
            self._taps[contract.APPLIED_CMD] = ViewerTap(self, TwistStamped,
                                                         contract.APPLIED_CMD)
            self._last_tick_ns: Optional[int] = None
            self._origin_ns: Optional[int] = None
            self.create_timer(1.0 / self.params.odom_rate, self._on_realtime_timer)
            self.create_timer(1.0, self._publish_diagnostics)
        mode = 'lock-step' if self._options.lockstep else 'real time'
        self.get_logger().info(
            f'plant at ({self.state[0]:g} m, {self.state[1]:g} m, {self.state[2]:g} rad), '
            f'{mode} at {self.params.odom_rate:g} Hz, disturbance '
            f'{self._disturbance.params.mode}, duration '
            f'{self.params.duration:g} s' + (' (until shut down)' if self._steps is None else ''))

    def _on_parameters(self, changed) -> None:
        if DisturbanceParams in changed:
            self._disturbance = DisturbanceModel(changed[DisturbanceParams])

    # ------------------------------------------------------------------------------ commands
    def _on_cmd(self, data: bytes) -> None:
        try:
            msg = self._read_cmd(data)
        except ValueError as exc:
            self.counters['rejected_commands'] += 1
            self.get_logger().warning(f'command refused: {exc}', throttle_duration_sec=1.0)
            if self._options.lockstep and self._awaiting and self._cmd_type is Twist:
                self._advance(self._held)  # as for a NaN: the step was answered, unusably
            # (A TwistStamped without a readable stamp answers no known step: the step's
            # timeout decides.)
            return
        command = (msg.vx, msg.wz)
        if not all(math.isfinite(c) for c in command):
            self.counters['rejected_commands'] += 1
            self.get_logger().warning(f'command refused (not finite): {command!r}',
                                      throttle_duration_sec=1.0)
            if self._options.lockstep and self._awaiting and self._answers_step(msg):
                self._advance(self._held)  # the step was answered, with an unusable value
            return
        if not self._options.lockstep:
            if self._options.command_latch == 'arrival':
                # The wheels react when the command arrives: integrate up to now with the old
                # command first.
                now = self._now_ns()
                self._advance_real_time(now)
                self._held = command
                if self._last_tick_ns is not None:
                    self._publish_applied(now, command)
            else:
                # Latched at the next tick, as a ros2_control base reads cmd_vel once per
                # update cycle: the delay is a whole number of periods, not a random one.
                self._received = command
            self._last_cmd_receipt = self._now_ns()
            if self._unanswered_odom is not None:
                self.latency.add(self._last_cmd_receipt - self._unanswered_odom)
                self._unanswered_odom = None
            if self._resting:
                self._resting = False
                self.get_logger().info('commands are back')
            return
        if not self._awaiting or not self._answers_step(msg):
            self.counters['ignored_commands'] += 1
            return
        self._held = command
        self._advance(command)

    def _answers_step(self, msg: wire.TwistFields) -> bool:
        if self._cmd_type is TwistStamped:
            return msg.stamp == self._step * self._period_ns
        return True

    # ----------------------------------------------------------------------------- lock-step
    def _on_lockstep_timer(self) -> None:
        if self.finished:
            return
        if not self.started:
            if not self._peers_ready():
                return
            self.started = True
            self._wall_start = time.monotonic()
            self.get_logger().info(f'lock-step run starts: its peers were there after '
                                   f'{self._wall_start - self._created:.1f} s')
            self._publish_step()
            return
        if self._awaiting:
            limit = self._options.start_timeout if self._step == 0 \
                else self._options.lockstep_timeout
            if time.monotonic() - self._waiting_since > limit:
                self.counters['missed_steps'] += 1
                command = self._held if self._options.missed_command_policy == 'hold' \
                    else (0.0, 0.0)
                self.get_logger().warning(
                    f'no command for step {self._step} within {limit:g} s: proceeding with '
                    f'the {self._options.missed_command_policy} command '
                    f'({self.counters["missed_steps"]} missed)', throttle_duration_sec=1.0)
                self._held = command
                self._advance(command)

    def _integrate(self, command: Tuple[float, float], t0: float, dt: float) -> None:
        """Advance the state; a command so large that the state would overflow is refused."""
        drive = wheels.step(self._wheels, self._drive, command, t0, dt, self._disturbance,
                            self.params.integration_step)
        if all(math.isfinite(v) for v in (*drive.pose, *drive.odometry, *drive.wheel_speeds)):
            self._drive = drive
            self.state = drive.pose
            return
        self.counters['rejected_commands'] += 1
        self.get_logger().warning(f'command {command!r} would take the state out of range: '
                                  'refused, the robot stays where it was',
                                  throttle_duration_sec=1.0)
        self._held = (0.0, 0.0)

    def _peers_ready(self) -> bool:
        """Return True once the run may start: its peers are there, or start_timeout passed."""
        missing = []
        subscribers = self._odom_pub.get_subscription_count()
        if subscribers < self._options.min_odom_subscribers:
            missing.append(f'{self._options.min_odom_subscribers - subscribers} of '
                           f'{self._options.min_odom_subscribers} odom subscribers')
        # The controller's cmd_vel writer must be *matched* with this reader, not only seen
        # in the graph: else its first commands wait in DDS until it matches (measured in real
        # time: the first 16 commands of a 200 Hz run applied 80 ms late, all at once, while
        # the controller's integral took them as applied — s2 = 1.9 after 55 ms).
        if self._cmd_subscription.get_publisher_count() < 1:
            missing.append('a cmd_vel publisher (the controller)')
        elif not self._options.lockstep and self._last_cmd_receipt is None:
            # Matching is per side: this reader may see the controller's writer before the
            # writer sees this reader, and commands sent meanwhile never arrive (measured: the
            # robot drifting with the disturbance under v = w = 0 while the controller's
            # integral counted its −4 m/s, −6 rad/s as applied; the guard tripped at 50 ms).
            # The controller holds the robot with zero commands until odometry comes: one of
            # them arriving proves the path.
            missing.append('a first command on cmd_vel (the controller holds with zeros before '
                           'odometry)')
        clock_wanted = max(1, self._options.min_clock_subscribers)
        clock_subscribers = self._peer_clock_readers() if self._options.lockstep \
            else clock_wanted
        if clock_subscribers < clock_wanted:
            # The controller's time source alone counts as one: measured with 16 robots on
            # two cores, a plant started while its reference publisher had not yet seen its
            # clock, and the run was 600 missed steps.
            missing.append(f'{clock_wanted - clock_subscribers} of {clock_wanted} '
                           '/clock subscribers of other nodes (the reference publisher, the '
                           'nodes on sim time)')
        if self._options.start_gate and not os.path.exists(self._options.start_gate):
            missing.append(f'the start gate {self._options.start_gate} (opened by ismc_run once '
                           'its monitor has matched the peers and its recorder is ready)')
        if not missing:
            return True
        waited = time.monotonic() - self._created
        if waited < self._options.start_timeout:
            return False
        if self._options.lockstep:
            # A lock-step run without its peers would only count missed steps: refuse it.
            self.get_logger().error(f'after {waited:.1f} s still missing '
                                    f'{"; ".join(missing)}: the lock-step run does not start')
            self.exit_code = 1
            self.finished = True
            return False
        self.get_logger().warning(f'after {waited:.1f} s still missing {"; ".join(missing)}: '
                                  'starting anyway (real time)')
        return True

    def _peer_clock_readers(self) -> int:
        """
        Return how many matched ``/clock`` readers belong to other nodes.

        A plant on sim time reads its own ``/clock`` (rclpy's time source subscribes it), and
        that reader matches at once: counted, it stood in for one of the peers the wait is
        for. Its own readers are taken off the matched count; one that is listed but not yet
        matched only makes the wait longer.
        """
        own = sum(1 for info in self.get_subscriptions_info_by_topic(self._clock_pub.topic_name)
                  if info.node_name == self.get_name()
                  and info.node_namespace == self.get_namespace())
        return self._clock_pub.get_subscription_count() - own

    def _advance(self, command: Tuple[float, float]) -> None:
        self._awaiting = False
        if self._steps is not None and self._step >= self._steps:
            self._finish()
            return
        t0 = seconds(self._step * self._period_ns)
        self._integrate(command, t0, seconds(self._period_ns))
        self._step += 1
        self.counters['steps'] += 1
        self._publish_step()

    def _publish_step(self) -> None:
        stamp = self._step * self._period_ns
        self._clock_pub.publish(wire.clock(stamp))
        self._publish_odometry(stamp, seconds(stamp))
        self._awaiting = True
        self._waiting_since = time.monotonic()

    def _finish(self) -> None:
        self.finished = True
        self.wall_time = time.monotonic() - (self._wall_start or time.monotonic())
        simulated = seconds(self._step * self._period_ns)
        held = ''
        steps = self.counters['steps']
        if not self._options.lockstep and self._last_tick_ns is not None:
            # Real time integrates the time that elapsed, ticks skipped in a stall included.
            simulated = seconds(self._last_tick_ns - self._origin_ns)
        speed = simulated / self.wall_time if self.wall_time > 0 else float('inf')
        if not self._options.lockstep and steps:
            # Real time: whether the rate was held, in the log as in /diagnostics.
            within = 1.0 - self.counters['off_rate_periods'] / steps
            held = (f'; {100 * within:.1f} % of the odometry periods within 10 % of '
                    f'{seconds(self._period_ns) * 1e3:g} ms'
                    + ('' if within >= 0.99 else ' — the rate was NOT held'))
            held += self.latency_text()
        self.get_logger().info(
            f'run finished: {self._step} steps, {simulated:g} s simulated in '
            f'{self.wall_time:.2f} s wall ({speed:.1f}× real time), '
            f'{self.counters["missed_steps"]} missed{held}')

    # ----------------------------------------------------------------------------- real time
    def _on_realtime_timer(self) -> None:
        now = self._now_ns()
        if self._last_tick_ns is None and not self._peers_ready():
            return
        if self._last_tick_ns is None or now < self._last_tick_ns:
            if self._last_tick_ns is not None:
                self.get_logger().warning('clock jumped back: plant time restarts')
            self._origin_ns = now
            self._last_tick_ns = now
            self.started = True
            self._wall_start = time.monotonic()
            if self._options.command_latch == 'tick':
                self._held = self._received
            self._publish_applied(now, self._held)
            self._publish_odometry(now, 0.0)
            return
        if self.finished:
            return
        interval = now - self._last_tick_ns
        if abs(interval - self._period_ns) > 0.1 * self._period_ns:
            self.counters['off_rate_periods'] += 1
        command = self._advance_real_time(now)
        if self._options.command_latch == 'tick' and not self._resting:
            # The newest command takes effect now; the odometry reports the twist in force
            # from its stamp on (REP 105: the body velocity at the stamp).
            self._held = command = self._received
        self.counters['steps'] += 1
        t = seconds(now - self._origin_ns)
        if self._options.command_latch == 'tick':
            self._publish_applied(now, command)
        self._publish_odometry(now, t, command)
        if self._steps is not None and t >= self.params.duration:
            self._step = self.counters['steps']
            self._finish()

    def _advance_real_time(self, now: int) -> Tuple[float, float]:
        """Integrate from the last integration time to ``now`` with the command in force."""
        command = self._held
        if self._last_tick_ns is None or self.finished or now <= self._last_tick_ns:
            return command
        timeout = self._options.cmd_timeout
        if timeout > 0.0 and (self._last_cmd_receipt is None
                              or seconds(now - self._last_cmd_receipt) > timeout):
            if not self._resting and self._last_cmd_receipt is not None:
                self.get_logger().warning(f'no command for {timeout:g} s: coming to rest')
            self._resting = self._last_cmd_receipt is not None
            # At rest the zero command is the one in force: a command that arrives later
            # takes over from zero, never from the stale one.
            command = self._held = (0.0, 0.0)
        t0 = seconds(self._last_tick_ns - self._origin_ns)
        self._integrate(command, t0, seconds(now - self._last_tick_ns))
        self._last_tick_ns = now
        return command

    # ---------------------------------------------------------------------------- publishing
    def _publish_odometry(self, stamp: int, t: float,
                          command: Optional[Tuple[float, float]] = None) -> None:
        command = self._held if command is None else command
        profile = self._disturbance(t)
        p = wheels.slip_disturbance(self._wheels, self._drive.wheel_speeds, profile)
        x, y, theta = self.state
        forward, lateral, yaw_rate = wheels.true_twist(self._wheels, self._drive, command,
                                                       profile)
        pack = self._odom_writer.pack
        ground_truth = None
        if self._wheels.enabled:
            ground_truth = pack(stamp, x, y, theta, forward, yaw_rate, lateral)
            if self._wheels.odometry_source == 'encoders':
                x, y, theta = self._drive.odometry
                forward, yaw_rate = self._drive.odometry_twist
                lateral = 0.0
        data = pack(stamp, x, y, theta, forward, yaw_rate, lateral)
        self._odom_pub.publish(data)
        if not self._options.lockstep:
            self._unanswered_odom = stamp
        self._taps[contract.ODOM].offer(data)
        if ground_truth is not None:
            self._ground_truth_pub.publish(ground_truth)
            self._taps[contract.GROUND_TRUTH].offer(ground_truth)
            self._joint_states.header.stamp = ns_to_stamp(stamp)
            self._joint_states.position = [float(a) for a in self._drive.encoder_angles]
            self._joint_states.velocity = [float(w) for w in self._drive.wheel_speeds]
            self._joint_states_pub.publish(self._joint_states)
        # Only when someone reads it (a recorder, a viewer, this node's own bag; volatile:
        # nothing is owed to a later subscriber): every publish costs the loop.
        if self.own_bag is not None or self._disturbance_pub.get_subscription_count() > 0:
            self._disturbance_pub.publish(self._vector_writer.pack(stamp, *p))
        self._taps[contract.DISTURBANCE].offer(lambda: self._vector_writer.pack(stamp, *p))
        collect_due()   # the tick's output is out: a due collection delays nothing of it

    def _publish_applied(self, stamp: int, command: Tuple[float, float]) -> None:
        """Say which command is in force from ``stamp`` on (``sim_plant/applied_cmd``)."""
        data = self._stamped_writer.pack(stamp, *command)
        self._applied_pub.publish(data)
        self._taps[contract.APPLIED_CMD].offer(data)

    def latency_text(self) -> str:
        """Return '; odometry → command at the plant p50 … ms, …' (empty before a command)."""
        h = self.latency
        if not h.count:
            return ''
        return (f'; odometry → command at the plant p50 {h.percentile(0.5) * 1e-6:.2f} ms, '
                f'p99 {h.percentile(0.99) * 1e-6:.2f} ms, max {h.max_ns * 1e-6:.2f} ms '
                f'({h.count} commands)')

    def _publish_diagnostics(self, final: bool = False) -> None:
        missed = self.counters['missed_steps']
        level = WARN if missed or self.counters['rejected_commands'] else OK
        message = f'{missed} missed steps' if missed else 'running'
        steps = self.counters['steps']
        if not self._options.lockstep and steps:
            within = 1.0 - self.counters['off_rate_periods'] / steps
            if within < 0.99:
                level = WARN
                message = (f'rate not held: {100 * within:.1f} % of the odometry periods '
                           f'within 10 % of {seconds(self._period_ns) * 1e3:g} ms')
        values = dict(self.counters, step=self._step, finished=self.finished,
                      x=self.state[0], y=self.state[1], theta=self.state[2])
        if not self._options.lockstep and self.latency.count:
            values.update(latency_count=self.latency.count,
                          latency_max_ms=self.latency.max_ns * 1e-6)
            if final:   # the percentiles walk the bins: not once a second beside the loop
                values.update(latency_p50_ms=self.latency.percentile(0.5) * 1e-6,
                              latency_p99_ms=self.latency.percentile(0.99) * 1e-6)
        self._diagnostics_pub.publish(diagnostic_array(self, 'plant', level, message, values))

    def on_shutdown(self) -> None:
        """Report the final state."""
        self._publish_diagnostics(final=True)


HELP = ('The simulated unicycle (33) with matched and unmatched disturbances: cmd_vel in, '
        'odom (and /clock in lock-step) out; ends after duration.')


def main(args=None) -> int:
    """Entry point of ``ros2 run ismc_controller sim_plant``; returns when the run ends."""
    return run_node(SimPlantNode, args, until=lambda node: node.finished,
                    help_text=lambda: node_help('sim_plant', HELP))


if __name__ == '__main__':
    exit_process(main())
