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
* ``batch_vs_scalar``: the batched closed loop at N = 10,000 against the scalar loop, one core.
* three processes without a viewer, with ``ismc_foxglove`` and no client, and with a client
  subscribed to every channel (:func:`ismc_controller.tools.viewer.bench_viewer`).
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
from pathlib import Path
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


def batch_vs_scalar(count: int = 10_000, duration: float = 10.0, scalar_runs: int = 20) -> float:
    """
    Figure ``batch_vs_scalar``: the batched closed loop against the scalar one, on one core.

    N = ``count`` scenarios of case (c) (random initial poses and disturbance phases, as the
    ``monte_carlo_paper`` sweep) in one :func:`~ismc_controller.system.batch.simulate_batch`
    call, against :func:`~ismc_controller.system.simulation.simulate` looping over
    ``scalar_runs`` of the same scenarios (evenly spread; the scalar time per scenario is
    the same for all, and looping over all 10,000 would take most of an hour).  Both in this
    process, timed by its CPU time.

    :return: the ratio of scenarios/s, batch / scalar.
    """
    import numpy as np
    from ismc_controller.system.batch import scenario_from_row, simulate_batch
    base = presets()['paper_c'].replace(plant={'duration': duration})
    rng = np.random.default_rng(2016)
    columns = {'plant.initial_x': rng.uniform(1.5, 2.5, count),
               'plant.initial_y': rng.uniform(0.0, 1.0, count),
               'plant.initial_theta': rng.uniform(0.0, 0.7, count),
               'disturbance.p1_sine_phase': rng.uniform(-3.14159, 3.14159, count),
               'disturbance.p2_sine_phase': rng.uniform(-3.14159, 3.14159, count),
               'disturbance.p3_sine_phase': rng.uniform(-3.14159, 3.14159, count)}
    picked = np.linspace(0, count - 1, scalar_runs).astype(int)

    def scalar_loop(indices):
        for index in indices:
            simulate(scenario_from_row({k: v[index] for k, v in columns.items()}, base=base))

    # CPU time of this process (one core): on a shared machine wall time would measure the
    # neighbours.  Half of the scalar runs before the batch, half after, so that a change of
    # load during the run affects both sides.
    clock = time.process_time
    start = clock()
    scalar_loop(picked[0::2])
    scalar_time = clock() - start
    start = clock()
    simulate_batch(columns, base=base)
    batch = count / (clock() - start)
    start = clock()
    scalar_loop(picked[1::2])
    scalar = scalar_runs / (scalar_time + clock() - start)
    print(f'batch_vs_scalar: case (c), {duration:g} s at 200 Hz, N = {count}: batch '
          f'{batch:.1f} scenarios/s, scalar loop {scalar:.2f} scenarios/s ({scalar_runs} of '
          f'the same scenarios) -> {batch / scalar:.1f}x on one core (CPU time)')
    return batch / scalar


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
        from ismc_controller.tools.viewer import bench_viewer, format_bench
        viewer_lines = format_bench(bench_viewer(scenario, args.repeat, Path(directory)))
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
    batch_vs_scalar(duration=args.duration)
    print('\n'.join(viewer_lines))
    print('\n'.join(bench_fleet_scale(min(args.duration, 5.0))))  # fleets: steps/s against N
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
