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
Reading a bag into a recording, and the run's series and metrics measured from it.

One pass over the bag (:func:`read`) collects what the check needs: the run's topics (the
names of :mod:`ismc_controller.system.contract`; relative names resolve in the run's
namespace, found from the topic ``…/ismc/tracking_error`` or given with ``--namespace``),
their message counts and log times, stamps, series and NaN/Inf counts, the controller's mode
and the plant's missed steps from ``/diagnostics``, and the ``ismc_run`` metadata record.
A fleet bag (:mod:`ismc_controller.system.fleet`) holds one run per namespace: reading one
robot decodes only its topics and the shared ``/diagnostics`` (its statuses told apart by the
nodes' full names), takes its clock ``<ns>/clock`` and its record ``ismc_run<ns>``.

What is then computed from the recorded topics:

* the run metrics of :func:`ismc_controller.core.run_series.series_metrics` — the same function
  the live monitor uses, over the same series: samples t_k = stamps of
  ``ismc/tracking_error`` (from the first), position error ‖(xe, ye)‖, u = ``cmd_vel`` in
  order, s from ``ismc/sliding_surface``.  RMS / max / final position error over the window
  [3, 10] s, max |s1| [rad], |s2| [m], max |v| [m/s], |w| [rad/s], control total variation,
  first time under 5 cm, settling time (see :mod:`ismc_controller.core.metrics`).  When the
  recording ends between a sample and its command (a recovered bag), the samples without a
  command are left out and counted (``samples_without_command``)
  (:func:`measure_series`);
* the bag-level figures (topics, steps, wheels) are in :mod:`ismc_controller.bag.check.figures`,
  a path run's (cross-track error, goal, limits) in :mod:`ismc_controller.bag.check.path_rules`;
  this module collects what they read: per-topic counts and log times, the stamps of every
  stamped run topic (header stamp; ``/clock``'s clock), the NaN/Inf count over every decoded
  floating-point field of the run's topics, the ``joint_states`` and ``ground_truth``
  series, the twists of ``reference``, and every ``reference_path`` message.

Before any of it, the bag must be one the standard readers (rosbag2, Foxglove,
mcap-ros2-support) read: :meth:`BagContents.raw_by_topic` with ``check=True`` checks every
channel's encodings, schema and type hash, the ``rosbag2`` metadata record and every
payload's size (:mod:`ismc_controller.bag.validation`), and raises :class:`BagError` (exit 2)
otherwise; what is readable but odd (log times that run backwards) becomes a ``warning:``
note.

ROS-free.  The bag is read once, undecoded (:meth:`BagContents.raw_by_topic`); the run's
fixed layouts are read column-wise from the CDR bytes with numpy
(:mod:`ismc_controller.bag.columns`), anything else (``/diagnostics``, a topic whose frames
change) is decoded by mcap_ros2 through :mod:`ismc_controller.bag.reader`.
"""

from __future__ import annotations

import array
import dataclasses
import math
from types import SimpleNamespace
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

from ismc_controller.bag.check.spec import PathLike
from ismc_controller.bag.columns import count_non_finite, read_columns
from ismc_controller.bag.reader import BagError, open_bag
from ismc_controller.core.geometry import planar_yaw
from ismc_controller.core.metrics import METRIC_KEYS
from ismc_controller.core.run_series import series_metrics
from ismc_controller.core.timing import seconds, stamp_nanoseconds
from ismc_controller.system import contract
from ismc_controller.system.scenarios import Scenario
import numpy as np

#: Topics the check cannot do without (relative: they resolve in the run's namespace).
REQUIRED_TOPICS = contract.REQUIRED_TOPICS
#: The message types the check reads the required topics as.
REQUIRED_TYPES: Mapping[str, Tuple[str, ...]] = {
    name: contract.TOPICS[name].types for name in REQUIRED_TOPICS}
#: The run's topics: their stamps and numeric fields are checked when present.
RUN_TOPICS = contract.RUN_TOPICS
#: The topic whose name gives the namespace of the run.
ANCHOR_TOPIC = contract.ANCHOR_TOPIC
#: Name of the bag's run-context metadata record (written by ``ismc_record``).
RUN_METADATA = contract.RUN_RECORD


# ------------------------------------------------------------------------------ bag reading
def _count_non_finite(value: Any) -> int:
    """Count NaN/Inf in every float of a decoded message (SimpleNamespace tree)."""
    if isinstance(value, float):
        return 0 if math.isfinite(value) else 1
    if isinstance(value, SimpleNamespace):
        # mcap_ros2's message classes keep their fields in __slots__ (vars() is empty).
        fields = getattr(type(value), '__slots__', None) or list(vars(value))
        return sum(_count_non_finite(getattr(value, name)) for name in fields)
    if isinstance(value, array.array):
        return int(np.count_nonzero(~np.isfinite(value))) if value.typecode in 'fd' else 0
    if isinstance(value, (list, tuple)):
        if value and isinstance(value[0], float):
            return sum(1 for v in value if isinstance(v, float) and not math.isfinite(v))
        return sum(_count_non_finite(v) for v in value)
    return 0


def _stamp_ns(message: Any) -> Optional[int]:
    header = getattr(message, 'header', None)
    stamp = getattr(header, 'stamp', None) if header is not None \
        else getattr(message, 'clock', None)
    if stamp is None:
        return None
    return stamp_nanoseconds(stamp)


def _pose(message: Any) -> Tuple[float, float, float, float, float, float]:
    pose = message.pose.pose
    o = pose.orientation
    return (pose.position.x, pose.position.y, o.x, o.y, o.z, o.w)


def _path(stamp: Optional[int], message: Any) -> Tuple[int, Tuple[Tuple[float, ...], ...]]:
    """Read a nav_msgs/Path: (header stamp [ns], ((pose stamp [ns], x, y, θ), ...))."""
    poses = message.poses
    rows = np.array([(p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z,
                      p.pose.orientation.w) for p in poses], dtype=float).reshape(-1, 4)
    yaws = _yaw(rows).tolist()
    return (stamp or 0, tuple((stamp_nanoseconds(p.header.stamp), p.pose.position.x,
                               p.pose.position.y, yaw) for p, yaw in zip(poses, yaws)))


def _yaw(quaternions: np.ndarray) -> np.ndarray:
    """Heading of (x, y, z, w) rows [rad], wrapped to (−π, π]."""
    x, y, z, w = (quaternions[:, i] for i in range(4))
    return planar_yaw(x, y, z, w, atan2=np.arctan2)


def _resolve_namespace(path: PathLike, topics: Sequence[str],
                       namespace: Optional[str]) -> str:
    if namespace is not None:
        namespace = '/' + namespace.strip('/') if namespace.strip('/') else ''
        return namespace
    suffix = '/' + ANCHOR_TOPIC
    candidates = sorted({t[:-len(suffix)] for t in topics if t.endswith(suffix)})
    if not candidates:
        raise BagError(path, f'required topic {ANCHOR_TOPIC} is not in the bag (topics: '
                       f'{", ".join(topics) or "none"}): not a recording of an ISMC run?')
    if len(candidates) > 1:
        raise BagError(path, f'the bag holds several runs (namespaces '
                       f'{", ".join(c or "/" for c in candidates)}); choose one with '
                       '--namespace')
    return candidates[0]


def _resolve(namespace: str, topic: str) -> str:
    return topic if topic.startswith('/') else f'{namespace}/{topic}'


@dataclasses.dataclass
class Recording:
    """
    What one pass over the bag collects (filled by :func:`read`, read-only afterwards).

    :ivar namespace: the run's namespace (``''`` for none).
    :ivar metadata: the ``ismc_run`` metadata record (empty when the bag has none).
    :ivar notes: remarks on the reading (a missing metadata record).
    :ivar counts: messages per topic, in channel order.
    :ivar first_log: first log time per topic [ns].
    :ivar last_log: last log time per topic [ns].
    :ivar non_finite: NaN/Inf count per run topic.
    :ivar stamps: the stamps of every stamped run topic, in log order [ns].
    :ivar error: (stamp, (xe, ye, θe)) of ``ismc/tracking_error``.
    :ivar surface: (stamp, (s1, s2, 0)) of ``ismc/sliding_surface``.
    :ivar commands: (v, w) of ``cmd_vel``, in order.
    :ivar switching: (stamp, (ud_v, ud_w)) of ``ismc/switching_cmd`` (the health's input).
    :ivar estimate: (stamp, (p̂1, 0, p̂3)) of ``ismc/disturbance_estimate`` (absent in a bag
        made before the controller published it).
    :ivar early_commands: ``cmd_vel`` messages logged before the first tracking-error sample:
        in real time these are the controller's watchdog zeros while it waited for odometry
        (they answer no sample).
    :ivar odom: (stamp, (x, y, qx, qy, qz, qw)) of ``odom``.
    :ivar reference: (stamp, (x, y, qx, qy, qz, qw)) of ``reference``.
    :ivar ground_truth: (stamp, (x, y, qx, qy, qz, qw)) of ``ground_truth``.
    :ivar joint_states: (stamp, (ωL, ωR)) of ``joint_states`` (velocities, in name order).
    :ivar twists: per relative topic (``reference``): (v, w) of each message's twist, in the
        order of :attr:`reference`.
    :ivar paths: the ``reference_path`` messages in log order: (header stamp [ns], its poses
        as (stamp [ns], x [m], y [m], θ wrapped [rad])).
    :ivar diagnostics_mode: the controller's ``mode`` from ``/diagnostics``, or None.
    :ivar plant_missed_steps: the plant's last ``missed_steps`` in ``/diagnostics``, or None.
    :ivar guard_trips: the controller's largest ``guard_trips`` in ``/diagnostics``, or None.
    """

    namespace: str = ''
    metadata: Dict[str, str] = dataclasses.field(default_factory=dict)
    notes: List[str] = dataclasses.field(default_factory=list)
    counts: Dict[str, int] = dataclasses.field(default_factory=dict)
    first_log: Dict[str, int] = dataclasses.field(default_factory=dict)
    last_log: Dict[str, int] = dataclasses.field(default_factory=dict)
    non_finite: Dict[str, int] = dataclasses.field(default_factory=dict)
    stamps: Dict[str, List[int]] = dataclasses.field(default_factory=dict)
    error: List[Tuple[int, Tuple[float, float, float]]] = dataclasses.field(
        default_factory=list)
    surface: List[Tuple[int, Tuple[float, float, float]]] = dataclasses.field(
        default_factory=list)
    commands: List[Tuple[float, float]] = dataclasses.field(default_factory=list)
    switching: List[Tuple[int, Tuple[float, float]]] = dataclasses.field(default_factory=list)
    estimate: List[Tuple[int, Tuple[float, float, float]]] = dataclasses.field(
        default_factory=list)
    early_commands: int = 0
    odom: List[Tuple[int, Tuple[float, ...]]] = dataclasses.field(default_factory=list)
    reference: List[Tuple[int, Tuple[float, ...]]] = dataclasses.field(default_factory=list)
    ground_truth: List[Tuple[int, Tuple[float, ...]]] = dataclasses.field(default_factory=list)
    joint_states: List[Tuple[int, Tuple[float, ...]]] = dataclasses.field(default_factory=list)
    twists: Dict[str, List[Tuple[float, float]]] = dataclasses.field(
        default_factory=lambda: {contract.REFERENCE: []})
    paths: List[Tuple[int, Tuple[Tuple[float, ...], ...]]] = dataclasses.field(
        default_factory=list)
    diagnostics_mode: Optional[str] = None
    plant_missed_steps: Optional[int] = None
    guard_trips: Optional[int] = None


def read(path: PathLike, namespace: Optional[str] = None) -> Recording:
    """
    Read the bag once: its run metadata and every series and statistic the check needs.

    :param path: the ``.mcap`` file (or a bag directory holding one).
    :param namespace: the run's namespace; None: found from ``…/ismc/tracking_error``.
    :return: the recording.
    :raises BagError: if the bag cannot be read, holds no run or several, or a required
        topic is missing or of another type.
    """
    with open_bag(path) as bag:
        topics = list(bag.topics())
        namespace = _resolve_namespace(path, topics, namespace)
        names = {topic: _resolve(namespace, topic) for topic in RUN_TOPICS}
        if namespace and contract.clock_topic(namespace) in topics:
            names[contract.CLOCK] = contract.clock_topic(namespace)  # a fleet's robot
        missing = [names[t] for t in REQUIRED_TOPICS if names[t] not in topics]
        if missing:
            raise BagError(path, f'required topic{"s" if len(missing) > 1 else ""} '
                           f'{", ".join(missing)} not in the bag (topics: '
                           f'{", ".join(topics)})')
        info = bag.topics()
        for relative, types in REQUIRED_TYPES.items():
            found = info[names[relative]].type_name
            if found not in types:
                raise BagError(path, f'has type {found or "(no schema)"}, expected '
                               f'{" or ".join(types)}', topic=names[relative])
        # Only this run's topics and the diagnostics: a fleet bag holds many runs.
        wanted = [t for t in topics if t in names.values() or t.endswith(contract.DIAGNOSTICS)]
        recording = Recording(namespace=namespace,
                              counts={topic: 0 for topic in wanted})  # channel order
        record_names = bag.metadata_names()
        own_record = contract.run_record_name(namespace)
        if own_record in record_names:  # a robot of a fleet bag
            recording.metadata = bag.metadata(own_record)
        elif RUN_METADATA in record_names:
            recording.metadata = bag.metadata(RUN_METADATA)
        else:
            recording.notes.append(f'no {RUN_METADATA!r} metadata record: scenario, '
                                   'parameters and timing unknown, the checks that need '
                                   'them are skipped')
        run_topics = {name: relative for relative, name in names.items() if name in topics}
        raw = bag.raw_by_topic(check=True)  # checks what the standard readers need, or raises
        recording.notes.extend(f'warning: {warning}' for warning in bag.warnings)
        for topic, (payloads, log_times) in raw.items():
            if topic not in recording.counts:  # another robot's topic in a fleet bag
                continue
            recording.counts[topic] = len(payloads)
            recording.first_log[topic] = log_times[0]
            recording.last_log[topic] = log_times[-1]
            relative = run_topics.get(topic)
            if relative is None:
                if topic.endswith(contract.DIAGNOSTICS):
                    decode = bag.decoder(topic)
                    for data in payloads:
                        _read_diagnostics(decode(data), recording, recording.namespace)
                continue
            type_name = info[topic].type_name
            columns = read_columns(type_name, payloads)
            if columns is not None:
                _add_columns(recording, topic, relative, type_name, columns)
            else:  # not one of the fixed layouts: decode message by message
                decode = bag.decoder(topic)
                for data in payloads:
                    _add_message(recording, topic, decode(data), relative)
        recording.early_commands = _early_commands(bag, raw, names)
    drop_references_not_started(recording)
    return recording


#: A stamp this late is a wall-clock time (real time), never a sim time [ns] (11.6 days).
WALL_CLOCK_STAMP = 10 ** 15


def drop_references_not_started(recording: Recording) -> int:
    """
    Drop a real-time run's references stamped 0: the reference publisher's "ready, not started".

    Before the first odometry the reference publisher sends qr(0) at rest stamped 0
    (``ros/reference_node.py``); in a recorded real-time run those messages come before the
    trajectory, and a time axis from the run's stamps would put them 1.8e9 s before it.  In
    lock-step a stamp 0 is the run's first instant, so only a bag whose references carry
    wall-clock stamps loses them.

    :return: how many were dropped (also said in ``recording.notes``).
    """
    if not recording.reference or max(s for s, _ in recording.reference) < WALL_CLOCK_STAMP:
        return 0
    keep = [stamp != 0 for stamp, _ in recording.reference]
    kept = [row for row, wanted in zip(recording.reference, keep) if wanted]
    dropped = len(recording.reference) - len(kept)
    if dropped:
        recording.reference = kept
        twists = recording.twists[contract.REFERENCE]
        recording.twists[contract.REFERENCE] = [t for t, wanted in zip(twists, keep) if wanted]
        recording.notes.append(f'{dropped} reference message(s) stamped 0 before the '
                               'trajectory started (ready, not started) left out of the series')
    return dropped


def _early_commands(bag, raw, names) -> int:
    """Count the ``cmd_vel`` messages logged before the first tracking-error sample."""
    commands, errors = raw.get(names[contract.CMD_VEL]), raw.get(names[contract.TRACKING_ERROR])
    if not commands:
        return 0
    if not errors:
        return len(commands[0])
    first = errors[1][0]
    times = np.asarray(commands[1], dtype=np.int64)
    early = int(np.count_nonzero(times < first))
    if np.any(times == first):  # a tie in log time: the order in the bag decides
        for item in bag.messages([names[contract.CMD_VEL], names[contract.TRACKING_ERROR]],
                                 start_ns=first, end_ns=first + 1, decode=False):
            if item.topic == names[contract.TRACKING_ERROR]:
                break
            early += 1
    return early


def _add_columns(recording: Recording, topic: str, relative: str, type_name: str,
                 columns: Dict[str, np.ndarray]) -> None:
    """Add a run topic read column-wise (the same values :func:`_add_message` keeps)."""
    recording.non_finite[topic] = recording.non_finite.get(topic, 0) \
        + count_non_finite(columns)
    stamps = columns['stamp'].tolist() if 'stamp' in columns else None
    if stamps is not None:
        recording.stamps.setdefault(topic, []).extend(stamps)

    def rows(*names):
        return list(zip(*(columns[name].tolist() for name in names)))
    if relative in (contract.TRACKING_ERROR, contract.SLIDING_SURFACE):
        target = recording.error if relative == contract.TRACKING_ERROR else recording.surface
        target.extend(zip(stamps, rows('vector.x', 'vector.y', 'vector.z')))
    elif relative == contract.DISTURBANCE_ESTIMATE:
        recording.estimate.extend(zip(stamps, rows('vector.x', 'vector.y', 'vector.z')))
    elif relative == contract.SWITCHING_CMD:
        recording.switching.extend(zip(stamps, rows('twist.linear.x', 'twist.angular.z')))
    elif relative == contract.CMD_VEL:
        prefix = 'twist.' if type_name == contract.TWIST_STAMPED else ''
        recording.commands.extend(rows(f'{prefix}linear.x', f'{prefix}angular.z'))
    elif relative in (contract.ODOM, contract.REFERENCE, contract.GROUND_TRUTH):
        target = {contract.ODOM: recording.odom, contract.REFERENCE: recording.reference,
                  contract.GROUND_TRUTH: recording.ground_truth}[relative]
        target.extend(zip(stamps, rows(
            'pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.orientation.x',
            'pose.pose.orientation.y', 'pose.pose.orientation.z', 'pose.pose.orientation.w')))
        if relative in recording.twists:
            recording.twists[relative].extend(rows('twist.twist.linear.x',
                                                   'twist.twist.angular.z'))


def _add_message(recording: Recording, topic: str, message: Any, relative: str) -> None:
    """Add one decoded message of a run topic to the recording."""
    recording.non_finite[topic] = recording.non_finite.get(topic, 0) \
        + _count_non_finite(message)
    stamp = _stamp_ns(message)
    if stamp is not None:
        recording.stamps.setdefault(topic, []).append(stamp)
    if relative == contract.TRACKING_ERROR:
        v = message.vector
        recording.error.append((stamp, (v.x, v.y, v.z)))
    elif relative == contract.SLIDING_SURFACE:
        v = message.vector
        recording.surface.append((stamp, (v.x, v.y, v.z)))
    elif relative == contract.DISTURBANCE_ESTIMATE:
        v = message.vector
        recording.estimate.append((stamp, (v.x, v.y, v.z)))
    elif relative == contract.SWITCHING_CMD:
        twist = message.twist
        recording.switching.append((stamp, (twist.linear.x, twist.angular.z)))
    elif relative == contract.CMD_VEL:
        twist = getattr(message, 'twist', message)  # Twist or TwistStamped
        recording.commands.append((twist.linear.x, twist.angular.z))
    elif relative in (contract.ODOM, contract.REFERENCE):
        (recording.odom if relative == contract.ODOM else recording.reference).append(
            (stamp, _pose(message)))
        if relative in recording.twists:
            twist = message.twist.twist
            recording.twists[relative].append((twist.linear.x, twist.angular.z))
    elif relative == contract.REFERENCE_PATH:
        recording.paths.append(_path(stamp, message))
    elif relative == contract.GROUND_TRUTH:
        recording.ground_truth.append((stamp, _pose(message)))
    elif relative == contract.JOINT_STATES:
        recording.joint_states.append((stamp, tuple(float(v) for v in message.velocity)))


def _read_diagnostics(message: Any, recording: Recording, namespace: str = '') -> None:
    """
    Read this run's statuses from one ``/diagnostics`` message.

    ``hardware_id`` is the node's full name, so in a fleet bag the shared ``/diagnostics`` is
    split by namespace (a status without one is taken).
    """
    for status in getattr(message, 'status', []):
        node = getattr(status, 'hardware_id', '') or ''
        if node.startswith('/') and node.rsplit('/', 1)[0] != namespace:
            continue
        for pair in getattr(status, 'values', []):
            if pair.key == 'mode' and pair.value in ('ismc', 'nominal'):
                recording.diagnostics_mode = pair.value
            elif pair.key == 'missed_steps' and str(pair.value).isdigit():
                recording.plant_missed_steps = int(pair.value)
            elif pair.key == 'guard_trips' and str(pair.value).isdigit():
                recording.guard_trips = max(int(pair.value), recording.guard_trips or 0)


# ----------------------------------------------------------------------------- the context
@dataclasses.dataclass(frozen=True)
class RunContext:
    """
    The run as its metadata (or, lacking it, the bag) describes it.

    :ivar scenario: the scenario name from ``ismc_run``, or None.
    :ivar description: its description.
    :ivar run_mode: ``lockstep`` or ``real_time`` (None if unknown).
    :ivar controller_mode: ``ismc`` or ``nominal`` (None if unknown).
    :ivar control_rate: [Hz], or None.
    :ivar duration: the scenario's duration [s], or None.
    :ivar parameters: the scenario rebuilt from ``ismc_run`` → ``parameters``, or None.
    :ivar notes: remarks (parameters that do not parse, timing guessed, ...).
    """

    scenario: Optional[str] = None
    description: str = ''
    run_mode: Optional[str] = None
    controller_mode: Optional[str] = None
    control_rate: Optional[float] = None
    duration: Optional[float] = None
    parameters: Optional[Scenario] = None
    notes: Tuple[str, ...] = ()


def run_context(recording: Recording) -> RunContext:
    """
    Read the run's context from the ``ismc_run`` record (:class:`contract.RunRecord`).

    Without parameters the controller's mode comes from ``/diagnostics`` and the rate from
    the record's ``control_rate``; without a timing, a ``/clock`` topic means lock-step (only
    the lock-step plant publishes it).

    :param recording: what :func:`read` collected.
    :return: the context.
    """
    metadata = recording.metadata
    record = contract.RunRecord.decode(metadata)
    notes: List[str] = []
    scenario = record.scenario or None
    run_mode = record.run_mode
    parameters = None
    if record.parameters:
        try:
            parameters = record.rebuild_scenario()
        except ValueError as error:
            notes.append(f'the parameters of {RUN_METADATA!r} do not parse '
                         f'({" ".join(str(error).split())[:200]}): the checks that need them '
                         'are skipped')
    elif metadata:
        notes.append(f'{RUN_METADATA!r} has no parameters: the checks that need them are '
                     'skipped')
    control_rate = duration = None
    if parameters is not None:
        controller_mode = parameters.controller.mode
        control_rate = parameters.plant.odom_rate
        duration = parameters.plant.duration
    else:
        controller_mode = recording.diagnostics_mode
        try:
            control_rate = float(record.control_rate)
        except ValueError:
            pass
    if run_mode is None and recording.counts.get(contract.CLOCK):
        run_mode = 'lockstep'  # only the lock-step plant publishes /clock
        if metadata:
            notes.append('timing not in the metadata: /clock present, taken as lock-step')
    return RunContext(scenario=scenario, description=record.description, run_mode=run_mode,
                      controller_mode=controller_mode, control_rate=control_rate,
                      duration=duration, parameters=parameters, notes=tuple(notes))


# ------------------------------------------------------------------------------ the series
@dataclasses.dataclass
class RunSeries:
    """
    The series of a run as recorded, for the plots (times from the first sample [s]).

    :ivar t: (N,) sample times (``ismc/tracking_error`` stamps) [s].
    :ivar s: (N, 2) sliding variable s1 [rad], s2 [m].
    :ivar u: (N, 2) command v [m/s], w [rad/s], the one answering each sample.
    :ivar position_error: (N,) ‖(xe, ye)‖ [m].
    :ivar odom_t: (M,) odometry stamps [s].
    :ivar odom: (M, 3) robot x, y [m], θ wrapped [rad].
    :ivar reference_t: (K,) reference stamps [s].
    :ivar reference: (K, 3) reference xr, yr [m], θr wrapped [rad].
    """

    t: np.ndarray
    s: np.ndarray
    u: np.ndarray
    position_error: np.ndarray
    odom_t: np.ndarray
    odom: np.ndarray
    reference_t: np.ndarray
    reference: np.ndarray


@dataclasses.dataclass(frozen=True)
class SeriesMeasures:
    """
    The metrics of a run and the series they were computed from.

    :ivar metrics: :data:`METRIC_KEYS` and the series counts (None values when they could not
        be computed, see ``metrics_error``).
    :ivar metrics_error: why the metrics could not be computed, or None.
    :ivar commands: the commands that answer samples (real time: without the early ones).
    :ivar figures: ``samples_without_command``, ``max_abs_command_v``, ``max_abs_command_w``.
    :ivar notes: remarks (commands or samples left out).
    :ivar series: the series, for the plots.
    """

    metrics: Dict[str, Any]
    metrics_error: Optional[str]
    commands: List[Tuple[float, float]]
    figures: Dict[str, Any]
    notes: Tuple[str, ...]
    series: RunSeries


def measure_series(recording: Recording, run_mode: Optional[str],
                   window: Tuple[float, float]) -> SeriesMeasures:
    """
    Compute the run metrics from the recorded series (see the module docstring).

    :param recording: what :func:`read` collected.
    :param run_mode: ``lockstep``, ``real_time`` or None.
    :param window: the error window of the metrics (t_a, t_b) [s].
    :return: the metrics, the figures on the commands and the series.
    """
    notes: List[str] = []
    commands = recording.commands
    if run_mode == 'real_time' and recording.early_commands:
        # In lock-step the controller sends nothing before the first odometry, and a tie in
        # log time may put sample 0's command first; in real time these are watchdog zeros.
        notes.append(f'{recording.early_commands} command(s) before the first sample '
                     '(watchdog zeros while waiting for odometry) left out')
        commands = commands[recording.early_commands:]
    stamps = sorted({stamp for stamp, _ in recording.error})
    usable = len(stamps)
    without_command = max(0, len(stamps) - len(commands))
    if without_command:
        usable = len(commands)
        kept = set(stamps[:usable])
        notes.append(f'{without_command} sample(s) at the end have no command (the '
                     'recording stops between a sample and its cmd_vel); left out of '
                     'the metrics')
    else:
        kept = set(stamps)
    error = [(s, v) for s, v in recording.error if s in kept]
    figures = {'samples_without_command': without_command,
               'max_abs_command_v': _finite_max_abs([c[0] for c in commands]),
               'max_abs_command_w': _finite_max_abs([c[1] for c in commands])}
    metrics_error = None
    try:
        metrics = series_metrics(error, recording.surface, commands, window=window)
    except ValueError as problem:
        metrics_error = str(problem)
        metrics = {key: None for key in METRIC_KEYS}
        metrics['samples'] = len(stamps)
    if metrics.get('samples') is None:
        metrics['samples'] = len(stamps)
    origin = stamps[0] if stamps else 0
    errors = dict(error)
    surfaces = dict(recording.surface)
    used = stamps[:usable]
    series = RunSeries(
        t=np.array([seconds(s - origin) for s in used]),
        s=np.array([surfaces.get(s, (0.0, 0.0))[:2] for s in used], dtype=float).reshape(-1, 2),
        u=np.array(commands[:usable], dtype=float).reshape(-1, 2),
        position_error=np.array([math.hypot(*errors[s][:2]) for s in used]),
        odom_t=np.array([seconds(s - origin) for s, _ in recording.odom]),
        odom=_poses(recording.odom),
        reference_t=np.array([seconds(s - origin) for s, _ in recording.reference]),
        reference=_poses(recording.reference))
    return SeriesMeasures(metrics=metrics, metrics_error=metrics_error, commands=commands,
                          figures=figures, notes=tuple(notes), series=series)


def _poses(rows: List[Tuple[int, Tuple[float, ...]]]) -> np.ndarray:
    data = np.array([values for _, values in rows], dtype=float).reshape(-1, 6)
    return np.column_stack([data[:, 0], data[:, 1], _yaw(data[:, 2:6])])


def _finite_max_abs(values: Sequence[float]) -> Optional[float]:
    finite = [abs(v) for v in values if math.isfinite(v)]
    return max(finite) if finite else None
