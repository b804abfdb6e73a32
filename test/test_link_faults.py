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
The degraded link: the ROS-free delay line (exact, seeded), then the real-time loop over it.

Unit tier (:mod:`ismc_controller.core.link`): a message leaves exactly d after it came in,
in order, and is lost by the line's own seeded Bernoulli draw — so the schedule is a pure
function of (seed, line, message index), whatever the timing.

Process tier (real time, :mod:`ismc_controller.faults.link_faults`, case (b) at 100 Hz, 6 s,
the scheduling ``ismc_run`` uses): the direct run and the run through the link relay at
5 ms one way and 1 % loss, in the same test (so both see the same machine load).  Bounds:

* every command the plant received within the real-time limits (4 m/s, 6 rad/s), finite;
* 5 ms + 1 %: the guard never trips, and RMS ≤ 2× the ROS-free loop's with one period of
  uncompensated delay and 1 % loss each way, scaled by what real time costs in this session
  (the direct run over its lock-step figure, at least 1).  Why that model: 5 ms each way makes
  the round trip odometry → command ≈ 11 ms, so the plant latches the command one tick later
  than without the link; the controller predicts over the odometry's age (5 ms) but not over
  the command path's (``command_transport`` assumes 0.3 ms), so one period of the delay is
  uncompensated.  Measured (README, 10-s runs): 37.5 mm against the model's 24.3 mm (1.5×),
  the direct run 9.1 mm;
* a delay above ``max_odom_age`` (100 ms > 50 ms): the controller answers no odometry (every
  message arrives too old and is skipped) and the plant receives only zero commands — it holds
  the robot instead of tracking on stale data.
