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
Reference trajectories qr(t) = (xr, yr, θr) with their exact feed-forward ur(t) = (vr, wr).

Each trajectory is a pure function of time.  The feed-forward comes from analytic
derivatives, so that a unicycle driven open-loop by ur(t) from qr(0) follows qr(t):

    vr = ẋr cos θr + ẏr sin θr   [m/s]     (signed: negative when the path is driven backwards)
    wr = θ̇r = (ẋr ÿr − ẏr ẍr) / (ẋr² + ẏr²)   [rad/s]

θr is continuous (unwrapped): it grows without bound on the circle (the paper plots θ up to
10 rad).  Wrapping happens only in the error, eq. (30).

Trajectories
------------
* ``circle`` — the paper's eq. (45): xr = R sin ωt, yr = R(1 − cos ωt), θr = ωt,
  vr = Rω, wr = ω.  R [m], ω [rad/s]; starts at the origin heading +x.
* ``figure_eight`` — a lemniscate of Gerono scaled by (A, A/2):
  xr = A sin ωt, yr = (A/2) sin 2ωt.  Its speed never vanishes, so θr is defined everywhere.
* ``line`` — a straight line through the origin at heading ψ, driven at speed V:
  xr = V t cos ψ, yr = V t sin ψ, θr = ψ, vr = V, wr = 0.
* ``path`` — a user's path from ``path_file`` (CSV ``t,x,y[,theta]`` or ``x,y[,theta]``, or
  YAML waypoints; :mod:`ismc_controller.core.path_input`): a timed file is followed at its
  stamps, an untimed one is timed under the base's limits ``path.*`` — by default
  v_max = 0.5 m/s, a_max = 0.5 m/s², lateral acceleration 0.5 m/s², w_max = 1 rad/s, wheels
  r = 0.1 m, b = 0.5 m, ≤ 6 rad/s; corners rounded to 0.5 m, knots every 0.05 m (the table of
  :class:`~ismc_controller.core.path_profile.PathTimingParams`, whose specs these fields
  copy: one place) — as a C² curve with its exact feed-forward
  (:mod:`ismc_controller.core.path_timing`).  t = 0 is the path's start (a timed path's first
  stamp); before it and after its end the reference holds the first or last pose at rest.
  The file is read and timed outside the core (it needs PyYAML and the package's config
  directories): :func:`ismc_controller.system.references.build_trajectory` builds the
  :class:`~ismc_controller.core.path_timing.PathTrajectory` and hands it to
  :class:`Trajectory`.

Symbols: R ↔ ``radius`` [m], ω ↔ ``angular_frequency`` [rad/s], A ↔ ``amplitude`` [m],
V ↔ ``speed`` [m/s], ψ ↔ ``heading`` [rad].

ROS-free core: standard library only (a path arrives built).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, NamedTuple, Optional

from ismc_controller.core.parameters import from_mapping, spec, specs, validate
from ismc_controller.core.path_profile import PathTimingParams


class ReferenceSample(NamedTuple):
    """The reference at one instant: pose qr and feed-forward ur."""

    x: float        # [m]
    y: float        # [m]
    theta: float    # [rad], continuous
    v: float        # [m/s]
    w: float        # [rad/s]


#: The kinds of :class:`TrajectoryParams`; ``path`` is a file (module docstring).
KINDS = ('circle', 'figure_eight', 'line', 'path')
#: The ROS prefix of the path timing limits (``path.v_max`` …).
PATH_LIMITS_PREFIX = 'path.'


def path_limit_field(name: str) -> Any:
    """
    Declare a ``path_<name>`` field with the spec of ``PathTimingParams.<name>``.

    :param name: a field of :class:`~ismc_controller.core.path_profile.PathTimingParams`.
    :return: the field: same default, description, unit and bounds; ROS name ``path.<name>``.
    """
    source = next(field_spec for field_spec in specs(PathTimingParams)
                  if field_spec.name == name)
    return spec(source.default, source.description, source.unit, minimum=source.minimum,
                maximum=source.maximum, ros_name=PATH_LIMITS_PREFIX + source.ros_name)


