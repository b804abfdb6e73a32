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
The ISMC controller node: odometry and reference in, velocity command out.

Thin adapter over :class:`ismc_controller.core.control_law.IsmcController`: it converts messages,
reads the clock, calls ``step`` and publishes.  ``controller.law`` (read-only: fixed at start)
chooses the law (:mod:`ismc_controller.core.node_law`): ``ismc`` (the default), ``kanayama``,
or a peer that looks ahead (``pure_pursuit``, ``regulated_pure_pursuit``, ``mppi``, on their
``pure_pursuit.*`` … tables), which reads the path ahead from ``reference_path``
(:mod:`ismc_controller.ros.path_preview`); a peer's published uc, udisc and s are zeros.

Subscribes ``odom`` (nav_msgs/Odometry), ``reference`` (nav_msgs/Odometry: pose = qr,
twist = (vr, wr)).  Publishes ``cmd_vel`` (geometry_msgs/Twist, or TwistStamped when
``use_stamped_cmd_vel``), ``ismc/sliding_surface`` (Vector3Stamped: x = s1, y = s2),
``ismc/tracking_error`` (Vector3Stamped: xe, ye, θe), ``ismc/nominal_cmd`` and
``ismc/switching_cmd`` (TwistStamped: uc and udisc) and ``/diagnostics``.  Every stamp of the
outputs is the stamp of the odometry they answer.

Timing: one command per odometry message, dt = difference of odometry stamps.  In lock-step
(``lockstep``, the default) the command is computed once the reference with the same stamp
has arrived.  In real time the reference is **aligned by time**: the latest reference
message carries qr(tr), vr(tr), wr(tr), and qr at the odometry stamp tk follows from the
unicycle kinematics with ur held (:func:`~ismc_controller.core.trajectories.propagate`):
exact for the circle and the line, within ½·max‖u̇r‖·(tk − tr)² for the figure-eight
(0.13 mm at 10 ms) — where using the sample as it is would be vr·(tk − tr) off (20 mm at
2 m/s and 10 ms).  A reference whose stamp is more than ``reference_timeout`` from the
odometry stamp, either way, is not used (zero command, as for no reference).  Real-time
readers keep depth 1 (the newest sample; a queue of old states is only delay), and odometry
older than ``max_odom_age`` on arrival is skipped: the robot holds the last command, and when
no usable odometry has come for ``odom_timeout`` (a link slower than ``max_odom_age``) the
watchdog stops it, as for no odometry at all.

