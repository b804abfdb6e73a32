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
Unit tier: the ISMC law of Bessas et al. (2016) (ismc_controller.core.control_law).

Independent solutions used here:

* the structural identities of the surface (H·g⊥ = 0, det(H·g) = −1, H = ∂s0/∂qe) are checked
  with numpy matrices and finite differences;
* the error dynamics (31) are checked against finite differences of the tracking error along
  an exact unicycle arc;
* the stability of the corrected eq. (36), and the instability of the printed one, come from
  the eigenvalues of a numerical Jacobian of the closed-loop error dynamics;
* the discrete controller is compared step by step with a numpy re-implementation written
  from the module docstring (:class:`ReferenceLaw`).
"""

import dataclasses
import math

from ismc_controller.core.control_law import (ControllerParams, error_drift, input_matrix,
                                              IsmcController, nominal_control, surface_function,
                                              surface_jacobian, switching_term, tracking_error,
                                              TrackingError)
from ismc_controller.core.parameters import ParameterError
from ismc_controller.core.trajectories import ReferenceSample, Trajectory, TrajectoryParams
import numpy as np
import pytest
from sim_plant.model import integrate

CIRCLE = ReferenceSample(0.0, 0.0, 0.0, 2.0, 1.0)      # the paper's vr = 2 m/s, wr = 1 rad/s


# ----------------------------------------------------------------------------- helpers
def matrix_h(error):
    return np.array(surface_jacobian(error))             # 2 × 3, rows


def matrix_g(error):
    return np.array(input_matrix(error)).T               # 3 × 2, columns → matrix


def random_errors(count, seed, theta_bound=1.5):
    rng = np.random.default_rng(seed)
    return [TrackingError(float(x), float(y), float(th))
            for x, y, th in zip(rng.uniform(-3, 3, count), rng.uniform(-3, 3, count),
                                rng.uniform(-theta_bound, theta_bound, count))]


def wrap(angle):
    return float(np.angle(np.exp(1j * angle)))


class ReferenceLaw:
    """The sampled ISMC law, written from the module docstring with numpy (no limits)."""

    def __init__(self, params):
        self.p = params
        self.started = False

    def step(self, pose, reference, dt):
        p = self.p
        rotation = np.array([[math.cos(reference.theta), -math.sin(reference.theta)],
                             [math.sin(reference.theta), math.cos(reference.theta)]])
        xe, ye = rotation.T @ (np.array(pose[:2]) - np.array([reference.x, reference.y]))
        te = wrap(pose[2] - reference.theta)
        c, s = math.cos(te), math.sin(te)
        h = np.array([[0.0, 0.0, 1.0], [c, s, -xe * s + ye * c]])
        g = np.array([[c, 0.0], [s, 0.0], [0.0, 1.0]])
        f = np.array([ye * reference.w - reference.v, -xe * reference.w, -reference.w])
        vr, wr = reference.v, reference.w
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
        if p.mode == 'nominal':
            udisc = np.zeros(2)
        elif p.tau == 0.0:
            udisc = raw
        elif not self.started:
            udisc = np.zeros(2)
        else:
            udisc = self.filtered + (1.0 - math.exp(-dt / p.tau)) * (raw - self.filtered)
        self.filtered = udisc
        self.rate = h @ (f + g @ uc)
        self.started = True
        return uc + udisc, uc, udisc, surface


def noisy_sequence(count=200, dt=0.005, seed=0, kind='circle', variable_dt=False):
    """Poses near a reference, and the reference, at t_k; arbitrary (not a closed loop)."""
    rng = np.random.default_rng(seed)
    trajectory = Trajectory(TrajectoryParams(kind=kind))
    steps = rng.uniform(0.2 * dt, 2.0 * dt, count) if variable_dt else np.full(count, dt)
    steps[0] = 0.0
    times = np.cumsum(steps)
    references = [trajectory.sample(float(t)) for t in times]
    offsets = np.cumsum(rng.normal(0.0, 0.01, (count, 3)), axis=0) + [0.3, -0.2, 0.2]
    poses = [(r.x + o[0], r.y + o[1], r.theta + o[2]) for r, o in zip(references, offsets)]
    return poses, references, steps


def run(controller, poses, references, steps):
    return [controller.step(p, r, float(d)) for p, r, d in zip(poses, references, steps)]


# ----------------------------------------------------------------------------- structure
def test_surface_jacobian_annihilates_the_unmatched_direction():
    for error in random_errors(500, seed=1, theta_bound=math.pi):
        g_perp = np.array([-math.sin(error.theta), math.cos(error.theta), 0.0])
        np.testing.assert_allclose(matrix_h(error) @ g_perp, [0.0, 0.0], atol=1e-15)


def test_hg_is_always_invertible_with_determinant_minus_one():
    for error in random_errors(500, seed=2, theta_bound=math.pi):
        hg = matrix_h(error) @ matrix_g(error)
        assert np.linalg.det(hg) == pytest.approx(-1.0, abs=1e-12)
        b = error.y * math.cos(error.theta) - error.x * math.sin(error.theta)
        np.testing.assert_allclose(hg, [[0.0, 1.0], [1.0, b]], atol=1e-15)


def test_input_matrix_columns_are_orthonormal_so_g_pseudo_inverse_is_its_transpose():
    for error in random_errors(100, seed=3, theta_bound=math.pi):
        g = matrix_g(error)
        np.testing.assert_allclose(g.T @ g, np.eye(2), atol=1e-15)
        np.testing.assert_allclose(np.linalg.pinv(g), g.T, atol=1e-12)


def test_surface_jacobian_is_the_derivative_of_surface_function():
    h = 1e-6
    for error in random_errors(200, seed=4, theta_bound=3.0):
        numerical = np.zeros((2, 3))
        for i in range(3):
            step = np.zeros(3)
            step[i] = h
            plus = surface_function(TrackingError(*(np.array(error) + step)))
            minus = surface_function(TrackingError(*(np.array(error) - step)))
            numerical[:, i] = (np.array(plus) - np.array(minus)) / (2.0 * h)
        np.testing.assert_allclose(matrix_h(error), numerical, atol=1e-8)


def test_surface_function_is_equation_43():
    for error in random_errors(50, seed=5):
        expected = (error.theta,
                    error.x * math.cos(error.theta) + error.y * math.sin(error.theta))
        np.testing.assert_allclose(surface_function(error), expected, rtol=1e-15)


@pytest.mark.parametrize('seed', range(5))
def test_tracking_error_is_the_position_error_in_the_reference_frame(seed):
    rng = np.random.default_rng(seed)
    xr, yr, thr = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-20, 20)
    pose = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-20, 20))
    reference = ReferenceSample(xr, yr, thr, 1.0, 0.5)
    error = tracking_error(pose, reference)
    # Rotate the world-frame error by −θr, as a complex number.
    rotated = complex(pose[0] - xr, pose[1] - yr) * np.exp(-1j * thr)
    np.testing.assert_allclose([error.x, error.y], [rotated.real, rotated.imag], atol=1e-12)
    assert error.theta == pytest.approx(wrap(pose[2] - thr), abs=1e-12)
    assert -math.pi < error.theta <= math.pi


@pytest.mark.parametrize('kind,u', [('circle', (1.5, 0.7)), ('circle', (-0.5, -2.0)),
                                    ('figure_eight', (1.0, 0.3)), ('line', (2.0, 0.0)),
                                    ('line', (0.4, -1.1))])
def test_error_drift_and_input_matrix_reproduce_the_error_dynamics_31(kind, u):
    # Robot on an exact arc q(t) with u held; reference qr(t). d/dt of qe(t) by central
    # differences must equal f(qe, t) + g(qe)·u.
    trajectory = Trajectory(TrajectoryParams(kind=kind))
    x0, y0, th0 = 0.4, -0.3, 0.25
    v, w = u

    def pose(t):
        if w == 0.0:
            return (x0 + v * t * math.cos(th0), y0 + v * t * math.sin(th0), th0)
        return (x0 + v / w * (math.sin(th0 + w * t) - math.sin(th0)),
                y0 - v / w * (math.cos(th0 + w * t) - math.cos(th0)), th0 + w * t)

    h = 1e-6
    for t in np.linspace(0.0, 1.0, 11):
        error = tracking_error(pose(t), trajectory.sample(t))
        derivative = (np.array(tracking_error(pose(t + h), trajectory.sample(t + h)))
                      - np.array(tracking_error(pose(t - h), trajectory.sample(t - h)))) / (2 * h)
        predicted = np.array(error_drift(error, trajectory.sample(t))) + matrix_g(error) @ u
        np.testing.assert_allclose(derivative, predicted, atol=1e-7)


# ----------------------------------------------------------------------------- nominal law
@pytest.mark.parametrize('vr,wr', [(2.0, 1.0), (-1.5, 0.3), (0.7, -2.0), (0.0, 0.5)])
@pytest.mark.parametrize('gains', [{}, {'kx': 3.0, 'ky': 0.5, 'k_theta': 2.0}])
def test_nominal_control_is_equation_36_with_the_corrected_sign(vr, wr, gains):
    params = ControllerParams(**gains)
    reference = ReferenceSample(0.0, 0.0, 0.0, vr, wr)
    for error in random_errors(50, seed=6, theta_bound=1.3):
        vc = vr - params.kx * abs(vr) * error.x
        wc = wr - params.ky * vr * error.y - params.k_theta * abs(vr) * math.tan(error.theta)
        np.testing.assert_allclose(nominal_control(error, reference, params), (vc, wc),
                                   rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize('theta_e', [1.4, 1.5, math.pi / 2, 1.6, 2.5, math.pi,
                                     -1.4, -1.5, -math.pi / 2, -2.0, -3.1])
def test_tan_singularity_gives_the_command_at_the_clip(theta_e):
    params = ControllerParams()
    error = TrackingError(0.1, -0.2, theta_e)
    clipped = math.copysign(params.theta_e_tan_limit, theta_e)
    expected_w = (CIRCLE.w - params.ky * CIRCLE.v * error.y
                  - params.k_theta * abs(CIRCLE.v) * math.tan(clipped))
    vc, wc = nominal_control(error, CIRCLE, params)
    assert math.isfinite(vc) and math.isfinite(wc)
    assert wc == pytest.approx(expected_w, rel=1e-14)
    # The controller too, with the pose that produces this heading error.
    out = IsmcController(params).step((0.1, -0.2, theta_e), CIRCLE, 0.0)
    assert math.isfinite(out.v) and math.isfinite(out.w)
    assert out.nominal[1] == pytest.approx(expected_w, rel=1e-12)


def test_tan_term_is_continuous_and_monotonic_through_the_clip():
    params = ControllerParams()
    limit = params.theta_e_tan_limit
    thetas = np.linspace(limit - 1e-3, limit + 1e-3, 2001)
    w = np.array([nominal_control(TrackingError(0.0, 0.0, t), CIRCLE, params)[1]
                  for t in thetas])
    assert np.all(np.diff(w) <= 0.0)             # −kθ|vr| tan θe: non-increasing
    slope = params.k_theta * abs(CIRCLE.v) / math.cos(limit) ** 2
    assert np.max(np.abs(np.diff(w))) <= slope * (thetas[1] - thetas[0]) * 1.01


def closed_loop_jacobian(law, reference=CIRCLE, h=1e-6):
    """Numerical Jacobian at qe = 0 of q̇e = f(qe) + g(qe)·law(qe)."""
    def dynamics(qe):
        error = TrackingError(*qe)
        return np.array(error_drift(error, reference)) + matrix_g(error) @ law(error)

    jacobian = np.zeros((3, 3))
    for i in range(3):
        step = np.zeros(3)
        step[i] = h
        jacobian[:, i] = (dynamics(step) - dynamics(-step)) / (2.0 * h)
    return jacobian


def hand_linearisation(printed):
    """Return the same Jacobian, derived by hand from (31) and (36) with Table 1's gains."""
    kx, ky, kt, vr, wr = 10.0, 5.0, 10.0, CIRCLE.v, CIRCLE.w
    sign = 1.0 if printed else -1.0
    return np.array([[-kx * abs(vr), wr, 0.0],
                     [-wr, 0.0, vr],
                     [0.0, -ky * vr, sign * kt * abs(vr)]])


