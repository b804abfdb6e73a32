"""
What the three nodes share on the ROS side: QoS, parameter declaration, message conversion.

QoS (defined once, here)
------------------------
Every publisher keeps a deep history (:data:`HISTORY_DEPTH` = 1000 samples).  A lock-step run
publishes far faster than real time, and with DDS keep-last a reliable reader that falls
behind by more than the *writer's* depth loses samples for good: a recorder sharing two cores
with four other processes stalls for tens of milliseconds at a time (measured: gaps of up to
68 steps with depth 10).  1000 samples cover 5 s of a 200 Hz run.

* :data:`STATE_QOS` — ``odom``: reliable, volatile.  Before step 0 the lock-step plant waits
  until its ``odom`` has as many subscribers as it was told to expect, so nothing is lost
  to late discovery; volatile, so a late joiner does not get a burst of stale odometry.
* :data:`REFERENCE_QOS` — ``reference``: reliable, transient-local, so a controller that
  matches the reference publisher a moment late (DDS discovery of a late joiner takes
  seconds here) still gets the references of the first steps instead of stalling the loop.
* :data:`COMMAND_QOS` — ``cmd_vel``: reliable, volatile (as turtlesim and
  diff_drive_controller): a command is never replayed to a late-joining base.
* :data:`MONITOR_QOS` — ``ismc/*``, ``sim_plant/disturbance``: reliable, volatile.
* :data:`PATH_QOS` — ``reference_path``: reliable, transient-local, depth 1 (one latched
  message with the whole trajectory, as map servers publish maps).
* :data:`CLOCK_QOS` — ``/clock`` from the plant and the reference's lock-step subscription:
  reliable, transient-local, so a reference publisher that matches late still gets the tick the
  plant is waiting on; rclpy's time source subscribes best-effort and volatile, which this
  publisher serves.
* ``/diagnostics``: rclpy's default (reliable, volatile, depth 10).
* Subscriptions of monitors and recorders: :func:`recording_qos` (deep, reliable).

Parameters are declared from the core's tables (:mod:`ismc_controller.parameters`) with
description, unit and range; changes are validated in the on-set callback (a refused change
says why and keeps the old values) and applied in the post-set callback.
"""

from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, Callable, Dict, Iterable, List, Optional, Tuple

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from ismc_controller.geometry import quaternion_to_yaw, yaw_to_quaternion
from ismc_controller.parameters import from_mapping, specs
from ismc_controller.scenarios import ros_parameter_name
from ismc_controller.timing import stamp_nanoseconds
from ismc_controller.trajectories import ReferenceSample
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

HISTORY_DEPTH = 1000


def _qos(durability: DurabilityPolicy, depth: int = HISTORY_DEPTH) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


