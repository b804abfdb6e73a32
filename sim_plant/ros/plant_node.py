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

Thin adapter over :mod:`sim_plant.model`, :mod:`sim_plant.disturbances`,
:mod:`sim_plant.wheels` and :mod:`sim_plant.stepping` (when to step: the lock-step machine and
the real-time latch, whose transitions are described there).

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

Real time (``lockstep: false``): the run waits for no controller.  Once ``min_odom_subscribers``
readers of ``odom`` are matched and the ``start_gate`` (if any) exists — the launcher's asks;
standalone, the defaults wait for one ``odom`` reader and no gate — or ``start_timeout``
passed, a timer at ``odom_rate`` on the node clock integrates over the elapsed time and
publishes odometry stamped now, from its first tick, the robot at rest until commands come
(as Gazebo's diff-drive or ros2_control's diff_drive_controller publish odometry whoever
commands them: a controller that answers odometry, or publishes only while it follows a path,
gets it).  ``command_latch: tick`` (default): the newest command received takes
effect at the next tick and is held until the one after, as a ros2_control base samples
``cmd_vel`` once per update cycle (the delay is then a whole number of periods, which the
controller predicts, :mod:`ismc_controller.core.latency`); the odometry's twist is the one in
force from its stamp on.  ``arrival``: a command takes effect when it arrives (the state is
integrated up to that moment with the previous one).  A command older than
``cmd_timeout`` (default 0.5 s, as diff_drive_controller's ``cmd_vel_timeout``; 0 = off)
brings the robot to rest: a controller that died without a last zero command (SIGKILL, a
crash) does not leave the robot driving on its last command.

The loop's latency, seen from the robot: in real time the plant counts, for each odometry it
publishes, the time until the first command that arrives after it
(:class:`~ismc_controller.core.timing.LatencyHistogram`, 10-µs bins, constant memory) and
reports p50 / p99 / max.  Measured here, in the plant's own process under ``SCHED_FIFO``, it
is free of an observer's scheduling (the run monitor, on the normal scheduler, sees the same
pairs later).

When the run ends the plant logs its figures in the ``run finished`` line (for people) and,
if ``report_file`` names a file, writes them there as JSON, atomically (:mod:`sim_plant.report`
defines the keys), for programs; its last ``/diagnostics`` status carries them too.