def test_corrected_equation_36_is_stable_on_the_circle():
    params = ControllerParams()
    jacobian = closed_loop_jacobian(lambda e: np.array(nominal_control(e, CIRCLE, params)))
    np.testing.assert_allclose(jacobian, hand_linearisation(printed=False), atol=1e-6)
    eigenvalues = np.sort(np.linalg.eigvals(jacobian).real)
    assert np.all(eigenvalues < 0.0)
    # The README's numbers: ≈ −20, −18.9, −1.11.
    np.testing.assert_allclose(eigenvalues, [-20.0, -18.9, -1.11], atol=0.06)


def test_printed_sign_of_equation_36_is_unstable_on_the_circle():
    def printed(error):
        vr, wr = CIRCLE.v, CIRCLE.w
        return np.array([vr - 10.0 * abs(vr) * error.x,
                         wr - 5.0 * vr * error.y + 10.0 * abs(vr) * math.tan(error.theta)])

    jacobian = closed_loop_jacobian(printed)
    np.testing.assert_allclose(jacobian, hand_linearisation(printed=True), atol=1e-6)
    eigenvalues = np.linalg.eigvals(jacobian)
    assert np.max(eigenvalues.real) > 1.0
    # The README's (ye, θe) block: s² − kθ|vr|s + ky·vr², roots +18.9 and +1.06.
    block = np.sort(np.roots([1.0, -10.0 * 2.0, 5.0 * 4.0]).real)
    np.testing.assert_allclose(block, [1.06, 18.9], atol=0.06)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(jacobian[1:, 1:]).real), block,
                               atol=1e-6)


