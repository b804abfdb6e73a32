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
A planner written from the public interface only: a ``nav_msgs/Path`` on ``path``.

It imports nothing of this package; it is what Nav2's planner server or a user's script
looks like to the reference publisher: one latched plan (reliable, transient-local, depth 1)
in the ``odom`` frame, poses stamped zero (untimed: the package times it), published once at
start; then the process stays up (a latched message lives with its writer) until SIGINT or
SIGTERM.  It prints ``planner ready`` once the message is out.

    python independent_planner.py X0,Y0 X1,Y1 ... [--frame odom] [--topic path]
"""

import argparse
import math
import signal
import sys

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


def plan(points, frame):
    """Return the Path through the points, each pose heading to the next."""
    message = Path()
    message.header.frame_id = frame
    for k, (x, y) in enumerate(points):
        nx, ny = points[min(k + 1, len(points) - 1)]
        px, py = points[max(k - 1, 0)]
        yaw = math.atan2(ny - py, nx - px)
        pose = PoseStamped()
        pose.header.frame_id = frame
        pose.pose.position.x, pose.pose.position.y = x, y
        pose.pose.orientation.z, pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        message.poses.append(pose)
    return message


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('points', nargs='+', help='x,y of each waypoint')
    parser.add_argument('--frame', default='odom')
    parser.add_argument('--topic', default='path')
    args = parser.parse_args()
    points = [tuple(float(v) for v in p.split(',')) for p in args.points]
    rclpy.init()
    node = rclpy.create_node('independent_planner')
    publisher = node.create_publisher(Path, args.topic, LATCHED)
    message = plan(points, args.frame)
    message.header.stamp = node.get_clock().now().to_msg()
    publisher.publish(message)
    print('planner ready', flush=True)
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    try:
        while not stop:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