@dataclasses.dataclass(frozen=True)
class TrajectoryParams:
    """
    Parameter table of the reference trajectory (the reference publisher's parameters).

    The ``path_*`` fields but ``path_file`` are the base's limits and the smoothing of a
    ``path`` (ROS names ``path.v_max`` …), as :class:`~ismc_controller.core.path_profile.
    PathTimingParams` defines them; :meth:`path_timing` returns that table.
    """

    kind: str = spec('circle', 'Trajectory shape: circle (45), figure_eight, line, or path '
                     '(the file path_file).', choices=KINDS)
    radius: float = spec(2.0, 'Circle radius R, eq. (45).', 'm', minimum=1e-3, maximum=1e3)
    angular_frequency: float = spec(1.0, 'Angular frequency ω of circle and figure-eight, '
                                    'eq. (45); negative turns clockwise.', 'rad/s',
                                    minimum=-10.0, maximum=10.0)
    amplitude: float = spec(2.0, 'Figure-eight half-width A (height is A/2).', 'm',
                            minimum=1e-3, maximum=1e3)
    speed: float = spec(1.0, 'Line speed V (negative drives backwards; 0: at rest at the '
                        'origin, a reference that waits for a plan on `path`).', 'm/s',
                        minimum=-20.0, maximum=20.0)
    heading: float = spec(0.0, 'Line heading ψ.', 'rad', minimum=-math.pi, maximum=math.pi)
    path_file: str = spec('', 'The path of kind path: a CSV (t,x,y[,theta] or x,y[,theta]) or '
                          'YAML waypoint file; a relative name is looked up in config/ of the '
                          'source tree, then share/ismc_controller/config under '
                          'AMENT_PREFIX_PATH and sys.prefix, then the working directory.')
    path_v_max: float = path_limit_field('v_max')
    path_a_max: float = path_limit_field('a_max')
    path_lateral_acceleration_max: float = path_limit_field('lateral_acceleration_max')
    path_w_max: float = path_limit_field('w_max')
    path_wheel_radius: float = path_limit_field('wheel_radius')
    path_wheel_separation: float = path_limit_field('wheel_separation')
    path_wheel_speed_max: float = path_limit_field('wheel_speed_max')
    path_corner_radius: float = path_limit_field('corner_radius')
    path_resample_step: float = path_limit_field('resample_step')

    def extra_checks(self) -> list:
        """Cross-field checks: a circle or figure-eight must turn; a path needs its file."""
        if self.kind in ('circle', 'figure_eight') and self.angular_frequency == 0.0:
            return ['angular_frequency: must be non-zero for a circle or figure-eight']
        if self.kind != 'path':
            return []           # the path limits' cross-field check concerns a path only
        if not self.path_file.strip():
            return ['path_file: a path trajectory needs its file (CSV or YAML)']
        return [f'path.{problem}' for problem in validate(self.path_timing())]

    def path_timing(self) -> PathTimingParams:
        """Return the ``path_*`` limits as the path timing table."""
        return PathTimingParams(**{field_spec.name: getattr(self, 'path_' + field_spec.name)
                                   for field_spec in specs(PathTimingParams)})


