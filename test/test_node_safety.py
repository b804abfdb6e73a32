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
Node tier: the safety promises of the controller and plant nodes, in-process and over DDS.

The controller promises (``ismc_controller/ros/controller_node.py`` docstring): no or stale
odometry gives zero commands, a reset law and a diagnostics WARN; a message with NaN/Inf or a
bad quaternion is refused and answered with the last safe command, leaving the law exactly as
if the message had never come; time jumping back resets the law; refused parameter changes
keep the old values everywhere; a zero command goes out on shutdown; a bad start-up parameter
ends the process with a one-line reason.  The plant promises (``sim_plant/ros/plant_node.py``):
a command watchdog in real time, refusal of non-finite commands, and in lock-step a missed
step replaced by the held or zero command and stale stamped commands ignored.

Independent references: the law's expected commands come from a fresh
:class:`~ismc_controller.core.control_law.IsmcController` fed the valid messages only; the plant's
expected poses from a chain of :func:`sim_plant.model.integrate` calls.

In-process tests build every node in a private Context (``ros_harness.ros_session``); the
process-level tests start ``python -m <module>`` in the same ``ROS_DOMAIN_ID`` with discovery
on loopback (test/conftest.py enforces both).
"""

import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from ismc_controller.core.control_law import ControllerParams, IsmcController, tracking_error
from ismc_controller.core.timing import seconds
from ismc_controller.core.trajectories import propagate, ReferenceSample
from ismc_controller.ros import wire
from ismc_controller.ros.controller_node import IsmcControllerNode
from ismc_controller.ros.conversions import (pose_from_odometry, reference_from_odometry,
                                             stamp_to_ns)
from ismc_controller.ros.qos import DIAGNOSTICS_QOS, REFERENCE_QOS, STATE_QOS
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
import ros_harness
from ros_harness import command_of, ControllerDriver, is_zero_command, odometry, PlantDriver
from sim_plant.disturbances import DisturbanceModel, DisturbanceParams
from sim_plant.model import integrate, PlantParams
from sim_plant.report import read_report, REPORT_FILE
from sim_plant.ros.plant_node import SimPlantNode

pytestmark = pytest.mark.ros

REPO_ROOT = Path(__file__).resolve().parents[1]
MATCH_TIMEOUT = ros_harness.MATCH_TIMEOUT
WAIT = 10.0          # [s] wall: bound on any in-process condition (generous: loaded machine)
PROCESS_TIMEOUT = 30.0   # [s] wall: bound on a child process starting or stopping

# The reference of the in-process controller tests: a constant sample.  In real time the
# controller moves the reference it holds to the odometry stamp (along vr, wr), and so does
# ExpectedLaw, with the stamp of the reference last sent.
REFERENCE = {'x': 0.0, 'y': 0.0, 'theta': 0.0, 'v': 1.0, 'w': 0.5}


# ------------------------------------------------------------------------------ helpers
def controller_overrides(**values):
    """
    Return the controller parameters of the real-time tests, updated with ``values``.

    The driver here does not move the robot it reports, so the sliding surface drifts by
    design: the sliding-loss guard is off (it has its own tests, test_guard.py), and so is the
    latency prediction, so that each step compares exactly with the law's own (the law sees
    the pose as sent).  Odometry stamped long ago on purpose is allowed through
    (``max_odom_age``).
    """
    base = {'lockstep': False, 'use_sim_time': False, 'odom_timeout': 0.3,
            'watchdog_rate': 50.0, 'surface_guard': 0.0, 'latency_compensation': 'none',
            'max_odom_age': 10.0}
    base.update(values)
    return [Parameter(name, value=value) for name, value in base.items()]


def exact_controller(session, **values):
    """
    Start a controller (stamped cmd_vel) and a matched driver for the exactness tests.

    Timeouts are long here: a watchdog reset in the middle would break the step-by-step
    comparison with the reference law (the stale case has its own test).
    """
    options = {'use_stamped_cmd_vel': True, 'odom_timeout': 5.0, 'reference_timeout': 5.0}
    options.update(values)
    controller = session.add(IsmcControllerNode,
                             parameter_overrides=controller_overrides(**options))
    driver = session.add(ControllerDriver, stamped_cmd_vel=True)
    driver.controller = controller
    assert session.spin_until(driver.matched, MATCH_TIMEOUT), 'controller topics not matched'
    return controller, driver


def exchange(session, driver, odom_msg, with_reference=True, expect_surface=True):
    """
    Publish the reference (unless told not to) and an odometry message; await the answer.

    :return: (v, w) of the TwistStamped stamped like ``odom_msg``, and the surface sample
        (s1, s2) with that stamp or None.
    """
    stamp = stamp_to_ns(odom_msg.header.stamp)
    if with_reference:
        driver.publish_reference(odometry(stamp, **REFERENCE))
        driver.held_reference_stamp = stamp
        controller = getattr(driver, 'controller', None)
        if controller is not None and not controller.get_parameter('lockstep').value:
            # Real time: the reference must be held before the odometry is handled (the two
            # subscriptions' callbacks may run in either order), since it is moved to the
            # odometry stamp: which one is held matters.
            assert session.spin_until(lambda: controller.reference_stamp == stamp, WAIT)
    driver.publish_odom(odom_msg)
    assert session.spin_until(
        lambda: driver.commands_stamped(stamp)
        and (not expect_surface or driver.surfaces_stamped(stamp)), WAIT), \
        f'no answer to the odometry stamped {stamp}'
    surfaces = driver.surfaces_stamped(stamp)
    surface = (surfaces[0].vector.x, surfaces[0].vector.y) if surfaces else None
    return command_of(driver.commands_stamped(stamp)[0]), surface


def start_tracking(session, controller, driver, pose):
    """
    Exchange messages until the controller computes its first step (s(t0) = 0).

    The first odometry may beat the first reference through the executor: it is then
    answered with a zero command and no step.  :return: the odometry message of t0.
    """
    deadline = time.monotonic() + WAIT
    while time.monotonic() < deadline:
        msg = odometry(driver.now_ns(), *pose)
        exchange(session, driver, msg, expect_surface=False)
        if controller.counters['steps'] == 1:
            assert session.spin_until(
                lambda: driver.surfaces_stamped(stamp_to_ns(msg.header.stamp)), WAIT)
            return msg
        assert controller.counters['steps'] == 0
    raise AssertionError('the controller never computed a step')


class ExpectedLaw:
    """A fresh IsmcController fed the valid (odometry, reference) messages, as the node does."""

    def __init__(self, params=None):
        """Create the reference law."""
        self.law = IsmcController(params or ControllerParams())
        self.last_stamp = None

    def step(self, odom_msg, reference_stamp=None):
        """
        Feed one valid odometry message; return the output.

        The reference is the constant sample, stamped ``reference_stamp`` (default: the
        odometry's); as the node does, it is moved to the odometry stamp along its own arc.
        """
        stamp = stamp_to_ns(odom_msg.header.stamp)
        dt = 0.0 if self.last_stamp is None else seconds(stamp - self.last_stamp)
        self.last_stamp = stamp
        held = stamp if reference_stamp is None else reference_stamp
        reference = propagate(reference_from_odometry(odometry(held, **REFERENCE)),
                              seconds(stamp - held))
        return self.law.step(pose_from_odometry(odom_msg), reference, dt)


def track(session, driver, expected, poses, with_reference=True):
    """Run valid steps through node and reference law; assert each command is identical."""
    for pose in poses:
        msg = odometry(driver.now_ns(), *pose)
        command, surface = exchange(session, driver, msg, with_reference)
        with_reference = True
        out = expected.step(msg, driver.held_reference_stamp)
        assert command == (out.v, out.w)
        assert surface == out.surface
    return command


def warm_poses(count, start=0):
    """Poses off the reference (so commands and s are not trivially zero)."""
    return [(0.3 + 0.01 * k, -0.2 + 0.005 * k, 0.2 - 0.01 * k)
            for k in range(start, start + count)]


# ----------------------------------------------------------------- controller, in-process
def test_no_odometry_gives_zero_commands_and_a_warning():
    with ros_harness.ros_session() as session:
        session.add(IsmcControllerNode, parameter_overrides=controller_overrides())
        driver = session.add(ControllerDriver)
        assert session.spin_until(lambda: driver.matched(with_outputs=True), MATCH_TIMEOUT)
        # No reference yet: no command at all (a simulated plant starts on the first one, and
        # the reference publisher sends a reference only once its odometry path is there).
        session.spin_for(0.5)
        assert driver.commands == []
        driver.publish_reference(odometry(driver.now_ns(), **REFERENCE))
        assert session.spin_until(
            lambda: driver.control_statuses() and len(driver.commands) >= 5, WAIT)
        assert all(is_zero_command(m) for m in driver.commands)
        status = driver.control_statuses()[-1]
        assert status.level == bytes([1]), f'diagnostics level {status.level!r}, not WARN'


def feed_at_50_hz(session, driver, pose, seconds, age=0.0):
    """
    Publish the reference and odometry ~50 times a second for ``seconds`` (node clock).

    The odometry is stamped ``age`` s before now: what a slow link delivers.
    """
    start = time.monotonic()
    while time.monotonic() - start < seconds:
        stamp = driver.now_ns()
        driver.publish_reference(odometry(stamp, **REFERENCE))
        driver.publish_odom(odometry(stamp - int(age * 1e9), *pose))
        session.spin_for(0.02)


def test_stale_odometry_stops_the_robot_and_tracking_restarts():
    with ros_harness.ros_session() as session:
        # A long reference_timeout: only the odometry goes stale here.
        controller = session.add(IsmcControllerNode, parameter_overrides=controller_overrides(
            odom_timeout=0.5, reference_timeout=30.0))
        driver = session.add(ControllerDriver)
        assert session.spin_until(driver.matched, MATCH_TIMEOUT)
        pose = (0.3, -0.2, 0.2)
        feed_at_50_hz(session, driver, pose, 1.0)
        assert session.spin_until(lambda: controller.counters['steps'] >= 10, WAIT)
        assert controller.law.started
        assert controller.counters['stale_events'] == 0
        assert not is_zero_command(driver.commands[-1]), 'the robot was not being driven'

        stopped_at = len(driver.commands)      # the messages stop
        stopped = time.monotonic()
        assert session.spin_until(
            lambda: not controller.law.started
            and any(is_zero_command(m) for m in driver.commands[stopped_at:]), WAIT), \
            'no zero command after the odometry went stale'
        # (The last message arrived at most one 20 ms pacing period before `stopped`.)
        assert time.monotonic() - stopped >= 0.4, 'stopped before odom_timeout had passed'
        assert controller.counters['stale_events'] == 1
        assert is_zero_command(driver.commands[-1])
        assert session.spin_until(lambda: driver.control_statuses()
                                  and driver.control_statuses()[-1].level == bytes([1]), WAIT)

        surfaces_before = len(driver.surfaces)
        steps_before = controller.counters['steps']
        stamp = driver.now_ns()
        driver.publish_odom(odometry(stamp, *pose))
        assert session.spin_until(lambda: len(driver.surfaces) > surfaces_before, WAIT)
        first = driver.surfaces[surfaces_before]
        assert stamp_to_ns(first.header.stamp) == stamp
        assert (first.vector.x, first.vector.y) == (0.0, 0.0), 'tracking did not restart'
        assert controller.counters['steps'] == steps_before + 1
        assert controller.law.started
        assert controller.counters['stale_events'] == 1


def test_odometry_that_keeps_arriving_too_old_stops_the_robot_after_odom_timeout():
    """A link slower than max_odom_age: every message is skipped, so none is fresh."""
    with ros_harness.ros_session() as session:
        controller = session.add(IsmcControllerNode, parameter_overrides=controller_overrides(
            odom_timeout=0.5, reference_timeout=30.0, max_odom_age=0.05))
        driver = session.add(ControllerDriver)
        assert session.spin_until(driver.matched, MATCH_TIMEOUT)
        pose = (0.3, -0.2, 0.2)
        feed_at_50_hz(session, driver, pose, 1.0)
        assert session.spin_until(lambda: controller.counters['steps'] >= 10, WAIT)
        assert not is_zero_command(driver.commands[-1]), 'the robot was not being driven'
        late_from = len(driver.commands)
        skipped = controller.counters['late_odom']
        feed_at_50_hz(session, driver, pose, 1.2, age=0.2)  # 200 ms old, > odom_timeout long
        assert controller.counters['late_odom'] > skipped + 20
        assert controller.counters['stale_events'] == 1, controller.counters
        assert not controller.law.started
        assert any(is_zero_command(m) for m in driver.commands[late_from:])
        assert is_zero_command(driver.commands[-1]), 'the robot kept its last command'


BAD_ODOMETRY = {
    'nan_position': {'x': math.nan},
    'inf_position': {'y': math.inf},
    'zero_quaternion': {'quaternion': (0.0, 0.0, 0.0, 0.0)},
    'non_unit_quaternion': {'quaternion': (0.0, 0.0, 2.0 * math.sin(0.1), 2.0 * math.cos(0.1))},
}


@pytest.mark.parametrize('kind', sorted(BAD_ODOMETRY))
def test_bad_odometry_is_refused_and_leaves_the_law_intact(kind):
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session)
        t0 = start_tracking(session, controller, driver, warm_poses(1)[0])
        expected = ExpectedLaw()
        expected.step(t0)
        last_safe = track(session, driver, expected, warm_poses(4, start=1))

        pose = dict(zip(('x', 'y', 'theta'), warm_poses(1, start=5)[0]))
        pose.update(BAD_ODOMETRY[kind])
        bad = odometry(driver.now_ns(), **pose)
        steps = controller.counters['steps']
        command, _ = exchange(session, driver, bad, expect_surface=False)
        assert controller.counters['rejected_odom'] == 1
        assert command == last_safe, 'the answer to a refused message is not the last command'
        assert controller.counters['steps'] == steps, 'a refused message made a control step'

        track(session, driver, expected, warm_poses(3, start=6))
        assert controller.counters['rejected_odom'] == 1
        assert controller.counters['stale_events'] == 0
        assert controller.counters['time_jumps'] == 0


def test_odometry_bytes_that_are_not_odometry_are_refused_and_leave_the_law_intact():
    """The controller reads odometry from its CDR bytes (ros/wire.py): a truncated message."""
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session)
        t0 = start_tracking(session, controller, driver, warm_poses(1)[0])
        expected = ExpectedLaw()
        expected.step(t0)
        last_safe = track(session, driver, expected, warm_poses(4, start=1))

        steps, answered = controller.counters['steps'], len(driver.commands)
        whole = serialize_message(odometry(driver.now_ns(), *warm_poses(1, start=5)[0]))
        driver.publish_odom(whole[:len(whole) // 2])
        assert session.spin_until(lambda: controller.counters['rejected_odom'] == 1, WAIT)
        assert session.spin_until(lambda: len(driver.commands) > answered, WAIT)
        assert command_of(driver.commands[answered]) == last_safe
        assert controller.counters['steps'] == steps, 'a refused message made a control step'

        track(session, driver, expected, warm_poses(3, start=6))
        assert controller.counters['rejected_odom'] == 1
        assert controller.counters['law_errors'] == 0


@pytest.mark.parametrize('field', ['x', 'v'])
def test_bad_reference_is_refused_and_leaves_the_law_intact(field):
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session)
        t0 = start_tracking(session, controller, driver, warm_poses(1)[0])
        expected = ExpectedLaw()
        expected.step(t0)
        track(session, driver, expected, warm_poses(3, start=1))

        stamp = driver.now_ns()
        bad_reference = odometry(stamp, **{**REFERENCE, field: math.nan})
        driver.publish_reference(bad_reference)
        assert session.spin_until(lambda: controller.counters['rejected_reference'] == 1, WAIT)
        # The next step gets no new reference: it must use the last good one.
        track(session, driver, expected, warm_poses(3, start=4), with_reference=False)
        assert controller.counters['rejected_reference'] == 1
        assert controller.counters['law_errors'] == 0


def test_time_jumping_back_resets_the_law():
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session)
        t0 = start_tracking(session, controller, driver, warm_poses(1)[0])
        expected = ExpectedLaw()
        expected.step(t0)
        track(session, driver, expected, warm_poses(4, start=1))
        assert controller.counters['time_jumps'] == 0

        earlier = stamp_to_ns(t0.header.stamp) - 1_000_000_000   # a bag loop / sim restart
        jumped = odometry(earlier, *warm_poses(1, start=5)[0])
        command, surface = exchange(session, driver, jumped)
        assert controller.counters['time_jumps'] == 1
        assert surface == (0.0, 0.0), 'the law was not reset'
        restarted = ExpectedLaw()
        out = restarted.step(jumped)
        assert command == (out.v, out.w)
        track(session, driver, restarted, warm_poses(3, start=6))
        assert controller.counters['time_jumps'] == 1


@pytest.mark.parametrize('heading_error', [math.pi / 2, 1.6, -1.6, 3.0, math.pi])
def test_command_stays_finite_at_and_beyond_a_quarter_turn(heading_error):
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session)
        pose = (0.1, 0.05, heading_error)
        start_tracking(session, controller, driver, pose)
        # Finite, and bounded as the clip of tan θe promises: |w − wr + ky·vr·ye| is at most
        # kθ|vr|·tan(theta_e_tan_limit) (nominal) plus M2 (switching).
        p, vr, wr = ControllerParams(), REFERENCE['v'], REFERENCE['w']
        error = tracking_error(pose, ReferenceSample(**REFERENCE))
        bound = p.k_theta * abs(vr) * math.tan(p.theta_e_tan_limit) + p.m2
        for _ in range(5):
            command, surface = exchange(session, driver, odometry(driver.now_ns(), *pose))
            assert all(math.isfinite(c) for c in command), f'command {command}'
            assert all(math.isfinite(c) for c in surface), f'surface {surface}'
            assert abs(command[1] - wr + p.ky * vr * error.y) <= bound + 1e-9, command
        assert controller.counters['law_errors'] == 0
        assert controller.counters['steps'] >= 6


def test_gain_changes_are_applied_or_refused_with_a_reason():
    with ros_harness.ros_session() as session:
        controller = session.add(IsmcControllerNode, parameter_overrides=controller_overrides())
        [result] = controller.set_parameters([Parameter('kx', value=3.0)])
        assert result.successful, result.reason
        assert controller.law.params.kx == 3.0
        assert controller.get_parameter('kx').value == 3.0

        before = controller.law.params
        for name, value in (('kx', -1.0), ('kx', math.nan), ('mode', 'bogus')):
            [result] = controller.set_parameters([Parameter(name, value=value)])
            assert not result.successful, f'{name} = {value!r} was accepted'
            assert name in result.reason, f'reason {result.reason!r} does not name {name}'
            assert controller.law.params == before
            assert controller.get_parameter('kx').value == 3.0
            assert controller.get_parameter('mode').value == 'ismc'

        # All or nothing: one bad value in a batch leaves the good one unapplied too.
        result = controller.set_parameters_atomically(
            [Parameter('kx', value=4.0), Parameter('mode', value='bogus')])
        assert not result.successful
        assert controller.law.params == before
        assert controller.get_parameter('kx').value == 3.0


def test_shutdown_publishes_a_zero_command():
    with ros_harness.ros_session() as session:
        # The watchdog must not send a zero while we wait: only the shutdown can.
        controller, driver = exact_controller(session, odom_timeout=1000.0)
        start_tracking(session, controller, driver, warm_poses(1)[0])
        command, _ = exchange(session, driver, odometry(driver.now_ns(), *warm_poses(1)[0]))
        assert command != (0.0, 0.0)
        received = len(driver.commands)
        controller.on_shutdown()
        assert session.spin_until(lambda: len(driver.commands) > received, WAIT)
        assert is_zero_command(driver.commands[-1])


# ------------------------------------------------------------------------- plant, in-process
def plant_overrides(**values):
    """Return the plant parameters of the tests (no disturbance), updated with ``values``."""
    base = {'use_sim_time': False, 'lockstep': False, 'disturbance.mode': 'none'}
    base.update(values)
    return [Parameter(name, value=value) for name, value in base.items()]


def test_plant_comes_to_rest_when_commands_stop():
    with ros_harness.ros_session() as session:
        plant = session.add(SimPlantNode, parameter_overrides=plant_overrides(
            cmd_timeout=0.2, duration=0.0, odom_rate=50.0))
        driver = session.add(PlantDriver)
        assert session.spin_until(driver.matched, MATCH_TIMEOUT)
        start = time.monotonic()
        while time.monotonic() - start < 1.0:
            driver.send(0.5, 0.2)
            session.spin_for(0.05)
        moving = [m for m in driver.odometry if m.twist.twist.linear.x == 0.5]
        assert moving, 'the plant never moved with the command'
        assert ros_harness.pose_of(moving[-1]) != ros_harness.pose_of(driver.odometry[0])

        def at_rest():
            last = driver.odometry[-2:]
            return len(last) == 2 and all(
                m.twist.twist.linear.x == 0.0 and m.twist.twist.angular.z == 0.0
                for m in last) and ros_harness.pose_of(last[0]) == ros_harness.pose_of(last[1])
        assert session.spin_until(at_rest, WAIT), 'the plant did not come to rest'
        resting = ros_harness.pose_of(driver.odometry[-1])
        count = len(driver.odometry)
        assert session.spin_until(lambda: len(driver.odometry) >= count + 5, WAIT)
        assert all(ros_harness.pose_of(m) == resting for m in driver.odometry[count:])
        assert plant.counters['rejected_commands'] == 0
        # A command after the rest takes over from zero, never from the stale one: the tick
        # that latches it starts from the resting pose.
        driver.send(0.2, 0.0)

        def resumed():
            return next((m for m in driver.odometry[count:] if m.twist.twist.linear.x == 0.2),
                        None)
        assert session.spin_until(lambda: resumed() is not None, WAIT)
        assert ros_harness.pose_of(resumed()) == resting


# What a plant must refuse and ride over on cmd_vel: a NaN, and bytes that are not a Twist
# (it reads cmd_vel from its CDR bytes, ros/wire.py).
BAD_COMMANDS = {
    'nan': lambda driver: driver.send(math.nan, 0.0),
    'truncated_bytes': lambda driver: driver._cmd_pub.publish(wire.twist(-3.0, 1.0)[:20]),
}


@pytest.mark.parametrize('kind', sorted(BAD_COMMANDS))
def test_plant_refuses_a_bad_command_and_holds_the_last_one(kind):
    with ros_harness.ros_session() as session:
        plant = session.add(SimPlantNode, parameter_overrides=plant_overrides(
            cmd_timeout=0.0, duration=0.0, odom_rate=50.0))
        driver = session.add(PlantDriver)
        assert session.spin_until(driver.matched, MATCH_TIMEOUT)
        driver.send(0.5, 0.0)
        assert session.spin_until(lambda: driver.odometry
                                  and driver.odometry[-1].twist.twist.linear.x == 0.5, WAIT)
        BAD_COMMANDS[kind](driver)
        assert session.spin_until(lambda: plant.counters['rejected_commands'] == 1, WAIT)
        count = len(driver.odometry)
        assert session.spin_until(lambda: len(driver.odometry) >= count + 10, WAIT)
        after = driver.odometry[count:]
        assert all((m.twist.twist.linear.x, m.twist.twist.angular.z) == (0.5, 0.0)
                   for m in after)
        first, last = after[0], after[-1]
        (x0, y0, _), (x1, y1, _) = ros_harness.pose_of(first), ros_harness.pose_of(last)
        elapsed = seconds(stamp_to_ns(last.header.stamp) - stamp_to_ns(first.header.stamp))
        assert elapsed > 0.0
        np.testing.assert_allclose(math.hypot(x1 - x0, y1 - y0), 0.5 * elapsed, rtol=1e-9)


PERIOD_NS = 10_000_000     # odom_rate 100 Hz


def lockstep_command(step):
    """Return the fake controller's (v, w) for a step: different at every step."""
    return (0.4 + 0.1 * step, 0.3 - 0.1 * step)


def integrated_chain(commands):
    """Return the plant's pose after the given held commands, from the core model alone."""
    defaults = PlantParams()
    state = (defaults.initial_x, defaults.initial_y, defaults.initial_theta)
    disturbance = DisturbanceModel(DisturbanceParams())     # mode none
    for step, command in enumerate(commands):
        state = integrate(state, command, seconds(step * PERIOD_NS), seconds(PERIOD_NS),
                          disturbance, defaults.integration_step)
    return np.array(state)


# A lock-step plant waits for /clock readers of other nodes; the controller's time source
# is one, so a driver standing in for it runs on sim time too.
ON_SIM_TIME = [Parameter('use_sim_time', value=True)]


def lockstep_plant(session, answer, **values):
    """Start a fake controller answering with ``answer``, then a 5-step lock-step plant."""
    driver = session.add(PlantDriver, answer=answer,
                         stamped_cmd_vel=values.get('use_stamped_cmd_vel', False),
                         parameter_overrides=ON_SIM_TIME)
    plant = session.add(SimPlantNode, parameter_overrides=plant_overrides(
        use_sim_time=True, lockstep=True, duration=0.05, odom_rate=100.0,
        lockstep_timeout=0.3, min_odom_subscribers=1, **values))
    assert session.spin_until(lambda: plant.finished, 2 * MATCH_TIMEOUT), 'run did not finish'
    return driver, plant


def test_lockstep_plant_starts_only_once_its_start_gate_exists(tmp_path):
    """``start_gate``: ismc_run starts the plant's process early and opens the gate later."""
    gate = tmp_path / 'start_gate'

    def answer(msg):
        stamp = stamp_to_ns(msg.header.stamp)
        return [(*lockstep_command(stamp // PERIOD_NS), stamp)]

    with ros_harness.ros_session() as session:
        driver = session.add(PlantDriver, answer=answer, parameter_overrides=ON_SIM_TIME)
        plant = session.add(SimPlantNode, parameter_overrides=plant_overrides(
            use_sim_time=True, lockstep=True, duration=0.05, odom_rate=100.0,
            min_odom_subscribers=1, start_gate=str(gate), start_timeout=120.0))
        assert session.spin_until(driver.matched, MATCH_TIMEOUT)
        session.spin_for(1.0)
        assert not plant.started and driver.odometry == [], 'started with the gate shut'
        gate.touch()
        assert session.spin_until(lambda: plant.finished, 2 * MATCH_TIMEOUT)
        assert plant.exit_code == 0 and plant.counters['missed_steps'] == 0
        assert len(driver.odometry) == 6   # steps 0 … 5


class DiagnosticsListener(Node):
    """Collects every ``/diagnostics`` status (and reads nothing else of the loop)."""

    def __init__(self, **kwargs) -> None:
        """Subscribe ``/diagnostics``."""
        super().__init__('diagnostics_listener', **kwargs)
        self.statuses: list = []
        self._subscription = self.create_subscription(
            DiagnosticArray, '/diagnostics', lambda m: self.statuses.extend(m.status),
            DIAGNOSTICS_QOS)


def test_a_finished_plant_reports_its_figures_in_its_file_and_last_diagnostics(tmp_path):
    report_file = tmp_path / REPORT_FILE

    def answer(msg):
        stamp = stamp_to_ns(msg.header.stamp)
        return [(*lockstep_command(stamp // PERIOD_NS), stamp)]

    with ros_harness.ros_session() as session:
        listener = session.add(DiagnosticsListener)
        _, plant = lockstep_plant(session, answer, report_file=str(report_file))
        figures = read_report(report_file)
        assert figures == {'steps': 5, 'wall_seconds': pytest.approx(plant.wall_time)}
        assert plant.wall_time > 0.0
        plant.on_shutdown()

        def final():
            return [s for s in listener.statuses
                    if any(v.key == 'wall_seconds' for v in s.values)]
        assert session.spin_until(final, WAIT), 'no final diagnostics'
        values = {v.key: v.value for v in final()[-1].values}
        assert values['steps'] == '5' and values['finished'] == 'True'
        assert float(values['wall_seconds']) == pytest.approx(figures['wall_seconds'])


@pytest.mark.parametrize('policy', ['hold', 'zero'])
def test_lockstep_missed_step_proceeds_with_the_policy_command(policy):
    missed = 2

    def answer(msg):
        stamp = stamp_to_ns(msg.header.stamp)
        step = stamp // PERIOD_NS
        return [] if step == missed else [(*lockstep_command(step), stamp)]

    with ros_harness.ros_session() as session:
        _, plant = lockstep_plant(session, answer, missed_command_policy=policy)
        assert plant.counters['missed_steps'] == 1
        assert plant.counters['steps'] == 5
        replaced = {'hold': lockstep_command(missed - 1), 'zero': (0.0, 0.0)}
        chains = {name: integrated_chain([command if step != missed else replaced[name]
                                          for step, command in
                                          enumerate(lockstep_command(k) for k in range(5))])
                  for name in replaced}
        assert not np.allclose(chains['hold'], chains['zero'], rtol=0, atol=1e-6)
        np.testing.assert_allclose(plant.state, chains[policy], rtol=0, atol=1e-12)


def test_lockstep_stamped_command_for_the_wrong_step_is_ignored():
    def answer(msg):
        stamp = stamp_to_ns(msg.header.stamp)
        step = stamp // PERIOD_NS
        wrong = stamp - PERIOD_NS if step > 0 else stamp + PERIOD_NS   # late / early
        return [(100.0, 100.0, wrong), (*lockstep_command(step), stamp)]

    with ros_harness.ros_session() as session:
        _, plant = lockstep_plant(session, answer, use_stamped_cmd_vel=True)
        assert plant.counters['missed_steps'] == 0
        assert plant.counters['steps'] == 5
        assert plant.counters['ignored_commands'] == 6     # one per step 0 … 5
        expected = integrated_chain([lockstep_command(k) for k in range(5)])
        np.testing.assert_allclose(plant.state, expected, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------------- processes
def child_environment():
    """Return the child's environment: loopback discovery, this domain, unbuffered output."""
    env = dict(os.environ)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


class ChildProcess:
    """``python -m module --ros-args ...`` with its output in files; killed if left running."""

    def __init__(self, tmp_path, module, *ros_args):
        """Start the process."""
        name = module.rsplit('.', 1)[-1]
        self.stdout_path = tmp_path / f'{name}.stdout'
        self.stderr_path = tmp_path / f'{name}.stderr'
        with open(self.stdout_path, 'w') as out, open(self.stderr_path, 'w') as err:
            self.process = subprocess.Popen(
                [sys.executable, '-m', module, '--ros-args', *ros_args], cwd=REPO_ROOT,
                env=child_environment(), stdout=out, stderr=err, start_new_session=True)

    def interrupt_and_wait(self):
        """Send SIGINT; return the exit code."""
        self.process.send_signal(signal.SIGINT)
        return self.process.wait(timeout=PROCESS_TIMEOUT)

    def output(self):
        """Return (stdout, stderr) so far."""
        return self.stdout_path.read_text(), self.stderr_path.read_text()

    def kill(self):
        """Kill the process if it still runs."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait(timeout=PROCESS_TIMEOUT)


def test_controller_process_stops_the_robot_on_sigint(tmp_path):
    # A long odom_timeout: a watchdog zero must not pass for the shutdown command.
    child = ChildProcess(tmp_path, 'ismc_controller.ros.controller_node', '-p', 'lockstep:=false',
                         '-p', 'odom_timeout:=100.0')
    try:
        with ros_harness.ros_session() as session:
            driver = session.add(ControllerDriver)
            # Matched both ways (cmd_vel discovered), and the watchdog's zeros arriving once a
            # first reference came.
            assert session.spin_until(lambda: driver.matched(), MATCH_TIMEOUT + PROCESS_TIMEOUT), \
                'the controller process was not discovered'
            driver.publish_reference(odometry(driver.now_ns(), **REFERENCE))
            assert session.spin_until(lambda: driver.commands, WAIT), 'no hold command'
            pose = (0.3, -0.2, 0.2)

            def feed():
                stamp = driver.now_ns()
                driver.publish_reference(odometry(stamp, **REFERENCE))
                driver.publish_odom(odometry(stamp, *pose))
                session.spin_for(0.02)
            start = time.monotonic()
            while time.monotonic() - start < WAIT and (
                    not driver.commands or is_zero_command(driver.commands[-1])):
                feed()
            assert not is_zero_command(driver.commands[-1]), 'the process never drove'
            child.process.send_signal(signal.SIGINT)
            # Keep the odometry fresh: a zero from here on can only be the shutdown command.
            start = time.monotonic()
            while child.process.poll() is None and time.monotonic() - start < PROCESS_TIMEOUT:
                feed()
            code = child.process.wait(timeout=PROCESS_TIMEOUT)
            session.spin_until(lambda: is_zero_command(driver.commands[-1]), 2.0)
            _, stderr = child.output()
            assert code == 0, stderr
            assert 'Traceback' not in stderr and 'Exception in' not in stderr, stderr
            assert is_zero_command(driver.commands[-1]), \
                f'no zero command after SIGINT: {[command_of(m) for m in driver.commands[-20:]]}'
    finally:
        child.kill()


@pytest.mark.parametrize('module, topic, qos', [
    ('sim_plant.ros.plant_node', 'odom', STATE_QOS),
    ('ismc_controller.ros.reference_node', 'reference', REFERENCE_QOS)])
def test_node_process_exits_cleanly_on_sigint(tmp_path, module, topic, qos):
    # The real-time plant waits up to start_timeout for a controller and a reference that
    # this test does not start: one second, not the default 30.
    extra = ('-p', 'start_timeout:=1.0') if module.startswith('sim_plant') else ()
    child = ChildProcess(tmp_path, module, '-p', 'lockstep:=false', *extra)
    try:
        with ros_harness.ros_session() as session:
            listener = session.add(Node, node_name='listener')
            received = []
            subscription = listener.create_subscription(Odometry, topic, received.append, qos)
            # In real time the reference starts at the first odometry (its t = 0): send it.
            odom_pub = listener.create_publisher(Odometry, 'odom', STATE_QOS)

            def started():
                if topic == 'reference' and not received:
                    odom_pub.publish(odometry(listener.get_clock().now().nanoseconds,
                                              0.0, 0.0, 0.0))
                return subscription.get_publisher_count() >= 1 and received
            assert session.spin_until(started, MATCH_TIMEOUT + PROCESS_TIMEOUT), \
                f'{module} was not discovered'
            code = child.interrupt_and_wait()
            _, stderr = child.output()
            assert code == 0, stderr
            assert 'Traceback' not in stderr and 'Exception in' not in stderr, stderr
    finally:
        child.kill()


@pytest.mark.parametrize('argument', ['kx:=-5.0', 'kx:=10', 'mode:=bogus'])
def test_bad_start_up_parameter_ends_the_process_with_a_one_line_reason(tmp_path, argument):
    name = argument.split(':=')[0]
    child = ChildProcess(tmp_path, 'ismc_controller.ros.controller_node',
                         '-p', argument, '-p', 'lockstep:=false')
    try:
        code = child.process.wait(timeout=PROCESS_TIMEOUT)
    finally:
        child.kill()
    stdout, stderr = child.output()
    output = stdout + stderr
    assert code != 0
    assert 'Traceback' not in output, output
    naming = [line for line in output.splitlines() if name in line]
    assert len(naming) == 1, f'expected one line naming {name}:\n{output}'


# ------------------------------------------------------------------ review findings (fixed)
def test_lockstep_refused_reference_is_answered_with_the_last_safe_command():
    """Lock-step: the step whose reference is refused still gets an answer, not a stall."""
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session, lockstep=True)
        t0 = start_tracking(session, controller, driver, warm_poses(1)[0])
        expected = ExpectedLaw()
        expected.step(t0)
        last = track(session, driver, expected, warm_poses(2, start=1))
        stamp = driver.now_ns()
        driver.publish_reference(odometry(stamp, **{**REFERENCE, 'x': math.nan}))
        driver.publish_odom(odometry(stamp, *warm_poses(1, start=3)[0]))
        assert session.spin_until(lambda: driver.commands_stamped(stamp), WAIT), \
            'the step of a refused reference was never answered'
        assert ros_harness.command_of(driver.commands_stamped(stamp)[0]) == last
        assert controller.counters['rejected_reference'] == 1
        # and tracking goes on with the law intact
        track(session, driver, expected, warm_poses(2, start=4))


def _listener(context):
    """Return a second cmd_vel subscriber (an observer joining late), nothing else."""
    from geometry_msgs.msg import TwistStamped
    from ismc_controller.ros.qos import topic_qos
    from ismc_controller.system import contract
    node = Node('late_cmd_listener', context=context)
    node.create_subscription(TwistStamped, contract.CMD_VEL, lambda msg: None,
                             topic_qos(contract.CMD_VEL))
    return node


def test_lockstep_first_command_waits_for_its_subscribers_then_goes_out_unchanged():
    """
    Lock-step: the first command is held until ``min_cmd_subscribers`` readers are matched.

    Matching is per side: a plant can see the controller's writer and start while that writer
    has not matched the plant's reader; the first command sent then never arrives.  The
    step's internals are held with it (a recorder or monitor matched on cmd_vel has had its
    readers of them matched first; sent before, they would be lost to it).
    """
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session, lockstep=True, min_cmd_subscribers=2,
                                              first_command_timeout=60.0)
        stamp = driver.now_ns()
        first = odometry(stamp, *warm_poses(1)[0])
        driver.publish_reference(odometry(stamp, **REFERENCE))
        driver.publish_odom(first)
        assert session.spin_until(lambda: controller.counters['steps'] == 1, WAIT)
        session.spin_until(lambda: bool(driver.commands_stamped(stamp)), 0.3)
        assert driver.commands_stamped(stamp) == [], 'sent before its 2 readers matched'
        assert driver.surfaces_stamped(stamp) == [], \
            'the internals went out before the command they belong to'
        session.add(_listener)
        assert session.spin_until(lambda: driver.commands_stamped(stamp), WAIT), \
            'the held command never went out'
        assert session.spin_until(lambda: driver.surfaces_stamped(stamp), WAIT), \
            'the held internals never went out'
        out = ExpectedLaw().step(first)
        assert command_of(driver.commands_stamped(stamp)[0]) == (out.v, out.w)
        assert len(driver.commands_stamped(stamp)) == 1
        assert len(driver.surfaces_stamped(stamp)) == 1
        assert controller.counters['first_command_hold_ms'] > 0


def test_lockstep_first_command_goes_out_after_its_timeout_without_its_subscribers():
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session, lockstep=True, min_cmd_subscribers=5,
                                              first_command_timeout=0.2)
        t0 = start_tracking(session, controller, driver, warm_poses(1)[0])
        assert controller.counters['first_command_hold_ms'] >= 200
        expected = ExpectedLaw()
        expected.step(t0)
        track(session, driver, expected, warm_poses(2, start=1))  # then nothing is held


def test_real_time_commands_are_never_held():
    # Real time queues no command for later: until min_cmd_subscribers readers are matched
    # (test_any_controller.py) each odometry is answered at once with zero and no step; the
    # first step then answers the odometry it came with.
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session, min_cmd_subscribers=5,
                                              first_command_timeout=0.2)
        t0 = start_tracking(session, controller, driver, warm_poses(1)[0])
        assert controller.counters['first_command_hold_ms'] >= 200
        expected = ExpectedLaw()
        expected.step(t0)
        track(session, driver, expected, warm_poses(2, start=1))


def test_stale_reference_in_real_time_resets_the_law():
    with ros_harness.ros_session() as session:
        controller, driver = exact_controller(session, reference_timeout=0.2)
        start_tracking(session, controller, driver, warm_poses(1)[0])
        assert controller.law.started
        session.spin_for(0.4)  # the reference goes stale (odometry keeps coming below)
        stamp = driver.now_ns()
        driver.publish_odom(odometry(stamp, *warm_poses(1, start=1)[0]))
        assert session.spin_until(lambda: driver.commands_stamped(stamp), WAIT)
        assert ros_harness.is_zero_command(driver.commands_stamped(stamp)[0])
        assert not controller.law.started, 'the integral would cover the gap'
        assert controller.counters['tracking_stops'] == 1
        assert controller.counters['reference_stale_events'] == 1  # once per outage
        # tracking restarts at a new t0 when the reference returns
        steps = controller.counters['steps']
        deadline = time.monotonic() + WAIT
        while controller.counters['steps'] == steps and time.monotonic() < deadline:
            msg = odometry(driver.now_ns(), *warm_poses(1, start=2)[0])
            exchange(session, driver, msg, expect_surface=False)
        stamp = stamp_to_ns(msg.header.stamp)
        assert session.spin_until(lambda: driver.surfaces_stamped(stamp), WAIT)
        surface = driver.surfaces_stamped(stamp)[0].vector
        assert (surface.x, surface.y) == (0.0, 0.0)
        assert controller.counters['reference_stale_events'] == 1


def test_plant_refuses_a_command_that_would_overflow_the_state():
    with ros_harness.ros_session() as session:
        plant = session.add(SimPlantNode, parameter_overrides=[
            Parameter('lockstep', value=False), Parameter('use_sim_time', value=False),
            Parameter('odom_rate', value=50.0), Parameter('duration', value=0.0),
            Parameter('start_timeout', value=0.0)])
        driver = session.add(PlantDriver)
        assert session.spin_until(driver.matched, MATCH_TIMEOUT)
        assert session.spin_until(lambda: len(driver.odometry) >= 2, WAIT)
        driver.send(1e308, 0.0)
        assert session.spin_until(lambda: plant.counters['rejected_commands'] >= 1, WAIT)
        count = len(driver.odometry)
        assert session.spin_until(lambda: len(driver.odometry) >= count + 3, WAIT)
        assert all(math.isfinite(v) for v in plant.state)
        assert all(math.isfinite(v) for v in ros_harness.pose_of(driver.odometry[-1]))


def test_lockstep_plant_without_its_peers_refuses_to_start():
    # Nothing publishes cmd_vel or subscribes /clock: a lock-step run would only count
    # missed steps, so it must fail clearly after start_timeout instead of "starting anyway".
    with ros_harness.ros_session() as session:
        plant = session.add(SimPlantNode, parameter_overrides=plant_overrides(
            use_sim_time=True, lockstep=True, duration=0.05, odom_rate=100.0,
            start_timeout=0.5, min_odom_subscribers=1))
        start = time.monotonic()
        assert session.spin_until(lambda: plant.finished, 10.0), 'the plant kept waiting'
        assert time.monotonic() - start < 5.0
        assert plant.exit_code == 1
        assert not plant.started and plant.counters['steps'] == 0


def test_lockstep_plant_does_not_count_its_own_clock_reader_as_a_peer():
    # A plant on sim time reads its own /clock (rclpy's time source): that reader matched at
    # once and stood in for a peer's, so a driver with no /clock reader at all let a run
    # start that waits for one. The driver below answers every step but reads no /clock.
    def answer(msg):
        stamp = stamp_to_ns(msg.header.stamp)
        return [(*lockstep_command(stamp // PERIOD_NS), stamp)]

    with ros_harness.ros_session() as session:
        driver = session.add(PlantDriver, answer=answer)
        plant = session.add(SimPlantNode, parameter_overrides=plant_overrides(
            use_sim_time=True, lockstep=True, duration=0.05, odom_rate=100.0,
            min_odom_subscribers=1, min_clock_subscribers=1, start_timeout=2.0))
        assert session.spin_until(driver.matched, MATCH_TIMEOUT)
        own = [info for info in plant.get_subscriptions_info_by_topic('/clock')
               if info.node_name == plant.get_name()]
        assert len(own) == 1, 'the plant on sim time should read its own /clock'
        assert session.spin_until(lambda: plant.finished, 10.0), 'the plant kept waiting'
        assert not plant.started and plant.exit_code == 1 and driver.odometry == []
        # A node on sim time beside it is the reader it waits for.
        reader = session.add(lambda **kwargs: Node('clock_reader', **kwargs),
                             parameter_overrides=ON_SIM_TIME)
        assert session.spin_until(
            lambda: plant.peer_clock_readers() == 1, MATCH_TIMEOUT), 'the reader never counted'
        assert reader.get_clock().ros_time_is_active


# ------------------------------------------------------------ the loop's reader QoS
@pytest.mark.parametrize('lockstep', [False, True], ids=['real_time', 'lockstep'])
def test_in_real_time_the_loop_reads_odometry_and_commands_best_effort(lockstep):
    # Real time: one lost sample must not hold back the later ones (a reliable reader waits
    # for the repair: odometry arrived 275-336 ms old; contract.REAL_TIME_BEST_EFFORT).
    # Lock-step: nothing may be lost, so reliable.
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    with ros_harness.ros_session() as session:
        controller = session.add(IsmcControllerNode, parameter_overrides=[
            *controller_overrides(), Parameter('lockstep', value=lockstep),
            Parameter('use_sim_time', value=lockstep)])
        plant = session.add(SimPlantNode, parameter_overrides=plant_overrides(
            lockstep=lockstep, use_sim_time=False))

        def reader(node, topic):
            infos = [info for info in node.get_subscriptions_info_by_topic(topic)
                     if info.node_name == node.get_name()]
            assert len(infos) == 1, infos
            return infos[0].qos_profile

        assert session.spin_until(lambda: controller.get_subscriptions_info_by_topic('/odom')
                                  and plant.get_subscriptions_info_by_topic('/cmd_vel'), WAIT)
        expected = ReliabilityPolicy.RELIABLE if lockstep else ReliabilityPolicy.BEST_EFFORT
        for node, topic in ((controller, '/odom'), (plant, '/cmd_vel')):
            profile = reader(node, topic)
            assert profile.reliability == expected, (topic, profile)
        # The reference keeps reliable and transient-local: a late controller still gets it.
        reference = reader(controller, '/reference')
        assert reference.reliability == ReliabilityPolicy.RELIABLE
        assert reference.durability == DurabilityPolicy.TRANSIENT_LOCAL
    # The depth is not in the graph's information: the contract's, which the nodes use.
    from ismc_controller.system import contract
    for topic in (contract.ODOM, contract.CMD_VEL):
        assert contract.reader_qos(topic, lockstep).depth == \
            (contract.HISTORY_DEPTH if lockstep else 1)


# ------------------------------------------- real time: the start of the reference's clock
def test_in_real_time_the_reference_waits_for_its_odometry_path_then_starts_at_the_first_stamp():
    """qr(0) at rest, stamped 0, once its odom reader is matched; then t = 0 at the first stamp."""
    from ismc_controller.ros.reference_node import ReferencePublisher
    from rclpy.qos import QoSProfile
    from rclpy.qos import ReliabilityPolicy
    with ros_harness.ros_session() as session:
        received = []
        listener = session.add(lambda **kw: Node('reference_listener', **kw))
        listener.create_subscription(Odometry, 'reference', received.append,
                                     QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        session.add(ReferencePublisher, parameter_overrides=[
            Parameter('lockstep', value=False), Parameter('use_sim_time', value=False),
            Parameter('publish_rate', value=50.0)])
        assert session.spin_until(lambda: listener.count_publishers('reference') >= 1,
                                  MATCH_TIMEOUT)
        session.spin_for(0.5)
        assert received == [], 'a reference before any odometry writer was matched'
        odom_pub = listener.create_publisher(Odometry, 'odom', STATE_QOS)
        # At rest, at qr(0), stamped 0 ("ready, not started"), while no odometry has come.
        assert session.spin_until(lambda: len(received) >= 3, WAIT)
        assert session.spin_until(lambda: odom_pub.get_subscription_count() >= 1, WAIT)
        assert all(m.twist.twist.linear.x == 0.0 and m.twist.twist.angular.z == 0.0
                   for m in received)
        start = received[0].pose.pose.position
        assert all(m.pose.pose.position == start for m in received)
        assert all(m.header.stamp.sec == 0 and m.header.stamp.nanosec == 0 for m in received)
        # The first odometry: t = 0 at its stamp, the trajectory's own twist from then on.
        first_stamp = listener.get_clock().now().nanoseconds - 10 ** 9   # an old stamp: still
        received.clear()                                                # the origin
        odom_pub.publish(odometry(first_stamp, 0.0, 0.0, 0.0))
        assert session.spin_until(lambda: any(m.twist.twist.linear.x != 0.0 for m in received),
                                  WAIT)
        moving = [m for m in received if m.twist.twist.linear.x != 0.0]
        assert moving[0].header.stamp.sec * 10 ** 9 + moving[0].header.stamp.nanosec == \
            first_stamp
        assert moving[0].pose.pose.position == start   # qr(0)


def test_a_reference_stamped_0_lets_the_first_command_go_but_is_not_tracked():
    # The reference publisher's "ready, not started" (real time): the controller may hold the
    # robot with zeros (a simulated plant starts on them), and odometry meanwhile is answered
    # with zeros and no tracking, until a reference with a real stamp comes.
    with ros_harness.ros_session() as session:
        controller = session.add(IsmcControllerNode, parameter_overrides=controller_overrides())
        driver = session.add(ControllerDriver)
        assert session.spin_until(lambda: driver.matched(with_outputs=True), MATCH_TIMEOUT)
        driver.publish_reference(odometry(0, 0.0, 0.0, 0.0))
        assert session.spin_until(lambda: len(driver.commands) >= 3, WAIT), 'no hold command'
        pose = (0.3, -0.2, 0.2)
        for _ in range(10):
            driver.publish_odom(odometry(driver.now_ns(), *pose))
            session.spin_for(0.02)
        assert all(is_zero_command(m) for m in driver.commands)
        assert not controller.law.started
        feed_at_50_hz(session, driver, pose, 0.5)   # references with real stamps: tracking
        assert controller.law.started
        assert not is_zero_command(driver.commands[-1])


def test_spin_for_returns_on_time_while_callbacks_never_pause():
    # The EventsExecutor checks spin_until_future_complete's timeout only when its queue runs
    # empty: under a ping-pong that never pauses (16 lock-step robots in one executor) a
    # 20-ms spin_for did not return until the traffic stopped.  Here the traffic stops by
    # itself after STOP seconds, so an overdue return shows as a duration, not a hang.
    import rclpy
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Int64

    from ismc_controller.ros.node_main import SpinBound, spin_for
    stop_after = 3.0
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        ping = rclpy.create_node('ping', context=context)
        pong = rclpy.create_node('pong', context=context)
        deadline = time.monotonic() + stop_after
        to_pong = ping.create_publisher(Int64, 'spin_ping', 10)
        to_ping = pong.create_publisher(Int64, 'spin_pong', 10)
        counts = []

        def forward(publisher):
            def callback(msg):
                counts.append(msg.data)
                if time.monotonic() < deadline:
                    publisher.publish(Int64(data=msg.data + 1))
            return callback
        pong.create_subscription(Int64, 'spin_ping', forward(to_ping), 10)
        ping.create_subscription(Int64, 'spin_pong', forward(to_pong), 10)
        executor = EventsExecutor(context=context)
        executor.add_node(ping)
        executor.add_node(pong)
        while not (to_pong.get_subscription_count() and to_ping.get_subscription_count()):
            assert time.monotonic() < deadline, 'ping and pong never matched'
            spin_for(executor, 0.01)
        bound = SpinBound(ping, 0.02)
        to_pong.publish(Int64(data=0))
        spin_for(executor, 0.05, bound=bound)
        assert counts, 'the ping-pong did not start'
        start = time.monotonic()
        spin_for(executor, 0.02, bound=bound)
        took = time.monotonic() - start
        flowing = time.monotonic() < deadline
        assert flowing and took < 1.0, (
            f'spin_for(0.02, bound=SpinBound(0.02)) returned after {took:.2f} s, '
            + ('with the traffic still flowing' if flowing else 'once the traffic stopped'))
        executor.shutdown()
    finally:
        context.try_shutdown()


def test_collect_due_runs_the_pass_the_interpreter_would_have_run():
    # With the collector off (a node process between its safe points), garbage cycles stay
    # until collect_due finds a pass due: none below the generation-0 threshold, one above.
    import gc
    import weakref

    from ismc_controller.ros import node_main

    class Cycle:
        pass
    enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        freed = []
        cycle = Cycle()
        cycle.me = cycle
        weakref.finalize(cycle, freed.append, 1)
        del cycle
        node_main.collect_due()
        assert not freed and gc.get_count()[0] < node_main.GC_THRESHOLDS[0]
        keep = [[] for _ in range(node_main.GC_THRESHOLDS[0] + 10)]  # allocations: a pass due
        node_main.collect_due()
        assert freed == [1], 'the due generation-0 pass did not run'
        assert gc.get_count()[0] < 10
        del keep
    finally:
        if enabled:
            gc.enable()


@pytest.mark.parametrize('lockstep', [False, True], ids=['real_time', 'lockstep'])
def test_a_step_publishes_its_command_first_in_real_time_and_last_in_lockstep(lockstep):
    # Real time: the robot waits for the command and nothing waits for the internals, so the
    # command goes out first.  Lock-step: the internals first (once cmd_vel is out the plant
    # moves on, and a recorder should already have the step's internals).
    from ismc_controller.ros import wire
    with ros_harness.ros_session() as session:
        options = {'lockstep': True, 'use_sim_time': False} if lockstep else {}
        controller, driver = exact_controller(session, **options)
        order = []   # (topic, stamp) in publishing order

        def logged(name, publish, read):
            def publish_and_log(data):
                order.append((name, read(data).stamp))
                publish(data)
            return publish_and_log
        controller._cmd_pub.publish = logged('cmd_vel', controller._cmd_pub.publish,
                                             wire.read_twist_stamped)
        controller._surface_pub.publish = logged('sliding_surface',
                                                 controller._surface_pub.publish,
                                                 wire.read_vector3_stamped)
        start_tracking(session, controller, driver, warm_poses(1)[0])
        surfaces = [stamp for name, stamp in order if name == 'sliding_surface']
        assert surfaces, 'no step published its internals'
        step = [name for name, stamp in order if stamp == surfaces[0]]
        wanted = ['sliding_surface', 'cmd_vel'] if lockstep \
            else ['cmd_vel', 'sliding_surface']
        assert step == wanted, order
