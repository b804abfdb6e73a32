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

r"""
Gains from a bag (``ismc_check BAG --advise``): the switching gain and filter a run needed.

From the bag's equivalent control — the recorded ``ismc/disturbance_estimate``, or for a bag
made before it existed the estimate computed offline from the recorded internals by the same
core (:class:`~ismc_controller.core.sliding_health.SlidingHealth` over
``ismc/switching_cmd``, ``ismc/sliding_surface``, ``ismc/tracking_error``) — this module
says per matched channel the smallest switching gain M and the largest filter τ that would
have kept sliding with a stated margin, and confirms both by replaying the estimated
disturbance through the batched loop (:func:`ismc_controller.system.batch.simulate_batch`).

In real time the controller corrects its integral by the command the plant applied
(``adjust_integral``), which moves s without a disturbance; its recorded estimate takes the
corrections out (``SlidingHealth.shift_surface``), the internals cannot (the corrections are
not recorded): a real-time bag's advice should come from its recorded estimate (said in a
note otherwise; on a 10-s real-time run of ``paper_b`` the internals gave M1 11.4 where
the recorded estimate gave 3.8).

The disturbance, offline and without lag
----------------------------------------
The estimate d̂ (H4) is the first-order filter, time constant τh, of the one-period samples
e_k of (H3), each the mean of p̄ = (p1, p3) over [t_{k−1}, t_k].  Offline the filter is
inverted exactly, which takes its lag (τh + dt/2, the health's stated error under a
sinusoid) out again:

    e_k = d̂_{k−1} + (d̂_k − d̂_{k−1}) / α_k,   α_k = 1 − e^{−(t_k − t_{k−1})/τh},          (V1)

placed at the middle of its period, t_k − dt_k/2.  On ``bags/paper_b.mcap`` (200 Hz) e_k is
the period mean of the true p̄ to 2.4e-3 m/s (0.12 % of A1 = 2) from t = 0.5 s on, but not
during the first steps, while the pose error is large and Hg drifts within a period (0.67
m/s in the first 0.5 s, at t ≤ 5 ms).  The maxima below are taken from
t ≥ ``settle`` = 5·τh (0.1 s: the health's settling time for a bias, e^{−5}) on.

Each e_k carries the pose noise of one period amplified by 1/dt (why the health filters with
τh at all), and in real time a late or lost command shows in it as a burst of one or two
periods.  For the maxima the e_k are averaged over τh, centred (zero phase, no lag):

    p̄_k = mean of e_j over the n samples centred on k,  n = the odd count nearest τh/dt,   (V1b)

which lowers a sinusoid's peak by 1 − sinc(ω·n·dt/2) (1.0 % for 20 rad/s at 200 Hz, n = 5:
within the margin below) and a one-period burst by n.  The replay (below) takes the e_k as
they are: they are what entered s.

What the switching term must reach (the gain)
---------------------------------------------
On the surface ṡ = Hg·(ud + p̄) = 0 (H1), so the switching term *as applied* is
ud = −p̄.  The applied ud is the relay through the law's filter τ, ud + τ·u̇d = udisc, so the
relay must give udisc = −(p̄ + τ·ṗ̄) =: −q, and its values lie on the ellipse
(u1/M1)² + (u2/M2)² = 1 (eq. (14); inside it only on average, by chattering).  Sliding
is possible while

    ρ(M) = max_t ‖(q1/M1, q3/M2)‖ < 1,    q = p̄ + τ·ṗ̄,                                 (V2)

the paper's M > ‖(p1, p3)‖ with the filter's lag (for a sinusoid |q| = A·√(1 + ω²τ²)).
q comes from e_k (V1), ṗ̄ by central differences (relative error (ω·dt)²/6: 0.2 % at
20 rad/s and 200 Hz).

**Margin** m = 1/``warn_ratio`` − 1 = 25 %: the advised gains satisfy ρ ≤ 1/(1 + m) =
``warn_ratio`` (0.8), so this run replayed would keep the controller's own health at OK —
the use of the reach where :mod:`~ismc_controller.core.sliding_health` warns.  It covers
what (V1)–(V2) leave out: the estimate's error (0.12 % here in lock-step; in real time the
pose noise of one period, which Δs/dt amplifies by 1/dt), Hg's drift within a period, and a
next run's disturbance a little above this one's.  (The ``matched_boundary`` sweep finds the
sampled law sliding down to M ≈ 0.9–1.0·A — the nominal law carries a little of p̄ — so
(V2) without the margin is already on the safe side of that edge.)

Per channel, the need alone (the other channel undisturbed) is N1 = (1 + m)·max|q1|,
N3 = (1 + m)·max|q3|.  Both at once need more where the two channels' peaks coincide; the
advised pair is the smallest pair proportional to the needs alone:

    M_i = κ·N_i,   κ = max_t ‖(q1/Q1, q3/Q3)‖ ∈ [1, √2],  Q_i = max|q_i|,                (V3)

so that ρ(M) = 1/(1 + m) exactly (κ = 1 when the peaks never coincide, √2 when they do).
A channel without disturbance (Q_i = 0) gets the adaptive gain's floor (``m1_min``,
``m2_min``: the smallest gain the package lets a law run with).  Also given: the bag's own
gains scaled by c = (1 + m)·ρ(M_bag) (the smallest multiple of them keeping the margin), and
the margin the bag had, 1/ρ(M_bag) − 1.

What limits the filter (its time constant)
------------------------------------------
τ enters (V2) only through the lag term τ·ṗ̄: the filter delays the switching term, and the
relay has to lead by τ·ṗ̄.  ρ(τ) = max_t ‖((p1 + τṗ1)/M1, (p3 + τṗ3)/M2)‖ is convex in τ
(a maximum of norms of affine functions) and grows without bound when ṗ̄ ≠ 0, so the largest τ
keeping ρ ≤ 1/(1 + m) at the bag's gains is found by bisection (and the edge, ρ ≤ 1, beside
it).  A disturbance that is constant has no such limit (ṗ̄ = 0: any τ; reported as the
search's top, 1 s, with a note); where ρ(0) is already above the limit no filter helps (None).
The ``rate_and_filter`` sweep finds the cliff at τ = 0.05–0.06 s at 200 Hz under (46) with
M = 3; (V2) puts the edge at 0.053 s on ``bags/paper_b.mcap``.

Confirmation by replay
----------------------
The estimated p̄ (e_k at the middles of their periods, linear between them:
:class:`~sim_plant.batch.SampledDisturbance`) is replayed through the batched loop on the
bag's scenario (its ``ismc_run`` record: reference, start pose, rate, law), for the bag's
gains, the advised gains, the bag's gains scaled, and the largest τ: max|s1|, max|s2| each,
against the spec's ``surface_bound``.  p2 is not observable from the switching term (H2):
it is replayed as 0 (it passes through s unchanged, (18): only the path moves).  The replay
is lock-step at the scenario's rate (a real-time bag's latencies are not replayed), its RK4
step is the control period (the series is linear between period samples: finer substeps
resolve nothing it holds, and cost the replay their number: 5 at 200 Hz), and it has no
wheel layer (a wheeled run is replayed on the unicycle; its estimate is of what the
odometry shows: encoder odometry does not see wheel slip).  When the replay with the bag's
gains slides and the run did not, the run lost sliding to its timing (latency, jitter,
missed steps), not to the reach of M: said in a note.  The replay with the bag's gains
reproduces the bag's max|s| on ``bags/paper_b.mcap`` (max|s1| 0.00662 against 0.00655,
max|s2| 0.0106 against 0.0112; ``test/test_advise.py`` allows 20 %: in sliding max|s| is
the relay's ripple), which says the replayed disturbance is the one the run saw.

ROS-free: numpy, the core and the batched loop; the bag is read through
:mod:`ismc_controller.bag.reader` and :mod:`ismc_controller.bag.columns`.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

from ismc_controller.bag.columns import read_columns
from ismc_controller.bag.reader import BagError, open_bag
from ismc_controller.core.control_law import ControllerParams, ControlOutput, TrackingError
from ismc_controller.core.parameters import specs
from ismc_controller.core.sliding_health import SlidingHealth, SlidingHealthParams
from ismc_controller.core.timing import stamp_nanoseconds
from ismc_controller.system import contract
from ismc_controller.system.batch import columns_from_scenarios, simulate_batch
from ismc_controller.system.scenarios import Scenario
from ismc_controller.system.tables import json_safe, text_table
import numpy as np

#: The internals the estimate is computed from when the bag has none recorded.
INTERNAL_TOPICS = (contract.SWITCHING_CMD, contract.SLIDING_SURFACE, contract.TRACKING_ERROR)
#: The settling time of the estimate, in units of its time constant τh (module docstring).
SETTLE_TIME_CONSTANTS = 5.0
#: The top of the search for the largest τ [s] (the law's own maximum is 10 s).
TAU_SEARCH_TOP = 1.0
#: The replay's RK4 step is the control period, at most this [s] (the plant's own bound).
REPLAY_STEP_MAX = 0.1
_CHANNELS = ('p1', 'p3')
_GAINS = ('m1', 'm2')


@dataclasses.dataclass(frozen=True)
class DisturbanceSeries:
    """
    The matched disturbance a run saw, from its bag.

    :ivar source: ``recorded`` (``ismc/disturbance_estimate``) or ``internals``.
    :ivar t: (K,) sample times from the first sample [s].
    :ivar estimate: (K, 2) d̂ = (p̂1 [m/s], p̂3 [rad/s]), eq. (H4).
    :ivar time_constant: τh of the estimate [s].
    :ivar mid_t: (K,) the times the period means belong to (t_k − dt_k/2; t_0 for k = 0).
    :ivar period_mean: (K, 2) e_k of (V1), p̄ over each period.
    """

    source: str
    t: np.ndarray
    estimate: np.ndarray
    time_constant: float
    mid_t: np.ndarray
    period_mean: np.ndarray


def period_means(t: np.ndarray, estimate: np.ndarray, time_constant: float
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """
    Eq. (V1): invert the estimate's filter, giving the one-period means of p̄.

    :param t: (K,) increasing sample times [s].
    :param estimate: (K, 2) d̂.
    :param time_constant: τh [s], > 0.
    :return: (the middles of the periods (K,), e (K, 2)).
    """
    e = np.array(estimate, dtype=float, copy=True)
    mid = np.array(t, dtype=float, copy=True)
    if t.size > 1:
        dt = np.diff(t)
        alpha = -np.expm1(-dt / time_constant)
        e[1:] = estimate[:-1] + (estimate[1:] - estimate[:-1]) / alpha[:, None]
        mid[1:] = t[1:] - 0.5 * dt
    return mid, e


def estimate_from_internals(t_ns: np.ndarray, switching: np.ndarray, surface: np.ndarray,
                            error: np.ndarray, params: SlidingHealthParams) -> np.ndarray:
    """
    Compute d̂ offline from the recorded internals, by the controller's own core.

    :param t_ns: (K,) the steps' stamps [ns], increasing.
    :param switching: (K, 2) ud as applied (``ismc/switching_cmd``: linear.x, angular.z).
    :param surface: (K, 2) s (``ismc/sliding_surface``).
    :param error: (K, 3) qe (``ismc/tracking_error``).
    :param params: the run's sliding-health table (τh).
    :return: (K, 2) d̂.
    """
    health = SlidingHealth(params)
    out = np.zeros((t_ns.size, 2))
    previous = None
    for k in range(t_ns.size):
        step = ControlOutput(0.0, 0.0, (0.0, 0.0), (float(switching[k, 0]),
                                                    float(switching[k, 1])),
                             (float(surface[k, 0]), float(surface[k, 1])),
                             TrackingError(*(float(v) for v in error[k])), False)
        dt = 0.0 if previous is None else (int(t_ns[k]) - previous) * 1e-9
        out[k] = health.step(step, (1.0, 1.0), dt).estimate   # the gain sets the ratio only
        previous = int(t_ns[k])
    return out


def _columns(bag, raw, topic: str) -> Tuple[np.ndarray, Dict[str, np.ndarray]]:
    """Return (stamps [ns], fields) of a Vector3Stamped or TwistStamped topic."""
    type_name = bag.topics()[topic].type_name
    payloads = raw[topic][0]
    columns = read_columns(type_name, payloads)
    if columns is None:   # not one fixed layout: decode message by message
        decode = bag.decoder(topic)
        messages = [decode(data) for data in payloads]
        stamps = np.array([stamp_nanoseconds(m.header.stamp) for m in messages], np.int64)
        if type_name == contract.TWIST_STAMPED:
            return stamps, {'x': np.array([m.twist.linear.x for m in messages]),
                            'z': np.array([m.twist.angular.z for m in messages])}
        return stamps, {axis: np.array([getattr(m.vector, axis) for m in messages])
                        for axis in ('x', 'y', 'z')}
    stamps = columns['header.stamp.sec'].astype(np.int64) * 10 ** 9 \
        + columns['header.stamp.nanosec'].astype(np.int64)
    if type_name == contract.TWIST_STAMPED:
        return stamps, {'x': columns['twist.linear.x'], 'z': columns['twist.angular.z']}
    return stamps, {axis: columns[f'vector.{axis}'] for axis in ('x', 'y', 'z')}


def _unique(stamps: np.ndarray, values: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Keep the first sample of each stamp, in stamp order."""
    order = np.argsort(stamps, kind='stable')
    stamps, values = stamps[order], values[order]
    keep = np.concatenate([[True], np.diff(stamps) > 0]) if stamps.size else stamps.astype(bool)
    return stamps[keep], values[keep]


