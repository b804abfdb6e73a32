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
Parameter abuse: random names, types and values through the parameter services, bad files.

hypothesis (derandomized: the same examples every run) draws parameter sets; each is sent to
the running controller's ``set_parameters`` service, and the answer is compared with what the
table says (:func:`expected_valid`): every invalid set is refused with a reason and leaves the
old values, every valid set is accepted and applied, and the node keeps controlling (a
lock-step step after each set gets a finite command).  Parameter files: random YAML gives a
scenario or a :class:`ParameterError` with a reason, never another exception.
"""

import dataclasses
import math

from ismc_controller.core.control_law import ControllerParams
from ismc_controller.core.parameters import ParameterError, specs, validate
from ismc_controller.system.scenarios import load_scenario
import pytest

hypothesis = pytest.importorskip('hypothesis')
rclpy = pytest.importorskip('rclpy')
from hypothesis import example, given, HealthCheck, settings, strategies  # noqa: E402,I100
from ismc_controller.ros.controller_node import IsmcControllerNode  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
import ros_harness  # noqa: E402
from ros_harness import ControllerDriver, odometry  # noqa: E402

# `law` is read-only in a dynamic table (fixed at start: core/node_law.py).
DYNAMIC = {f.ros_name: f for f in specs(ControllerParams) if f.name != 'law'}
READ_ONLY = ['odom_timeout', 'lockstep', 'surface_guard', 'use_stamped_cmd_vel', 'law']
NAMES = sorted(DYNAMIC) + READ_ONLY + ['bogus', 'kx.extra', 'disturbance.p1.bias', '']
VALUES = strategies.one_of(
    strategies.booleans(), strategies.integers(min_value=-2 ** 63, max_value=2 ** 63 - 1),
    strategies.floats(allow_nan=True, allow_infinity=True),
    strategies.floats(min_value=0.0, max_value=1500.0),
    strategies.sampled_from(['ismc', 'nominal', 'mppi', 'bogus', '']),
    strategies.lists(strategies.floats(allow_nan=False, width=32), max_size=3))
SETS = strategies.lists(strategies.tuples(strategies.sampled_from(NAMES), VALUES),
                        min_size=1, max_size=3)
ABUSE = settings(max_examples=40, derandomize=True, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.function_scoped_fixture,
                                        HealthCheck.too_slow])


def expected_valid(current: ControllerParams, name: str, value) -> bool:
    """Tell whether setting one parameter should be accepted, from the table alone."""
    field = DYNAMIC.get(name)
    if field is None:
        return False  # read-only, unknown or not this node's
    if field.value_type is float and not isinstance(value, float):
        return False  # ROS types are strict: an integer is not a double
    if field.value_type is not float and type(value) is not field.value_type:
        return False
    if field.check(value) is not None:
        return False
    return not validate(dataclasses.replace(current, **{field.name: value}))


class _Rig:
    """A lock-step controller, its driver and a client of its set_parameters service."""

    def __init__(self, session):
        self.session = session
        self.controller = session.add(IsmcControllerNode, parameter_overrides=[
            Parameter('surface_guard', value=0.0), Parameter('use_stamped_cmd_vel', value=True)])
        self.driver = session.add(ControllerDriver, stamped_cmd_vel=True)
        self.client = self.driver.create_client(SetParameters,
                                                '/ismc_controller/set_parameters')
        assert self.client.wait_for_service(timeout_sec=ros_harness.MATCH_TIMEOUT)
        assert session.spin_until(self.driver.matched, ros_harness.MATCH_TIMEOUT)
        self.step = 0

    def set_parameters(self, parameters):
        request = SetParameters.Request(parameters=[p.to_parameter_msg() for p in parameters])
        future = self.client.call_async(request)
        assert self.session.spin_until(future.done, ros_harness.MATCH_TIMEOUT)
        return future.result().results

    def control_once(self):
        """Send one lock-step step; return its command."""
        stamp = self.step * 5_000_000
        self.step += 1
        self.driver.publish_reference(odometry(stamp, 0.01 * self.step, 0.0, 0.0, v=2.0, w=0.0))
        self.driver.publish_odom(odometry(stamp, 0.01 * self.step, 0.05, 0.02))
        assert self.session.spin_until(lambda: self.driver.commands_stamped(stamp),
                                       ros_harness.MATCH_TIMEOUT)
        return ros_harness.command_of(self.driver.commands_stamped(stamp)[-1])


@pytest.fixture(scope='module')
def rig():
    with ros_harness.ros_session() as session:
        yield _Rig(session)


@ABUSE
@given(parameter_set=SETS)
@example(parameter_set=[('kx', 5.0), ('mode', 'nominal'), ('phi', 0.05)])  # valid ones
@example(parameter_set=[('mode', 'ismc'), ('kx', 10.0), ('phi', 0.0)])
@example(parameter_set=[('kx', 5), ('tau', math.nan), ('lockstep', False)])  # invalid ones
def test_every_invalid_set_is_refused_and_every_valid_one_applied(rig, parameter_set):
    parameters = [Parameter(name, value=value) if name else Parameter('x', value=value)
                  for name, value in parameter_set]
    for parameter in parameters:
        before = rig.controller.law.params
        [result] = rig.set_parameters([parameter])
        valid = expected_valid(before, parameter.name, parameter.value)
        assert result.successful == valid, (parameter.name, parameter.value, result.reason)
        if valid:
            field = DYNAMIC[parameter.name]
            assert getattr(rig.controller.law.params, field.name) == parameter.value
            assert rig.controller.get_parameter(parameter.name).value == parameter.value
        else:
            assert result.reason, 'a refusal must say why'
            assert rig.controller.law.params == before
    v, w = rig.control_once()
    assert math.isfinite(v) and math.isfinite(w)


def test_the_node_still_controls_after_the_abuse(rig):
    rig.set_parameters([Parameter('mode', value='ismc'), Parameter('kx', value=10.0)])
    v, w = rig.control_once()
    assert math.isfinite(v) and math.isfinite(w)
    assert rig.controller.counters['law_errors'] == 0


YAML_VALUES = strategies.recursive(
    strategies.one_of(strategies.none(), strategies.booleans(), strategies.integers(),
                      strategies.floats(), strategies.text(max_size=8)),
    lambda children: strategies.one_of(
        strategies.lists(children, max_size=3),
        strategies.dictionaries(strategies.sampled_from(
            ['ismc_controller', 'sim_plant', 'reference_publisher', 'ros__parameters', 'kx',
             'mode', 'disturbance', 'p1', 'bias', 'odom_rate', 'bogus']), children,
            max_size=3)), max_leaves=8)


@settings(max_examples=150, derandomize=True, deadline=None, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(content=YAML_VALUES)
def test_a_bad_parameters_file_gives_a_reason_never_another_exception(tmp_path, content):
    import yaml
    path = tmp_path / 'abuse.yaml'
    path.write_text(yaml.safe_dump(content), encoding='utf-8')
    try:
        load_scenario(str(path))
    except ParameterError as error:
        assert str(error).strip()


@pytest.mark.parametrize('text', ['- 1\n- 2\n', 'just a string\n', '{ismc_controller: 3}\n',
                                  'ismc_controller: {ros__parameters: {bogus: 1.0}}\n',
                                  ': : :\n'])
def test_named_bad_parameters_files_are_refused_with_a_reason(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(ParameterError) as caught:
        load_scenario(str(path))
    assert str(caught.value).strip()