# ----------------------------------------------------------------------------- switching term
@pytest.mark.parametrize('phi', [0.0, 0.05, 1.0])
def test_switching_term_is_zero_and_defined_at_z_zero(phi):
    assert switching_term((0.0, 0.0), 3.0, 3.0, phi) == (0.0, 0.0)


@pytest.mark.parametrize('magnitude', [1e-300, 1e-12, 1e-3, 1.0, 1e6, 1e300, 1e308])
def test_unit_vector_law_has_norm_m_for_any_nonzero_z(magnitude):
    # φ = 0 is the paper's −M z/‖z‖: exactly M in norm (with M1 = M2), for any finite z ≠ 0.
    for angle in np.linspace(-math.pi, math.pi, 37):
        z = (magnitude * math.cos(angle), magnitude * math.sin(angle))
        if z == (0.0, 0.0):
            continue
        out = switching_term(z, 3.0, 3.0, 0.0)
        assert math.hypot(*out) == pytest.approx(3.0, rel=1e-15)
        # Opposite to z.
        assert out[0] * z[0] + out[1] * z[1] < 0.0


@pytest.mark.parametrize('m1,m2', [(3.0, 3.0), (2.0, 0.5), (0.0, 4.0)])
def test_unit_vector_law_is_minus_m_times_the_direction_of_z(m1, m2):
    rng = np.random.default_rng(8)
    for z in rng.normal(size=(100, 2)):
        expected = -np.array([m1, m2]) * z / np.linalg.norm(z)
        np.testing.assert_allclose(switching_term(tuple(z), m1, m2, 0.0), expected,
                                   rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize('phi', [1e-3, 0.05, 0.5, 2.0])
@pytest.mark.parametrize('direction', [0.0, 0.7, -2.0, math.pi])
@pytest.mark.parametrize('m1,m2', [(3.0, 3.0), (3.0, 1.0)])
def test_boundary_layer_has_no_jump_across_phi(phi, direction, m1, m2):
    # Sample ‖z‖ densely across φ from both sides, in steps of 1e-9 near the layer's edge and
    # coarser elsewhere; the output moves by at most max(M)/φ · |Δz| (its Lipschitz bound).
    unit = np.array([math.cos(direction), math.sin(direction)])
    near = phi + np.arange(-1000, 1001) * 1e-9
    wide = np.linspace(0.0, 3.0 * phi, 3001)
    for radii in (near, wide):
        outputs = np.array([switching_term(tuple(r * unit), m1, m2, phi) for r in radii])
        jumps = np.linalg.norm(np.diff(outputs, axis=0), axis=1)
        bound = max(m1, m2) / phi * np.diff(radii)
        assert np.all(jumps <= bound * (1.0 + 1e-6) + 1e-15)
    inside = switching_term(tuple(0.5 * phi * unit), m1, m2, phi)
    np.testing.assert_allclose(inside, -np.array([m1, m2]) * 0.5 * unit, atol=1e-15)


def test_boundary_layer_is_lipschitz_between_arbitrary_points():
    rng = np.random.default_rng(9)
    phi, m = 0.05, 3.0
    for a, b in zip(rng.normal(0, 0.06, (2000, 2)), rng.normal(0, 0.06, (2000, 2))):
        jump = np.linalg.norm(np.subtract(switching_term(tuple(a), m, m, phi),
                                          switching_term(tuple(b), m, m, phi)))
        assert jump <= m / phi * np.linalg.norm(a - b) * (1.0 + 1e-9) + 1e-15


# ----------------------------------------------------------------------------- the controller
@pytest.mark.parametrize('params', [ControllerParams(), ControllerParams(tau=0.0),
                                    ControllerParams(phi=0.05, tau=0.0),
                                    ControllerParams(mode='nominal'),
                                    ControllerParams(tau=0.05, phi=0.02, m1=2.0, m2=1.0)],
                         ids=['table1', 'unfiltered', 'boundary_layer', 'nominal', 'mixed'])
@pytest.mark.parametrize('variable_dt', [False, True])
def test_controller_matches_an_independent_implementation(params, variable_dt):
    poses, references, steps = noisy_sequence(variable_dt=variable_dt)
    independent = ReferenceLaw(params)
    outputs = run(IsmcController(params), poses, references, steps)
    for out, pose, reference, dt in zip(outputs, poses, references, steps):
        u, uc, udisc, surface = independent.step(pose, reference, float(dt))
        np.testing.assert_allclose(out.surface, surface, atol=1e-12)
        np.testing.assert_allclose(out.nominal, uc, atol=1e-11)
        np.testing.assert_allclose(out.switching, udisc, atol=1e-9)
        np.testing.assert_allclose((out.v, out.w), u, atol=1e-9)
        assert not out.saturated
    assert max(np.max(np.abs(o.surface)) for o in outputs) > 1e-3   # s did move


@pytest.mark.parametrize('params', [ControllerParams(tau=0.0), ControllerParams(phi=0.5, tau=0.0),
                                    ControllerParams(tau=0.0, theta_e_tan_limit=0.3)],
                         ids=['table1_unfiltered', 'wide_boundary_layer', 'tight_tan_clip'])
def test_the_step_is_the_documented_functions_bit_for_bit(params):
    # step() inlines tracking_error, nominal_control, error_drift, switching_term and H for
    # speed: the same doubles, not merely close (lock-step runs are compared bit for bit),
    # over poses far off (|θe| up to π and beyond the tan clip, the wrap at ±π, φ > ‖z‖).
    rng = np.random.default_rng(7)
    law = IsmcController(params)
    for k in range(400):
        reference = ReferenceSample(*(float(v) for v in rng.uniform(-5.0, 5.0, 3)),
                                    float(rng.uniform(-3.0, 3.0)), float(rng.uniform(-2.0, 2.0)))
        theta = reference.theta + (math.pi if k % 50 == 0 else float(rng.uniform(-4.0, 4.0)))
        pose = (reference.x + float(rng.normal(0.0, 0.5)),
                reference.y + float(rng.normal(0.0, 0.5)), theta)
        dt = 0.0 if k == 0 else float(rng.uniform(1e-4, 0.02))
        out = law.step(pose, reference, dt)
        error = tracking_error(pose, reference)
        assert tuple(out.error) == tuple(error)
        assert out.nominal == nominal_control(error, reference, params)
        c, s = math.cos(error.theta), math.sin(error.theta)
        z = (out.surface[1], out.surface[0] + (error.y * c - error.x * s) * out.surface[1])
        assert out.switching == switching_term(z, params.m1, params.m2, params.phi)
        # the integral's input H (f + g uc), from the documented matrices
        h, f, g = surface_jacobian(error), error_drift(error, reference), input_matrix(error)
        gu = [g[0][i] * out.nominal[0] + g[1][i] * out.nominal[1] for i in range(3)]
        rate = [sum(h[r][i] * (f[i] + gu[i]) for i in range(3)) for r in range(2)]
        np.testing.assert_allclose(law._pending, rate, rtol=1e-12, atol=1e-12)


def test_surface_is_exactly_zero_at_the_first_step_and_after_reset():
    poses, references, steps = noisy_sequence(count=50)
    controller = IsmcController()
    first = run(controller, poses, references, steps)
    assert first[0].surface == (0.0, 0.0)
    assert first[-1].surface != (0.0, 0.0)
    controller.reset()
    assert not controller.started and controller.last_output is None
    # Restart mid-run, from an arbitrary pose and time.
    out = controller.step(poses[30], references[30], 123.0)
    assert out.surface == (0.0, 0.0)
    assert out.switching == (0.0, 0.0)


def test_reset_restores_first_step_behaviour():
    poses, references, steps = noisy_sequence(count=60, seed=4)
    used = IsmcController(ControllerParams(tau=0.02, phi=0.01))
    run(used, poses, references, steps)
    used.reset()
    fresh = IsmcController(ControllerParams(tau=0.02, phi=0.01))
    again = run(used, poses[20:], references[20:], np.r_[0.0, steps[21:]])
    expected = run(fresh, poses[20:], references[20:], np.r_[0.0, steps[21:]])
    assert again == expected


def test_zero_dt_repeats_the_last_output_and_leaves_the_state_alone():
    poses, references, steps = noisy_sequence(count=40, seed=5)
    controller, twin = IsmcController(), IsmcController()
    run(controller, poses[:20], references[:20], steps[:20])
    last = run(twin, poses[:20], references[:20], steps[:20])[-1]
    # Another pose, dt = 0: the very last output again.
    assert controller.step(poses[25], references[25], 0.0) == last
    assert run(controller, poses[20:], references[20:], steps[20:]) == \
        run(twin, poses[20:], references[20:], steps[20:])


@pytest.mark.parametrize('dt', [-1e-9, -0.005])
def test_negative_dt_is_refused(dt):
    controller = IsmcController()
    controller.step((0.1, 0.0, 0.0), CIRCLE, 0.0)
    with pytest.raises(ValueError):
        controller.step((0.1, 0.0, 0.0), CIRCLE, dt)


@pytest.mark.parametrize('bad', ['pose', 'reference', 'dt'])
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_non_finite_input_is_refused_and_the_state_is_unchanged(bad, value):
    poses, references, steps = noisy_sequence(count=40, seed=6)
    controller, twin = IsmcController(), IsmcController()
    run(controller, poses[:20], references[:20], steps[:20])
    run(twin, poses[:20], references[:20], steps[:20])
    pose, reference, dt = poses[20], references[20], float(steps[20])
    if bad == 'pose':
        pose = (pose[0], value, pose[2])
    elif bad == 'reference':
        reference = reference._replace(w=value)
    else:
        dt = value
    with pytest.raises(ValueError):
        controller.step(pose, reference, dt)
    assert controller.last_output == twin.last_output
    assert run(controller, poses[20:], references[20:], steps[20:]) == \
        run(twin, poses[20:], references[20:], steps[20:])


def test_nominal_mode_applies_uc_only():
    poses, references, steps = noisy_sequence(count=100, seed=7)
    for out in run(IsmcController(ControllerParams(mode='nominal')), poses, references, steps):
        assert out.switching == (0.0, 0.0)
        assert (out.v, out.w) == out.nominal


def test_unfiltered_ismc_applies_minus_m_along_hg_transpose_s():
    poses, references, steps = noisy_sequence(count=100, seed=8)
    params = ControllerParams(tau=0.0, phi=0.0, m1=2.5, m2=2.5)
    for out in run(IsmcController(params), poses, references, steps)[1:]:
        z = (matrix_h(out.error) @ matrix_g(out.error)).T @ np.array(out.surface)
        np.testing.assert_allclose(out.switching, -2.5 * z / np.linalg.norm(z), rtol=1e-9)
        assert math.hypot(*out.switching) == pytest.approx(2.5, rel=1e-14)
        np.testing.assert_allclose((out.v, out.w), np.add(out.nominal, out.switching),
                                   rtol=1e-15)


@pytest.mark.parametrize('tau', [0.01, 0.02, 0.1])
@pytest.mark.parametrize('variable_dt', [False, True])
def test_low_pass_filter_step_response_is_one_minus_exp(tau, variable_dt):
    # A standing reference (vr = wr = 0) gives uc = 0 and no integral, so after the first
    # step the surface is the constant s0(qe) − s0(0): the unit vector is a constant step of
    # height −M1 on v, and the filter's output must be −M1·(1 − exp(−t/τ)) at every t_k.
    rng = np.random.default_rng(10)
    standing = ReferenceSample(1.0, 2.0, 0.3, 0.0, 0.0)
    steps = rng.uniform(0.001, 0.01, 200) if variable_dt else np.full(200, 0.005)
    controller = IsmcController(ControllerParams(tau=tau, m1=3.0, m2=1.0))
    controller.step((1.0, 2.0, 0.3), standing, 0.0)             # t0, on the reference
    offset = (1.0 + 0.1 * math.cos(0.3), 2.0 + 0.1 * math.sin(0.3), 0.3)   # xe = 0.1
    t = 0.0
    for dt in steps:
        t += dt
        out = controller.step(offset, standing, float(dt))
        np.testing.assert_allclose(out.surface, (0.0, 0.1), atol=1e-15)
        np.testing.assert_allclose(out.switching, (-3.0 * (1.0 - math.exp(-t / tau)), 0.0),
                                   rtol=1e-12, atol=1e-15)


def test_low_pass_filter_follows_its_recurrence_on_a_varying_input():
    poses, references, steps = noisy_sequence(count=150, seed=11, variable_dt=True)
    params = ControllerParams(tau=0.03, phi=0.02)
    outputs = run(IsmcController(params), poses, references, steps)
    assert outputs[0].switching == (0.0, 0.0)
    for previous, out, dt in zip(outputs, outputs[1:], steps[1:]):
        z = (matrix_h(out.error) @ matrix_g(out.error)).T @ np.array(out.surface)
        raw = np.array(switching_term(tuple(z), params.m1, params.m2, params.phi))
        alpha = 1.0 - math.exp(-dt / params.tau)
        np.testing.assert_allclose(out.switching,
                                   np.add(previous.switching, alpha * (raw - previous.switching)),
                                   atol=1e-12)


@pytest.mark.parametrize('limits', [{'v_max': 1.0}, {'w_max': 0.5},
                                    {'v_max': 2.0, 'w_max': 1.0}])
def test_velocity_limits_clip_the_command_and_say_so(limits):
    poses, references, steps = noisy_sequence(count=100, seed=12)
    params = ControllerParams(**limits)
    free = run(IsmcController(dataclasses.replace(params, v_max=0.0, w_max=0.0)),
               poses[:1], references[:1], steps[:1])[0]
    outputs = run(IsmcController(params), poses, references, steps)
    v_max, w_max = params.v_max or math.inf, params.w_max or math.inf
    assert any(o.saturated for o in outputs)
    for out in outputs:
        assert abs(out.v) <= v_max and abs(out.w) <= w_max
        wanted = np.add(out.nominal, out.switching)
        clipped = (float(np.clip(wanted[0], -v_max, v_max)),
                   float(np.clip(wanted[1], -w_max, w_max)))
        assert (out.v, out.w) == pytest.approx(clipped, abs=1e-15)
        assert out.saturated == (clipped != tuple(wanted))
    # First step: the same nominal command as without limits (only the applied one differs).
    assert outputs[0].nominal == free.nominal


@pytest.mark.parametrize('saturate', [True, False])
def test_integral_is_fed_with_the_applied_nominal_share_under_saturation(saturate):
    # Over two steps, by the documented formula: s1 = s0(qe1) − s0(qe0) − H0 (f0 + g0 ũ0)·dt,
    # with ũ0 = u_applied0 − udisc0 when saturated, and uc0 otherwise.
    params = ControllerParams(tau=0.0, v_max=3.0 if saturate else 0.0)
    poses, references, steps = noisy_sequence(count=2, seed=13)
    poses[0] = (references[0].x + 2.0, references[0].y + 0.5, 0.35)   # vc ≈ −38 m/s
    first, second = run(IsmcController(params), poses, references, steps)
    assert first.saturated == saturate
    share = np.subtract((first.v, first.w), first.switching) if saturate else first.nominal
    error0 = first.error
    rate = matrix_h(error0) @ (np.array(error_drift(error0, references[0]))
                               + matrix_g(error0) @ share)
    expected = (np.array(surface_function(second.error)) - surface_function(error0)
                - rate * steps[1])
    np.testing.assert_allclose(second.surface, expected, atol=1e-12)


def closed_loop(params, clip=None, duration=3.0, dt=0.005):
    """Paper start, undisturbed; returns max |s| and the final position error."""
    controller, trajectory = IsmcController(params), Trajectory(TrajectoryParams())
    state, largest = (2.0, 0.5, math.radians(20.0)), 0.0
    for k in range(int(round(duration / dt)) + 1):
        reference = trajectory.sample(k * dt)
        out = controller.step(state, reference, dt if k else 0.0)
        u = (out.v, out.w) if clip is None else (float(np.clip(out.v, -clip[0], clip[0])),
                                                 float(np.clip(out.w, -clip[1], clip[1])))
        largest = max(largest, *np.abs(out.surface))
        state = integrate(state, u, k * dt, dt, lambda t: (0.0, 0.0, 0.0), 1e-3)
    return largest, math.hypot(state[0] - reference.x, state[1] - reference.y)


def test_saturated_run_does_not_wind_up_the_surface():
    # The limiter inside the law keeps s near zero; the same clipping applied outside the law
    # lets s grow as Hg·(u_applied − uc) while the command is clipped.
    inside, inside_error = closed_loop(ControllerParams(v_max=4.0, w_max=3.0))
    outside, _ = closed_loop(ControllerParams(), clip=(4.0, 3.0))
    assert inside <= 0.01
    assert outside >= 100.0 * inside
    assert inside_error <= 0.02


@pytest.mark.parametrize('a_max,alpha_max', [(5.0, 0.0), (0.0, 20.0), (2.0, 4.0)])
@pytest.mark.parametrize('variable_dt', [False, True])
def test_acceleration_limits_bound_the_change_per_step(a_max, alpha_max, variable_dt):
    poses, references, steps = noisy_sequence(count=200, seed=14, variable_dt=variable_dt)
    params = ControllerParams(a_max=a_max, alpha_max=alpha_max, v_max=3.0)
    outputs = run(IsmcController(params), poses, references, steps)
    assert any(o.saturated for o in outputs)
    for previous, out, dt in zip(outputs, outputs[1:], steps[1:]):
        if a_max:
            assert abs(out.v - previous.v) <= a_max * dt * (1.0 + 1e-12)
        if alpha_max:
            assert abs(out.w - previous.w) <= alpha_max * dt * (1.0 + 1e-12)
        assert abs(out.v) <= 3.0


def test_invalid_params_are_refused_and_the_old_ones_stay_in_force():
    poses, references, steps = noisy_sequence(count=30, seed=15)
    controller, twin = IsmcController(), IsmcController()
    run(controller, poses[:10], references[:10], steps[:10])
    run(twin, poses[:10], references[:10], steps[:10])
    old = controller.params
    for bad in ({'kx': -1.0}, {'tau': math.nan}, {'mode': 'pid'}, {'m1': '3'},
                {'theta_e_tan_limit': 1.6}):
        with pytest.raises(ParameterError):
            controller.set_params(dataclasses.replace(old, **bad))
        assert controller.params is old
    assert run(controller, poses[10:], references[10:], steps[10:]) == \
        run(twin, poses[10:], references[10:], steps[10:])


def test_invalid_params_are_refused_at_construction():
    with pytest.raises(ParameterError):
        IsmcController(ControllerParams(ky=-5.0))
    with pytest.raises(ParameterError):
        IsmcController.from_mapping({'k_theta': 'ten'})


def test_set_params_keeps_the_integral_and_applies_the_new_gains_next_step():
    poses, references, steps = noisy_sequence(count=30, seed=16)
    new = ControllerParams(kx=3.0, m1=1.0, m2=1.0)
    changed, reference_law = IsmcController(), ReferenceLaw(ControllerParams())
    for pose, reference, dt in zip(poses[:15], references[:15], steps[:15]):
        changed.step(pose, reference, float(dt))
        reference_law.step(pose, reference, float(dt))
    changed.set_params(new)
    reference_law.p = new
    for pose, reference, dt in zip(poses[15:], references[15:], steps[15:]):
        out = changed.step(pose, reference, float(dt))
        u, uc, udisc, surface = reference_law.step(pose, reference, float(dt))
        np.testing.assert_allclose(out.surface, surface, atol=1e-12)
        np.testing.assert_allclose((out.v, out.w), u, atol=1e-9)


def test_an_absurd_but_finite_pose_is_refused_and_leaves_the_law_intact():
    law, twin = IsmcController(), IsmcController()
    for controller in (law, twin):
        controller.step((0.3, -0.2, 0.1), CIRCLE, 0.0)
    with pytest.raises(ValueError, match='not be finite'):
        law.step((1e307, 0.0, 0.0), CIRCLE, 0.005)  # vc = vr − kx|vr|xe overflows
    after = law.step((0.31, -0.2, 0.1), CIRCLE, 0.005)
    assert after == twin.step((0.31, -0.2, 0.1), CIRCLE, 0.005)
    assert all(math.isfinite(v) for v in (after.v, after.w, *after.surface))


def test_a_rate_limit_that_does_not_bind_changes_nothing_and_flags_nothing():
    limited = IsmcController(ControllerParams(a_max=1e4, alpha_max=1e4))
    rng = np.random.default_rng(7)
    # Commands of very different sizes from step to step: where adding an unclipped
    # increment back to the last command is not exact in floating point.
    poses = [tuple(rng.uniform([-1.0, -1.0, -0.5], [1.0, 1.0, 0.5])) for _ in range(300)]
    limited.step(poses[0], CIRCLE, 0.0)  # the first step of a limited law starts from rest
    flagged = 0
    for pose in poses[1:]:
        out = limited.step(pose, CIRCLE, 0.005)
        flagged += out.saturated
        wanted = (out.nominal[0] + out.switching[0], out.nominal[1] + out.switching[1])
        if not out.saturated:
            assert (out.v, out.w) == wanted  # bit for bit: no ulp added by the limiter
    # |Δv| ≤ 2·(kx·|vr|·|xe| + M1) ≈ 63 m/s and |Δw| similar, against 1e4·0.005 = 50 per
    # step: a few steps may bind; those are flagged, and every other one is exact
    assert flagged <= 10