def read_disturbance(path, namespace: str, health: SlidingHealthParams, *,
                     source: Optional[str] = None) -> DisturbanceSeries:
    """
    Read the run's matched-disturbance estimate from its bag (module docstring).

    :param path: the bag (already checked readable by ``check_bag``).
    :param namespace: the run's namespace (``''`` for none).
    :param health: the run's sliding-health table (τh of a computed estimate, and of (V1)).
    :param source: ``recorded`` or ``internals`` to insist on one; None: the recorded
        estimate if the bag has one, else the internals.
    :return: the series.
    :raises BagError: when the bag has neither (naming the missing topics), or too few
        samples.
    """
    def name(relative: str) -> str:
        return f'{namespace}/{relative}'

    with open_bag(path) as bag:
        raw = bag.raw_by_topic()
        estimate_topic = name(contract.DISTURBANCE_ESTIMATE)
        if source not in (None, 'recorded', 'internals'):
            raise ValueError(f'source must be recorded or internals, got {source!r}')
        if source == 'recorded' and estimate_topic not in raw:
            raise BagError(path, f'--advise: no recorded estimate {estimate_topic}')
        if estimate_topic in raw and source != 'internals':
            stamps, fields = _columns(bag, raw, estimate_topic)
            stamps, values = _unique(stamps, np.column_stack([fields['x'], fields['z']]))
            source = 'recorded'
        else:
            missing = [name(t) for t in INTERNAL_TOPICS if name(t) not in raw]
            if missing:
                raise BagError(path, f'--advise needs the disturbance estimate '
                               f'{estimate_topic} or the internals '
                               f'{", ".join(name(t) for t in INTERNAL_TOPICS)}; missing: '
                               f'{", ".join([estimate_topic] + missing)}')
            series = {}
            for relative in INTERNAL_TOPICS:
                stamps, fields = _columns(bag, raw, name(relative))
                keys = ('x', 'z') if relative == contract.SWITCHING_CMD else ('x', 'y', 'z')
                series[relative] = _unique(stamps, np.column_stack([fields[k] for k in keys]))
            common = series[INTERNAL_TOPICS[0]][0]
            for relative in INTERNAL_TOPICS[1:]:
                common = np.intersect1d(common, series[relative][0])
            picked = [series[r][1][np.searchsorted(series[r][0], common)]
                      for r in INTERNAL_TOPICS]
            stamps = common
            values = estimate_from_internals(common, picked[0], picked[1][:, :2], picked[2],
                                             health)
            source = 'internals'
    if stamps.size < 3:
        raise BagError(path, f'--advise needs at least 3 samples of the estimate, the bag has '
                       f'{stamps.size}')
    t = (stamps - stamps[0]) * 1e-9
    mid, e = period_means(t, values, health.time_constant)
    return DisturbanceSeries(source=source, t=t, estimate=values,
                             time_constant=health.time_constant, mid_t=mid, period_mean=e)


