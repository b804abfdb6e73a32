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
ROS-side options of the plant node (everything that is not the physics or the disturbance).

ROS-free: a plain parameter table; the plant node declares it as ROS parameters.
"""

from __future__ import annotations

import dataclasses

from ismc_controller.core.node_params import OWN_BAG_HELP
from ismc_controller.core.parameters import spec


@dataclasses.dataclass(frozen=True)
class PlantNodeParams:
    """ROS-side options of the plant node."""

    lockstep: bool = spec(True, 'Own /clock and advance one step only after the command for '
                          'the current step has arrived; false integrates on a wall timer.')
    lockstep_timeout: float = spec(1.0, 'Wall-clock wait for a command in lock-step before the '
                                   'step proceeds without it (counted as missed).', 's',
                                   minimum=1e-3, maximum=60.0)
    missed_command_policy: str = spec('hold', 'What a missed lock-step command is replaced '
                                      'with.', choices=('hold', 'zero'))
    start_timeout: float = spec(30.0, 'Wall-clock wait for the peers (and the start gate) '
                                'before the run starts: lock-step refuses to start after it, '
                                'real time starts anyway, with a warning.', 's',
                                minimum=0.0, maximum=600.0)
    min_odom_subscribers: int = spec(1, 'The run waits for this many matched `odom` '
                                     'subscribers (controller, monitors, recorders) before '
                                     'step 0 (lock-step) or its first tick (real time, which '
                                     'waits for no command).', minimum=0, maximum=100)
    min_clock_subscribers: int = spec(1, 'Lock-step waits for this many `/clock` subscribers '
                                      'of other nodes (the reference publisher, and the '
                                      'time source of each other node on sim time; the '
                                      "plant's own is not counted) before step 0.",
                                      minimum=0, maximum=100)
    start_gate: str = spec('', 'Besides its peers, the run waits until this file exists '
                           "(ismc_run sets it: the plant's process starts beside its peers and "
                           "begins once the run's monitor and recorder have matched them); "
                           'empty: no gate.')
    own_bag: str = spec('', OWN_BAG_HELP)
    report_file: str = spec('', "Write the run's figures (steps, wall time; in real time the "
                            'rate held and odometry → command at the plant) to this JSON file '
                            'when the run ends, atomically (ismc_run sets '
                            '<work_dir>/sim_plant_report.json); empty: none.')
    cmd_timeout: float = spec(0.5, 'Real time: a command older than this brings the robot '
                              'to rest, as the cmd_vel timeout of a base does '
                              '(diff_drive_controller: 0.5 s); 0 = off: the last command is '
                              'held for ever.', 's', minimum=0.0, maximum=1e3)
    use_stamped_cmd_vel: bool = spec(False, 'Subscribe cmd_vel as TwistStamped.')
    command_latch: str = spec(
        'tick', 'Real time: when a command takes effect.  tick: at the next odometry tick '
        '(held from there for a period, as a ros2_control base or the DiffDrive system of '
        'Gazebo samples cmd_vel in its update cycle); arrival: the moment it arrives.',
        choices=('tick', 'arrival'))
    odom_frame_id: str = spec('odom', 'Frame of the odometry pose (REP 105).')
    base_frame_id: str = spec('base_link', 'Child frame of the odometry (REP 105).')
