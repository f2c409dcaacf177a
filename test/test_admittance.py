"""
The virtual admittance robot against closed forms and an independent discretisation.

Closed forms: constant force -> exponential approach to F/D (position too);
zero force -> exp(-D t / M) decay; no damping -> ballistic. Independent
oracle for the closed loop: scipy.signal.cont2discrete (zero-order hold) of
the same linear system.
"""

from hypothesis import given, settings, strategies as st
from minjerk_ros.tools.admittance import AdaptationLaw, AdmittanceError, OperatorModel, \
    VirtualRobot, zoh_step
from minjerk_ros.trajectory import plan
import mpmath
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import cont2discrete


def _steps(v, x, force, mass, damping, dt, n):
    for _ in range(n):
        v, x = zoh_step(v, x, force, mass, damping, dt)
    return v, x


@pytest.mark.parametrize('dt,n', [(0.001, 1000), (0.01, 100), (0.25, 4), (1.0, 1)])
def test_constant_force_approaches_f_over_d_exactly(dt, n):
    mass, damping, force, v0, x0 = 4.0, 20.0, 7.0, -0.3, 0.1
    t = dt * n
    v, x = _steps(v0, x0, force, mass, damping, dt, n)
    v_inf = force / damping
    a = damping / mass
    assert v == pytest.approx(v_inf + (v0 - v_inf) * np.exp(-a * t), abs=1e-13)
    assert x == pytest.approx(
        x0 + v_inf * t + (v0 - v_inf) * (1.0 - np.exp(-a * t)) / a, abs=1e-13)
    # Long enough, the velocity is F / D (to 1e-9 after ~21 time constants).
    v, _ = _steps(v0, x0, force, mass, damping, 0.05, 100)
    assert v == pytest.approx(v_inf, abs=1e-9)


def test_zero_force_decays_as_exp_minus_d_t_over_m():
    mass = np.array([2.0, 5.0, 1.0])
    damping = np.array([10.0, 3.0, 0.5])
    v0 = np.array([0.5, -0.2, 1.0])
    x0 = np.array([0.0, 1.0, -1.0])
    dt, n = 0.003, 700
    v, x = _steps(v0, x0, 0.0, mass, damping, dt, n)
    t = dt * n
    np.testing.assert_allclose(v, v0 * np.exp(-damping * t / mass), rtol=1e-12)
    np.testing.assert_allclose(
        x, x0 + v0 * mass / damping * (1.0 - np.exp(-damping * t / mass)), rtol=1e-12)


def test_no_damping_is_ballistic():
    v, x = zoh_step(0.2, 1.0, 3.0, 2.0, 0.0, 0.5)
    assert v == pytest.approx(0.2 + 3.0 * 0.5 / 2.0)
    assert x == pytest.approx(1.0 + 0.2 * 0.5 + 3.0 * 0.25 / 4.0)
    # Continuous in D at 0: a tiny damping gives almost the same step.
    v_small, x_small = zoh_step(0.2, 1.0, 3.0, 2.0, 1e-9, 0.5)
    assert v_small == pytest.approx(v, abs=1e-9) and x_small == pytest.approx(x, abs=1e-9)


@pytest.mark.parametrize('u', [0.0, 1e-12, 1e-6, 1e-3, 0.049999, 0.05, 0.050001, 0.3, 2.0,
                               40.0, 800.0])
def test_step_is_accurate_for_any_damping_against_mpmath(u):
    mpmath.mp.dps = 40
    mass, dt, force, v0, x0 = 2.5, 0.01, 4.0, -0.7, 0.3
    damping = u * mass / dt
    v, x = zoh_step(v0, x0, force, mass, damping, dt)
    if u == 0.0:
        v_exact = v0 + mpmath.mpf(force) * dt / mass
        x_exact = x0 + v0 * dt + mpmath.mpf(force) * dt * dt / (2 * mass)
    else:
        a = mpmath.mpf(damping) / mass
        v_inf = mpmath.mpf(force) / damping
        decay = 1 - mpmath.exp(-a * dt)
        v_exact = v_inf + (v0 - v_inf) * (1 - decay)
        x_exact = x0 + v_inf * dt + (v0 - v_inf) * decay / a
    assert v == pytest.approx(float(v_exact), rel=1e-14, abs=1e-16)
    assert x == pytest.approx(float(x_exact), rel=1e-14, abs=1e-16)


def test_piecewise_constant_force_matches_an_ode_solver():
    rng = np.random.default_rng(3)
    mass, damping, dt = 3.0, 12.0, 0.02
    forces = rng.normal(0.0, 5.0, 50)
    v, x = 0.1, 0.0
    for force in forces:
        v, x = zoh_step(v, x, force, mass, damping, dt)

    def rhs(t, y):
        force = forces[min(int(t / dt), len(forces) - 1)]
        return [(force - damping * y[0]) / mass, y[0]]

    edges = np.arange(len(forces) + 1) * dt
    y = [0.1, 0.0]
    for lo, hi in zip(edges[:-1], edges[1:]):
        y = solve_ivp(rhs, (lo, hi), y, rtol=1e-12, atol=1e-14,
                      t_eval=[hi], first_step=dt / 10).y[:, -1]
    assert v == pytest.approx(y[0], abs=1e-10)
    assert x == pytest.approx(y[1], abs=1e-10)