"""

import math

from ismc_controller.core.link import DelayLine, LINES, link_lines, LinkParams
from ismc_controller.core.parameters import from_mapping, ParameterError
import numpy as np
import pytest
from timing_retry import retry_once

MS = 1_000_000  # [ns]


def _line(delay_ns=5 * MS, p=0.0, seed=0):
    return DelayLine(delay_ns, p, np.random.default_rng([seed, 0]))


def test_a_message_leaves_exactly_the_delay_after_it_came_in():
    line = _line(5 * MS)
    assert line.push(100 * MS, 'a')
    assert line.next_due() == 105 * MS
    assert line.due(105 * MS - 1) == []
    assert line.due(105 * MS) == ['a']
    assert line.counters() == {'sent': 1, 'lost': 0, 'delivered': 1, 'in_flight': 0}


def test_messages_leave_in_the_order_they_came_in():
    line = _line(3 * MS)
    for k in range(10):
        line.push(k * MS, k)
    assert line.due(7 * MS) == [0, 1, 2, 3, 4]
    assert line.in_flight == 5
    assert line.due(100 * MS) == [5, 6, 7, 8, 9]


def test_zero_delay_delivers_at_once():
    line = _line(0)
    line.push(42, 'x')
    assert line.due(42) == ['x']


def test_loss_is_the_seeded_bernoulli_draw_of_each_message():
    p, seed = 0.05, 7
    line = DelayLine(MS, p, np.random.default_rng([seed, 0]))
    kept = [line.push(k * MS, k) for k in range(2000)]
    draws = np.random.default_rng([seed, 0]).random(2000)
    assert kept == [bool(u >= p) for u in draws]
    assert line.lost == int(np.sum(draws < p))
    # Near p: within 4 standard deviations of the binomial.
    assert abs(line.lost - 2000 * p) < 4 * math.sqrt(2000 * p * (1 - p))


def test_the_same_seed_gives_the_same_schedule_whatever_the_timing():
    a, b = _line(MS, 0.3, seed=3), _line(20 * MS, 0.3, seed=3)
    kept_a = [a.push(k * MS, k) for k in range(500)]
    kept_b = [b.push(k * 7 * MS, k) for k in range(500)]
    assert kept_a == kept_b


def test_each_line_draws_from_its_own_stream():
    # The odometry's losses do not move when commands cross the link too (and differ from
    # the commands' own losses).
    alone = link_lines(LinkParams(loss_probability=0.2, seed=1))
    busy = link_lines(LinkParams(loss_probability=0.2, seed=1))
    odom_alone = [alone['odom'].push(k, k) for k in range(300)]
    odom_busy = []
    for k in range(300):
        busy['cmd_vel'].push(k, k)
        busy['cmd_vel'].push(k, k)
        odom_busy.append(busy['odom'].push(k, k))
    assert odom_alone == odom_busy
    cmd = [busy['cmd_vel'].push(300 + k, k) for k in range(300)]
    assert cmd != odom_alone
    assert tuple(alone) == LINES


def test_no_loss_and_certain_loss():
    assert all(_line(MS, 0.0).push(k, k) for k in range(100))
    assert not any(_line(MS, 1.0).push(k, k) for k in range(100))


def test_bad_figures_and_time_going_back_are_refused():
    with pytest.raises(ValueError):
        _line(-1)
    with pytest.raises(ValueError):
        _line(MS, 1.5)
    line = _line(MS)
    line.push(10 * MS, 'a')
    with pytest.raises(ValueError):
        line.push(9 * MS, 'b')


def test_link_parameters_have_units_and_ranges():
    assert LinkParams().delay == 0.0 and LinkParams().loss_probability == 0.0
    link = from_mapping(LinkParams, {'delay': 0.02, 'loss_probability': 0.05, 'seed': 3})
    assert link_lines(link)['odom'].push(0, 'x')
    for bad in ({'delay': -0.001}, {'loss_probability': 1.01}, {'delay': 11.0}):
        with pytest.raises(ParameterError):
            from_mapping(LinkParams, bad)


# ------------------------------------------------------------------ the relay, in process
@pytest.mark.ros
def test_the_relay_delivers_each_message_the_delay_later_with_its_stamp(tmp_path):
    # The median lateness is a wall-clock bound (the sender's wake-up, this process's
    # executors on the normal scheduler): a stall of the machine breaks one run (measured
    # once in a fresh-clone suite: a median of 27 ms against 25), so one more run
    # (timing_retry.py); a regression fails both.
    pytest.importorskip('rclpy')
    retry_once(_relay_delivers_the_delay_later, tmp_path, "the link relay's delay")


def _relay_delivers_the_delay_later(tmp_path):
    import rclpy
    import time

    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from ismc_controller.ros.conversions import ns_to_stamp, stamp_to_ns
    from ismc_controller.ros.link_relay import LinkRelay, ROUTES
    from ismc_controller.ros.qos import topic_qos
    from ismc_controller.system import contract
    delay = 0.02
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        report = tmp_path / 'link_relay_report.json'
        relay = LinkRelay(context=context, parameter_overrides=[
            Parameter('delay', value=delay), Parameter('loss_probability', value=0.0),
            Parameter('report_file', value=str(report))])
        node = rclpy.create_node('link_probe', context=context)
        publisher = node.create_publisher(Odometry, contract.ODOM, topic_qos(contract.ODOM))
        received = []
        node.create_subscription(Odometry, contract.FAULTY_ODOM,
                                 lambda msg: received.append((time.monotonic_ns(),
                                                              stamp_to_ns(msg.header.stamp))),
                                 topic_qos(contract.ODOM))
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(relay)
        executor.add_node(node)
        deadline = time.monotonic() + 20.0
        while (publisher.get_subscription_count() < 1 or
               relay.count_subscribers(contract.FAULTY_ODOM) < 1) and \
                time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        # Every line's source is read best effort: a reliable reader would hold later samples
        # behind a lost one until the writer's repair (odometry 341 ms old, the guard tripping).
        from rclpy.qos import ReliabilityPolicy
        for _, source, _ in ROUTES.values():
            readers = [info for info in node.get_subscriptions_info_by_topic(source)
                       if info.node_name == 'link_relay']
            assert [info.qos_profile.reliability for info in readers] == \
                [ReliabilityPolicy.BEST_EFFORT], (source, readers)
        sent = {}
        for k in range(20):
            msg = Odometry()
            msg.header.stamp = ns_to_stamp(1_000_000_000 + k * 10 * MS)
            sent[stamp_to_ns(msg.header.stamp)] = time.monotonic_ns()
            publisher.publish(msg)
            end = time.monotonic() + 0.01
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.002)
        end = time.monotonic() + 1.0
        while len(received) < 20 and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        relay.on_shutdown()
        assert [stamp for _, stamp in received] == sorted(sent)   # in order, stamps unchanged
        late = [(arrival - sent[stamp]) * 1e-9 for arrival, stamp in received]
        assert min(late) >= delay, late
        # The wake-up of the sender and the executors of this process (normal scheduler).
        assert np.median(late) < delay + 0.005, late
        assert relay.counters()['odom'] == {'sent': 20, 'lost': 0, 'delivered': 20,
                                            'in_flight': 0}
        # What the link tool reads: the counters as data, not a log line.
        from ismc_controller.faults.link_faults import relay_counters
        assert relay_counters(tmp_path) == relay.counters()
    finally:
        context.try_shutdown()


def test_the_link_tool_reads_the_relays_report_and_refuses_a_damaged_one(tmp_path):
    from ismc_controller.faults.link_faults import relay_counters
    from ismc_controller.launch.relays import link_relay_command, LINK_RELAY_REPORT
    assert relay_counters(tmp_path) == {}   # no relay ran, or it was killed before its end
    (tmp_path / LINK_RELAY_REPORT).write_text('{"odom": {"sent": 3')
    with pytest.raises(ValueError, match=LINK_RELAY_REPORT):
        relay_counters(tmp_path)
    (tmp_path / LINK_RELAY_REPORT).write_text('[1, 2]')
    with pytest.raises(ValueError, match='object'):
        relay_counters(tmp_path)
    command = link_relay_command(LinkParams(delay=0.005), report_file=tmp_path / 'r.json')
    assert f'report_file:={tmp_path / "r.json"}' in command
    assert not any('report_file' in part for part in link_relay_command(LinkParams()))


# ------------------------------------------------------------- the loop, in real time
@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.extended     # 17 s; make test keeps the link relay's hold beyond max_odom_age
def test_over_a_5_ms_lossy_link_the_loop_stays_within_the_one_period_delay_model(tmp_path):
    pytest.importorskip('rclpy')
    from ismc_controller.core.faults import FaultParams
    from ismc_controller.faults.link_faults import run_link, scenario
    from ismc_controller.launch import scheduling
    from ismc_controller.launch.runner import REAL_TIME_LIMITS, with_real_time_limits
    from ismc_controller.system.fault_simulation import simulate_faults
    from ismc_controller.system.simulation import simulate
    ideal = with_real_time_limits(scenario(6.0))
    model = simulate_faults(ideal, FaultParams(odom_delay=1, odom_drop_probability=0.01,
                                               cmd_drop_probability=0.01)).rms_error
    lockstep = simulate(ideal).metrics()['rms_position_error']
    priority, _ = scheduling.resolve('auto', True)

    def attempt(directory):
        direct = run_link(None, duration=6.0, rt_priority=priority,
                          work_dir=directory / 'direct')
        link = run_link(0.005, 0.01, duration=6.0, rt_priority=priority,
                        work_dir=directory / 'link')
        for run in (direct, link):
            assert run.failures == [], run.failures
            assert run.max_command[0] <= REAL_TIME_LIMITS['v_max']
            assert run.max_command[1] <= REAL_TIME_LIMITS['w_max']
        counters = link.relay
        assert counters['odom']['lost'] > 0 or counters['cmd_vel']['lost'] > 0, counters
        rms, base = (run.metrics['rms_position_error'] for run in (link, direct))
        bound = 2.0 * model * max(1.0, base / lockstep)
        report = (f'RMS {rms * 1e3:.2f} mm over the link (bound {bound * 1e3:.2f}: model '
                  f'{model * 1e3:.2f}), {base * 1e3:.2f} mm direct '
                  f'(lock-step {lockstep * 1e3:.2f}); '
                  f'guard trips {link.guard_trips}, load {link.load}; {link.wall}')
        assert link.guard_trips == 0, report
        assert rms <= bound, report

    retry_once(attempt, tmp_path, 'real time over a 5-ms lossy link')


@pytest.mark.ros
def test_beyond_max_odom_age_the_controller_holds_the_robot(tmp_path):
    pytest.importorskip('rclpy')
    from ismc_controller.faults.link_faults import run_link
    from ismc_controller.launch import scheduling
    priority, _ = scheduling.resolve('auto', True)
    run = run_link(0.1, duration=3.0, rt_priority=priority, work_dir=tmp_path)
    assert run.failures == [], run.failures
    assert run.relay['odom']['delivered'] > 0, run.relay   # odometry did arrive, late
    assert run.answered == 0.0                             # and none of it was answered
    assert run.max_command == (0.0, 0.0)                   # the robot is held at rest
    assert 'skipped' in (tmp_path / 'ismc_controller.log').read_text(encoding='utf-8')