# --------------------------------------------------------------------------- the advice
def smoothed(values: np.ndarray, t: np.ndarray, window: float) -> np.ndarray:
    """
    Return a centred moving average of the samples over ``window`` (zero phase, (V1b)).

    :param values: (K, 2) samples.
    :param t: (K,) their times [s] (the median step sets the number of samples).
    :param window: the averaging width [s]; n = the odd number of samples nearest to it.
    :return: (K, 2), the ends padded with the end values.
    """
    if values.shape[0] < 3:
        return np.array(values, dtype=float, copy=True)
    step = float(np.median(np.diff(t)))
    count = max(1, int(round(window / step))) if step > 0.0 else 1
    count += 1 - count % 2                                  # odd: centred
    if count == 1:
        return np.array(values, dtype=float, copy=True)
    half = count // 2
    padded = np.concatenate([np.repeat(values[:1], half, 0), values,
                             np.repeat(values[-1:], half, 0)])
    kernel = np.full(count, 1.0 / count)
    return np.column_stack([np.convolve(padded[:, c], kernel, mode='valid')
                            for c in range(values.shape[1])])


def required_output(mid_t: np.ndarray, period_mean: np.ndarray, tau: float) -> np.ndarray:
    """
    Return q = p̄ + τ·ṗ̄ of (V2) at the middles of the periods.

    :param mid_t: (K,) increasing times [s].
    :param period_mean: (K, 2) p̄.
    :param tau: the law's filter time constant [s] (0: q = p̄).
    :return: (K, 2) q.
    """
    if tau == 0.0 or mid_t.size < 2:
        return np.array(period_mean, dtype=float, copy=True)
    return period_mean + tau * np.gradient(period_mean, mid_t, axis=0)