@pytest.mark.parametrize('kwargs,match', [
    ({'mass': 0.0}, 'mass > 0'),
    ({'damping': -1.0}, 'damping >= 0'),
    ({'dt': -0.1}, 'dt >= 0'),
])
def test_zoh_step_refuses_bad_parameters(kwargs, match):
    args = {'velocity': 0.0, 'position': 0.0, 'force': 1.0, 'mass': 1.0, 'damping': 1.0,
            'dt': 0.01, **kwargs}
    with pytest.raises(AdmittanceError, match=match):
        zoh_step(**args)


# --- the adaptation law ------------------------------------------------------------------


def test_adaptation_sign_convention():
    law = AdaptationLaw(gain=100.0, damping_min=5.0, damping_max=60.0, rate_max=1e6)
    # Robot slower than the reference, same direction: e v > 0 -> lighter.
    assert law.update(20.0, 0.1, 0.4, 0.01) == pytest.approx(20.0 - 100.0 * 0.1 * 0.4 * 0.01)
    # Faster than the reference (e v < 0) or against it: heavier.
    assert law.update(20.0, -0.1, 0.4, 0.01) == pytest.approx(20.0 + 0.04)
    assert law.update(20.0, 0.3, -0.1, 0.01) == pytest.approx(20.0 + 0.03)
    # At rest nothing changes.
    assert law.update(20.0, 0.3, 0.0, 0.01) == 20.0


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-5, 5), st.floats(-5, 5)), min_size=1, max_size=60),
       st.floats(0.0, 1e4), st.floats(0.0, 50.0), st.floats(0.0, 50.0),
       st.floats(0.0, 500.0), st.floats(1e-4, 0.1))
def test_adaptation_stays_in_bounds_and_rate_limited(samples, gain, lo, width, rate, dt):
    law = AdaptationLaw(gain=gain, damping_min=lo, damping_max=lo + width, rate_max=rate)
    damping = np.array([lo + 0.5 * width])
    for error, velocity in samples:
        new = law.update(damping, error, velocity, dt)
        assert lo <= new[0] <= lo + width
        # Up to the rounding of D + change (D up to 100, so a few 1e-14).
        assert abs(new[0] - damping[0]) <= rate * dt + 1e-13 * max(1.0, abs(damping[0]))
        unclipped = damping[0] - gain * error * velocity * dt
        expected = min(max(unclipped, damping[0] - rate * dt), damping[0] + rate * dt)
        assert new[0] == pytest.approx(min(max(expected, lo), lo + width), abs=1e-12)
        damping = new


@pytest.mark.parametrize('kwargs,match', [
    ({'damping_min': 10.0, 'damping_max': 5.0}, 'damping_min=10.0: must be <= damping_max'),
    ({'gain': -1.0}, 'adaptation_gain=-1.0: must be finite and >= 0'),
    ({'rate_max': float('nan')}, 'damping_rate_max=nan'),
])
def test_adaptation_refuses_bad_parameters(kwargs, match):
    args = {'gain': 1.0, 'damping_min': 1.0, 'damping_max': 50.0, 'rate_max': 10.0, **kwargs}
    with pytest.raises(AdmittanceError, match=match):
        AdaptationLaw(**args)


# --- the robot with its operator ---------------------------------------------------------


def _robot(**kwargs):
    args = {'position': [0.0, 0.0], 'mass': 3.0, 'damping': 25.0, 'dt': 0.005,
            'operator': OperatorModel(stiffness=300.0, damping=15.0)}
    args.update(kwargs)
    return VirtualRobot(**args)