Latency (real time, ``latency_compensation: predict``): a robot base latches its command at
its own ticks (ros2_control's update cycle, Gazebo's DiffDrive, this package's plant), so the
command computed from the odometry at tk takes effect at tk+n, n = ⌊L̂/T̂⌋ + 1, with L̂ the
loop latency (the measured odometry age on arrival + a running mean of the compute time +
``command_transport``) and T̂ the tick period (a running mean of the odometry stamp
intervals).  The law is evaluated for tk+n: the pose predicted with the odometry's twist over
the first period and the commands sent but not yet in force (plus the disturbance estimate
p̂ = measured twist − command in force) over the others, the reference at that time, dt
between those instants — so the interval the integral counts is the one the command is held
over (:mod:`ismc_controller.core.latency`, with its error bound and the ROS-free figures:
3.6 mm at 200 Hz with one period of delay, against 3.5 mm lock-step and 16.1 mm
unpredicted).  ``prediction_twist: command`` predicts from the commands alone, for odometry
without a twist.
``ismc/tracking_error`` stays the error at tk (what the metrics compare).  With
``use_applied_command`` the integral is corrected by what the robot reports it applied
(``sim_plant/applied_cmd``, (P2)).  The estimates and their bookkeeping (T̂, the compute time, the
commands sent, the law time, the applied reports) are ROS-free:
:class:`~ismc_controller.core.command_timing.LatencyPredictor` and
:class:`~ismc_controller.core.command_timing.IntegralCorrector`; this node feeds them.

The first command in real time: this node reads ``odom`` (creates its subscription) only once
its ``cmd_vel`` writer has matched max(1, ``min_cmd_subscribers``) subscriptions, or one after
``first_command_timeout``, logged once when it waits and once when the wait ends; tracking then
starts with s(t0) = 0 at the first odometry. A plant that waits for its ``odom`` readers
(``sim_plant``'s ``min_odom_subscribers``, which ``ismc_run`` sets) therefore starts only once
the path of the commands is proven, and tracking starts with the plant's first odometry, as in
lock-step; a plant that publishes anyway is at rest meanwhile. Why here and on this side: DDS
matching is per side, and a writer sends only to the readers it has matched, so a plant's
reader may see this writer (and the plant run) while this writer does not see it yet; a command
sent meanwhile never arrives, while the integral counts it as applied (measured: the first 16
commands of a 200 Hz run applied 80 ms late, all at once, s2 = 1.9 after 55 ms; or lost, the
robot drifting with the disturbance under v = w = 0 while the integral counted −4 m/s, −6
rad/s, the guard tripping at 50 ms). The plant used to wait for a first command to cover this,
which only this controller sends before odometry: a robot publishes odometry whoever its
controller is (Gazebo, ros2_control), so the controller that counts on delivery checks it.
Correcting the integral by ``sim_plant/applied_cmd`` instead
(:class:`~ismc_controller.core.command_timing.IntegralCorrector`) would need a robot that
reports it (a real base does not), and would still run the law on commands never applied;
waiting costs at most the matching time at the start, with the robot at rest. ``ismc_run`` sets
``min_cmd_subscribers`` to the plant and its observers, so that the run monitor's reader,
matched first, does not stand in for the plant's (measured at 100 Hz: 1 of 2 matched at the
first odometry, the second 30–80 ms later).

Path runs (``path_following``, :mod:`ismc_controller.ros.path_follow`): the path from
``reference_path`` is supervised per step — feedback on ``ismc/path_tracking`` and
``ismc/path_progress``, a zero command held at the goal or on an abort (no progress, too far
from the path) until a new path comes, the state in ``/diagnostics``
(:mod:`ismc_controller.core.path_supervisor`).

Sliding health (ISMC mode, :mod:`ismc_controller.ros.health_tap`): per step the matched
disturbance the law rejects, estimated from its equivalent control, on
``ismc/disturbance_estimate``; its ratio to the switching gain, the share of steps on the
surface and a chattering index in ``/diagnostics``, WARN / ERROR before sliding is lost
(:mod:`ismc_controller.core.sliding_health`).

Sliding-loss guard (``surface_guard``, ISMC mode): when max(|s1|, |s2|) leaves the bound the
controller declares a fault — zero command, diagnostics ERROR, a log line with the figures —
and restarts tracking with s(t0) = 0 only after odometry and reference have flowed for
``guard_clear_time`` since.  In sliding, |s| stays within about (M + d̄)·(T + τ) (d̄ the
matched disturbance bound, T the control period, τ the filter): 0.13 for the paper's case at
200 Hz, so the default 0.25 never trips there, and does when M < d̄ (the guard test).

Safety: odometry older than ``odom_timeout`` (or none yet, in real time, once a first
reference came — one stamped 0, the reference publisher's "ready, not started", counts and is
not tracked; before it no command at all) → zero command, integral reset, throttled
warning, diagnostics WARN; tracking restarts (s(t0) = 0) when it returns.  The same for a
reference older than ``reference_timeout`` in real time (the reference publisher stopped):
counted once per outage (``reference_stale_events``), diagnostics WARN "no fresh reference"
until it is back.  A message with NaN/Inf or a bad quaternion is refused and counted; the last
safe command is sent instead.  Odometry stamped before the last one (sim restart, bag loop)
resets the law (logged).  On shutdown a zero command is published.
"""

from __future__ import annotations

import time
from typing import Dict, Optional, Set, Tuple

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, TwistStamped, Vector3Stamped
from ismc_controller.core.command_timing import (IntegralCorrector, LatencyPredictor,
                                                 law_interval)
from ismc_controller.core.control_law import ControllerParams, ControlOutput, tracking_error
from ismc_controller.core.node_law import LOOK_AHEAD_LAWS, NodeLaw
from ismc_controller.core.node_params import ControllerNodeParams
from ismc_controller.core.path_supervisor import PathFollowingParams
from ismc_controller.core.peer_laws import PARAMETER_TABLES
from ismc_controller.core.sliding_health import SlidingHealthParams
from ismc_controller.core.timing import seconds
from ismc_controller.core.trajectories import propagate, ReferenceSample
from ismc_controller.ros import wire
from ismc_controller.ros.conversions import (clock_reader, diagnostic_array, ERROR, OK,
                                             pose_of, reference_of, WARN)
from ismc_controller.ros.health_tap import HealthTap
from ismc_controller.ros.intruders import IntruderWatch
from ismc_controller.ros.node_main import collect_due, exit_process, node_help, run_node
from ismc_controller.ros.own_bag import OwnBagNode
from ismc_controller.ros.parameters import ParameterTables
from ismc_controller.ros.path_follow import PathFollow
from ismc_controller.ros.path_preview import PathPreview
from ismc_controller.ros.qos import reader_qos, topic_qos
from ismc_controller.ros.time_source import read_clock_raw
from ismc_controller.ros.viewer_tap import ViewerTap
from ismc_controller.system import contract
from ismc_controller.system.registry import node_tables
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

# References (and odometry waiting for its reference) kept for lock-step matching; older
# stamps are pruned as steps are computed, and the buffers never exceed this many entries.
_MAX_BUFFERED = 200


class IsmcControllerNode(OwnBagNode, Node):
    """ROS adapter of the ISMC law."""

    def __init__(self, **kwargs) -> None:
        """Declare parameters, create the law, the topics and the watchdog."""
        super().__init__('ismc_controller', **kwargs)
        read_clock_raw(self)  # /clock read from its bytes (ros/time_source.py)
        #: This node's clock now [ns] (sim time in lock-step).
        self._now_ns = clock_reader(self.get_clock())
        self._parameter_tables = ParameterTables(
            self, node_tables('ismc_controller'), on_change=self._on_parameters)
        self._options: ControllerNodeParams = self._parameter_tables.get(ControllerNodeParams)
        self.open_own_bag(self._options.own_bag)
        tables = self._parameter_tables
        self.law = NodeLaw(tables.get(ControllerParams),
                           {name: tables.get(PARAMETER_TABLES[name]) for name in LOOK_AHEAD_LAWS})
        following = tables.get(PathFollowingParams)
        self._path = PathFollow(self, following) if following.enabled else None
        # The laws that look ahead read the path from reference_path (core/node_law.py).
        self._preview = PathPreview(self, goal=following.enabled,
                                    on_first_path=self._on_path_ahead) \
            if self.law.looks_ahead else None
        self._odom_twist = (0.0, 0.0)   # (v, w) of the last odometry (the goal checker's)
        self._health = HealthTap(self, self._parameter_tables.get(SlidingHealthParams),
                                 self._options.base_frame_id)
        self._health_level = None       # the level last published in /diagnostics
        stamped = self._options.use_stamped_cmd_vel
        self._cmd_type = TwistStamped if stamped else Twist
        self._cmd_pub = self.create_publisher(self._cmd_type, contract.CMD_VEL,
                                              topic_qos(contract.CMD_VEL))
        # Lock-step: the first command(s) wait for min_cmd_subscribers (_flush_unsent).
        self._unsent: Optional[list] = [] if self._options.lockstep \
            and self._options.min_cmd_subscribers > 0 else None
        self._hold_since: Optional[float] = None
        self._reference_ready = False   # a reference came ("ready, not started" too)
        self._hold_timer = None
        # The loop's messages go out and come in as CDR bytes (ros/wire.py: a fifth of the
        # CPU of rclpy's message objects); the types on the wire are the same.
        frame = self._options.base_frame_id
        self._stamped_writer = wire.TwistStampedWriter(frame)
        self._vector_writer = wire.Vector3StampedWriter(frame)
        # Decimated copies for viewers (ros/viewer_tap.py): a viewer is no reader of the loop.
        self._taps = {name: ViewerTap(self, kind, name) for name, kind in (
            (contract.CMD_VEL, self._cmd_type), (contract.SLIDING_SURFACE, Vector3Stamped),
            (contract.TRACKING_ERROR, Vector3Stamped), (contract.NOMINAL_CMD, TwistStamped),
            (contract.SWITCHING_CMD, TwistStamped))}
        self._surface_pub = self.create_publisher(
            Vector3Stamped, contract.SLIDING_SURFACE, topic_qos(contract.SLIDING_SURFACE))
        self._error_pub = self.create_publisher(
            Vector3Stamped, contract.TRACKING_ERROR, topic_qos(contract.TRACKING_ERROR))
        self._nominal_pub = self.create_publisher(TwistStamped, contract.NOMINAL_CMD,
                                                  topic_qos(contract.NOMINAL_CMD))
        self._switching_pub = self.create_publisher(TwistStamped, contract.SWITCHING_CMD,
                                                    topic_qos(contract.SWITCHING_CMD))
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS,
                                                      topic_qos(contract.DIAGNOSTICS))
        lockstep = self._options.lockstep
        self._odom_subscription = None
        if lockstep:
            self._subscribe_odometry()
        else:
            # Real time: odometry is read once cmd_vel has its readers (module docstring, "The
            # first command in real time").
            self._match_timer = self.create_timer(
                0.005, self._await_cmd_path, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._reference_sub = self.create_subscription(
            Odometry, contract.REFERENCE, self._on_reference,
            reader_qos(contract.REFERENCE, lockstep), raw=True)
        if not lockstep:
            self.create_subscription(TwistStamped, contract.APPLIED_CMD, self._on_applied,
                                     reader_qos(contract.APPLIED_CMD, lockstep), raw=True)
        self.create_timer(1.0 / self._options.watchdog_rate, self._on_watchdog)
        self.create_timer(1.0, self._publish_diagnostics)

        self._references: Dict[int, ReferenceSample] = {}
        self._pending: Dict[int, Tuple[float, float, float]] = {}
        self._refused_references: Set[int] = set()
        self._latest_reference: Optional[ReferenceSample] = None
        self._latest_reference_receipt: Optional[int] = None
        self._latest_reference_stamp: Optional[int] = None
        self._fault: Optional[str] = None          # why the guard tripped, while it holds
        self._fault_since: Optional[int] = None    # odometry stamp from which it may clear
        self._last_law_time: Optional[int] = None  # the instant the last step was for [ns]
        # Real time (core/command_timing.py): the commands sent, the tick period and compute
        # time (when a command takes effect), and what the robot reports it applied (P2).
        self._predictor = LatencyPredictor()
        self._corrector = IntegralCorrector()
        self._cmd_matched = False                  # cmd_vel's readers were matched (real time)
        self._match_wait_since: Optional[float] = None  # [s] monotonic: the wait's start
        self._last_stamp: Optional[int] = None
        self._last_odom_receipt: Optional[int] = None
        # The receipt of the last odometry that could be used (not refused, not too old): the
        # watchdog's measure of freshness, so that a link whose every message arrives later
        # than max_odom_age stops the robot after odom_timeout instead of going silent.
        self._last_usable_odom: Optional[int] = None
        self._stale = False
        self._reference_missing = False            # real time: held for want of a reference
        self._safe_command = (0.0, 0.0)
        self.counters = {'steps': 0, 'rejected_odom': 0, 'rejected_reference': 0,
                         'stale_events': 0, 'time_jumps': 0, 'law_errors': 0,
                         'tracking_stops': 0, 'late_odom': 0, 'guard_trips': 0,
                         'reference_misaligned': 0, 'integral_corrections': 0,
                         'reference_stale_events': 0, 'first_command_hold_ms': 0,
                         'health_alarms': 0}
        self._intruders = IntruderWatch(self, contract.ODOM, contract.CMD_VEL, self.counters)
        self.create_timer(1.0, self._watch_graph, clock=Clock(clock_type=ClockType.STEADY_TIME))
        mode = 'lock-step' if self._options.lockstep else 'real time'
        law = self.law.name + (f' (mode {self.law.params.mode})' if self.law.name == 'ismc'
                               else '')
        self.get_logger().info(f'controller ready: law {law}, {mode}, '
                               f'cmd_vel as {self._cmd_type.__name__}')

    # --------------------------------------------------------------------------- callbacks
    def _on_parameters(self, changed) -> None:
        if ControllerParams in changed:
            self.law.set_params(changed[ControllerParams])

    @property
    def reference_stamp(self) -> Optional[int]:
        """Return the stamp [ns] of the reference held (real time), or None."""
        return self._latest_reference_stamp

    def _on_odom(self, data: bytes) -> None:
        """Decode the odometry, refuse what is unusable, and answer it in the run's time mode."""
        try:
            odom = wire.read_odometry(data)
        except ValueError as exc:
            # Not even a stamp: answered like a NaN, stamped with this node's clock.
            self._refuse_odometry(exc, self._now_ns())
            return
        try:
            pose = pose_of(odom)
        except ValueError as exc:
            self._refuse_odometry(exc, odom.stamp)
            return
        stamp = odom.stamp
        if self._intruders.refuses(stamp, pose, self._options.lockstep,
                                   self._options.guard_clear_time):
            # A second odometry source (ros/intruders.py): in lock-step nothing of it is mixed
            # in; the robot is held and tracking restarts (s(t0) = 0) once it has gone.
            self._stop_tracking()
            self._publish_command(0.0, 0.0, stamp)
            return
        self._last_odom_receipt = self._now_ns()
        self._odom_twist = (odom.vx, odom.wz)
        if self._options.lockstep:
            self._step_lockstep(stamp, pose)
        else:
            self._step_real_time(odom, pose)

    def _step_lockstep(self, stamp: int, pose) -> None:
        """
        Answer the odometry at ``stamp`` with the reference of the same stamp.

        If that reference has not come yet the pose waits for it (:meth:`_on_reference`
        answers then); if it was refused, the last safe command answers the step.
        """
        self._last_usable_odom = self._last_odom_receipt
        reference = self._references.get(stamp)
        if stamp in self._refused_references:
            # Its reference was refused: answer the step with the last safe command.
            self._refused_references.discard(stamp)
            self._publish_command(*self._safe_command, stamp)
            return
        if reference is None or not self._path_ahead_ready():
            self._pending[stamp] = pose
            if len(self._pending) > _MAX_BUFFERED:  # the reference publisher is gone
                del self._pending[min(self._pending)]
            return
        self._compute(stamp, pose, reference)

    def _path_ahead_ready(self) -> bool:
        """Lock-step: a look-ahead law steps once it has the path ahead (reference_path)."""
        return self._preview is None or self._preview.source is not None

    def _on_path_ahead(self) -> None:
        """Lock-step: answer the steps that waited for the first path ahead, in order."""
        if not self._options.lockstep:
            return
        for stamp in sorted(self._pending):
            reference = self._references.get(stamp)
            if reference is not None:
                self._compute(stamp, self._pending.pop(stamp), reference)

    def _step_real_time(self, odom: wire.OdometryFields, pose) -> None:
        """
        Answer the odometry now, with the newest reference moved to its stamp.

        Skipped when too old or on another clock (odometry is read only once cmd_vel has its
        readers, :meth:`_await_cmd_path`); the robot is held while the tick period is unknown
        (prediction) or without a fresh reference.
        With ``latency_compensation: predict`` the law runs for the tick its command takes
        effect at (:meth:`_step_predicted`).
        """
        stamp = odom.stamp
        age = seconds(self._last_odom_receipt - stamp)
        if not self._odometry_timely(age):
            return
        self._last_usable_odom = self._last_odom_receipt
        if not self._cmd_path_matched():
            self._stop_tracking()
            self._publish_command(0.0, 0.0, stamp)   # at rest: lost or not, nothing counted
            return
        period = self._predictor.observe_stamp(stamp)
        predict = self._options.latency_compensation == 'predict'
        if predict and period is None:
            # The first odometry: the robot's tick period is not known yet, so when this
            # command would take effect is not either; the robot holds still one period.
            self._stop_tracking()
            self._publish_command(0.0, 0.0, stamp)
            return
        offset = self._reference_offset(stamp)
        if offset is None:
            return
        reference = self._latest_reference
        aligned = propagate(reference, offset)
        if not predict:
            self._compute(stamp, pose, aligned)
            return
        self._step_predicted(odom, pose, age, reference, offset, aligned)

    def _subscribe_odometry(self) -> None:
        self._odom_subscription = self.create_subscription(
            Odometry, contract.ODOM, self._on_odom,
            reader_qos(contract.ODOM, self._options.lockstep), raw=True)

    def _await_cmd_path(self) -> None:
        """Real time: subscribe ``odom`` once this node's ``cmd_vel`` writer has its readers."""
        if not self._cmd_path_matched():
            return
        self._match_timer.cancel()
        self.destroy_timer(self._match_timer)
        self._subscribe_odometry()

    def _cmd_path_matched(self) -> bool:
        """
        Return whether tracking may start: this node's ``cmd_vel`` writer has its readers.

        Real time (module docstring, "The first command in real time"): at least
        max(1, ``min_cmd_subscribers``) subscriptions matched on this writer's side; after
        ``first_command_timeout`` one is enough (with a warning).  Once true it stays true
        for the run: asked once, not on every odometry message.
        """
        if self._cmd_matched:
            return True
        matched = self._cmd_pub.get_subscription_count()
        wanted = max(1, self._options.min_cmd_subscribers)
        now = time.monotonic()
        if self._match_wait_since is None:
            self._match_wait_since = now
            if matched < wanted:
                self.get_logger().info(f'waiting for {wanted} matched cmd_vel subscriber(s) '
                                       f'({matched} now) before reading odometry')
        waited = now - self._match_wait_since
        timed_out = waited >= self._options.first_command_timeout
        if matched < wanted and not (timed_out and matched >= 1):
            return False
        if matched < wanted:
            self.get_logger().warning(
                f'{matched} of {wanted} cmd_vel subscribers matched after {waited:.1f} s: '
                'tracking starts anyway')
        elif waited > 0.0:
            self.get_logger().info(f'cmd_vel matched {matched} subscriber(s) after '
                                   f'{waited * 1e3:.0f} ms: odometry is read')
        self.counters['first_command_hold_ms'] = round(waited * 1e3)
        self._cmd_matched = True
        return True

    def _odometry_timely(self, age: float) -> bool:
        """
        Return whether odometry ``age`` s old on arrival may be used (real time); log if not.

        Stamped on another clock (or very late, beyond ``odom_timeout``): refused, and the
        stale check holds the robot.  Older than ``max_odom_age``: skipped, the robot holds
        the last command.
        """
        if abs(age) > self._options.odom_timeout:
            self.counters['rejected_odom'] += 1
            self.get_logger().warning(
                f'odometry stamp is {age:+.3f} s from the clock of this node (more than '
                f'odom_timeout {self._options.odom_timeout} s): not used; are the plant and '
                'the controller on one clock (use_sim_time, NTP)?', throttle_duration_sec=1.0)
            return False
        if age > self._options.max_odom_age:
            self.counters['late_odom'] += 1
            self.get_logger().warning(f'odometry {age * 1e3:.1f} ms old on arrival (> '
                                      f'max_odom_age): skipped', throttle_duration_sec=1.0)
            return False
        return True

    def _reference_offset(self, stamp: int) -> Optional[float]:
        """
        Return tk − tr [s] of the reference held for the odometry at ``stamp`` (real time).

        None when there is no fresh reference within ``reference_timeout`` of the stamp:
        then the robot has been stopped here (zero command, integral reset), the outage
        counted once and logged.
        """
        reference = self._latest_reference
        offset = None if reference is None else seconds(stamp - self._latest_reference_stamp)
        misaligned = offset is not None and abs(offset) > self._options.reference_timeout
        if not (reference is None or misaligned
                or self._reference_stale(self._last_odom_receipt)):
            return offset
        if misaligned:
            self.counters['reference_misaligned'] += 1
        if not self._reference_missing and reference is not None:
            # A reference had come and gone (not the start-up wait): counted once per
            # outage, and diagnostics WARN until tracking restarts.
            self._reference_missing = True
            self.counters['reference_stale_events'] += 1
            self._publish_diagnostics()
        self.get_logger().warning(
            'no fresh reference' + ('' if offset is None else
                                    f' (its stamp is {offset:+.3f} s from the odometry)')
            + ': zero command, integral reset', throttle_duration_sec=1.0)
        # As for stale odometry: the robot stops, and the integral must not later cover
        # the gap with a uc that was never applied.
        self._stop_tracking()
        self._publish_command(0.0, 0.0, stamp)
        return None

    def _step_predicted(self, odom: wire.OdometryFields, pose, age: float,
                        reference: ReferenceSample, offset: float, aligned) -> None:
        """
        Run the law for the tick the command will take effect at (core/command_timing.py).

        :param odom: the odometry (its stamp tk and body twist).
        :param pose: its pose.
        :param age: its age on arrival [s].
        :param reference: the reference held, stamped tr.
        :param offset: tk − tr [s].
        :param aligned: the reference moved to tk (for the tracking error published).
        """
        prediction = self._predictor.predict(
            odom.stamp, pose, (odom.vx, odom.vy, odom.wz), age, self._options.command_transport,
            use_measured_twist=self._options.prediction_twist != 'command')
        self._correct_integral(prediction.law_time)
        self._compute(odom.stamp, prediction.pose, propagate(reference, offset + prediction.lead),
                      law_time=prediction.law_time, measured=tracking_error(pose, aligned))

    def _refuse_odometry(self, exc: ValueError, stamp: int) -> None:
        self.counters['rejected_odom'] += 1
        self.get_logger().warning(f'odometry refused: {exc}', throttle_duration_sec=1.0)
        self._publish_command(*self._safe_command, stamp)

    def _on_applied(self, data: bytes) -> None:
        """Record what the robot reports it applied (real time; sim_plant/applied_cmd)."""
        try:
            applied = wire.read_twist_stamped(data)
        except ValueError:
            return  # what it says was applied is unknown: the integral stays uncorrected
        self._corrector.record_applied(applied.stamp, (applied.vx, applied.wz))

    def _correct_integral(self, law_time: int) -> None:
        """Correct the integral for the intervals the robot's reports now cover (P2)."""
        if not self._options.use_applied_command or not self.law.started:
            return
        for delta in self._corrector.due(law_time):
            self.counters['integral_corrections'] += 1
            self.law.adjust_integral(delta)
            self._health.shift_surface(delta)    # a correction is no disturbance

    def _on_reference(self, data: bytes) -> None:
        try:
            message = wire.read_odometry(data)
        except ValueError as exc:
            # Unreadable, so its stamp is unknown: counted and logged; in lock-step the step
            # it belonged to is answered when the plant's timeout passes.
            self.counters['rejected_reference'] += 1
            self.get_logger().warning(f'reference refused: {exc}', throttle_duration_sec=1.0)
            return
        try:
            reference = reference_of(message)
        except ValueError as exc:
            self.counters['rejected_reference'] += 1
            self.get_logger().warning(f'reference refused: {exc}', throttle_duration_sec=1.0)
            if self._options.lockstep:
                stamp = message.stamp
                if self._pending.pop(stamp, None) is not None:
                    self._publish_command(*self._safe_command, stamp)
                else:
                    self._refused_references.add(stamp)
                    if len(self._refused_references) > _MAX_BUFFERED:
                        self._refused_references.discard(min(self._refused_references))
            return
        stamp = message.stamp
        self._reference_ready = True
        if stamp == 0 and not self._options.lockstep:
            # The reference publisher's "ready, not started" (stamp 0 never occurs in real time
            # otherwise): its odometry path is there, so the first command may go; nothing to
            # track yet (tracking a held qr(0) would wind up the integral until the trajectory
            # moved: measured max|s2| 0.031-0.038 at t = 0.05 s when it was tracked).
            return
        self._latest_reference = reference
        self._latest_reference_receipt = self._now_ns()
        self._latest_reference_stamp = stamp
        if not self._options.lockstep:
            return
        self._references[stamp] = reference
        if len(self._references) > _MAX_BUFFERED:
            del self._references[min(self._references)]
        if not self._path_ahead_ready():
            return          # the step waits for the path ahead (_on_path_ahead answers it)
        pose = self._pending.pop(stamp, None)
        if pose is not None:
            self._compute(stamp, pose, reference)

    def _reference_stale(self, now: int) -> bool:
        if self._latest_reference_receipt is None:
            return True
        age = seconds(now - self._latest_reference_receipt)
        return age > self._options.reference_timeout

    def _compute(self, stamp: int, pose, reference: ReferenceSample,
                 law_time: Optional[int] = None, measured=None) -> None:
        """
        Run one control step and publish it.

        :param stamp: the odometry stamp the outputs carry [ns].
        :param pose: the pose the law sees.
        :param reference: the reference the law sees.
        :param law_time: the instant the law is evaluated for (real time with prediction:
            stamp + n·T̂, (C4) of core/command_timing.py); None: the stamp.
        :param measured: the tracking error at the stamp, published instead of the law's
            (with prediction); None: the law's.
        """
        law_time = stamp if law_time is None else law_time
        if self._stale:
            self._stale = False
            self.get_logger().info('odometry is back: tracking restarts (s(t0) = 0)')
        if self._reference_missing:
            self._reference_missing = False
            self.get_logger().info('the reference is back: tracking restarts (s(t0) = 0)')
        if self._last_stamp is not None and stamp < self._last_stamp:
            self.counters['time_jumps'] += 1
            self.get_logger().warning(
                f'time jumped back ({seconds(self._last_stamp):.3f} s → {seconds(stamp):.3f} '
                's): the law is reset')
            self.law.reset()
            self._last_stamp = None
            self._references = {k: v for k, v in self._references.items() if k <= stamp}
        if self._fault is not None:
            if not self._fault_cleared(stamp):
                self._publish_command(0.0, 0.0, stamp)
                return
        if self._path is not None and self._path.holds(stamp, pose, self._odom_twist,
                                                       reference):
            # At the goal or aborted (core/path_supervisor.py): zero until a new path; the
            # internals of the step as the ROS-free loop records them (the error, zeros).
            self._stop_tracking()
            self._publish_step(stamp, ControlOutput(0.0, 0.0, (0.0, 0.0), (0.0, 0.0),
                                                    (0.0, 0.0), tracking_error(pose, reference),
                                                    False))
            return
        new_start = self._last_stamp is None or not self.law.started
        dt = law_interval(None if new_start else self._last_law_time, law_time)
        if not self.law.started:
            self._corrector.restart()  # a new t0: nothing before it is corrected
        window = None if self._preview is None \
            else self._preview.window(seconds(law_time), reference)
        try:
            out = self.law.step(pose, reference, dt, window)
        except ValueError as exc:
            self.counters['law_errors'] += 1
            self.get_logger().error(f'control step refused: {exc}', throttle_duration_sec=1.0)
            self._publish_command(*self._safe_command, stamp)
            return
        self._last_stamp = stamp
        self._last_law_time = law_time
        self.counters['steps'] += 1
        if self._guard_trips(stamp, out):
            self._publish_internals(stamp, out)
            self._publish_command(0.0, 0.0, stamp)
            return
        for old in [k for k in self._references if k < stamp]:
            del self._references[old]
        for old in [k for k in self._pending if k < stamp]:
            del self._pending[old]
        self._safe_command = (out.v, out.w)
        self._step_health(out, dt)
        if not self._options.lockstep:
            self._corrector.record_step(law_time, (out.v, out.w), out.error, dt)
        if measured is not None:
            out = out._replace(error=measured)
        self._publish_step(stamp, out)
        if not self._options.lockstep and self._last_odom_receipt is not None:
            self._predictor.record_compute_time(
                seconds(self._now_ns() - self._last_odom_receipt))

    def _step_health(self, out: ControlOutput, dt: float) -> None:
        """Step the sliding health (ISMC mode); a change of its level goes out at once."""
        if not self.law.sliding:
            self._health.reset()
            return
        self._health.step(out, self.law.gain, dt)
        level = self._health.level      # (the status's words only when the level changes)
        if level != self._health_level:
            self._health_level = level
            if level is not None and level > OK:
                self.counters['health_alarms'] += 1
                self.get_logger().warning(f'sliding health {("", "WARN", "ERROR")[level]}: '
                                          f'{self._health.diagnostic()[1]}')
            self._publish_diagnostics()

    def _publish_step(self, stamp: int, out: ControlOutput) -> None:
        """Publish a step's command and internals, in the order its time mode wants."""
        if self._options.lockstep:
            # Internals first: once cmd_vel is out the plant moves on, and a recorder should
            # already have this step's internals.
            self._publish_internals(stamp, out)
            self._publish_command(out.v, out.w, stamp)
        else:
            # Real time: the command first.  The robot waits for it and nothing waits for the
            # internals; published before it, their four messages were on the odometry →
            # command latency of every step.
            self._publish_command(out.v, out.w, stamp)
            self._publish_internals(stamp, out)

    def _guard_trips(self, stamp: int, out: ControlOutput) -> bool:
        bound = self._options.surface_guard
        if bound <= 0.0 or not self.law.sliding:
            return False
        s1, s2 = out.surface
        if not max(abs(s1), abs(s2)) > bound:
            return False
        self.counters['guard_trips'] += 1
        self._fault = (f'sliding lost at t = {seconds(stamp):.3f} s: |s| = ({abs(s1):.3g}, '
                       f'{abs(s2):.3g}) > surface_guard {bound:g}')
        self._fault_since = stamp
        self.get_logger().error(self._fault + ': zero command; tracking restarts with '
                                f's(t0) = 0 after {self._options.guard_clear_time:g} s')
        self._stop_tracking()
        self._publish_diagnostics()
        return True

    def _fault_cleared(self, stamp: int) -> bool:
        if seconds(stamp - self._fault_since) < self._options.guard_clear_time:
            return False
        self.get_logger().info(f'guard fault cleared ({self._fault}): tracking restarts, '
                               's(t0) = 0')
        self._fault = None  # the law was reset at the trip and has not stepped since
        self._fault_since = None
        return True

    def _stop_tracking(self) -> None:
        """Reset the law (the next step is a new t0) and make zero the safe command."""
        if self.law.started:
            self.counters['tracking_stops'] += 1
        self.law.reset()
        self._health.reset()
        self._last_stamp = None
        self._safe_command = (0.0, 0.0)
        self._corrector.restart()

    def _on_watchdog(self) -> None:
        if self._last_usable_odom is None:
            if not self._options.lockstep:
                # Real time, nothing yet: hold the robot with zero — once a reference has
                # come (the reference publisher sends one once its own odometry reader is
                # matched; a plant that waits for a first command, as this package's did,
                # starts on it, and the plant's first odometry then reaches the reference
                # publisher too).  (In lock-step the plant waits for us, so a command now
                # would be taken as the answer to its first step.)
                if self._reference_ready:
                    self._publish_command(0.0, 0.0, self._now_ns())
                else:
                    self.get_logger().info('waiting for a first reference before the first '
                                           'command', throttle_duration_sec=2.0)
            return
        age = seconds(self._now_ns() - self._last_usable_odom)
        if age <= self._options.odom_timeout:
            return
        if not self._stale:
            self._stale = True
            self.counters['stale_events'] += 1
            self._stop_tracking()
        self.get_logger().warning(f'odometry is {age:.2f} s old (> {self._options.odom_timeout}'
                                  ' s): zero command, integral reset',
                                  throttle_duration_sec=1.0)
        self._publish_command(0.0, 0.0, self._now_ns())

    # ---------------------------------------------------------------------------- publishing
    def _publish_command(self, v: float, w: float, stamp: int) -> None:
        if self._cmd_type is TwistStamped:
            data = self._stamped_writer.pack(stamp, v, w)
        else:
            data = wire.twist(v, w)
        if self._unsent is not None:  # lock-step, before the first command went out
            self._unsent.append((contract.CMD_VEL, self._cmd_pub, data))
            self._flush_unsent()
            return
        self._send_command(data)
        if not self._options.lockstep:
            self._predictor.record_sent((v, w))

    def _flush_unsent(self) -> None:
        """
        Send the held first command(s) once ``min_cmd_subscribers`` readers are matched.

        Lock-step only.  Matching is per side: the plant's reader may see this writer (and
        the plant start) before this writer has matched that reader; a command sent meanwhile
        never arrives (volatile), and the plant waits its whole start timeout for it —
        measured with 8 robots on two cores: one plant in eight waited 48 s, its step 0 a
        missed step, while this node had answered it at once.
        """
        if not self._unsent:
            return
        matched = self._cmd_pub.get_subscription_count()
        wanted = self._options.min_cmd_subscribers
        now = time.monotonic()
        if self._hold_since is None:
            self._hold_since = now
        waited = now - self._hold_since
        if matched < wanted and waited < self._options.first_command_timeout:
            if self._hold_timer is None:
                self._hold_timer = self.create_timer(
                    0.005, self._flush_unsent, clock=Clock(clock_type=ClockType.STEADY_TIME))
            return
        if matched < wanted:
            self.get_logger().warning(
                f'first command held {waited:.1f} s for {wanted} matched cmd_vel '
                f'subscribers, {matched} matched: sent anyway')
        elif waited > 0.0:
            self.get_logger().info(f'first command held {waited * 1e3:.0f} ms until its '
                                   f'{wanted} cmd_vel subscribers were matched')
        self.counters['first_command_hold_ms'] = round(waited * 1e3)
        unsent, self._unsent = self._unsent, None
        if self._hold_timer is not None:
            self._hold_timer.cancel()
            self.destroy_timer(self._hold_timer)
            self._hold_timer = None
        self._send_held(unsent)

    def _send_held(self, held: list) -> None:
        """Send the held first outputs (internals and commands) in the order they came."""
        for topic, publisher, data in held:
            publisher.publish(data)
            if topic in self._taps:      # (the disturbance estimate has no viewer copy)
                self._taps[topic].offer(data)

    def _send_command(self, data: bytes) -> None:
        self._cmd_pub.publish(data)
        self._taps[contract.CMD_VEL].offer(data)
        collect_due()   # the step's output is out: a due collection delays nothing of it

    def _publish_internals(self, stamp: int, out: ControlOutput) -> None:
        vector, stamped, taps = self._vector_writer.pack, self._stamped_writer.pack, self._taps
        outputs = ((contract.SLIDING_SURFACE, self._surface_pub, vector(stamp, *out.surface)),
                   (contract.TRACKING_ERROR, self._error_pub, vector(stamp, *out.error)),
                   (contract.NOMINAL_CMD, self._nominal_pub, stamped(stamp, *out.nominal)),
                   (contract.SWITCHING_CMD, self._switching_pub,
                    stamped(stamp, *out.switching)), *self._health.messages(stamp))
        if self._unsent is not None:
            # Held with the first command: a monitor or recorder whose cmd_vel reader this
            # node's writer has matched has had its other readers matched first (they are
            # created before it), so what is held reaches every one of them.
            self._unsent.extend(outputs)
            return
        for topic, publisher, data in outputs:
            publisher.publish(data)
            if topic in taps:
                taps[topic].offer(data)

    def _watch_graph(self) -> None:
        """Report a second odom publisher or another cmd_vel publisher (ros/intruders.py)."""
        before = self._intruders.intruders
        found = self._intruders.graph_intruders()
        if found and found != before:
            self.counters['graph_intruders'] += 1
            self.get_logger().error('intruder on the domain: ' + '; '.join(found))

    def _publish_diagnostics(self) -> None:
        if self._fault is not None:
            level, message = ERROR, self._fault
        elif self._stale or self._last_odom_receipt is None:
            level, message = WARN, 'no fresh odometry: holding the robot'
        elif self._reference_missing:
            level, message = WARN, 'no fresh reference: holding the robot'
        else:
            level, message = OK, 'tracking'
        health_level, health_message, health_values = self._health.diagnostic()
        if health_level is not None and health_level > level:
            level, message = health_level, 'sliding health: ' + health_message
        path_values = {}
        if self._path is not None:
            path_level, path_message, path_values = self._path.diagnostic()
            if path_level == ERROR or (path_level is not None and level == OK):
                level, message = path_level, path_message
        if self._intruders.holding or (self._intruders.intruders and level == OK):
            level, message = ERROR, 'intruder: ' + ('; '.join(self._intruders.intruders)
                                                    or 'odometry from two sources')
        age = 'none' if self._last_odom_receipt is None \
            else f'{seconds(self._now_ns() - self._last_odom_receipt):.3f}'
        values = dict(self.counters, odom_age_s=age, law=self.law.name, mode=self.law.params.mode,
                      intruders='; '.join(self._intruders.intruders) or 'none', **path_values,
                      **health_values)
        self._diagnostics_pub.publish(diagnostic_array(self, 'control', level, message, values))

    def on_shutdown(self) -> None:
        """Publish a zero command (and the final counters) before the node goes."""
        unsent, self._unsent = self._unsent or [], None   # nothing waits any longer
        self._send_held(unsent)
        self._publish_command(0.0, 0.0, self._now_ns())
        self._publish_diagnostics()
        self.get_logger().info('zero command sent; controller stopped')


HELP = ('The ISMC trajectory-tracking controller (Bessas et al. 2016): odometry and reference'
        ' in, cmd_vel out, with the sliding surface, tracking error and both command parts '
        'published for monitoring.')


def main(args=None) -> int:
    """Entry point of ``ros2 run ismc_controller ismc_controller``."""
    return run_node(IsmcControllerNode, args,
                    help_text=lambda: node_help('ismc_controller', HELP))


if __name__ == '__main__':
    exit_process(main())