STATE_QOS = _qos(DurabilityPolicy.VOLATILE)
REFERENCE_QOS = _qos(DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND_QOS = _qos(DurabilityPolicy.VOLATILE)
MONITOR_QOS = _qos(DurabilityPolicy.VOLATILE)
PATH_QOS = _qos(DurabilityPolicy.TRANSIENT_LOCAL, depth=1)
CLOCK_QOS = _qos(DurabilityPolicy.TRANSIENT_LOCAL)
DIAGNOSTICS_QOS = 10
# Monitors and recorders: a lock-step run publishes far faster than real time, and a keep-last
# reader that falls behind drops the oldest samples; a deep queue keeps every one.
RECORDING_DEPTH = 100_000


def recording_qos(durability: DurabilityPolicy) -> QoSProfile:
    """Return a monitor's or recorder's subscription QoS: reliable, deep, given durability."""
    return _qos(durability, RECORDING_DEPTH)


# ---------------------------------------------------------------------------- time and stamps
stamp_to_ns = stamp_nanoseconds  # the one conversion, shared with the ROS-free checker


def ns_to_stamp(nanoseconds: int) -> TimeMsg:
    """Return integer nanoseconds as a ``builtin_interfaces/Time``."""
    sec, nanosec = divmod(int(nanoseconds), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


# --------------------------------------------------------------------------- message helpers
def pose_from_odometry(msg: Odometry) -> Tuple[float, float, float]:
    """
    Return (x, y, θ) of an odometry message, refusing bad input.

    :param msg: the odometry.
    :return: (x [m], y [m], θ [rad] in (−π, π]).
    :raises ValueError: on a non-finite position or a bad quaternion.
    """
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    if not (math.isfinite(p.x) and math.isfinite(p.y)):
        raise ValueError(f'position is not finite: ({p.x!r}, {p.y!r})')
    return (p.x, p.y, quaternion_to_yaw(q.x, q.y, q.z, q.w))


def reference_from_odometry(msg: Odometry) -> ReferenceSample:
    """
    Return the reference sample carried by a ``reference`` message.

    :param msg: pose = qr, twist = (vr, wr).
    :return: the sample (θr wrapped, as the quaternion carries it).
    :raises ValueError: on non-finite values or a bad quaternion.
    """
    x, y, theta = pose_from_odometry(msg)
    v, w = msg.twist.twist.linear.x, msg.twist.twist.angular.z
    if not (math.isfinite(v) and math.isfinite(w)):
        raise ValueError(f'feed-forward is not finite: ({v!r}, {w!r})')
    return ReferenceSample(x, y, theta, v, w)


def fill_odometry(msg: Odometry, stamp_ns: int, frame_id: str, child_frame_id: str,
                  x: float, y: float, theta: float, v: float, w: float,
                  v_lateral: float = 0.0) -> Odometry:
    """Fill an odometry message (pose in ``frame_id``, twist in ``child_frame_id``)."""
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = x
    msg.pose.pose.position.y = y
    msg.pose.pose.position.z = 0.0
    qx, qy, qz, qw = yaw_to_quaternion(theta)
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = qx, qy, qz, qw
    msg.twist.twist.linear.x = v
    msg.twist.twist.linear.y = v_lateral
    msg.twist.twist.angular.z = w
    return msg


def vector3_stamped(stamp_ns: int, frame_id: str, x: float, y: float,
                    z: float = 0.0) -> Vector3Stamped:
    """Build a ``geometry_msgs/Vector3Stamped``."""
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = float(x), float(y), float(z)
    return msg


def diagnostic_array(node: Node, name: str, level: int, message: str,
                     values: Dict[str, Any]) -> DiagnosticArray:
    """Build a one-status ``/diagnostics`` message stamped with the node's clock."""
    status = DiagnosticStatus(level=bytes([level]), name=f'{node.get_name()}: {name}',
                              message=message, hardware_id=node.get_fully_qualified_name(),
                              values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = node.get_clock().now().to_msg()
    return array


OK, WARN, ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


# ------------------------------------------------------------------------------- parameters
def _descriptor(field_spec, read_only: bool) -> ParameterDescriptor:
    unit = f' [{field_spec.unit}]' if field_spec.unit else ''
    descriptor = ParameterDescriptor(description=field_spec.description + unit,
                                     read_only=read_only)
    if field_spec.value_type is float and field_spec.minimum is not None \
            and field_spec.maximum is not None:
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=float(field_spec.minimum), to_value=float(field_spec.maximum),
            step=0.0)]
    elif field_spec.value_type is int and field_spec.minimum is not None \
            and field_spec.maximum is not None:
        descriptor.integer_range = [IntegerRange(from_value=int(field_spec.minimum),
                                                 to_value=int(field_spec.maximum), step=1)]
    if field_spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(field_spec.choices)
    return descriptor


@dataclasses.dataclass
class _Table:
    table: type
    prefix: str
    dynamic: bool
    value: Any
    names: Dict[str, str]   # ROS name → field name


class ParameterTables:
    """
    Declares a node's parameters from core tables and keeps the validated values.

    :param node: the node.
    :param tables: (table class, ROS prefix, changeable at run time) for each table.
    :param on_change: called with {table class: new value} after an accepted change.
    """

    def __init__(self, node: Node, tables: Iterable[Tuple[type, str, bool]],
                 on_change: Optional[Callable[[Dict[type, Any]], None]] = None) -> None:
        """Declare every parameter, read and validate the initial values."""
        self._node = node
        self._tables: List[_Table] = []
        self._on_change = on_change
        for table, prefix, dynamic in tables:
            names = {}
            values = {}
            for field_spec in specs(table):
                ros_name = ros_parameter_name(table, prefix, field_spec.name)
                names[ros_name] = field_spec.name
                parameter = node.declare_parameter(
                    ros_name, field_spec.default, _descriptor(field_spec, not dynamic))
                values[field_spec.name] = parameter.value
            value = from_mapping(table, values, what=f'{node.get_name()} parameters')
            self._tables.append(_Table(table, prefix, dynamic, value, names))
        node.add_on_set_parameters_callback(self._validate)
        node.add_post_set_parameters_callback(self._apply)

    def get(self, table: type) -> Any:
        """Return the value in force of one table."""
        for entry in self._tables:
            if entry.table is table:
                return entry.value
        raise KeyError(table)

    def _candidates(self, parameters) -> Dict[int, Dict[str, Any]]:
        changes: Dict[int, Dict[str, Any]] = {}
        for parameter in parameters:
            for index, entry in enumerate(self._tables):
                if parameter.name in entry.names:
                    changes.setdefault(index, {})[entry.names[parameter.name]] = \
                        parameter.value
        return changes

    def _validate(self, parameters) -> SetParametersResult:
        try:
            for index, values in self._candidates(parameters).items():
                entry = self._tables[index]
                from_mapping(entry.table, values, base=entry.value,
                             what=f'{self._node.get_name()} parameters')
        except ValueError as exc:
            self._node.get_logger().warning(f'parameter change refused: {exc}')
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply(self, parameters) -> None:
        changed = {}
        for index, values in self._candidates(parameters).items():
            entry = self._tables[index]
            entry.value = from_mapping(entry.table, values, base=entry.value)
            changed[entry.table] = entry.value
        if changed:
            self._node.get_logger().info(
                'parameters changed: ' + ', '.join(p.name for p in parameters))
            if self._on_change is not None:
                self._on_change(changed)


def run_node(node_factory: Callable[..., Node], args=None,
             until: Optional[Callable[[Node], bool]] = None) -> int:
    """
    Run a node with the standard ``main()`` shape: spin, Ctrl-C, clean shutdown.

    rclpy's own signal handler would shut the context down before the node could publish its
    last (zero) command, so SIGINT and SIGTERM are handled here: while spinning they only set a
    flag that ends the spin loop (an exception raised inside a callback would be caught and
    logged by the EventsExecutor as a "FATAL Exception in callback"), before that they raise
    KeyboardInterrupt; then the node's ``on_shutdown()`` runs while the context is valid.

    :param node_factory: builds the node (called after ``rclpy.init``).
    :param args: command-line arguments for ``rclpy.init``.
    :param until: stop spinning once this returns True (the plant's end of run).
    :return: the process exit code: 0, or 1 if the node could not start (bad parameters).

    The executor is rclpy's EventsExecutor (about 4× faster than the SingleThreadedExecutor
    here; always spun with a finite timeout, as it never dispatches with None), or the
    SingleThreadedExecutor when ``ISMC_EXECUTOR=single`` or the node's ``executor_kind`` is
    ``'single'`` (the recorder: the EventsExecutor of rclpy 7.1.6 fails on raw subscriptions
    with "SystemError: null argument to internal routine").
    """
    import signal

    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from rclpy.signals import SignalHandlerOptions

    state = {'spinning': False, 'stop': False}

    def interrupt(signum, frame):
        state['stop'] = True
        if not state['spinning']:
            raise KeyboardInterrupt

    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    code = 0
    try:
        try:
            node = node_factory()
        except (ValueError, LookupError, ParameterException) as exc:  # bad start-up: say why
            rclpy.logging.get_logger('ismc_controller').fatal(str(exc))
            return 1
        kind = getattr(node, 'executor_kind', os.environ.get('ISMC_EXECUTOR', 'events'))
        executor = EventsExecutor() if kind == 'events' else SingleThreadedExecutor()
        executor.add_node(node)
        state['spinning'] = True
        while rclpy.ok() and not state['stop'] and (until is None or not until(node)):
            executor.spin_once(timeout_sec=0.1)
        if state['stop']:
            # A recorder drains what is still queued before it finishes its file.
            drain = getattr(node, 'drain_on_shutdown', None)
            if drain is not None and rclpy.ok():
                _drain(executor, drain)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        state['spinning'] = False
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            try:
                node.on_shutdown()
                wait_for_acknowledgements(node)
            except Exception as exc:  # noqa: BLE001 - report, but still shut down cleanly
                node.get_logger().error(f'shutdown action failed: {exc}')
            node.destroy_node()
        rclpy.try_shutdown()
    return code


def _drain(executor, progress: Callable[[], int], quiet: float = 0.3,
           limit: float = 5.0) -> None:
    """Spin until ``progress()`` stops changing for ``quiet`` s (at most ``limit`` s)."""
    import time
    deadline = time.monotonic() + limit
    last, last_change = progress(), time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - last_change < quiet:
        executor.spin_once(timeout_sec=0.05)
        if progress() != last:
            last, last_change = progress(), time.monotonic()


def wait_for_acknowledgements(node: Node, timeout: float = 5.0) -> bool:
    """
    Wait until every reliable publisher of the node has its samples acknowledged.

    A process that exits right after publishing destroys its DDS writers, and a reader that
    was behind (a recorder) never gets the last samples.  Bounded by ``timeout`` in total.

    :param node: the node.
    :param timeout: the longest wait [s] (wall).
    :return: True if everything was acknowledged in time.
    """
    import time

    from rclpy.duration import Duration
    deadline = time.monotonic() + timeout
    done = True
    for publisher in list(node.publishers):
        remaining = max(0.0, deadline - time.monotonic())
        done = publisher.wait_for_all_acked(Duration(seconds=remaining)) and done
    return done
