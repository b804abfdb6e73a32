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
Node tier: lock-step with a ``/clock`` that is not ours.

The reference publisher and the controller run against :mod:`independent_plant`, a plant
written from the public interface only, whose ``/clock`` is offered reliable + volatile (a
simulator bridge), best effort + volatile (rclcpp's ClockQoS, ``ros2 bag play --clock``) or
reliable + transient-local (this package's plant).  Each must start the loop, answer every
step, and track.  (Before, a volatile ``/clock`` left the reference publisher deaf: it asked
for transient-local, "offering incompatible QoS … DURABILITY", and the loop never started.)
"""

import math
import time

import pytest

pytestmark = pytest.mark.ros
rclpy = pytest.importorskip('rclpy')

from independent_plant import BEST_EFFORT, MiniPlant, RealTimeMiniPlant  # noqa: E402,I100
from independent_plant import RELIABLE_LATCHED, RELIABLE_VOLATILE  # noqa: E402
from ismc_controller.core.trajectories import Trajectory  # noqa: E402
from ismc_controller.launch.runner import REAL_TIME_LIMITS  # noqa: E402
from ismc_controller.ros.controller_node import IsmcControllerNode  # noqa: E402
from ismc_controller.ros.reference_node import ReferencePublisher  # noqa: E402
from ismc_controller.system.scenarios import presets  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402


@pytest.mark.parametrize('clock_qos', [RELIABLE_VOLATILE, BEST_EFFORT, RELIABLE_LATCHED],
                         ids=['reliable_volatile', 'best_effort', 'reliable_transient_local'])
def test_reference_and_controller_run_in_lock_step_on_a_foreign_clock(clock_qos):
    scenario = presets()['paper_d'].replace(controller={'mode': 'ismc'})
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []
    try:
        def params(node):
            return [Parameter(k, value=v) for k, v in scenario.node_parameters(node).items()
                    ] + [Parameter('use_sim_time', value=True)]
        plant = MiniPlant(clock_qos, steps=400, context=context)
        nodes.append(plant)
        nodes.append(ReferencePublisher(parameter_overrides=params('reference_publisher'),
                                        context=context))
        nodes.append(IsmcControllerNode(parameter_overrides=params('ismc_controller'),
                                        context=context))
        executor = EventsExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + 20.0
        while not plant.peers_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert plant.peers_ready(), 'the reference publisher never subscribed /clock'
        plant.start()
        deadline = time.monotonic() + 60.0
        last_step, last_change = plant.step, time.monotonic()
        while not plant.finished and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if plant.step != last_step:
                last_step, last_change = plant.step, time.monotonic()
            elif time.monotonic() - last_change > 0.2:
                # The reference publisher subscribes /clock once it has seen its publisher;
                # a volatile tick sent before that is gone, so the clock ticks again (as a
                # bridge's does); the odometry is not resent.
                plant.republish_clock()
                last_change = time.monotonic()
        assert plant.finished, f'the loop stalled at step {plant.step} of 400'
        trajectory = Trajectory(scenario.trajectory)
        errors = [math.hypot(x - trajectory.sample(stamp * 1e-9).x,
                             y - trajectory.sample(stamp * 1e-9).y)
                  for stamp, x, y, _ in plant.poses]
        # From (2, 0.5, 20°) the undisturbed loop settles below 5 cm within about 1.5 s.
        assert errors[0] > 0.1 and max(errors[-50:]) < 0.05, (errors[0], max(errors[-50:]))
    finally:
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()


@pytest.mark.parametrize('with_twist', [False, True], ids=['no_twist', 'twist'])
def test_controller_tracks_a_foreign_real_time_robot(with_twist):
    """A robot that is not ours: applies commands on arrival, maybe no twist, no reports."""
    # With the limits ismc_run ships for real time (the paper's first command is 38 m/s).
    scenario = presets()['paper_d'].replace(controller=dict(REAL_TIME_LIMITS, mode='ismc'),
                                            plant={'odom_rate': 100.0})
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []
    try:
        def params(node):
            overrides = dict(scenario.node_parameters(node), lockstep=False)
            return [Parameter(k, value=v) for k, v in overrides.items()]
        plant = RealTimeMiniPlant(rate=100.0, with_twist=with_twist, context=context)
        reference = ReferencePublisher(
            parameter_overrides=params('reference_publisher')
            + [Parameter('publish_rate', value=100.0)], context=context)
        controller = IsmcControllerNode(parameter_overrides=params('ismc_controller'),
                                        context=context)
        nodes += [plant, reference, controller]
        executor = EventsExecutor(context=context)
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + 20.0
        while not plant.peers_ready() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        assert plant.peers_ready()
        plant.start()
        stop = time.monotonic() + 4.0
        while time.monotonic() < stop:
            executor.spin_once(timeout_sec=0.01)
        origin = reference._origin_ns  # noqa: SLF001 - the reference's t = 0 [ns]
        assert origin is not None, 'the reference never started'
        trajectory = Trajectory(scenario.trajectory)
        errors = [(stamp, math.hypot(x - trajectory.sample((stamp - origin) * 1e-9).x,
                                     y - trajectory.sample((stamp - origin) * 1e-9).y))
                  for stamp, x, y, _ in plant.poses if stamp >= origin]
        late = [e for stamp, e in errors if stamp - origin > 2.5e9]
        assert late and max(late) < 0.05, max(late, default=None)
        assert controller.counters['guard_trips'] == 0, controller.counters
        assert controller.counters['integral_corrections'] == 0  # nothing reported
    finally:
        for node in nodes:
            node.destroy_node()
        context.try_shutdown()


@pytest.mark.parametrize('sim_time', [True, False], ids=['sim_time', 'system_time'])
def test_the_nodes_clock_reader_reads_what_clock_now_reads(sim_time):
    # The nodes stamp arrivals and receipts with clock_reader (the clock handle's get_now,
    # not Clock.now's Time object): it must follow /clock as the node's clock does, from the
    # first override on, and read the system clock off sim time.
    from builtin_interfaces.msg import Time as TimeMsg
    from ismc_controller.ros.conversions import clock_reader
    from rosgraph_msgs.msg import Clock
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('clock_reader_probe', context=context,
                                 parameter_overrides=[Parameter('use_sim_time', value=sim_time)])
        publisher = node.create_publisher(Clock, '/clock', 10)
        read = clock_reader(node.get_clock())
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        for seconds in (3, 7, 2):  # forward, forward, back: a replayed bag restarting
            stamp = TimeMsg(sec=seconds, nanosec=250)
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline:
                publisher.publish(Clock(clock=stamp))
                executor.spin_once(timeout_sec=0.05)
                if not sim_time or node.get_clock().now().nanoseconds == seconds * 10**9 + 250:
                    break
            before = node.get_clock().now().nanoseconds
            value = read()
            after = node.get_clock().now().nanoseconds
            if sim_time:
                assert value == before == seconds * 10**9 + 250
            else:
                assert before <= value <= after
                assert abs(value - time.time_ns()) < 10**9
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()


def _spin_until_clock(executor, node, publisher, message, wanted_ns, timeout=10.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        publisher.publish(message)
        executor.spin_once(timeout_sec=0.05)
        if node.get_clock().now().nanoseconds == wanted_ns:
            break
    return node.get_clock().now().nanoseconds


def test_a_raw_clock_subscription_sets_the_nodes_sim_time_as_rclpys_does():
    from builtin_interfaces.msg import Time as TimeMsg
    from ismc_controller.ros.time_source import read_clock_raw
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('raw_clock_probe', context=context,
                                 parameter_overrides=[Parameter('use_sim_time', value=True)])
        qos = node._time_source._clock_sub.qos_profile
        assert read_clock_raw(node)
        swapped = node._time_source._clock_sub
        assert swapped.raw and swapped.topic_name == '/clock' and swapped.qos_profile == qos
        assert [i.topic_type for i in node.get_subscriptions_info_by_topic('/clock')] \
            == ['rosgraph_msgs/msg/Clock'], "one /clock reader, rclpy's type"
        publisher = node.create_publisher(Clock, '/clock', 10)
        raw = node.create_publisher(Clock, '/clock', 10)
        executor = EventsExecutor(context=context)
        executor.add_node(node)
        for sec in (3, 9, 1):  # forward, forward, back
            wanted = sec * 10**9 + 11
            assert _spin_until_clock(executor, node, publisher,
                                     Clock(clock=TimeMsg(sec=sec, nanosec=11)), wanted) == wanted
        # Bytes that are no Clock, and a negative time, change nothing.
        good = serialize_message(Clock(clock=TimeMsg(sec=1, nanosec=11)))
        for bad in (good[:6], serialize_message(Clock(clock=TimeMsg(sec=-4, nanosec=0)))):
            for _ in range(10):
                raw.publish(bad)
                executor.spin_once(timeout_sec=0.02)
            assert node.get_clock().now().nanoseconds == 1 * 10**9 + 11
        # use_sim_time stays rclpy's: off, the system clock; on again, /clock once more.
        node.set_parameters([Parameter('use_sim_time', value=False)])
        assert node._time_source._clock_sub is None
        assert abs(node.get_clock().now().nanoseconds - time.time_ns()) < 10**9
        node.set_parameters([Parameter('use_sim_time', value=True)])
        assert _spin_until_clock(executor, node, publisher,
                                 Clock(clock=TimeMsg(sec=5, nanosec=0)), 5 * 10**9) == 5 * 10**9
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()


def test_a_node_off_sim_time_keeps_no_clock_subscription():
    from ismc_controller.ros.time_source import read_clock_raw
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('wall_clock_probe', context=context)
        assert not read_clock_raw(node)
        assert node.get_subscriptions_info_by_topic('/clock') == []
        node.destroy_node()
    finally:
        context.try_shutdown()


def test_the_nodes_on_sim_time_read_clock_raw():
    scenario = presets()['paper_b']
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        def params(node):
            return [Parameter(k, value=v) for k, v in scenario.node_parameters(node).items()
                    ] + [Parameter('use_sim_time', value=True)]
        from ismc_controller.ros.monitor_node import RunMonitor
        from sim_plant.ros.plant_node import SimPlantNode
        for build in (lambda: ReferencePublisher(
                          parameter_overrides=params('reference_publisher'), context=context),
                      lambda: IsmcControllerNode(parameter_overrides=params('ismc_controller'),
                                                 context=context),
                      lambda: SimPlantNode(parameter_overrides=params('sim_plant'),
                                           context=context),
                      lambda: RunMonitor(parameter_overrides=[Parameter('use_sim_time',
                                                                        value=True)],
                                         context=context)):
            node = build()
            assert node._time_source._clock_sub.raw, node.get_name()
            node.destroy_node()
    finally:
        context.try_shutdown()
