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
Parameter tables of the three nodes' ROS-side options.

They hold everything that is not the law, the trajectory, the plant physics or the
disturbance, which live with their core modules.

Each node's full parameter set is the union of its tables (see :data:`NODE_TABLES`):

=======================  ===========================================================
node                     tables (ROS parameter prefix)
=======================  ===========================================================
``ismc_controller``      ControllerParams, ControllerNodeParams
``sim_plant``            PlantParams, PlantNodeParams, DisturbanceParams (``disturbance.``)
``reference_publisher``  TrajectoryParams, ReferenceNodeParams
=======================  ===========================================================

ROS-free core: these are plain dataclasses; the nodes turn them into declared parameters.
"""

from __future__ import annotations

import dataclasses

from ismc_controller.core.parameters import spec


#: The ``own_bag`` parameter's description (the three nodes share it).
OWN_BAG_HELP = ("Write every message this node publishes on the run's topics to this MCAP "
                'file too, in its own process (no recorder on the loop; ismc_run sets it '
                "for a recorded run of node processes and merges the nodes' files into the "
                "run's bag); empty: none.")


@dataclasses.dataclass(frozen=True)
class ControllerNodeParams:
    """ROS-side options of the controller node."""

    odom_timeout: float = spec(0.5, 'Odometry older than this (node clock) stops the robot '
                               'and resets the integral.', 's', minimum=1e-3, maximum=1e3)
    reference_timeout: float = spec(0.5, 'A reference older than this stops the robot.', 's',
                                    minimum=1e-3, maximum=1e3)
    use_stamped_cmd_vel: bool = spec(False, 'Publish cmd_vel as TwistStamped (the Jazzy '
                                     'ros2_control convention) instead of Twist.')
    base_frame_id: str = spec('base_link', 'Frame of the commands and internals (REP 105).')
    watchdog_rate: float = spec(20.0, 'Rate of the staleness check and diagnostics.', 'Hz',
                                minimum=0.1, maximum=1000.0)
    lockstep: bool = spec(True, 'Compute on each odometry message only once the reference '
                          'of the same stamp has arrived (deterministic runs); false uses '
                          'the latest reference moved to the odometry stamp (real time).')
    max_odom_age: float = spec(0.05, 'Real time: odometry older than this on arrival (node '
                               'clock − stamp) is skipped, not answered (the robot holds the '
                               'last command).', 's', minimum=1e-4, maximum=1e3)
    latency_compensation: str = spec(
        'predict', 'Real time: how the odometry-to-command latency L is handled.  predict: '
        'the robot latches commands at its ticks, so the command answering the odometry at '
        't_k takes effect at t_k+n, n = floor(L̂/T̂) + 1; the law is evaluated for t_k+n (the '
        'pose predicted with the measured twist and the commands not yet in force, the '
        'reference at that time), so each command is held over the interval the integral '
        'assumes; none: the law is evaluated for t_k.',
        choices=('predict', 'none'))
    prediction_twist: str = spec(
        'odometry', 'Real time, predict: the body twist the prediction starts from.  odometry: '
        'the twist of the odometry message (the command in force plus the disturbance, '
        'REP 105); command: the commands sent (for odometry without a twist; the disturbance '
        'is then not predicted).', choices=('odometry', 'command'))
    use_applied_command: bool = spec(
        True, 'Real time, predict: correct the integral by what the robot reports it applied '
        '(sim_plant/applied_cmd), so that a command late or never applied does not show in s '
        'as a disturbance; without such a publisher nothing changes.')
    command_transport: float = spec(0.0003, 'Real time: the assumed time from publishing a '
                                    'command to the robot applying it, added to the measured '
                                    'odometry transport and compute time in L̂.', 's',
                                    minimum=0.0, maximum=1.0)
    surface_guard: float = spec(0.25, 'Sliding-loss guard: when max(|s1|, |s2|) exceeds this '
                                '(ISMC mode), the controller declares a fault, commands zero '
                                'and restarts tracking (s(t0) = 0) once the fault has cleared '
                                'for guard_clear_time; 0 = off.  Default: twice the bound '
                                '(M + d̄)·(T + τ) ≈ 0.13 of the paper case at 200 Hz.',
                                minimum=0.0, maximum=1e6)
    guard_clear_time: float = spec(0.5, 'How long odometry and reference must flow after a '
                                   'guard trip before tracking restarts.', 's',
                                   minimum=0.0, maximum=1e3)
    min_cmd_subscribers: int = spec(1, 'The first command waits until this many `cmd_vel` '
                                    'subscribers are matched with this node’s writer '
                                    '(matching is per side: a command sent before the '
                                    'plant’s reader matched never arrives); lock-step holds '
                                    'it, real time starts tracking only then (at least one); '
                                    'ismc_run sets its plant and observers; 0 = do not wait '
                                    '(lock-step).', minimum=0, maximum=1000)
    first_command_timeout: float = spec(10.0, 'The longest wait for min_cmd_subscribers; then '
                                        'the first command is sent anyway (real time: '
                                        'tracking starts with one matched), with a warning '
                                        'naming what was missing.', 's',
                                        minimum=0.0, maximum=600.0)
    own_bag: str = spec('', OWN_BAG_HELP)


@dataclasses.dataclass(frozen=True)
class ReferenceNodeParams:
    """ROS-side options of the reference publisher."""

    publish_rate: float = spec(100.0, 'Rate of `reference` in real-time mode (in lock-step it '
                               'follows /clock).', 'Hz', minimum=0.1, maximum=10000.0)
    lockstep: bool = spec(True, 'Publish one reference per /clock message, for its time.')
    frame_id: str = spec('odom', 'Frame of the reference pose and path (REP 105).')
    child_frame_id: str = spec('reference', 'Frame of the reference twist (vr, wr).')
    path_duration: float = spec(10.0, 'Length of trajectory shown in `reference_path`.', 's',
                                minimum=0.0, maximum=1e4)
    path_resolution: float = spec(0.05, 'Time between poses of `reference_path`.', 's',
                                  minimum=1e-3, maximum=10.0)
    path_topic: bool = spec(False, 'Also take the reference from nav_msgs/Path messages on '
                            '`path` (reliable, depth 1; a transient-local reader for a '
                            'latched plan, a volatile one for volatile publishers): the '
                            'table’s '
                            'trajectory until a path is accepted; each accepted path replaces '
                            'the current one at the next tick (untimed: spliced in from the '
                            'reference now; timed: its header stamp is that tick). A bad or '
                            'wrong-frame path is refused and the current one kept.')
    anchor: str = spec('odom', 'Where a path from `path` lives: odom = as given, in frame_id; '
                       'robot = relative to the robot pose of the last odometry when it '
                       'arrives (refused before any odometry).', choices=('odom', 'robot'))
    own_bag: str = spec('', OWN_BAG_HELP)
