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
``ismc_foxglove``: serve a running loop to Foxglove over its WebSocket protocol.

Start it beside any graph of this package (``ismc_run … --foxglove`` starts it for you), then
in Foxglove: *Open connection → Foxglove WebSocket → ws://127.0.0.1:8765*, and import the
layout ``docs/foxglove_layout.json`` (the paper's Figs. 4–7 as panels).

Channels (names resolved in the node's namespace):

* every topic of the run contract (:data:`ismc_controller.system.contract.TOPICS`: ``odom``,
  ``reference``, ``reference_path``, ``cmd_vel``, ``ismc/sliding_surface``,
  ``ismc/tracking_error``, ``ismc/nominal_cmd``, ``ismc/switching_cmd``,
  ``sim_plant/disturbance``, ``/clock``, ``/diagnostics``) with its ``ros2msg`` schema (the text
  rosbag2 stores, :func:`ismc_controller.bag.schema.message_definition`) and ``cdr``
  messages: the bytes as they came over DDS, never decoded and re-encoded;
* ``ismc/scene`` (``foxglove.SceneUpdate``): the reference path, the robot's trail and its
  pose as an arrow, in the odometry frame; ``ismc/robot_frame`` (``foxglove.FrameTransform``):
  odom → base_link from the odometry.

The server is the ``foxglove-sdk`` one, bound to 127.0.0.1 on a private port, behind
:class:`~ismc_controller.viewer.subprotocol.SubprotocolFront` on the public port (both
``foxglove.sdk.v1`` and the older ``foxglove.websocket.v1`` accepted).  ``host`` 127.0.0.1
by default: only this machine can connect; pass ``--host 0.0.0.0`` to open it.

Never slowing the run: a loop topic ``T`` is read from its viewer tap ``viewer/T``
(:mod:`ismc_controller.ros.viewer_tap`: the same bytes, decimated by the publishing node to
``VIEWER_RATE`` per wall-clock second before the transport), so a viewer is no reader of the
loop's writers; in a graph whose nodes publish no tap the topic itself is read (the bridge
switches when it sees which exists).  A topic is subscribed only while a viewer is subscribed
to its channel (the scene needs ``odom`` and ``reference_path``), best effort (the latched
``reference_path`` alone is read reliably, one message), and at most ``max_rate`` messages per
wall-clock second of each topic are forwarded (:class:`~ismc_controller.viewer.live.Throttle`).
The bridge is not counted among the ``odom`` subscribers a lock-step plant waits for.  Time:
messages carry the node's clock (sim time with ``use_sim_time``), which is also sent as the
server time, so the viewer's clock follows the run.
"""

from __future__ import annotations

import argparse
import math
import sys
import threading
import time
from typing import Dict, List, Optional, Sequence, Set

from ismc_controller.bag.schema import message_definition
from ismc_controller.core.parameters import specs
from ismc_controller.ros.conversions import pose_from_odometry
from ismc_controller.ros.node_main import run_node
from ismc_controller.ros.parameters import ParameterTables
from ismc_controller.ros.recorder_node import message_class
from ismc_controller.system import contract
from ismc_controller.system.registry import TableRole
from ismc_controller.viewer.live import Throttle, Trail, ViewerParams
from ismc_controller.viewer.subprotocol import SubprotocolFront
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message

SCENE_TOPIC = 'ismc/scene'
FRAME_TOPIC = 'ismc/robot_frame'
#: What a viewer's subscription to a ROS topic uses: best effort, newest few.
VIEWER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
#: The latched path: one message, reliable and transient-local to get it at all.
PATH_VIEWER_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)


class _Listener:
    """The SDK server's callbacks (on its threads): which channels viewers want."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.subscribed: Dict[str, int] = {}
        self.clients = 0

    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.subscribed[channel.topic] = self.subscribed.get(channel.topic, 0) + 1

    def on_unsubscribe(self, client, channel) -> None:
        with self.lock:
            count = self.subscribed.get(channel.topic, 0) - 1
            if count > 0:
                self.subscribed[channel.topic] = count
            else:
                self.subscribed.pop(channel.topic, None)

    def topics(self) -> Set[str]:
        with self.lock:
            return set(self.subscribed)


class FoxgloveBridge(Node):
    """Serves the run's topics and a 3-D scene to Foxglove (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        """Declare the parameters, start the server and the front, arm the timers."""
        super().__init__('ismc_foxglove', **kwargs)
        import foxglove
        from foxglove.channels import FrameTransformChannel, SceneUpdateChannel
        from foxglove.websocket import Capability

        self._tables = ParameterTables(self, [TableRole(ViewerParams, 'viewer')])
        self.params: ViewerParams = self._tables.get(ViewerParams)
        self._fox_context = foxglove.Context()
        self._listener = _Listener()
        self._types: Dict[str, str] = {}
        self._channels: Dict[str, object] = {}
        for name, topic in contract.TOPICS.items():
            type_name = contract.cmd_vel_type(self.params.stamped_cmd_vel) \
                if name == contract.CMD_VEL else topic.message_type
            resolved = self.resolve_topic_name(name)
            self._types[resolved] = type_name
            schema = foxglove.Schema(name=type_name, encoding='ros2msg',
                                     data=message_definition(type_name).encode())
            self._channels[resolved] = foxglove.Channel(
                resolved, schema=schema, message_encoding='cdr', context=self._fox_context)
        # Channel topic → its viewer tap (the decimated copy the loop's nodes publish).
        self._taps = {self.resolve_topic_name(name):
                      self.resolve_topic_name(contract.viewer_topic(name))
                      for name in contract.VIEWER_TOPICS}
        self._odom = self.resolve_topic_name(contract.ODOM)
        self._path = self.resolve_topic_name(contract.REFERENCE_PATH)
        self._scene_topic = self.resolve_topic_name(SCENE_TOPIC)
        self._frame_topic = self.resolve_topic_name(FRAME_TOPIC)
        self._scene = SceneUpdateChannel(self._scene_topic, context=self._fox_context)
        self._frame = FrameTransformChannel(self._frame_topic, context=self._fox_context)
        self._throttle = Throttle(self.params.max_rate)
        self._trail = Trail(self.params.trail_length)
        self._path_points: List[tuple] = []
        self._frame_id = 'odom'
        self._child_frame_id = 'base_link'
        self._last_odom_ns: Optional[int] = None
        self._viewer_subscriptions: Dict[str, object] = {}
        self.forwarded = 0
        self.server = foxglove.start_server(
            name=f'ismc_controller {self.get_namespace()}', host='127.0.0.1', port=0,
            context=self._fox_context, server_listener=self._listener,
            capabilities=[Capability.Time])
        self.front = SubprotocolFront(self.params.host, self.params.port, self.server.port)
        try:
            self.port = self.front.start()
        except OSError as error:
            self.server.stop()
            raise ValueError(f'cannot listen on {self.params.host}:{self.params.port}: '
                             f'{error.strerror or error} (pick another port with --port, '
                             'or 0 for any free one)') from None
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(0.1, self._reconcile, clock=steady)
        self.create_timer(1.0 / self.params.scene_rate, self._publish_scene, clock=steady)
        self.url = f'ws://{self.params.host}:{self.port}'
        self.get_logger().info(
            f'Foxglove: serving {len(self._channels) + 2} channels on {self.url} (in Foxglove: '
            'Open connection → Foxglove WebSocket; layout docs/foxglove_layout.json)')

    # ------------------------------------------------------------------ subscriptions
    def wanted_topics(self) -> Set[str]:
        """:return: the ROS topics some viewer needs now."""
        wanted = {t for t in self._listener.topics() if t in self._types}
        if self._scene_topic in self._listener.topics():
            wanted |= {self._odom, self._path}
        if self._frame_topic in self._listener.topics():
            wanted.add(self._odom)
        return wanted

    def source(self, topic: str) -> str:
        """
        Return what a channel is read from.

        The topic's viewer tap, unless only the topic is published (a graph of other nodes);
        the tap while neither is (the nodes are not up yet).
        """
        tap = self._taps.get(topic)
        if tap is None or self.count_publishers(tap) > 0 or self.count_publishers(topic) < 1:
            return tap or topic
        return topic

    def _reconcile(self) -> None:
        wanted = self.wanted_topics()
        for topic in list(self._viewer_subscriptions):
            source = self._viewer_subscriptions[topic][0]
            if topic not in wanted or source != self.source(topic):
                self.destroy_subscription(self._viewer_subscriptions.pop(topic)[1])
        for topic in wanted - set(self._viewer_subscriptions):
            source = self.source(topic)
            self._viewer_subscriptions[topic] = (source, self._subscribe(topic, source))

    def _subscribe(self, topic: str, source: str):
        channel = self._channels[topic]
        throttle, clock = self._throttle, self.get_clock()
        listener = self._listener
        is_odom, is_path = topic == self._odom, topic == self._path

        def callback(data: bytes) -> None:
            if not throttle.admit(topic, time.monotonic()):
                return
            if is_odom:
                self._on_odom(data)
            elif is_path:
                self._on_path(data)
            if topic in listener.subscribed:
                channel.log(data, log_time=clock.now().nanoseconds)
                self.forwarded += 1

        qos = PATH_VIEWER_QOS if is_path else VIEWER_QOS
        return self.create_subscription(message_class(self._types[topic]), source, callback,
                                        qos, raw=True)

    def _on_odom(self, data: bytes) -> None:
        msg = deserialize_message(data, message_class(self._types[self._odom]))
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if self._last_odom_ns is not None and stamp < self._last_odom_ns:
            self._trail.clear()  # a new run (or a bag looping): time went back
        self._last_odom_ns = stamp
        self._frame_id = msg.header.frame_id or self._frame_id
        self._child_frame_id = msg.child_frame_id or self._child_frame_id
        self._trail.add(*pose_from_odometry(msg))

    def _on_path(self, data: bytes) -> None:
        msg = deserialize_message(data, message_class(self._types[self._path]))
        self._path_points = [(p.pose.position.x, p.pose.position.y) for p in msg.poses]

    # -------------------------------------------------------------------------- scene
    def _publish_scene(self) -> None:
        from foxglove.messages import (ArrowPrimitive, Color, FrameTransform, LinePrimitive,
                                       Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
                                       Timestamp, Vector3)
        now = self.get_clock().now().nanoseconds
        if now > 0:
            self.server.broadcast_time(now)
        topics = self._listener.topics()
        if self._trail.pose is None or not topics & {self._scene_topic, self._frame_topic}:
            return
        sec, nsec = divmod(self._last_odom_ns or 0, 1_000_000_000)
        stamp = Timestamp(sec, nsec)
        x, y, yaw = self._trail.pose
        orientation = Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2), w=math.cos(yaw / 2))
        log_time = self._last_odom_ns
        if self._frame_topic in topics:
            self._frame.log(FrameTransform(
                timestamp=stamp, parent_frame_id=self._frame_id,
                child_frame_id=self._child_frame_id, translation=Vector3(x=x, y=y, z=0.0),
                rotation=orientation), log_time=log_time)
        if self._scene_topic not in topics:
            return

        def line(entity_id, points, color):
            return SceneEntity(
                timestamp=stamp, frame_id=self._frame_id, id=entity_id,
                lines=[LinePrimitive(points=[Point3(x=px, y=py, z=0.0) for px, py in points],
                                     thickness=0.03, scale_invariant=False, color=color)])
        entities = [
            line('reference_path', self._path_points, Color(r=0.85, g=0.15, b=0.15, a=0.8)),
            line('trail', self._trail.points, Color(r=0.12, g=0.47, b=0.71, a=1.0)),
            SceneEntity(timestamp=stamp, frame_id=self._frame_id, id='robot', arrows=[
                ArrowPrimitive(pose=Pose(position=Vector3(x=x, y=y, z=0.0),
                                         orientation=orientation),
                               shaft_length=0.25, shaft_diameter=0.06, head_length=0.12,
                               head_diameter=0.14, color=Color(r=0.12, g=0.47, b=0.71, a=1.0))
            ]),
        ]
        self._scene.log(SceneUpdate(entities=entities), log_time=log_time)

    # ----------------------------------------------------------------------- shutdown
    def on_shutdown(self) -> None:
        """Close the front and the server (viewers see the connection end)."""
        self.front.stop()
        self.server.stop()
        self.get_logger().info(f'Foxglove: forwarded {self.forwarded} messages')


# ---------------------------------------------------------------------------- command line
EXIT_CODES = ('exit status: 0 stopped by Ctrl-C/SIGTERM; 1 could not start (port in use, '
              'bad parameter); 2 bad command line')


def parser() -> argparse.ArgumentParser:
    """Return the command-line parser of ``ismc_foxglove`` (every option from the table)."""
    result = argparse.ArgumentParser(
        prog='ismc_foxglove',
        description='Serve the topics of a running ismc_controller graph, and a 3-D scene, to '
        'Foxglove over its WebSocket protocol (foxglove.sdk.v1 and foxglove.websocket.v1). '
        'Runs until Ctrl-C.',
        epilog=EXIT_CODES + '. ROS arguments follow --ros-args (e.g. -r __ns:=/robot1 -p '
        'use_sim_time:=true).')
    for field in specs(ViewerParams):
        flag = '--' + field.name.replace('_', '-')
        unit = f' [{field.unit}]' if field.unit else ''
        if field.value_type is bool:
            result.add_argument(flag, action='store_true', default=None,
                                help=field.description)
        else:
            result.add_argument(flag, type=field.value_type, default=None,
                                metavar=field.name.upper(),
                                help=f'{field.description}{unit} (default {field.default})')
    result.add_argument('--namespace', default='', help='namespace of the graph to serve '
                        '(default: none)')
    result.add_argument('--use-sim-time', action='store_true',
                        help='stamp with /clock (a lock-step run or a bag played with --clock)')
    return result


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of ``ismc_foxglove`` (``ros2 run ismc_controller ismc_foxglove``)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: List[str] = []
    if '--ros-args' in argv:
        index = argv.index('--ros-args')
        argv, ros_args = argv[:index], argv[index:]
    args = parser().parse_args(argv)
    from rclpy.parameter import Parameter
    overrides = [Parameter(field.name, value=getattr(args, field.name))
                 for field in specs(ViewerParams) if getattr(args, field.name) is not None]
    if args.use_sim_time:
        overrides.append(Parameter('use_sim_time', value=True))
    contract.localhost_discovery_by_default()
    namespace = args.namespace

    def factory():
        return FoxgloveBridge(namespace=namespace, parameter_overrides=overrides) \
            if namespace else FoxgloveBridge(parameter_overrides=overrides)
    return run_node(factory, ['ismc_foxglove', *ros_args])


if __name__ == '__main__':
    raise SystemExit(main())
