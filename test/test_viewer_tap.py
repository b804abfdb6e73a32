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
Viewer taps (ismc_controller.ros.viewer_tap): decimated before the transport, silent unread.

A tap publishes nothing while nobody subscribes it (and does not even build the message), at
most ``rate`` messages per second of its clock when someone does, and the loop's nodes have
one beside each loop topic; the Foxglove bridge reads the tap, or the topic where no node
publishes a tap.
"""

from geometry_msgs.msg import Vector3Stamped
from ismc_controller.ros import wire
from ismc_controller.ros.viewer_tap import TAP_QOS, ViewerTap
from ismc_controller.system import contract
import pytest
from rclpy.node import Node
import ros_harness

pytestmark = pytest.mark.ros


class FakeClock:
    """A wall clock the test advances."""

    def __init__(self) -> None:
        """Start at 100 s."""
        self.now = 100.0

    def __call__(self) -> float:
        """:return: the time [s]."""
        return self.now


def test_a_tap_is_silent_without_a_subscriber_and_decimates_with_one():
    data = wire.Vector3StampedWriter('base_link').pack(1, 1.0, 2.0, 3.0)
    with ros_harness.ros_session() as session:
        clock = FakeClock()
        node = session.add(Node, node_name='tap_owner')
        tap = ViewerTap(node, Vector3Stamped, contract.SLIDING_SURFACE, rate=50.0, clock=clock)
        built = []

        def make():
            built.append(1)
            return data
        for _ in range(100):  # 0.1 s at 1 kHz, nobody listening
            tap.offer(make)
            clock.now += 0.001
        assert tap.published == 0 and not built, 'a tap with no subscriber published'

        received = []
        listener = session.add(Node, node_name='tap_listener')
        listener.create_subscription(Vector3Stamped, contract.viewer_topic(
            contract.SLIDING_SURFACE), received.append, TAP_QOS, raw=True)
        assert session.spin_until(lambda: node.count_subscribers(
            contract.viewer_topic(contract.SLIDING_SURFACE)) >= 1, ros_harness.MATCH_TIMEOUT)
        for _ in range(1000):  # 1 s at 1 kHz
            tap.offer(make)
            clock.now += 0.001
        # 50 per second of the tap's clock (the first look may fall on either side of a tick).
        assert 49 <= tap.published <= 51, tap.published
        assert len(built) == tap.published, 'the message was built when no copy was due'
        assert session.spin_until(lambda: len(received) >= 1, 5.0)
        assert received[0] == data


def test_the_loop_nodes_publish_a_tap_beside_each_loop_topic():
    from ismc_controller.ros.controller_node import IsmcControllerNode
    from ismc_controller.ros.reference_node import ReferencePublisher
    from sim_plant.ros.plant_node import SimPlantNode
    with ros_harness.ros_session() as session:
        nodes = [session.add(IsmcControllerNode), session.add(ReferencePublisher),
                 session.add(SimPlantNode)]

        def published():
            return {name for node in nodes
                    for name, _ in node.get_publisher_names_and_types_by_node(
                        node.get_name(), node.get_namespace())}
        # Lock-step, no wheels: every tap but ground_truth's and applied_cmd's.
        taps = {'/' + contract.viewer_topic(t) for t in contract.VIEWER_TOPICS
                if t not in (contract.GROUND_TRUTH, contract.APPLIED_CMD)}
        assert len(taps) == 8
        assert session.spin_until(lambda: taps <= published(), ros_harness.MATCH_TIMEOUT), \
            taps - published()
        # Each beside the topic it copies, of the same type.
        types = {name: kinds for node in nodes
                 for name, kinds in node.get_publisher_names_and_types_by_node(
                     node.get_name(), node.get_namespace())}
        for tap in taps:
            assert types[tap] == types[tap.replace('/' + contract.VIEWER_PREFIX, '/', 1)]


def test_the_bridge_reads_the_tap_where_there_is_one_and_the_topic_where_not():
    pytest.importorskip('foxglove')
    from ismc_controller.ros.foxglove_bridge import FoxgloveBridge
    from nav_msgs.msg import Odometry
    from rclpy.parameter import Parameter
    with ros_harness.ros_session() as session:
        bridge = session.add(FoxgloveBridge, parameter_overrides=[Parameter('port', value=0)])
        try:
            assert bridge.source('/odom') == '/viewer/odom'   # nothing up yet: the tap
            foreign = session.add(Node, node_name='foreign_plant')  # a plant without taps
            foreign.create_publisher(Odometry, 'odom', 10)
            assert session.spin_until(lambda: bridge.count_publishers('/odom') >= 1,
                                      ros_harness.MATCH_TIMEOUT)
            assert bridge.source('/odom') == '/odom'
            ViewerTap(foreign, Odometry, contract.ODOM)
            assert session.spin_until(lambda: bridge.source('/odom') == '/viewer/odom',
                                      ros_harness.MATCH_TIMEOUT)
            assert bridge.source('/reference_path') == '/reference_path'  # latched: no tap
        finally:
            bridge.on_shutdown()