def reach_in_use(q: np.ndarray, gains: Sequence[float]) -> float:
    """
    Return ρ of (V2): the largest share of the relay's reach q needs, max ‖(q1/M1, q3/M2)‖.

    :param q: (K, 2).
    :param gains: (M1, M2); a zero gain with q ≠ 0 gives inf.
    :return: ρ.
    """
    with np.errstate(divide='ignore', invalid='ignore'):
        ratio = np.where(q == 0.0, 0.0, np.abs(q) / np.asarray(gains, dtype=float))
    return float(np.max(np.hypot(ratio[:, 0], ratio[:, 1]))) if q.size else 0.0


def largest_tau(p: np.ndarray, p_dot: np.ndarray, gains: Sequence[float],
                limit: float) -> Optional[float]:
    """
    Return the largest τ with max ‖((p + τṗ)/M)‖ ≤ limit (module docstring), by bisection.

    :param p: (K, 2) p̄.
    :param p_dot: (K, 2) its derivative.
    :param gains: (M1, M2).
    :param limit: the bound on ρ.
    :return: τ [s] (:data:`TAU_SEARCH_TOP` when even that keeps it), or None when τ = 0
        does not.
    """
    def rho(tau: float) -> float:
        return reach_in_use(p + tau * p_dot, gains)

    if rho(0.0) > limit:
        return None
    if rho(TAU_SEARCH_TOP) <= limit:
        return TAU_SEARCH_TOP
    low, high = 0.0, TAU_SEARCH_TOP
    while high - low > 1e-5:
        middle = 0.5 * (low + high)
        if rho(middle) <= limit:
            low = middle
        else:
            high = middle
    return low


