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
The run contract: what the nodes publish, under which names, types and QoS, and the run record.

One table of topics (:data:`TOPICS`) is read by every part that needs it: the nodes create
their publishers and subscriptions from it (through :mod:`ismc_controller.ros.qos`), the
recorder knows the types and offered QoS of this package's topics from it, the run monitor and
the checker take their topic lists from it.  A new topic goes here, once.

Names are relative (they resolve in the node's namespace) except ``/clock`` and
``/diagnostics``.  QoS is given as plain data (:class:`Qos`); the ROS layer turns it into
``rclpy.qos.QoSProfile`` and the bag layer into the offered-QoS record rosbag2 stores.

QoS choices (why each):

* ``odom``: reliable, volatile.  Before step 0 the lock-step plant waits until its ``odom``
  has the subscribers it expects, so nothing is lost to late discovery; volatile, so a late
  joiner does not get a burst of stale odometry.  In real time the loop reads ``odom`` and
  ``cmd_vel`` best effort, depth 1 (:data:`REAL_TIME_BEST_EFFORT` says why).
* ``reference``: reliable, transient-local, so a controller that matches the reference
  publisher a moment late (DDS discovery of a late joiner takes seconds here) still gets the
  references of the first steps instead of stalling the loop.
* ``cmd_vel``: reliable, volatile (as turtlesim and diff_drive_controller): a command is never
  replayed to a late-joining base.
* ``ismc/*`` (``ismc/path_*`` only with ``path_following``), ``sim_plant/disturbance``:
  reliable, volatile.
* ``ground_truth``, ``joint_states`` (the wheel layer only): reliable, volatile, like
  ``odom`` (robot_state_publisher subscribes ``joint_states`` reliable).
* ``reference_path``: reliable, transient-local, depth 1 (one latched message with the whole
  trajectory, as map servers publish maps).
* ``/clock`` from the plant: reliable, transient-local, so a reference publisher that matches
  late still gets the tick the plant is waiting on.  rclpy's time source subscribes
  best-effort and volatile, which this publisher serves.
* ``/diagnostics``: rclpy's default (reliable, volatile, depth 10).

Every publisher keeps a deep history (:data:`HISTORY_DEPTH` = 1000 samples).  A lock-step run
publishes far faster than real time, and with DDS keep-last a reliable reader that falls
behind by more than the *writer's* depth loses samples for good: a recorder sharing two cores
with four other processes stalls for tens of milliseconds at a time (measured: gaps of up to
68 steps with depth 10).  1000 samples cover 5 s of a 200 Hz run.  Monitors and recorders
subscribe with :data:`RECORDING_DEPTH`.

The run record
--------------
``ismc_run`` writes the run's context into the bag as the MCAP metadata record
:data:`RUN_RECORD` (all values strings): :class:`RunRecord` is its one encoder and decoder,
used by the recorder's caller, the checker and the player.

ROS-free: standard library, PyYAML (for the parameters), and the scenario layer.
"""

from __future__ import annotations

import dataclasses
import json
import re
from typing import Dict, Mapping, Optional, Tuple

from ismc_controller.system.scenarios import dump_scenario, Scenario

#: Depth of every publisher's keep-last history.
HISTORY_DEPTH = 1000
#: Depth of a monitor's or recorder's subscription.
RECORDING_DEPTH = 100_000


@dataclasses.dataclass(frozen=True)
class Qos:
    """A QoS profile as plain data (rmw policy names)."""

    reliability: str = 'reliable'
    durability: str = 'volatile'
    depth: int = HISTORY_DEPTH


STATE_QOS = Qos()
REFERENCE_QOS = Qos(durability='transient_local')
COMMAND_QOS = Qos()
MONITOR_QOS = Qos()
PATH_QOS = Qos(durability='transient_local', depth=1)
CLOCK_QOS = Qos(durability='transient_local')
DIAGNOSTICS_QOS = Qos(depth=10)
#: Real time: what a reader of ``odom``, ``reference`` or ``cmd_vel`` keeps.  Only the newest
#: sample matters; with the deep lock-step queues a reader that falls behind works through a
#: backlog of ever older states (measured at 1 kHz on 2 cores: odometry → command 0.7 s at the
#: median) and the loop, whose gain kx·|vr| is 20 1/s, diverges.
REAL_TIME_READER_QOS = Qos(depth=1)
#: Real time: what the controller keeps of ``sim_plant/applied_cmd`` (the plant's report of
#: the command each tick applied; the integral correction needs the last few ticks only).  A
#: deep reliable reader that falls behind makes the plant's writer repair what it missed —
#: CPU taken from the loop when it has none to spare.
REAL_TIME_APPLIED_DEPTH = 32


@dataclasses.dataclass(frozen=True)
class Topic:
    """
    One topic of a run.

    :ivar name: relative (namespaced) or absolute (``/clock``) name.
    :ivar types: accepted message types, the default first (``cmd_vel``: Twist or
        TwistStamped).
    :ivar qos: what its publisher offers.
    :ivar publisher: the node that publishes it.
    """

    name: str
    types: Tuple[str, ...]
    qos: Qos
    publisher: str

    @property
    def message_type(self) -> str:
        """Return the default message type."""
        return self.types[0]


ODOM = 'odom'
REFERENCE = 'reference'
REFERENCE_PATH = 'reference_path'
#: A planner's path the reference publisher follows with ``path_topic`` (subscribed with
#: PATH_QOS: reliable, transient-local, depth 1 — a latched plan arrives, a volatile
#: publisher matches too).
PLAN = 'path'
CMD_VEL = 'cmd_vel'
SLIDING_SURFACE = 'ismc/sliding_surface'
TRACKING_ERROR = 'ismc/tracking_error'
NOMINAL_CMD = 'ismc/nominal_cmd'
SWITCHING_CMD = 'ismc/switching_cmd'
DISTURBANCE = 'sim_plant/disturbance'
#: The sliding health's matched-disturbance estimate (core/sliding_health.py), per step of
#: the ISMC law: x = p̂1 [m/s], y = 0 (p2 is not observable), z = p̂3 [rad/s].
DISTURBANCE_ESTIMATE = 'ismc/disturbance_estimate'
#: Path supervision (the controller's ``path_following``; core/path_supervisor.py), per
#: control step, stamped with the odometry it answers, in the path's frame:
#: x = along-track error [m] (+ = behind the schedule), y = signed cross-track error [m]
#: (+ = left of the path), z = heading error [rad] ...
PATH_TRACKING = 'ismc/path_tracking'
#: ... and x = distance to the goal [m], y = progress along the path [0..1], z = the state
#: (0 no path, 1 following, 2 goal reached, 3 aborted; PathState).
PATH_PROGRESS = 'ismc/path_progress'
APPLIED_CMD = 'sim_plant/applied_cmd'
GROUND_TRUTH = 'ground_truth'
JOINT_STATES = 'joint_states'
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
#: Real time: the topics the loop reads best effort (the writers stay reliable; a best-effort
#: reader matches both).  A reliable reader delivers in order, so one sample lost on the way
#: (where, not identified) holds back every later one until the writer repairs it, a
#: heartbeat and a resend later.  Measured in real-time fleets of two robots beside a CPU
#: burner: the controller got odometry 275-336 ms old on arrival in 5 of 16 runs with
#: reliable readers, among them all 4 runs that failed; with these readers best effort in 1
#: of 19, where both robots' controllers got it at the same instant (a stall of the whole
#: machine, which no QoS helps).  For the loop only the newest state and command count; a
#: lost one is replaced a period later.  The reference stays reliable and transient-local (a
#: late controller still gets it).
REAL_TIME_BEST_EFFORT = frozenset({ODOM, CMD_VEL})

TWIST = 'geometry_msgs/msg/Twist'
TWIST_STAMPED = 'geometry_msgs/msg/TwistStamped'
_ODOMETRY = 'nav_msgs/msg/Odometry'
_VECTOR = 'geometry_msgs/msg/Vector3Stamped'

#: Every topic of a run, in the order a recorder lists them.
TOPICS: Dict[str, Topic] = {t.name: t for t in (
    Topic(ODOM, (_ODOMETRY,), STATE_QOS, 'sim_plant'),
    Topic(REFERENCE, (_ODOMETRY,), REFERENCE_QOS, 'reference_publisher'),
    Topic(REFERENCE_PATH, ('nav_msgs/msg/Path',), PATH_QOS, 'reference_publisher'),
    Topic(CMD_VEL, (TWIST, TWIST_STAMPED), COMMAND_QOS, 'ismc_controller'),
    Topic(SLIDING_SURFACE, (_VECTOR,), MONITOR_QOS, 'ismc_controller'),
    Topic(TRACKING_ERROR, (_VECTOR,), MONITOR_QOS, 'ismc_controller'),
    Topic(NOMINAL_CMD, (TWIST_STAMPED,), MONITOR_QOS, 'ismc_controller'),
    Topic(SWITCHING_CMD, (TWIST_STAMPED,), MONITOR_QOS, 'ismc_controller'),
    Topic(DISTURBANCE_ESTIMATE, (_VECTOR,), MONITOR_QOS, 'ismc_controller'),
    # Only with path_following: the path supervision's feedback.
    Topic(PATH_TRACKING, (_VECTOR,), MONITOR_QOS, 'ismc_controller'),
    Topic(PATH_PROGRESS, (_VECTOR,), MONITOR_QOS, 'ismc_controller'),
    Topic(DISTURBANCE, (_VECTOR,), MONITOR_QOS, 'sim_plant'),
    # Real time only: the command the plant applied from the stamp on (each tick, or each
    # arrival with command_latch arrival); the controller corrects its integral with it.
    Topic(APPLIED_CMD, (TWIST_STAMPED,), MONITOR_QOS, 'sim_plant'),
    Topic(GROUND_TRUTH, (_ODOMETRY,), STATE_QOS, 'sim_plant'),
    Topic(JOINT_STATES, ('sensor_msgs/msg/JointState',), STATE_QOS, 'sim_plant'),
    Topic(CLOCK, ('rosgraph_msgs/msg/Clock',), CLOCK_QOS, 'sim_plant'),
    Topic(DIAGNOSTICS, ('diagnostic_msgs/msg/DiagnosticArray',), DIAGNOSTICS_QOS,
          'ismc_controller, sim_plant'),
)}

#: The fault relay's topics (:mod:`ismc_controller.ros.fault_relay`), apart from
#: :data:`TOPICS`: a run without the relay has none of them.  The controller is remapped to
#: ``faults/odom`` and ``faults/cmd_vel``; the relay sits between those and the plant's
#: ``odom`` and ``cmd_vel``, and publishes what it injected on ``faults/injected`` (one
#: DiagnosticArray per step with faults, stamped with the step; one status per fault).
FAULTY_ODOM = 'faults/odom'
CONTROLLER_CMD_VEL = 'faults/cmd_vel'
INJECTED_FAULTS = 'faults/injected'
FAULT_TOPICS: Dict[str, Topic] = {t.name: t for t in (
    Topic(FAULTY_ODOM, (_ODOMETRY,), STATE_QOS, 'fault_relay'),
    Topic(CONTROLLER_CMD_VEL, (TWIST_STAMPED,), COMMAND_QOS, 'ismc_controller'),
    Topic(INJECTED_FAULTS, ('diagnostic_msgs/msg/DiagnosticArray',), MONITOR_QOS,
          'fault_relay'),
)}

#: The real-time link relay (:mod:`ismc_controller.ros.link_relay`) carries, besides
#: ``faults/odom`` and ``faults/cmd_vel``, the plant's applied command to the controller
#: (remapped to this name).  Kept apart from :data:`FAULT_TOPICS` (what a recorder knows and
#: the README's topic table lists): nothing records it.
FAULTY_APPLIED_CMD = 'faults/applied_cmd'
LINK_TOPICS: Dict[str, Topic] = {t.name: t for t in (
    Topic(FAULTY_APPLIED_CMD, (TWIST_STAMPED,), MONITOR_QOS, 'link_relay'),
)}

#: The run's own topics (everything but the shared ``/diagnostics``).
RUN_TOPICS = tuple(name for name in TOPICS if name != DIAGNOSTICS)
#: What the metrics of a run are computed from.
METRIC_TOPICS = (CMD_VEL, SLIDING_SURFACE, TRACKING_ERROR)
#: Published only with the wheel layer on (``wheels.enabled``).
WHEEL_TOPICS = (GROUND_TRUTH, JOINT_STATES)
#: What every run publishes from its first step on, by node: a recorder of the run has a
#: matched writer on each before the run starts (``ismc_record``'s ``ready_topics``), or it
#: loses the start.  ``/clock`` in lock-step only; the applied command in real time only.
START_TOPICS = (ODOM, DISTURBANCE, REFERENCE, CMD_VEL, SLIDING_SURFACE, TRACKING_ERROR,
                NOMINAL_CMD, SWITCHING_CMD)


def start_topics(lockstep: bool, wheels: bool = False) -> Tuple[str, ...]:
    """Return :data:`START_TOPICS` of a run in this mode (with the wheel layer's topics)."""
    return ((CLOCK,) if lockstep else (APPLIED_CMD,)) + START_TOPICS \
        + (WHEEL_TOPICS if wheels else ())


#: The topics a bag must hold to be checked.
REQUIRED_TOPICS = (ODOM, REFERENCE, CMD_VEL, TRACKING_ERROR, SLIDING_SURFACE)
#: The topic whose full name gives the namespace of a run in a bag.
ANCHOR_TOPIC = TRACKING_ERROR

#: Viewer taps: a decimated copy of each loop topic, ``viewer/<topic>`` (same type), published
#: by the topic's own node at most :data:`VIEWER_RATE` times per wall-clock second and only
#: while someone subscribes it (best effort, depth 1).  The Foxglove bridge reads these
#: instead of the topics, so a viewer adds no reader to the loop's writers
#: (``ros/viewer_tap.py``).  Not in :data:`TOPICS`: nothing records them.
VIEWER_PREFIX = 'viewer/'
VIEWER_RATE = 50.0
VIEWER_TOPICS = (ODOM, REFERENCE, CMD_VEL, SLIDING_SURFACE, TRACKING_ERROR, NOMINAL_CMD,
                 SWITCHING_CMD, DISTURBANCE, GROUND_TRUTH, APPLIED_CMD)


def viewer_topic(name: str) -> str:
    """Return the viewer tap of a loop topic (relative: ``odom`` → ``viewer/odom``)."""
    return VIEWER_PREFIX + name


# ------------------------------------------------------------------------------ namespaces
_NAME_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def qualify_namespace(namespace: str) -> str:
    """
    Return a namespace fully qualified (``robot1`` → ``/robot1``; '' and ``/`` → '').

    rcl accepts only fully qualified namespaces in ``-r __ns:=…`` ("Namespace not remapped to
    a fully qualified name"); a relative one is qualified here, since a run's namespace can
    only mean one from the root.

    :raises ValueError: when it is not a ROS name (one line saying why).
    """
    text = str(namespace).strip()
    if text in ('', '/'):
        return ''
    tokens = text.strip('/').split('/')
    for token in tokens:
        if not _NAME_TOKEN.fullmatch(token):
            raise ValueError(f'namespace {namespace!r} is not a ROS namespace: each part must '
                             'start with a letter or _ and hold only letters, digits and _ '
                             f'(bad part {token!r})')
    return '/' + '/'.join(tokens)


def clock_topic(namespace: str) -> str:
    """
    Return the clock topic of the run in ``namespace``: ``/clock`` alone, ``<ns>/clock`` else.

    Several lock-step robots on one graph each own a clock: every node of a robot remaps
    ``/clock`` (rclpy's time source included) to it (:func:`clock_remap`).
    """
    namespace = qualify_namespace(namespace)
    return f'{namespace}/clock' if namespace else CLOCK


def clock_remap(namespace: str) -> Tuple[str, ...]:
    """Return the ROS arguments (after ``--ros-args``) that put a node in its robot's clock."""
    namespace = qualify_namespace(namespace)
    return ('-r', f'{CLOCK}:={clock_topic(namespace)}') if namespace else ()


def run_record_name(namespace: str = '') -> str:
    """Name of the run record of the robot in ``namespace`` (``ismc_run`` alone)."""
    namespace = qualify_namespace(namespace)
    return f'{RUN_RECORD}{namespace}' if namespace else RUN_RECORD


def reader_qos(name: str, lockstep: bool) -> Qos:
    """
    Return the QoS a node of the loop subscribes one of the run's topics with.

    Lock-step: the publisher's own profile (deep, nothing lost).  Real time: ``odom``,
    ``reference`` and ``cmd_vel`` are read depth 1 (the durability stays the publisher's, so
    a latched reference still reaches a late controller), ``sim_plant/applied_cmd``
    :data:`REAL_TIME_APPLIED_DEPTH`.
    """
    qos = TOPICS[name].qos
    if not lockstep and name == APPLIED_CMD:
        return dataclasses.replace(qos, depth=REAL_TIME_APPLIED_DEPTH)
    if lockstep or name not in (ODOM, REFERENCE, CMD_VEL):
        return qos
    if name in REAL_TIME_BEST_EFFORT:
        return dataclasses.replace(qos, depth=REAL_TIME_READER_QOS.depth,
                                   reliability='best_effort')
    return dataclasses.replace(qos, depth=REAL_TIME_READER_QOS.depth)


def cmd_vel_type(stamped: bool) -> str:
    """Return the type of ``cmd_vel`` for ``use_stamped_cmd_vel``."""
    return TWIST_STAMPED if stamped else TWIST


# ------------------------------------------------------------------------------ run record
#: Name of the MCAP metadata record holding the run's context.
RUN_RECORD = 'ismc_run'
#: The environment variable that keeps DDS discovery on this machine (``LOCALHOST``): the one
#: spelling of its name in the package.  Every command that starts DDS participants sets it to
#: ``LOCALHOST`` unless the caller chose (:func:`localhost_discovery_by_default`), and the
#: launch library refuses to start without it.
DISCOVERY_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'


def localhost_discovery_by_default(environ=None) -> str:
    """
    Set :data:`DISCOVERY_VARIABLE` to ``LOCALHOST`` unless it is set; return its value.

    :param environ: the environment to change (None: ``os.environ``).
    """
    import os
    environ = os.environ if environ is None else environ
    if not environ.get(DISCOVERY_VARIABLE):
        environ[DISCOVERY_VARIABLE] = 'LOCALHOST'
    return environ[DISCOVERY_VARIABLE]


#: The environment variable by which a launcher (``launch/scheduling.node_start``) asks a node
#: process for SCHED_FIFO at that priority once its node is built
#: (``ros/node_main.enter_requested_fifo``).
FIFO_REQUEST = 'ISMC_SCHED_FIFO'
#: The bounded waits of a node process's shutdown (``ros/node_main.run_node``) [s] wall: a
#: recorder drains what is still queued for at most this long, then every node waits at most
#: this long for its reliable samples to be acknowledged.  A launcher's grace before SIGKILL
#: (``launch/processes.STOP_GRACE``) is their sum and a margin.
SHUTDOWN_DRAIN_LIMIT = 5.0
SHUTDOWN_ACK_TIMEOUT = 5.0
RUN_MODES = ('lockstep', 'real_time')
#: Name of the metadata record of a fleet bag: ``namespaces`` (comma-separated); each robot's
#: run record is ``ismc_run<namespace>`` (:func:`run_record_name`).
FLEET_RECORD = 'ismc_fleet'


@dataclasses.dataclass(frozen=True)
class RunRecord:
    """
    The run's context as stored in a bag (the ``ismc_run`` metadata record).

    :ivar scenario: the scenario's name.
    :ivar description: its one-line description.
    :ivar mode: ``lockstep`` or ``real_time`` ('' when unknown).
    :ivar control_rate: the odometry (control) rate [Hz], as ``repr`` of a float.
    :ivar parameters: the scenario as a ROS 2 parameters file (YAML text).
    :ivar disturbance: the disturbance profile as JSON (field name → value), a copy of what
        ``parameters`` holds for readers that do not parse parameters files.
    :ivar package_version: ``ismc_controller.__version__``.
    :ivar git_commit: the commit of the source tree, or ``unknown``.
    """

    scenario: str = ''
    description: str = ''
    mode: str = ''
    control_rate: str = ''
    parameters: str = ''
    disturbance: str = ''
    package_version: str = ''
    git_commit: str = ''

    @classmethod
    def for_run(cls, scenario, lockstep: bool, *, version: str,
                commit: str) -> 'RunRecord':
        """
        Build the record of a run.

        :param scenario: the run's :class:`~ismc_controller.system.scenarios.Scenario`.
        :param lockstep: the run mode.
        :param version: the package version.
        :param commit: the source commit ('' → ``unknown``).
        """
        return cls(scenario=scenario.name, description=scenario.description,
                   mode='lockstep' if lockstep else 'real_time',
                   control_rate=repr(scenario.plant.odom_rate),
                   parameters=dump_scenario(scenario),
                   disturbance=json.dumps(dataclasses.asdict(scenario.disturbance)),
                   package_version=version, git_commit=commit or 'unknown')

    def encode(self) -> Dict[str, str]:
        """Return the record's string map, in field order."""
        return {f.name: str(getattr(self, f.name)) for f in dataclasses.fields(self)}

    @classmethod
    def decode(cls, mapping: Mapping[str, str]) -> 'RunRecord':
        """Read a record's string map; unknown keys are ignored, missing ones left empty."""
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: str(v) for k, v in mapping.items() if k in known})

    @property
    def run_mode(self) -> Optional[str]:
        """``lockstep``, ``real_time`` or None."""
        return self.mode if self.mode in RUN_MODES else None

    def rebuild_scenario(self, name: Optional[str] = None):
        """
        Return the scenario the run used, from ``parameters``.

        :param name: the name to give it (default: the recorded name, or ``custom``).
        :raises ValueError: when the record has no parameters or they do not parse (the
            message says which).
        """
        import yaml  # noqa: PLC0415 - only rebuilding needs PyYAML
        if not self.parameters:
            raise ValueError(f'{RUN_RECORD!r} has no parameters')
        try:
            data = yaml.safe_load(self.parameters)
        except yaml.YAMLError as exc:
            raise ValueError(f'not YAML ({exc})') from None
        return Scenario.from_ros_parameters(data or {}, name=name or self.scenario or 'custom',
                                            description=self.description)