def test_closed_loop_matches_the_zoh_discretisation_of_the_linear_system():
    traj = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    mass, damping, k, b, dt = 3.0, 25.0, 300.0, 15.0, 0.005
    robot = _robot(intention=traj)
    robot.start_intention(0.0)
    # Per axis: state (v, x), input F; F_k = K (x_d - x_k) + B (v_d - v_k).
    a = np.array([[-damping / mass, 0.0], [1.0, 0.0]])
    bm = np.array([[1.0 / mass], [0.0]])
    ad, bd, *_ = cont2discrete((a, bm, np.eye(2), np.zeros((2, 1))), dt, method='zoh')
    state = np.zeros((2, 2))  # rows: axis; columns: v, x
    for k_step in range(300):
        t = k_step * dt
        force = k * (traj.position(t) - state[:, 1]) + b * (traj.velocity(t) - state[:, 0])
        state = state @ ad.T + force[:, None] @ bd.T
        robot.step()
        np.testing.assert_allclose(robot.force, force, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(robot.velocity, state[:, 0], atol=1e-12)
    np.testing.assert_allclose(robot.position, state[:, 1], atol=1e-12)
    assert robot.time == pytest.approx(300 * dt)


def test_reaction_delay_uses_the_state_seen_n_steps_ago():
    traj = plan([0.0], [0.2], 0.5)
    dt, delay_steps = 0.01, 7
    op = OperatorModel(stiffness=200.0, damping=10.0, delay=delay_steps * dt)
    robot = _robot(position=[0.0], dt=dt, operator=op, intention=traj)
    assert robot.delay_steps == delay_steps
    robot.start_intention(0.0)
    history = []
    for k in range(60):
        history.append((robot.position.copy(), robot.velocity.copy()))
        t = robot.time
        robot.step()
        seen_x, seen_v = history[k - delay_steps] if k >= delay_steps else ([0.0], [0.0])
        expected = 200.0 * (traj.position(t) - seen_x) + 10.0 * (traj.velocity(t) - seen_v)
        np.testing.assert_allclose(robot.force, expected, rtol=1e-12, atol=1e-12)


def test_operator_holds_the_start_until_the_intention_starts():
    traj = plan([0.0, 0.0], [0.3, 0.0], 1.0)
    robot = _robot(intention=traj)
    for _ in range(20):
        robot.step()
    assert np.all(robot.force == 0.0) and np.all(robot.velocity == 0.0)
    robot.start_intention()
    assert robot.intention_start == pytest.approx(20 * robot.dt)
    for _ in range(int(3.0 / robot.dt)):
        robot.step()
    # After the movement the operator holds the goal: the robot settles there.
    np.testing.assert_allclose(robot.position, [0.3, 0.0], atol=1e-4)


def test_noise_is_seeded_and_of_the_given_spread():
    op = OperatorModel(stiffness=0.0, damping=0.0, noise_std=2.0, seed=42)
    a, b = _robot(operator=op), _robot(operator=op)
    forces = []
    for _ in range(4000):
        a.step()
        b.step()
        np.testing.assert_array_equal(a.force, b.force)
        forces.append(a.force)
    forces = np.array(forces)
    expected = np.random.default_rng(42).normal(0.0, 2.0, (4000, 2))
    np.testing.assert_array_equal(forces, expected)
    other = _robot(operator=OperatorModel(0.0, 0.0, noise_std=2.0, seed=43)).step()
    assert not np.array_equal(other.force, forces[0])


def test_adaptive_robot_error_and_damping():
    traj = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    law = AdaptationLaw(gain=400.0, damping_min=5.0, damping_max=60.0, rate_max=100.0)
    robot = _robot(intention=traj, adaptation=law,
                   operator=OperatorModel(300.0, 15.0, delay=0.08))
    robot.start_intention(0.0)
    previous = robot.damping.copy()
    for _ in range(300):
        reference = traj.velocity(robot.time)
        velocity = robot.velocity.copy()
        damping = robot.damping.copy()
        robot.step(reference)
        np.testing.assert_array_equal(robot.error, reference - velocity)
        np.testing.assert_allclose(robot.damping, law.update(damping, robot.error, velocity,
                                                             robot.dt))
        assert np.all(np.abs(robot.damping - previous) <= 100.0 * robot.dt + 1e-12)
        previous = robot.damping.copy()
    assert np.all((robot.damping >= 5.0) & (robot.damping <= 60.0))
    assert not np.allclose(robot.damping, 25.0)


@pytest.mark.parametrize('kwargs,match', [
    ({'position': []}, 'position=\\[\\]: must have 1 to 3 finite coordinates'),
    ({'position': [0, 0, 0, 0]}, 'must have 1 to 3'),
    ({'mass': 0.0}, 'mass=\\[0.0, 0.0\\]: must be finite and > 0'),
    ({'damping': [1.0, -2.0]}, 'damping=\\[1.0, -2.0\\]: must be finite and >= 0'),
    ({'dt': 0.0}, 'dt=0.0: must be finite and > 0'),
    ({'operator': None}, 'operator=None: must be an OperatorModel'),
])
def test_robot_refuses_bad_parameters(kwargs, match):
    with pytest.raises(AdmittanceError, match=match):
        _robot(**kwargs)


@pytest.mark.parametrize('kwargs,match', [
    ({'stiffness': -1.0}, 'operator_stiffness=-1.0'),
    ({'delay': float('inf')}, 'reaction_delay=inf'),
    ({'noise_std': -0.5}, 'noise_std=-0.5'),
])
def test_operator_refuses_bad_parameters(kwargs, match):
    args = {'stiffness': 1.0, 'damping': 1.0, **kwargs}
    with pytest.raises(AdmittanceError, match=match):
        OperatorModel(**args)
