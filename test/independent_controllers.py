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
Trajectory-tracking controllers written from the public interface only: topics and types.

They import nothing of this package: they are what a user's controller looks like to the
plant (``sim_plant``).  Each subscribes ``odom`` and ``reference`` (nav_msgs/Odometry: pose
qr, twist (vr, wr); a reference stamped 0 means "ready, not started" and is not tracked),
moves the newest reference to the odometry stamp along the exact arc of (vr, wr), runs the
sampled ISMC law of the paper (:class:`IsmcLaw`, the ``ReferenceLaw`` of
test/test_control_law.py with velocity limits) and publishes ``cmd_vel``.  None of them sends
anything before its first odometry, and none waits for its writer to match.

* ``answer``: one ``geometry_msgs/Twist`` per odometry message (most controllers);
* ``timer``: a Twist on its own timer from the newest odometry (Nav2's controller server);
* ``stamped``: one ``geometry_msgs/TwistStamped`` per odometry message, stamped with it.

Each keeps the tracking error (xe, ye, θe) at every odometry stamp it used, with the command
it sent, for the metrics; and when its first odometry arrived, with its pose.
"""

import math
import time

from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Readers take the newest sample; best effort matches any writer (reliable or not).
LATEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                    reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)
#: The command writer: rclpy's default (reliable, depth 10).
COMMANDS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def wrap(angle):
    """Return ``angle`` in (−π, π]."""
    return float(np.angle(np.exp(1j * angle)))


def stamp_ns(header):
    """Return a header's stamp [ns]."""
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def yaw(orientation):
    """Return the yaw of a planar quaternion [rad]."""
    return 2.0 * math.atan2(orientation.z, orientation.w)


class IsmcGains:
    """The gains of paper case (c), with a robot's velocity limits (0 = none)."""

    def __init__(self, kx=10.0, ky=5.0, k_theta=10.0, m1=3.0, m2=3.0, tau=0.02, phi=0.0,
                 theta_e_tan_limit=1.4, v_max=4.0, w_max=6.0) -> None:
        """Keep the gains."""
        self.kx, self.ky, self.k_theta = kx, ky, k_theta
        self.m1, self.m2, self.tau, self.phi = m1, m2, tau, phi
        self.theta_e_tan_limit = theta_e_tan_limit
        self.v_max, self.w_max = v_max, w_max


class IsmcLaw:
    """
    The sampled ISMC law with numpy: uc of (36), s = s0 − s0(t0) − ∫H(f + g·uc), udisc.

    As test/test_control_law.py's ``ReferenceLaw``, plus the limits |v| ≤ v_max, |w| ≤ w_max;
    under a clipped command the integral is fed the nominal share of what is applied
    (u − udisc), so that s measures the disturbance and not the limiter.
    """

    def __init__(self, gains: IsmcGains) -> None:
        """Start before t0."""
        self.p = gains
        self.started = False

    def step(self, pose, reference, dt):
        """Return (v, w), the tracking error (xe, ye, θe), s for ``pose`` at ``reference``."""
        p = self.p
        xr, yr, thr, vr, wr = reference
        rotation = np.array([[math.cos(thr), -math.sin(thr)], [math.sin(thr), math.cos(thr)]])
        xe, ye = rotation.T @ (np.array(pose[:2]) - np.array([xr, yr]))
        te = wrap(pose[2] - thr)
        c, s = math.cos(te), math.sin(te)
        h = np.array([[0.0, 0.0, 1.0], [c, s, -xe * s + ye * c]])
        g = np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])
        f = np.array([ye * wr - vr, -xe * wr, -wr])
        clipped = np.clip(te, -p.theta_e_tan_limit, p.theta_e_tan_limit)
        uc = np.array([vr - p.kx * abs(vr) * xe,
                       wr - p.ky * vr * ye - p.k_theta * abs(vr) * math.tan(clipped)])
        s0 = np.array([te, xe * c + ye * s])
        if not self.started:
            self.origin, self.integral, self.filtered = s0, np.zeros(2), np.zeros(2)
            surface = np.zeros(2)
        else:
            self.integral = self.integral + self.rate * dt
            surface = s0 - self.origin - self.integral
        z = (h @ g).T @ surface
        norm = np.linalg.norm(z)
        raw = np.zeros(2) if max(norm, p.phi) == 0.0 else \
            -np.array([p.m1, p.m2]) * z / max(norm, p.phi)
        if p.tau == 0.0:
            udisc = raw
        elif not self.started:
            udisc = np.zeros(2)
        else:
            udisc = self.filtered + (1.0 - math.exp(-dt / p.tau)) * (raw - self.filtered)
        self.filtered = udisc
        u = uc + udisc
        limits = np.array([p.v_max or np.inf, p.w_max or np.inf])
        applied = np.clip(u, -limits, limits)
        nominal = applied - udisc if np.any(applied != u) else uc
        self.rate = h @ (f + g @ nominal)
        self.started = True
        return (float(applied[0]), float(applied[1])), (float(xe), float(ye), te), surface


