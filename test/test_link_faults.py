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

Process tier (real time, :mod:`ismc_controller.tools.link_faults`, case (b) at 100 Hz, 6 s,
the scheduling ``ismc_run`` uses): the direct run and the run through the link relay at
5 ms one way and 1 % loss, in the same test (so both see the same machine load).  Bounds:

* every command the plant received within the real-time limits (4 m/s, 6 rad/s), finite;
* 5 ms + 1 %: RMS ≤ 4× the direct run's.  Why 4: 1 % loss alone is within 2× in lock-step
  (``make robustness``), and 5 ms one way is a round trip of one period at 100 Hz of which the
  controller sees only the odometry half (``command_transport`` assumes 0.3 ms), like the
  lock-step delay of one period that ISMC survives (the robustness rows);
* a delay above ``max_odom_age`` (100 ms > 50 ms): the controller answers no odometry (every
  message arrives too old and is skipped) and the plant receives only zero commands — it holds
  the robot instead of tracking on stale data.
"""

import math

from ismc_controller.core.link import DelayLine, LINES, link_lines, LinkParams
from ismc_controller.core.parameters import from_mapping, ParameterError
import numpy as np
import pytest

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