class Trajectory:
    """
    A reference trajectory; call :meth:`sample` with a time in seconds.

    :ivar params: its table.
    :ivar path: for kind ``path``, the timed path it samples (``duration``, ``goal``,
        ``arrays``: :class:`~ismc_controller.core.path_timing.PathTrajectory`); else None.
    """

    def __init__(self, params: TrajectoryParams, path: Optional[Any] = None) -> None:
        """
        Build the trajectory.

        :param params: a validated :class:`TrajectoryParams`.
        :param path: for kind ``path``: the timed path of ``params.path_file`` (a
            :class:`~ismc_controller.core.path_timing.PathTrajectory`, built by
            :func:`ismc_controller.system.references.build_trajectory`); None otherwise.
        :raises ValueError: a path without its trajectory, or one for another kind.
        """
        self.params = params
        self.path = path
        if params.kind == 'path':
            if path is None:
                raise ValueError(f'kind path ({params.path_file!r}) needs its timed path: '
                                 'build it with ismc_controller.system.references.'
                                 'build_trajectory')
            self._path_start = float(path.start_time)     # [s] on the path's clock
            self._sample = self._path
            return
        if path is not None:
            raise ValueError(f'a path was given for kind {params.kind!r}')
        self._sample = {'circle': self._circle, 'figure_eight': self._figure_eight,
                        'line': self._line}[params.kind]

    @classmethod
    def from_mapping(cls, mapping: dict) -> 'Trajectory':
        """
        Build from a plain mapping of :class:`TrajectoryParams` fields.

        :raises ismc_controller.core.parameters.ParameterError: on a bad value.
        """
        return cls(from_mapping(TrajectoryParams, mapping, what='trajectory parameters'))

    def sample(self, t: float) -> ReferenceSample:
        """
        Return qr(t) and ur(t).

        :param t: time since the start of the trajectory [s].
        :return: the reference sample.
        :raises ValueError: if ``t`` is not finite.
        """
        if not math.isfinite(t):
            raise ValueError(f'reference time must be finite, got {t!r}')
        return self._sample(t)

    def _circle(self, t: float) -> ReferenceSample:
        radius, omega = self.params.radius, self.params.angular_frequency
        phase = omega * t
        # For ω > 0 this is eq. (45) exactly; ω < 0 mirrors it in y (clockwise, still heading +x
        # at t = 0 and driven forwards).
        return ReferenceSample(radius * math.sin(abs(omega) * t),
                               math.copysign(radius, omega) * (1.0 - math.cos(phase)),
                               phase, radius * abs(omega), omega)

    def _figure_eight(self, t: float) -> ReferenceSample:
        a, omega = self.params.amplitude, self.params.angular_frequency
        s, c = math.sin(omega * t), math.cos(omega * t)
        s2, c2 = math.sin(2.0 * omega * t), math.cos(2.0 * omega * t)
        dx, dy = a * omega * c, a * omega * c2
        ddx, ddy = -a * omega * omega * s, -2.0 * a * omega * omega * s2
        speed_sq = dx * dx + dy * dy
        theta = _continuous_heading(dx, dy, omega)
        return ReferenceSample(a * s, 0.5 * a * s2, theta,
                               math.sqrt(speed_sq),
                               (dx * ddy - dy * ddx) / speed_sq)

    def _path(self, t: float) -> ReferenceSample:
        return self.path.sample(self._path_start + t)

    def _line(self, t: float) -> ReferenceSample:
        speed, heading = self.params.speed, self.params.heading
        return ReferenceSample(speed * t * math.cos(heading), speed * t * math.sin(heading),
                               heading, speed, 0.0)


def _continuous_heading(dx: float, dy: float, omega: float) -> float:
    """
    Return the figure-eight's heading, continuous in time, from its tangent (dx, dy).

    The tangent of x = A sin φ, y = (A/2) sin 2φ is ω·A·(cos φ, cos 2φ).  Where cos φ = 0,
    cos 2φ = −1, so for ω > 0 the tangent never points along +y (and for ω < 0 never along −y).
    Placing atan2's branch cut on that direction makes the heading continuous for all t; the
    curve has no net rotation per period, so the heading stays bounded.

    :param dx: ẋr [m/s].
    :param dy: ẏr [m/s].
    :param omega: ω [rad/s], non-zero.
    :return: θr [rad], in (−3π/2, π/2) for ω > 0 and in (−π/2, 3π/2) for ω < 0.
    """
    theta = math.atan2(dy, dx)
    if omega > 0.0 and theta > 0.5 * math.pi:
        return theta - 2.0 * math.pi
    if omega < 0.0 and theta < -0.5 * math.pi:
        return theta + 2.0 * math.pi
    return theta


def propagate(sample: ReferenceSample, dt: float) -> ReferenceSample:
    """
    Move a reference sample by dt along the unicycle arc of its own feed-forward (vr, wr).

    θ(t + dt) = θ + wr·dt and (x, y) moves along the chord of that arc, of length
    vr·dt·sin(wr·dt/2)/(wr·dt/2) in the direction θ + wr·dt/2.  This is the exact solution of
    the unicycle with ur held, so it is exact for the circle (45) and the line (constant
    ur); for the figure-eight, whose ur changes, the position error is bounded by
    about ½·max‖u̇r‖·dt²·(1 + vr·dt) (at the default size and dt = 10 ms: 0.13 mm at worst,
    against 20 mm for using the sample 10 ms old as it is).  dt may be negative.

    :param sample: qr and ur at some instant t.
    :param dt: the offset [s].
    :return: the sample at t + dt, with the same feed-forward.
    """
    if dt == 0.0:
        return sample
    half = 0.5 * sample.w * dt
    factor = 1.0 - half * half / 6.0 if abs(half) < 1e-4 else math.sin(half) / half
    distance = sample.v * dt * factor
    heading = sample.theta + half
    return ReferenceSample(sample.x + distance * math.cos(heading),
                           sample.y + distance * math.sin(heading),
                           sample.theta + sample.w * dt, sample.v, sample.w)