@dataclasses.dataclass
class Advice:
    """
    What ``--advise`` says about one bag (module docstring).

    :ivar source: where the estimate came from (``recorded`` or ``internals``).
    :ivar time_constant: τh of the estimate [s].
    :ivar settle: the maxima are over t ≥ this [s].
    :ivar margin: m of the module docstring.
    :ivar max_estimate: per channel max|p̄| over t ≥ settle.
    :ivar max_required: per channel max|q| (V2).
    :ivar need_alone: per channel N_i.
    :ivar coupling: κ of (V3).
    :ivar advised: the advised (M1, M2).
    :ivar bag_gains: the bag's (M1, M2), or None when the bag has no parameters.
    :ivar bag_tau: the bag's τ [s], or None.
    :ivar bag_reach: ρ at the bag's gains, or None.
    :ivar scaled: the bag's gains scaled to the margin, or None.
    :ivar tau_largest: the largest τ keeping the margin at the bag's gains, or None.
    :ivar tau_edge: the largest τ keeping ρ ≤ 1 at the bag's gains, or None.
    :ivar replay: rows of the confirmation (``case``, ``m1``, ``m2``, ``tau``, ``max_abs_s1``,
        ``max_abs_s2``, ``sliding``), empty without a scenario.
    :ivar recorded: the bag's own max|s1|, max|s2|.
    :ivar surface_bound: the spec's bound on |s| (None when off).
    :ivar notes: remarks (no replay, wheels, adaptation, real time).
    """

    source: str
    time_constant: float
    settle: float
    margin: float
    max_estimate: Tuple[float, float]
    max_required: Tuple[float, float]
    need_alone: Tuple[float, float]
    coupling: float
    advised: Tuple[float, float]
    bag_gains: Optional[Tuple[float, float]] = None
    bag_tau: Optional[float] = None
    bag_reach: Optional[float] = None
    scaled: Optional[Tuple[float, float]] = None
    tau_largest: Optional[float] = None
    tau_edge: Optional[float] = None
    replay: List[Dict[str, Any]] = dataclasses.field(default_factory=list)
    recorded: Tuple[Optional[float], Optional[float]] = (None, None)
    surface_bound: Optional[float] = None
    notes: List[str] = dataclasses.field(default_factory=list)

    def to_json(self) -> Dict[str, Any]:
        """Return the advice as strict-JSON data (the ``advice`` key of ``--json``)."""
        data = dataclasses.asdict(self)
        data['channels'] = {channel: {'max_estimate': self.max_estimate[i],
                                      'max_required': self.max_required[i],
                                      'need_alone': self.need_alone[i],
                                      'advised_gain': self.advised[i],
                                      'bag_gain': None if self.bag_gains is None
                                      else self.bag_gains[i]}
                            for i, channel in enumerate(_CHANNELS)}
        return json_safe(data)

    def to_text(self) -> str:
        """Return the advice for a person (no trailing newline)."""
        source = {'recorded': f'the recorded {contract.DISTURBANCE_ESTIMATE}',
                  'internals': 'the internals ' + ', '.join(INTERNAL_TOPICS)}[self.source]
        lines = [f'advice (--advise): from {source}; τh {self.time_constant:g} s, maxima over '
                 f't >= {self.settle:g} s, margin {self.margin:.0%} (ρ <= '
                 f'{1.0 / (1.0 + self.margin):.2f})']
        bag = self.bag_gains or (None, None)
        rows = [(f'{channel} ({gain.upper()})', f'{self.max_estimate[i]:.4g}',
                 f'{self.max_required[i]:.4g}', f'{self.need_alone[i]:.4g}',
                 f'{self.advised[i]:.4g}', '-' if bag[i] is None else f'{bag[i]:g}')
                for i, (channel, gain) in enumerate(zip(_CHANNELS, _GAINS))]
        lines.extend('  ' + line for line in text_table(
            ('channel', 'max|p̄|', 'max|p̄ + τṗ̄|', 'M alone', 'M advised', 'M bag'),
            rows).splitlines())
        lines.append(f'  both channels at once: κ = {self.coupling:.3f} (V3)')
        if self.bag_reach is not None:
            lines.append(f"  the bag's gains: ρ = {self.bag_reach:.3f} (margin "
                         f'{1.0 / self.bag_reach - 1.0 if self.bag_reach else math.inf:.0%}); '
                         f'scaled to the margin: M1 {self.scaled[0]:.4g}, M2 '
                         f'{self.scaled[1]:.4g}')
        if self.bag_tau is not None:
            largest = 'none (the gains are too small for any filter)' \
                if self.tau_largest is None else f'{self.tau_largest:.4g} s'
            edge = 'none' if self.tau_edge is None else f'{self.tau_edge:.4g} s'
            lines.append(f"  filter τ: the bag's {self.bag_tau:g} s; largest with the margin at "
                         f"the bag's gains {largest} (edge, ρ = 1: {edge})")
        if self.replay:
            bound = 'off' if self.surface_bound is None else f'{self.surface_bound:g}'
            lines.append(f'  confirmed by replay (batched loop, the estimated p1, p3; p2 as 0; '
                         f'sliding: max|s| <= {bound}):')
            rows = [(row['case'], f'{row["m1"]:.4g}', f'{row["m2"]:.4g}', f'{row["tau"]:.4g}',
                     f'{row["max_abs_s1"]:.4g}', f'{row["max_abs_s2"]:.4g}',
                     {True: 'yes', False: 'NO', None: '-'}[row['sliding']]) for row in self.replay]
            recorded = self.recorded
            rows.append(('the bag as recorded', f'{bag[0]:.4g}' if bag[0] is not None else '-',
                         f'{bag[1]:.4g}' if bag[1] is not None else '-',
                         f'{self.bag_tau:.4g}' if self.bag_tau is not None else '-',
                         _format(recorded[0]), _format(recorded[1]), '-'))
            lines.extend('    ' + line for line in text_table(
                ('gains', 'M1', 'M2', 'τ [s]', 'max|s1|', 'max|s2|', 'sliding'),
                rows).splitlines())
        for note in self.notes:
            lines.append(f'  note: {note}')
        return '\n'.join(lines)


