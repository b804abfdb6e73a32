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
``make bench``: speed figures of the loop, as ratios against baselines measured in the same run.

Prints (nothing here asserts a speed; a slow machine gives smaller figures, not failures):

* the ROS-free simulation of case (b) — the baseline, steps/s;
* lock-step over DDS in one process, with the EventsExecutor and the SingleThreadedExecutor;
* lock-step as three processes, without and with the MCAP recorder (the recording overhead);
* real time at 100 Hz: the achieved odometry rate and the odometry → command latency
  (odometry stamp to the command's arrival, on the same clock);
* the fleet scale figure: lock-step steps/s of 1, 2, 4, 8, 16 robots against N times one
  (:func:`ismc_controller.tools.fleet.bench_fleet_scale`).

Options: ``--duration S`` (default 10), ``--repeat N`` (default 3).  Each figure is the
median of the repeats, with the range.

Seen on the 2-core development machine: the cross-process rate is bimodal, ~320 or ~630
steps/s for the same run, and which one a session gets varies (the same command gave 627 three
times in a row, then 316 and 288 later).  In the fast mode, one more process subscribing
``odom`` drops it to ~320: the recorder recording only ``/clock`` or only ``cmd_vel``, or an
idle rclpy node with a do-nothing subscription, cost the same as the full recorder.  In the
slow mode the full recorder costs ~25 %, and the recorder's own writing is not measurable
(in one process an extra ``odom`` reader costs ≤ 12 %).  The cause lies below rclpy (Fast DDS
transports: the same with UDPv4 only and SHM only) and was not found.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from typing import List, Optional

from ismc_controller.system.scenarios import presets
from ismc_controller.system.simulation import simulate
from ismc_controller.tools.fleet import bench_fleet_scale


def _median(values):
    values = [v for v in values if v is not None]
    return statistics.median(values), min(values), max(values)


def main(argv: Optional[List[str]] = None) -> int:
    """Run the benchmarks and print the figures."""
    parser = argparse.ArgumentParser(prog='ismc_bench', description=__doc__.strip().split('\n')[0])
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--repeat', type=int, default=3)
    args = parser.parse_args(argv)
    from ismc_controller.tools.launch import run_in_process, run_processes
    scenario = presets()['paper_b'].replace(plant={'duration': args.duration})
    steps = int(round(args.duration * scenario.plant.odom_rate)) + 1

    figures = {}
    start = time.perf_counter()
    for _ in range(args.repeat):
        simulate(scenario)
    rate = steps * args.repeat / (time.perf_counter() - start)
    figures['ros_free'] = (rate, rate, rate)
    figures['in_process_events'] = _median(
        run_in_process(scenario, executor_kind='events').wall['steps_per_second']
        for _ in range(args.repeat))
    figures['in_process_single'] = _median(
        run_in_process(scenario, executor_kind='single').wall['steps_per_second']
        for _ in range(args.repeat))
    with tempfile.TemporaryDirectory() as directory:
        figures['processes'] = _median(
            run_processes(scenario, work_dir=f'{directory}/plain{i}').wall['steps_per_second']
            for i in range(args.repeat))
        figures['processes_recording'] = _median(
            run_processes(scenario, work_dir=f'{directory}/rec{i}',
                          record=f'{directory}/rec{i}.mcap').wall['steps_per_second']
            for i in range(args.repeat))
    real_time = scenario.replace(plant={'odom_rate': 100.0,
                                        'duration': min(args.duration, 5.0)})
    outcome = run_in_process(real_time, lockstep=False)
    odom = outcome.monitor_data['odom']
    stamps = [row[0] for row in odom]
    span = (stamps[-1] - stamps[0]) * 1e-9 if len(stamps) > 1 else float('nan')
    achieved = (len(stamps) - 1) / span if span else float('nan')
    # Each odometry message is answered by the first command that arrives after it.
    import bisect
    arrivals = outcome.monitor_data['arrivals']
    commands = arrivals['cmd_vel']
    latencies = []
    for stamp, odom_arrival in zip(stamps, arrivals['odom']):
        index = bisect.bisect_left(commands, odom_arrival)
        if index < len(commands):
            latencies.append((commands[index] - stamp) * 1e-6)

    base = figures['ros_free'][0]
    print(f'case (b), {args.duration:g} s at 200 Hz ({steps} steps), median of {args.repeat} '
          '[range]:')
    rows = [('ROS-free simulation (baseline)', 'ros_free'),
            ('lock-step, one process, EventsExecutor', 'in_process_events'),
            ('lock-step, one process, SingleThreadedExecutor', 'in_process_single'),
            ('lock-step, three processes', 'processes'),
            ('lock-step, three processes + recorder', 'processes_recording')]
    for label, key in rows:
        value, low, high = figures[key]
        print(f'  {label:48s} {value:7.0f} steps/s [{low:.0f}, {high:.0f}]  '
              f'{value / 200.0:6.1f}x real time  {value / base:6.3f} of baseline')
    overhead = 1.0 - figures['processes_recording'][0] / figures['processes'][0]
    print(f'  recording overhead (medians): {100 * overhead:.1f} % of the cross-process speed')
    print(f'  EventsExecutor / SingleThreadedExecutor (medians): '
          f'{figures["in_process_events"][0] / figures["in_process_single"][0]:.2f}x')
    print(f'real time at 100 Hz for {real_time.plant.duration:g} s: achieved odometry rate '
          f'{achieved:.1f} Hz')
    if latencies:
        print(f'  odometry -> command latency: median {statistics.median(latencies):.2f} ms, '
              f'max {max(latencies):.2f} ms ({len(latencies)} samples)')
    print('\n'.join(bench_fleet_scale(min(args.duration, 5.0))))  # fleets: steps/s against N
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