A command with NaN/Inf is refused and counted; the held command stays in force.
"""

from __future__ import annotations

import math
import os
import time
from typing import Dict, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from ismc_controller.core.timing import period_nanoseconds, seconds, step_count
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
from sim_plant import stepping, wheels
from sim_plant.disturbances import DisturbanceModel, DisturbanceParams
from sim_plant.model import PlantParams
from sim_plant.params import PlantNodeParams
from sim_plant.report import RATE_HELD_SHARE, RunSummary, write_report
from sim_plant.wheels import WheelParams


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
        steps = step_count(self.params.duration, self._period_ns) \
            if self.params.duration > 0.0 else None
        # When to step (sim_plant/stepping.py); this node converts, publishes and logs.
        self._stepping = stepping.LockStep(
            self._period_ns, steps, self._integrate,
            stamped=self._options.use_stamped_cmd_vel,
            lockstep_timeout=self._options.lockstep_timeout,
            start_timeout=self._options.start_timeout,
            missed_command_policy=self._options.missed_command_policy) \
            if self._options.lockstep else stepping.RealTime(
                self._period_ns, self.params.duration if steps is not None else None,
                self._integrate, command_latch=self._options.command_latch,
                cmd_timeout=self._options.cmd_timeout)
        self._summary: Optional[RunSummary] = None
        self.exit_code = 0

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
            self.create_timer(1.0 / self.params.odom_rate, self._on_realtime_timer)
            self.create_timer(1.0, self._publish_diagnostics)
        mode = 'lock-step' if self._options.lockstep else 'real time'
        self.get_logger().info(
            f'plant at ({self.state[0]:g} m, {self.state[1]:g} m, {self.state[2]:g} rad), '
            f'{mode} at {self.params.odom_rate:g} Hz, disturbance '
            f'{self._disturbance.params.mode}, duration '
            f'{self.params.duration:g} s' + (' (until shut down)' if steps is None else ''))

    def _on_parameters(self, changed) -> None:
        if DisturbanceParams in changed:
            self._disturbance = DisturbanceModel(changed[DisturbanceParams])

    # -------------------------------------------------------------------------- run state
    @property
    def counters(self) -> Dict[str, int]:
        """Return the run's counters by name (:data:`sim_plant.stepping.COUNTER_NAMES`)."""
        return self._stepping.counters

    @property
    def started(self) -> bool:
        """Whether step 0 (lock-step) or the first tick (real time) has been published."""
        return self._stepping.started

    @property
    def finished(self) -> bool:
        """Whether the run has ended (or was refused before it started)."""
        return self._stepping.finished

    @property
    def step(self) -> int:
        """Return the current step k (real time: the steps, once finished)."""
        return self._stepping.step

    @property
    def wall_time(self) -> Optional[float]:
        """Return the wall time [s] from step 0 to the end, once finished."""
        return self._stepping.wall_time

    # ------------------------------------------------------------------------------ commands
    def _on_cmd(self, data: bytes) -> None:
        lockstep = self._options.lockstep
        try:
            msg = self._read_cmd(data)
        except ValueError as exc:
            self.get_logger().warning(f'command refused: {exc}', throttle_duration_sec=1.0)
            # As for a NaN: the step was answered, unusably (a TwistStamped without a
            # readable stamp answers no known step: the step's timeout decides).
            if lockstep:
                self._take(self._stepping.refused(None, time.monotonic()))
            else:
                self._stepping.refused()
            return
        command = (msg.vx, msg.wz)
        stamp = msg.stamp if self._cmd_type is TwistStamped else None
        if not all(math.isfinite(c) for c in command):
            self.get_logger().warning(f'command refused (not finite): {command!r}',
                                      throttle_duration_sec=1.0)
            if lockstep:
                self._take(self._stepping.refused(stamp, time.monotonic()))
            else:
                self._stepping.refused()
            return
        if lockstep:
            self._take(self._stepping.command(command, stamp, time.monotonic()))
            return
        now = self._now_ns()
        arrival = self._stepping.command(command, now)
        if arrival.came_to_rest:
            self._log_rest()
        if arrival.applied:
            self._publish_applied(now, command)
        if arrival.back:
            self.get_logger().info('commands are back')

    # ----------------------------------------------------------------------------- lock-step
    def _on_lockstep_timer(self) -> None:
        if self.finished:
            return
        if not self.started:
            if not self._peers_ready():
                return
            wall = time.monotonic()
            stamp = self._stepping.start(wall)
            self.get_logger().info(f'lock-step run starts: its peers were there after '
                                   f'{wall - self._created:.1f} s')
            self._publish_step(stamp)
            return
        self._take(self._stepping.poll(time.monotonic()))

    def _take(self, advance: Optional[stepping.Advance]) -> None:
        """Publish what a lock-step advance asks for: the next step, or the end of the run."""
        if advance is None:
            return
        if advance.missed_after is not None:
            self.get_logger().warning(
                f'no command for step {advance.step} within {advance.missed_after:g} s: '
                f'proceeding with the {self._options.missed_command_policy} command '
                f'({self.counters["missed_steps"]} missed)', throttle_duration_sec=1.0)
        if advance.finished:
            self._finish()
        else:
            self._publish_step(advance.stamp)

    def _integrate(self, command: Tuple[float, float], t0: float, dt: float) -> bool:
        """Advance the state; a command so large that the state would overflow is refused."""
        drive = stepping.advance_drive(self._wheels, self._drive, command, t0, dt,
                                       self._disturbance, self.params.integration_step)
        if drive is not None:
            self._drive = drive
            self.state = drive.pose
            return True
        self.get_logger().warning(f'command {command!r} would take the state out of range: '
                                  'refused, the robot stays where it was',
                                  throttle_duration_sec=1.0)
        return False

    def _peers_ready(self) -> bool:
        """Return True once the run may start: its peers are there, or start_timeout passed."""
        missing = []
        subscribers = self._odom_pub.get_subscription_count()
        if subscribers < self._options.min_odom_subscribers:
            missing.append(f'{self._options.min_odom_subscribers - subscribers} of '
                           f'{self._options.min_odom_subscribers} odom subscribers')
        # Lock-step: the controller's cmd_vel writer must be *matched* with this reader, not
        # only seen in the graph, since step 0 waits for its answer.  Real time waits for no
        # controller: odometry flows from the first tick, the robot at rest until commands
        # come, as a Gazebo or ros2_control base does for whoever commands it.  That a command
        # sent before the writer matched is lost is the controller's to handle (ours does not
        # track until its writer has matched: ismc_controller/ros/controller_node.py).
        if self._options.lockstep and self._cmd_subscription.get_publisher_count() < 1:
            missing.append('a cmd_vel publisher (the controller)')
        clock_wanted = max(1, self._options.min_clock_subscribers)
        clock_subscribers = self.peer_clock_readers() if self._options.lockstep \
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
        waited = time.monotonic() - self._created
        verdict = stepping.start_verdict(bool(missing), waited, self._options.start_timeout,
                                         self._options.lockstep)
        if verdict == stepping.START:
            return True
        if verdict == stepping.WAIT:
            return False
        if verdict == stepping.REFUSE:
            # A lock-step run without its peers would only count missed steps: refuse it.
            self.get_logger().error(f'after {waited:.1f} s still missing '
                                    f'{"; ".join(missing)}: the lock-step run does not start')
            self.exit_code = 1
            self._stepping.refuse_start()
            return False
        self.get_logger().warning(f'after {waited:.1f} s still missing {"; ".join(missing)}: '
                                  'starting anyway (real time)')
        return True

    def peer_clock_readers(self) -> int:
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

    def _publish_step(self, stamp: int) -> None:
        self._clock_pub.publish(wire.clock(stamp))
        self._publish_odometry(stamp, seconds(stamp))
        self._stepping.published(time.monotonic())

    def _finish(self) -> None:
        """Say the run's figures: the INFO line for people, the report file for programs."""
        self._summary = self._stepping.summary()
        self.get_logger().info(self._summary.line())
        if self._options.report_file:
            try:
                write_report(self._options.report_file, self._summary.figures())
            except OSError as exc:
                self.get_logger().error(f'could not write the report file '
                                        f'{self._options.report_file}: {exc}')

    # ----------------------------------------------------------------------------- real time
    def _on_realtime_timer(self) -> None:
        now = self._now_ns()
        if not self.started and not self._peers_ready():
            return
        tick = self._stepping.tick(now, time.monotonic())
        if tick.kind == stepping.RealTime.IDLE:
            return
        if tick.jumped_back:
            self.get_logger().warning('clock jumped back: plant time restarts')
        if tick.came_to_rest:
            self._log_rest()
        if tick.kind == stepping.RealTime.RESTART or self._options.command_latch == 'tick':
            self._publish_applied(now, tick.command)
        self._publish_odometry(now, tick.t, tick.command)
        if tick.finished:
            self._finish()

    def _log_rest(self) -> None:
        self.get_logger().warning(f'no command for {self._options.cmd_timeout:g} s: coming '
                                  'to rest')

    # ---------------------------------------------------------------------------- publishing
    def _publish_odometry(self, stamp: int, t: float,
                          command: Optional[Tuple[float, float]] = None) -> None:
        command = self._stepping.held if command is None else command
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

    def _publish_diagnostics(self, final: bool = False) -> None:
        missed = self.counters['missed_steps']
        level = WARN if missed or self.counters['rejected_commands'] else OK
        message = f'{missed} missed steps' if missed else 'running'
        values = dict(self.counters, step=self.step, finished=self.finished,
                      x=self.state[0], y=self.state[1], theta=self.state[2])
        if not self._options.lockstep:
            within = self._stepping.periods_within()
            if within is not None and within < RATE_HELD_SHARE:
                level = WARN
                message = (f'rate not held: {100 * within:.1f} % of the odometry periods '
                           f'within 10 % of {seconds(self._period_ns) * 1e3:g} ms')
            latency = self._stepping.latency
            if latency.count:
                values.update(latency_count=latency.count,
                              latency_max_ms=latency.max_ns * 1e-6)
                if final:   # the percentiles walk the bins: not once a second beside the loop
                    values.update(latency_p50_ms=latency.percentile(0.5) * 1e-6,
                                  latency_p99_ms=latency.percentile(0.99) * 1e-6)
        if final and self._summary is not None:
            # The run's figures as data, as in the report file (sim_plant/report.py), beside
            # the counters they would repeat.
            values.update((key, value) for key, value in self._summary.figures().items()
                          if key not in values)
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