def _format(value: Optional[float]) -> str:
    return '-' if value is None else f'{value:.4g}'


def advise(report, *, margin: Optional[float] = None, replay: bool = True,
           source: Optional[str] = None) -> Advice:
    """
    Advise the gains of the run a check report is about.

    :param report: the :class:`~ismc_controller.bag.check.report.CheckReport` of the bag
        (its path, namespace, scenario, spec and metrics are used).
    :param margin: m (default 1/``warn_ratio`` − 1 of the run's health table).
    :param replay: confirm by the batched loop (needs the bag's parameters).
    :param source: the estimate to use (:func:`read_disturbance`; None: the recorded one if
        there is one).
    :return: the advice.
    :raises BagError: when the bag has neither the estimate nor the internals (naming what
        is missing), or too few samples.
    """
    scenario: Optional[Scenario] = report.parameters
    health = scenario.sliding_health if scenario is not None else SlidingHealthParams()
    if margin is None:
        margin = 1.0 / health.warn_ratio - 1.0
    limit = 1.0 / (1.0 + margin)
    series = read_disturbance(report.path, report.namespace, health, source=source)
    notes: List[str] = []
    if scenario is None:
        notes.append('the bag has no parameters: the filter τ is taken as 0, the gains and '
                     'filter it used are unknown, no replay')
    controller = scenario.controller if scenario is not None else ControllerParams()
    tau = controller.tau if scenario is not None else 0.0
    if series.source == 'internals' and report.run_mode == 'real_time':
        notes.append('a real-time bag without the recorded estimate: the controller corrected '
                     'its integral by the applied command, which moves s without a '
                     'disturbance; the internals then overstate p̄ (the recorded estimate '
                     'takes the corrections out)')
    span = float(report.series.t[-1]) if report.series is not None and \
        report.series.t.size else None
    if span is not None and series.source == 'recorded' and \
            span - float(series.t[-1]) > 2.0 * float(np.median(np.diff(series.t))):
        notes.append(f"the recorded estimate ends at {series.t[-1]:.3f} s of the run's "
                     f"{span:.3f} s (the controller's health stopped; its /diagnostics say "
                     'why): the advice is of that part')
    settle = SETTLE_TIME_CONSTANTS * series.time_constant
    after = series.mid_t >= settle
    if not np.any(after):
        after = np.ones_like(series.mid_t, dtype=bool)
        notes.append(f'the run is shorter than the settling time {settle:g} s: the maxima are '
                     "over the whole run (the first steps' estimate is rough)")
    mean = smoothed(series.period_mean, series.mid_t, series.time_constant)
    p_dot = np.gradient(mean, series.mid_t, axis=0)
    p = mean[after]
    p_dot = p_dot[after]
    q = p + tau * p_dot
    peak_q = np.max(np.abs(q), axis=0)
    need = (1.0 + margin) * peak_q
    floors = (controller.m1_min, controller.m2_min)
    scaled_q = np.divide(q, peak_q, out=np.zeros_like(q), where=peak_q > 0.0)
    coupling = float(np.max(np.hypot(scaled_q[:, 0], scaled_q[:, 1]))) if q.size else 1.0
    coupling = max(coupling, 1.0)
    advised = tuple(float(max(coupling * need[i], floors[i])) for i in range(2))
    advice = Advice(source=series.source, time_constant=series.time_constant, settle=settle,
                    margin=margin, max_estimate=tuple(float(v) for v in np.max(np.abs(p), 0)),
                    max_required=tuple(float(v) for v in peak_q),
                    need_alone=tuple(float(v) for v in need), coupling=coupling,
                    advised=advised, notes=notes,
                    recorded=(report.metrics.get('max_abs_s1'),
                              report.metrics.get('max_abs_s2')))
    bound = report.spec.invariants.get('surface_bound')
    advice.surface_bound = float(bound) if bound not in (None, False) else None
    if scenario is None:
        return advice
    bag_gains = (controller.m1, controller.m2)
    advice.bag_gains = bag_gains
    advice.bag_tau = tau
    advice.bag_reach = reach_in_use(q, bag_gains)
    factor = (1.0 + margin) * advice.bag_reach
    advice.scaled = (factor * bag_gains[0], factor * bag_gains[1])
    advice.tau_largest = largest_tau(p, p_dot, bag_gains, limit)
    advice.tau_edge = largest_tau(p, p_dot, bag_gains, 1.0)
    if advice.tau_largest == TAU_SEARCH_TOP:
        notes.append(f'the disturbance hardly changes: any τ up to {TAU_SEARCH_TOP:g} s keeps '
                     "the margin (the loop's own time scale limits it then, not sliding)")
    if controller.mode != 'ismc':
        notes.append(f'the bag ran the {controller.mode} law: the gains are what ISMC would '
                     'have needed against its disturbance')
    if controller.gain_adaptation:
        notes.append('the bag adapted its gain: its row is replayed with the fixed m1, m2 (the '
                     'batched law has no adaptation)')
    if replay:
        advice.replay = confirm(scenario, series, advice)
        left = _time_off_surface(report, advice.surface_bound)
        if left is not None and advice.replay[0]['sliding']:
            if left > float(series.t[-1]):
                notes.append(f'the run left the surface at t = {left:.3f} s, after its '
                             'estimate ends: that part is not replayed, the advice cannot say '
                             'why')
            else:
                notes.append(f'the run left the surface at t = {left:.3f} s (|s| > '
                             f'{advice.surface_bound:g}) but the replay of its disturbance '
                             'with its own gains did not: the run lost sliding to its timing '
                             '(latency, jitter, missed steps), not to the reach of M')
        if report.run_mode == 'real_time':
            notes.append("a real-time bag: the replay is lock-step at the scenario's rate; "
                         "the run's latencies and jitter are not replayed")
        if scenario.wheels.enabled:
            notes.append('the run had the wheel layer: the replay is of the unicycle (the '
                         'batched loop has no wheels), and the estimate is of what the '
                         'odometry shows (encoder odometry does not see wheel slip)')
    return advice