def propagate(reference, seconds):
    """Return the reference (x, y, θ, v, w) moved ``seconds`` along the arc of its (v, w)."""
    x, y, theta, v, w = reference
    half = 0.5 * w * seconds
    chord = v * seconds * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
    return (x + chord * math.cos(theta + half), y + chord * math.sin(theta + half),
            theta + w * seconds, v, w)


class IndependentController(Node):
    """A tracking controller of one of the styles of the module docstring."""

    STYLES = ('answer', 'timer', 'stamped')

    def __init__(self, style: str, *, timer_rate: float = 20.0, gains=None, **kwargs) -> None:
        """Create the topics (and the timer, for ``timer``)."""
        super().__init__(f'independent_{style}_controller', **kwargs)
        if style not in self.STYLES:
            raise ValueError(f'style: one of {self.STYLES}, got {style!r}')
        self.style = style
        self.law = IsmcLaw(gains or IsmcGains())
        self.reference = None          # (stamp [ns], (x, y, θ, v, w))
        self.odometry = None           # (stamp [ns], (x, y, θ)) the newest
        self.last_law_stamp = None
        self.errors = []               # (stamp [ns], (xe, ye, θe)) per step
        self.surfaces = []             # (stamp [ns], (s1, s2, 0))
        self.commands = []             # (v, w) per step
        self.odometry_count = 0
        self.first_odometry = None     # (monotonic [s], stamp [ns], pose, twist (vx, vy, wz))
        self.odometry_matched_at = None  # [s] monotonic: this reader first saw a writer
        kind = TwistStamped if style == 'stamped' else Twist
        self._cmd_pub = self.create_publisher(kind, 'cmd_vel', COMMANDS)
        self._odom_sub = self.create_subscription(Odometry, 'odom', self._on_odom, LATEST)
        self.create_subscription(Odometry, 'reference', self._on_reference, LATEST)
        if style == 'timer':
            self.create_timer(1.0 / timer_rate, self._on_timer)

    def watch_matching(self) -> None:
        """Note when the ``odom`` reader first has a writer (call it while spinning)."""
        if self.odometry_matched_at is None and self._odom_sub.get_publisher_count() >= 1:
            self.odometry_matched_at = time.monotonic()

    def _on_reference(self, msg: Odometry) -> None:
        stamp = stamp_ns(msg.header)
        if stamp == 0:
            return   # "ready, not started"
        pose = msg.pose.pose
        self.reference = (stamp, (pose.position.x, pose.position.y, yaw(pose.orientation),
                                  msg.twist.twist.linear.x, msg.twist.twist.angular.z))

    def _on_odom(self, msg: Odometry) -> None:
        stamp = stamp_ns(msg.header)
        pose = msg.pose.pose
        self.odometry = (stamp, (pose.position.x, pose.position.y, yaw(pose.orientation)))
        self.odometry_count += 1
        if self.first_odometry is None:
            twist = msg.twist.twist
            self.first_odometry = (time.monotonic(), stamp, self.odometry[1],
                                   (twist.linear.x, twist.linear.y, twist.angular.z))
        if self.style != 'timer':
            self._step(self.odometry)

    def _on_timer(self) -> None:
        if self.odometry is not None:
            self._step(self.odometry)

    def _step(self, odometry) -> None:
        stamp, pose = odometry
        if self.reference is None:
            self._publish((0.0, 0.0), stamp)
            return
        if self.last_law_stamp is not None and stamp <= self.last_law_stamp:
            self._publish(self.commands[-1], stamp)   # nothing new (timer style): the same
            return
        reference_stamp, reference = self.reference
        aligned = propagate(reference, (stamp - reference_stamp) * 1e-9)
        dt = 0.0 if self.last_law_stamp is None else (stamp - self.last_law_stamp) * 1e-9
        command, error, surface = self.law.step(pose, aligned, dt)
        self.last_law_stamp = stamp
        self._publish(command, stamp)
        self.errors.append((stamp, error))
        self.surfaces.append((stamp, (float(surface[0]), float(surface[1]), 0.0)))
        self.commands.append(command)

    def _publish(self, command, stamp) -> None:
        if self.style == 'stamped':
            msg = TwistStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            msg.header.frame_id = 'base_link'
            msg.twist.linear.x, msg.twist.angular.z = command
        else:
            msg = Twist()
            msg.linear.x, msg.angular.z = command
        self._cmd_pub.publish(msg)