def _time_off_surface(report, bound: Optional[float]) -> Optional[float]:
    """Return when the recorded max(|s1|, |s2|) first exceeds the bound [s], or None."""
    series = getattr(report, 'series', None)
    if bound is None or series is None or not series.s.size:
        return None
    off = np.nonzero(np.max(np.abs(series.s), axis=1) > bound)[0]
    return float(series.t[off[0]]) if off.size else None


def confirm(scenario: Scenario, series: DisturbanceSeries, advice: Advice
            ) -> List[Dict[str, Any]]:
    """
    Replay the estimated disturbance through the batched loop under each gain set.

    :param scenario: the bag's scenario.
    :param series: the estimated disturbance (e_k at the middles of their periods).
    :param advice: the advice (bag gains, advised gains, scaled gains, largest τ).
    :return: one row per gain set: ``case``, ``m1``, ``m2``, ``tau``, ``max_abs_s1``,
        ``max_abs_s2``, ``rms_position_error``, ``sliding`` (None when the bound is off).
    """
    duration = max(float(series.t[-1]), 1.0 / scenario.plant.odom_rate)
    period = 1.0 / scenario.plant.odom_rate
    base = scenario.replace(plant={'duration': duration,
                                   'integration_step': min(period, REPLAY_STEP_MAX)},
                            controller={'gain_adaptation': False})
    bag = advice.bag_gains
    cases = [("the bag's", bag, advice.bag_tau, scenario.controller.mode),
             ('advised', advice.advised, advice.bag_tau, 'ismc'),
             ("the bag's scaled", advice.scaled, advice.bag_tau, 'ismc')]
    if advice.tau_largest is not None and advice.tau_largest != advice.bag_tau:
        cases.append(("the bag's, largest τ", bag, min(advice.tau_largest, 10.0), 'ismc'))
    # a gain beyond the law's table (M ≤ 1e3: an absurd disturbance) is not replayed
    top = max(spec.maximum for spec in specs(ControllerParams) if spec.name in _GAINS)
    cases = [case for case in cases if all(math.isfinite(g) and g <= top for g in case[1])]
    scenarios = [base.replace(controller={'m1': gains[0], 'm2': gains[1], 'tau': tau,
                                          'mode': mode})
                 for _, gains, tau, mode in cases]
    values = np.column_stack([series.period_mean[:, 0], np.zeros(series.t.size),
                              series.period_mean[:, 1]])
    result = simulate_batch(columns_from_scenarios(scenarios),
                            disturbance_series=(series.mid_t, values))
    rows = []
    for index, (case, gains, tau, _) in enumerate(cases):
        s1 = float(result.metrics['max_abs_s1'][index])
        s2 = float(result.metrics['max_abs_s2'][index])
        bound = advice.surface_bound
        rows.append({'case': case, 'm1': float(gains[0]), 'm2': float(gains[1]),
                     'tau': float(tau), 'max_abs_s1': s1, 'max_abs_s2': s2,
                     'rms_position_error': float(result.metrics['rms_position_error'][index]),
                     'sliding': None if bound is None else bool(max(s1, s2) <= bound)})
    return rows
