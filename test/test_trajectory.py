"""Tests of the planning core against the chapter and independent computations."""

from fractions import Fraction
import subprocess
import sys

from hypothesis import assume, example, given, HealthCheck, settings, strategies as st
from minjerk_ros.planning.errors import shown
from minjerk_ros.trajectory import plan, PlanningError, tau1_polynomial
import numpy as np
from numpy.polynomial import Polynomial
import pytest
from reference_solver import optimal_cost, solve_fixed

pytestmark = pytest.mark.filterwarnings('error')

# The chapter's four curved examples: goal, via point, t_f, printed tau_1.
CHAPTER_CURVED = [
    ((0.0, 0.3), (0.1, 0.2), 1.0, '0.553'),
    ((0.0, 0.4), (0.1, 0.1), 1.0, '0.4055'),
    ((0.3, 0.0), (0.2, 0.2), 1.0, '0.5245'),
    ((0.6, 0.0), (0.1, 0.3), 2.0, '0.4355'),
]


def left_right(traj, order):
    """
    Left and right limits of the order-th derivative at each via time.

    Evaluated from the public per-segment coefficients with numpy's own
    polynomial class, independently of Trajectory's evaluation code.
    """
    knots = traj.breakpoints
    left, right = [], []
    for k in range(len(knots) - 2):
        h_left, h_right = knots[k + 1] - knots[k], knots[k + 2] - knots[k + 1]
        left.append([Polynomial(traj.coefficients[k, :, d]).deriv(order)(1.0) / h_left ** order
                     if order else Polynomial(traj.coefficients[k, :, d])(1.0)
                     for d in range(traj.dim)])
        right.append([Polynomial(traj.coefficients[k + 1, :, d]).deriv(order)(0.0)
                      / h_right ** order if order else traj.coefficients[k + 1, 0, d]
                      for d in range(traj.dim)])
    return np.array(left), np.array(right)


# --- the chapter's numbers ----------------------------------------------------

@pytest.mark.parametrize('goal, via, duration, printed', CHAPTER_CURVED)
def test_chapter_curved_examples_give_the_printed_tau1(goal, via, duration, printed):
    traj = plan((0.0, 0.0), goal, duration, [via])
    tau1 = traj.via_times[0] / duration
    digits = len(printed.split('.')[1])
    assert f'{tau1:.{digits}f}' == printed
    np.testing.assert_allclose(traj.position(traj.via_times[0]), via, atol=1e-12)


def test_chapter_straight_example_peak_speed():
    traj = plan([0.0], [0.3], 1.0)
    assert traj.velocity(0.5)[0] == pytest.approx(0.5625, abs=1e-12)
    times = np.linspace(0.0, 1.0, 10001)
    speeds = traj.velocity(times)[:, 0]
    assert times[np.argmax(speeds)] == pytest.approx(0.5)
    assert speeds.max() == pytest.approx(0.5625, abs=1e-12)


@pytest.mark.parametrize('goal, via, duration, printed', CHAPTER_CURVED)
def test_tau1_is_a_root_of_the_chapter_polynomial_as_printed(goal, via, duration, printed):
    # Appendix 1's MATLAB expressions, literally (x0 = 0).
    xf, yf = goal
    x1, y1 = via

    def chapter_polynomial(t1):
        a2 = xf * (120 * t1**5 - 300 * t1**4 + 200 * t1**3) - 20 * x1
        a22 = yf * (120 * t1**5 - 300 * t1**4 + 200 * t1**3) - 20 * y1
        a1 = (xf * (300 * t1**5 - 1200 * t1**4 + 1600 * t1**3)
              + t1**2 * (-720 * xf + 120 * x1) - x1 * (300 * t1 - 200))
        a11 = (yf * (300 * t1**5 - 1200 * t1**4 + 1600 * t1**3)
               + t1**2 * (-720 * yf + 120 * y1) - y1 * (300 * t1 - 200))
        a3 = 60 * t1**7 - 210 * t1**6 + 240 * t1**5 - 90 * t1**4
        a4 = 60 * t1**3 - 30 * t1**2 - 30 * t1**4
        return a3 * a2 * a2 + a3 * a22 * a22 + t1**3 * a1 * a2 * a4 + t1**3 * a11 * a22 * a4

    tau1 = plan((0.0, 0.0), goal, duration, [via]).via_times[0] / duration
    slope = (chapter_polynomial(tau1 + 1e-6) - chapter_polynomial(tau1 - 1e-6)) / 2e-6
    assert abs(chapter_polynomial(tau1)) <= 1e-9 * abs(slope)
    # The module's reduced polynomial Q: P = -36000 tau^4 (tau - 1)^4 Q.
    reduced = Polynomial(tau1_polynomial((0.0, 0.0), goal, via))
    for tau in np.linspace(0.05, 0.95, 7):
        expected = -36000 * tau**4 * (tau - 1) ** 4 * reduced(tau)
        assert chapter_polynomial(tau) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize('goal, via, duration, printed', CHAPTER_CURVED)
def test_chapter_closed_form_with_corrected_eq_5_6(goal, via, duration, printed):
    # Eqs. 5.5-5.8 from an arbitrary start (A1 carries x0 as in eq. 5.7).
    # Eq. 5.6 as printed has tau_1^5 where t_f^5 belongs; with t_f^5 the
    # closed form matches the planner; the velocity is d/dt = (1/t_f) d/dtau.
    start = np.array([0.05, -0.1])
    traj = plan(start, start + goal, duration, [start + via])
    t1 = traj.via_times[0] / duration
    tf = duration
    tau = np.linspace(0.0, 1.0, 41)
    for axis in range(2):
        x0, xf, x1 = start[axis], start[axis] + goal[axis], start[axis] + via[axis]
        a1 = ((xf - x0) * (300 * t1**5 - 1200 * t1**4 + 1600 * t1**3)
              + t1**2 * (-720 * xf + 120 * x1 + 600 * x0) + (x0 - x1) * (300 * t1 - 200))
        a2 = (xf - x0) * (120 * t1**5 - 300 * t1**4 + 200 * t1**3) - 20 * (x1 - x0)
        c1 = a1 / (tf**5 * t1**2 * (1 - t1) ** 5)
        pi1 = a2 / (tf**5 * t1**5 * (1 - t1) ** 5)
        cubic = -10 * c1 + pi1 * (80 * t1**3 - 30 * t1**4 - 60 * t1**2)
        quartic = 15 * c1 + pi1 * (15 * t1**4 - 30 * t1**3 + 30 * t1)
        quintic = -6 * c1 - 6 * pi1
        minus = Polynomial([0, 0, 0, cubic, quartic, quintic]) * (tf**5 / 720) + x0
        jump = Polynomial([-t1, 1]) ** 5 * (pi1 * tf**5 / 120)
        position = np.where(tau <= t1, minus(tau), minus(tau) + jump(tau))
        velocity = np.where(tau <= t1, minus.deriv()(tau), minus.deriv()(tau)
                            + jump.deriv()(tau)) / tf
        np.testing.assert_allclose(traj.position(tau * tf)[:, axis], position, atol=1e-12)
        np.testing.assert_allclose(traj.velocity(tau * tf)[:, axis], velocity, atol=1e-11)
        # pi_1 is the jump of the fifth time derivative at t_1.
        left, right = left_right(traj, 5)
        assert right[0, axis] - left[0, axis] == pytest.approx(pi1, rel=1e-8)


def test_straight_velocity_is_eq_5_3_with_the_missing_factors():
    # Eq. 5.3 prints x_f (30 tau^4 - 60 tau^3 + 30 tau^2): correct only for x0 = 0
    # and t_f = 1 s. The derivative of eq. 5.2 is (x_f - x0)(...) / t_f.
    x0, xf, tf = 0.2, -0.4, 2.5
    traj = plan([x0], [xf], tf)
    tau = np.linspace(0.0, 1.0, 21)
    expected = (xf - x0) * (30 * tau**4 - 60 * tau**3 + 30 * tau**2) / tf
    np.testing.assert_allclose(traj.velocity(tau * tf)[:, 0], expected, atol=1e-13)
    position = x0 + (xf - x0) * (6 * tau**5 - 15 * tau**4 + 10 * tau**3)
    np.testing.assert_allclose(traj.position(tau * tf)[:, 0], position, atol=1e-13)


def test_segment_cost_matrix_from_exact_integration():
    # z = (p0, v0, a0, p1, v1, a1) on [0, 1]: quintic through z, then the
    # integral of its squared third derivative, all in exact rationals.
    from minjerk_ros.planning import fixed_times

    def quintic(z):
        p0, v0, a0, p1, v1, a1 = z
        c3 = 10 * (p1 - p0) - 6 * v0 - 4 * v1 - Fraction(3, 2) * a0 + Fraction(1, 2) * a1
        c4 = -15 * (p1 - p0) + 8 * v0 + 7 * v1 + Fraction(3, 2) * a0 - a1
        c5 = 6 * (p1 - p0) - 3 * v0 - 3 * v1 - Fraction(1, 2) * a0 + Fraction(1, 2) * a1
        return [p0, v0, a0 / 2, c3, c4, c5]

    def cost(z):
        c = quintic(z)
        jerk = [6 * c[3], 24 * c[4], 60 * c[5]]  # coefficients of 1, s, s^2
        return sum(jerk[i] * jerk[j] / Fraction(i + j + 1) for i in range(3) for j in range(3))

    unit = [[Fraction(int(i == k)) for i in range(6)] for k in range(6)]
    for k in range(6):
        for j in range(6):
            both = [a + b for a, b in zip(unit[k], unit[j])]
            entry = (cost(both) - cost(unit[k]) - cost(unit[j])) / 2
            assert fixed_times.SEGMENT_COST[k, j] == float(entry)
    # The quintic really meets its end states.
    z = [Fraction(v) for v in (1, -2, 3, 5, 7, -11)]
    poly = Polynomial([float(c) for c in quintic(z)])
    ends = [poly(0), poly.deriv()(0), poly.deriv(2)(0), poly(1), poly.deriv()(1),
            poly.deriv(2)(1)]
    np.testing.assert_allclose(ends, [float(v) for v in z], atol=1e-12)


# --- structure of every plan ------------------------------------------------

coordinate = st.floats(-2.0, 2.0, allow_nan=False)


@st.composite
def movements(draw, max_vias=3, moving=True, min_gap=0.05):
    dim = draw(st.integers(1, 3))
    n = draw(st.integers(0, max_vias))
    points = draw(st.lists(st.lists(coordinate, min_size=dim, max_size=dim),
                           min_size=n + 2, max_size=n + 2))
    points = np.array(points)
    # Keep the points apart: coinciding points are a different (rejected)
    # request, and nearly coinciding ones make the independent solver's
    # search ill-conditioned.
    gaps = np.linalg.norm(points[:, None] - points[None, :], axis=-1)
    gaps[0, -1] = gaps[-1, 0] = np.inf
    assume(np.all(gaps[np.triu_indices(n + 2, 1)] >= min_gap))
    duration = draw(st.floats(0.5, 3.0))
    v0 = a0 = None
    if moving and draw(st.booleans()):
        v0 = draw(st.lists(st.floats(-1.0, 1.0), min_size=dim, max_size=dim))
        a0 = draw(st.lists(st.floats(-3.0, 3.0), min_size=dim, max_size=dim))
    return points[0], points[-1], duration, points[1:-1], v0, a0


@settings(max_examples=120, deadline=None, derandomize=True)
@given(movements())
def test_boundary_conditions_passage_and_continuity(movement):
    start, goal, duration, vias, v0, a0 = movement
    traj = plan(start, goal, duration, vias, start_velocity=v0, start_acceleration=a0)
    scale = 1.0 + np.abs(np.vstack([start, goal, vias])).max()
    np.testing.assert_allclose(traj.position(0.0), start, atol=1e-12 * scale)
    np.testing.assert_allclose(traj.velocity(0.0), np.zeros_like(start) if v0 is None else v0,
                               atol=1e-10 * scale)
    np.testing.assert_allclose(traj.acceleration(0.0),
                               np.zeros_like(start) if a0 is None else a0, atol=1e-9 * scale)
    end = traj.breakpoints[-1]
    assert end == duration
    last = traj.coefficients[-1]
    np.testing.assert_allclose(last.sum(axis=0), goal, atol=1e-12 * scale)
    np.testing.assert_allclose(Polynomial(last[:, 0]).deriv()(1.0), 0.0, atol=1e-9 * scale)
    np.testing.assert_allclose(traj.velocity(duration), 0.0, atol=0)
    assert np.all(np.diff(traj.breakpoints) > 0)
    np.testing.assert_allclose(traj.position(traj.via_times), vias.reshape(-1, start.size),
                               atol=1e-12 * scale)
    samples = np.linspace(0.0, duration, 201)
    for order in range(5):
        left, right = left_right(traj, order)
        if left.size:
            # Relative to the size of this derivative over the whole movement.
            magnitude = np.abs(traj.derivative(samples, order)).max() + 1.0
            np.testing.assert_allclose(left, right, atol=1e-11 * magnitude)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(movements(max_vias=3))
def test_optimal_against_independent_solver(movement):
    start, goal, duration, vias, v0, a0 = movement
    traj = plan(start, goal, duration, vias, start_velocity=v0, start_acceleration=a0)
    # Same trajectory and cost at the planner's own passage times ...
    pieces, cost = solve_fixed(start, goal, vias, traj.via_times, duration, v0, a0)
    assert traj.cost() == pytest.approx(cost, rel=1e-9, abs=1e-12)
    times = np.linspace(0.0, duration, 37)
    for k, t0 in enumerate(traj.breakpoints[:-1]):
        inside = (times >= t0) & (times <= traj.breakpoints[k + 1])
        expected = np.array([[poly(t - t0) for poly in pieces[k]] for t in times[inside]])
        if inside.any():
            np.testing.assert_allclose(traj.position(times[inside]), expected, atol=1e-10)
    # ... and no passage times give less.
    if len(vias):
        best, _ = optimal_cost(start, goal, vias, duration, v0, a0)
        assert traj.cost() == pytest.approx(best, rel=1e-9)


@settings(max_examples=80, deadline=None, derandomize=True)
@given(movements(max_vias=3, min_gap=0.3))
def test_hamiltonian_condition_at_optimal_passage_times(movement):
    # Eq. 5.13 generalised: at each via point the jump pi of the fifth
    # derivative is orthogonal to the velocity. (Points kept well apart: with
    # nearly coinciding points the fifth derivative is huge and this product
    # is a difference of large numbers; optimality there is checked by
    # test_optimal_against_independent_solver.)
    start, goal, duration, vias, v0, a0 = movement
    traj = plan(start, goal, duration, vias, start_velocity=v0, start_acceleration=a0)
    left, right = left_right(traj, 5)
    velocity, _ = left_right(traj, 1)
    speed = np.abs(traj.velocity(np.linspace(0.0, duration, 201))).max()
    fifth = np.abs(np.concatenate([left, right])).max() if len(vias) else 0.0
    for i in range(len(vias)):
        jump = right[i] - left[i]
        assert abs(jump @ velocity[i]) <= 1e-6 * fifth * speed


@settings(max_examples=60, deadline=None, derandomize=True)
@given(movements(max_vias=2))
def test_derivatives_are_derivatives(movement):
    start, goal, duration, vias, v0, a0 = movement
    traj = plan(start, goal, duration, vias, start_velocity=v0, start_acceleration=a0)
    knots = traj.breakpoints
    step = 1e-5 * duration
    # Central differences inside segments, away from the knots.
    times = np.concatenate([np.linspace(a + 3 * step, b - 3 * step, 9)
                            for a, b in zip(knots[:-1], knots[1:]) if b - a > 10 * step])
    chain = [traj.position, traj.velocity, traj.acceleration, traj.jerk]
    for lower, upper in zip(chain[:-1], chain[1:]):
        estimate = (lower(times + step) - lower(times - step)) / (2 * step)
        exact = upper(times)
        # Error of the central difference ~ step^2 |f'''| / 6, bounded via the
        # values two derivatives further up the chain.
        tolerance = 1e-5 * (np.abs(exact).max() + 1.0) + 1e-6 * np.abs(lower(times)).max()
        np.testing.assert_allclose(estimate, exact, atol=tolerance)


@settings(max_examples=50, deadline=None, derandomize=True)
@given(movements(max_vias=3))
def test_cost_is_the_integral_of_squared_jerk(movement):
    start, goal, duration, vias, v0, a0 = movement
    traj = plan(start, goal, duration, vias, start_velocity=v0, start_acceleration=a0)
    # Gauss-Legendre with 3 nodes is exact for the degree-4 integrand.
    nodes, weights = np.polynomial.legendre.leggauss(3)
    total = 0.0
    for a, b in zip(traj.breakpoints[:-1], traj.breakpoints[1:]):
        t = 0.5 * (b - a) * nodes + 0.5 * (a + b)
        total += 0.5 * (b - a) * weights @ np.sum(traj.jerk(t) ** 2, axis=1)
    assert traj.cost() == pytest.approx(total, rel=1e-10)


def test_fixed_via_times_are_used():
    traj = plan([0, 0, 0], [1, 0, 0.5], 2.0, [[0.5, 0.5, 0], [0.8, 0.2, 0.3]],
                via_times=[0.5, 1.2])
    np.testing.assert_array_equal(traj.via_times, [0.5, 1.2])
    np.testing.assert_allclose(traj.position([0.5, 1.2]), [[0.5, 0.5, 0], [0.8, 0.2, 0.3]],
                               atol=1e-13)
    free = plan([0, 0, 0], [1, 0, 0.5], 2.0, [[0.5, 0.5, 0], [0.8, 0.2, 0.3]])
    assert free.cost() < traj.cost()


def test_replanning_from_a_moving_state_is_continuous():
    first = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    t = 0.37
    p, v, a = first.state(t)
    second = plan(p, [0.2, 0.1], 1.5, start_velocity=v, start_acceleration=a)
    for order in range(3):
        np.testing.assert_allclose(second.derivative(0.0, order), first.derivative(t, order),
                                   atol=1e-12)


def test_round_trip_through_a_via_point():
    traj = plan([0.1, 0.1], [0.1, 0.1], 1.0, [[0.3, 0.1]])
    assert traj.via_times[0] == pytest.approx(0.5)
    np.testing.assert_allclose(traj.position(1.0), [0.1, 0.1])


# --- evaluation contract ---------------------------------------------------------

def test_shapes_and_holding_outside_the_interval():
    traj = plan([0, 0, 0], [0.3, 0.2, 0.1], 2.0, [[0.2, 0.0, 0.1]],
                start_velocity=[0.1, 0, 0])
    assert traj.position(0.3).shape == (3,)
    assert traj.velocity([0.1, 0.2]).shape == (2, 3)
    assert traj.velocity(np.array([0.1])).shape == (1, 3)
    assert traj.position([]).shape == (0, 3)
    np.testing.assert_array_equal(traj.position(5.0), [0.3, 0.2, 0.1])
    for method in (traj.velocity, traj.acceleration, traj.jerk):
        np.testing.assert_array_equal(method(2.0 + 1e-9), [0.0, 0.0, 0.0])
    np.testing.assert_array_equal(traj.position(-1.0), traj.position(0.0))
    np.testing.assert_array_equal(traj.velocity(-1.0), traj.velocity(0.0))
    np.testing.assert_allclose(traj.velocity(0.0), [0.1, 0, 0], rtol=1e-15, atol=1e-15)
    assert traj.dim == 3 and traj.duration == 2.0


def test_trajectory_is_immutable_and_does_not_alias_inputs():
    goal = np.array([0.3, 0.0])
    traj = plan([0.0, 0.0], goal, 1.0)
    goal[0] = 99.0
    assert traj.goal[0] == 0.3
    for array in (traj.goal, traj.start, traj.via_times, traj.coefficients, traj.breakpoints):
        with pytest.raises(ValueError):
            array[...] = 0.0
    with pytest.raises(AttributeError):
        traj.duration = 3.0


def test_planning_core_imports_no_ros():
    code = ('import sys, minjerk_ros.trajectory\n'
            'bad = [m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "rcl_interfaces", "geometry_msgs", "std_srvs", "nav_msgs")]\n'
            'assert not bad, bad\n')
    subprocess.run([sys.executable, '-c', code], check=True)


# --- bad input --------------------------------------------------------------------

NAN, INF = float('nan'), float('inf')


@pytest.mark.parametrize('kwargs, match', [
    ({'start': [NAN, 0]}, r'start\[0\] is nan'),
    ({'goal': [0, INF]}, r'goal\[1\] is inf'),
    ({'goal': [0, -INF]}, r'goal\[1\] is -inf'),
    ({'via_points': [[0.1, NAN]]}, r'via_points\[0\]\[1\] is nan'),
    ({'start': []}, r'start must be a point with 1 to 3 coordinates'),
    ({'start': [0, 0, 0, 0], 'goal': [1, 1, 1, 1], 'via_points': ()}, r'1 to 3'),
    ({'start': [[0, 0]]}, r'start must be a point'),
    ({'start': 'ab'}, r'start must be numbers'),
    ({'start': [0.0, 1j]}, r'start must be real numbers'),
    # numpy would drop the imaginary parts of a complex array, with a warning only.
    ({'goal': np.array([0.0, 0.3 + 0.1j])}, r'goal must be real numbers'),
    ({'via_points': np.array([[0.1, 0.2j]])}, r'via_points must be real numbers'),
    ({'start_velocity': np.zeros(2, dtype=complex)}, r'start_velocity must be real numbers'),
    ({'goal': [0, 0.3, 0.1]}, r'goal has 3 coordinates but start has 2'),
    ({'via_points': [[0.1, 0.2, 0.3]]}, r'via_points must be a sequence of points with 2'),
    ({'via_points': [0.1, 0.2]}, r'shape \(n, 2\)'),
    ({'via_points': [[0.1, 0.2], [0.3]]}, r'via_points must be numbers'),
    ({'duration': 0.0}, r'duration must be finite and > 0'),
    ({'duration': -1.0}, r'duration must be finite and > 0'),
    ({'duration': NAN}, r'duration must be finite and > 0'),
    ({'duration': INF}, r'duration must be finite and > 0'),
    ({'duration': '1'}, r'duration must be a number'),
    ({'duration': True}, r'duration must be a number'),
    ({'duration': [1.0]}, r'duration must be a number'),
    ({'via_points': [[0.0, 0.0]]}, r'via_points\[0\] \[0.0, 0.0\] coincides with start'),
    ({'via_points': [[0.0, 0.3]]}, r'goal \[0.0, 0.3\] coincides with via_points\[0\]'),
    ({'via_points': [[0.1, 0.2], [0.2, 0.2], [0.1, 0.2]]},
     r'via_points\[2\] .* coincides with via_points\[0\]'),
    ({'via_times': [0.5, 0.6]}, r'one time per via point \(1\)'),
    ({'via_times': [0.0]}, r'strictly inside \(0, 1.0\)'),
    ({'via_times': [1.0]}, r'strictly inside'),
    ({'via_times': [NAN]}, r'via_times\[0\] is nan'),
    ({'via_points': [[0.1, 0.2], [0.2, 0.2]], 'via_times': [0.6, 0.4]},
     r'via_times must be strictly increasing'),
    ({'start_velocity': [0.1]}, r'start_velocity must have 2 components'),
    ({'start_acceleration': [0.0, NAN]}, r'start_acceleration\[1\] is nan'),
    ({'duration': 1e-80}, r'cannot be represented'),
    # A duration of a few ulps: passage times collapse onto the ends (one via point,
    # two, several: the closed form, the Python-float sweep, the pivoted one).
    ({'duration': 5e-324}, r'cannot be represented'),
    ({'duration': 5e-324, 'via_points': [[0.1, 0.2], [0.0, 0.1]]}, r'cannot be represented'),
    ({'duration': 5e-324, 'via_points': [[0.1, 0.2], [0.0, 0.1], [0.2, 0.0], [0.3, 0.1]]},
     r'cannot be represented'),
    # Extents whose power-of-two scale is past the largest double (2**1024).
    ({'goal': [1e308, 0.3], 'via_points': []}, r'cannot be represented'),
    ({'goal': [0.0, 0.3], 'via_points': [[1.7e308, -1.7e308]]}, r'cannot be represented'),
    ({'goal': [0.0, 0.3], 'start_velocity': [1e308, 0.0]}, r'cannot be represented'),
])
def test_bad_input_raises_planning_error(kwargs, match):
    arguments = {'start': [0.0, 0.0], 'goal': [0.0, 0.3], 'duration': 1.0,
                 'via_points': [[0.1, 0.2]]}
    arguments.update(kwargs)
    with pytest.raises(PlanningError, match=match):
        plan(arguments.pop('start'), arguments.pop('goal'), arguments.pop('duration'),
             arguments.pop('via_points'), **arguments)


_MANY = np.linspace(0.0, 1.0, 10002)[1:-1]


@pytest.mark.parametrize('kwargs, rule', [
    ({'via_points': np.column_stack([_MANY, _MANY])}, 'via_points has 10000 points'),
    ({'via_points': [[float(x), 0.1] for x in _MANY] + [[0.2, 'x']]},
     'via_points must be numbers'),
    ({'via_points': [[float(x), 0.1] for x in _MANY] + [[0.2]]}, 'via_points must be numbers'),
    ({'via_times': _MANY}, 'via_times must hold one time per via point (1)'),
    ({'via_points': [[0.05 + 0.9 * k / 99, 0.1] for k in range(100)],
      'via_times': np.linspace(0.5, 0.99, 100)[::-1]}, 'via_times must be strictly increasing'),
    ({'via_points': [[0.05 + 0.9 * k / 99, 0.1] for k in range(100)],
      'via_times': np.linspace(0.0, 0.99, 100)}, 'via_times must lie strictly inside'),
    ({'via_points': [[0.05 + 0.9 * k / 99, 0.1] for k in range(100)],
      'via_times': np.concatenate([[0.1, 0.1 + 1e-8], np.linspace(0.2, 0.9, 98)])},
     'via_times must leave every segment at least 1e-06'),
    ({'start': [0.0] * 10000}, 'start must be a point with 1 to 3 coordinates'),
    ({'start_velocity': list(_MANY)}, 'start_velocity must have 2 components'),
    ({'duration': 'x' * 10000}, 'duration must be a number of seconds'),
])
def test_refusals_of_huge_requests_state_the_rule_first_in_a_few_hundred_characters(
        kwargs, rule):
    arguments = {'start': [0.0, 0.0], 'goal': [1.0, 0.3], 'duration': 1.0,
                 'via_points': [[0.1, 0.2]]}
    arguments.update(kwargs)
    with pytest.raises(PlanningError) as refusal:
        plan(arguments.pop('start'), arguments.pop('goal'), arguments.pop('duration'),
             arguments.pop('via_points'), **arguments)
    message = str(refusal.value)
    assert message.startswith(rule)
    assert len(message) <= 400, message


def test_shown_values_are_bounded_and_keep_both_ends():
    assert shown([0.5, 1.5]) == '[0.5, 1.5]'
    assert shown(np.arange(10.0)) == '[0.0, 1.0, 2.0, ..., 8.0, 9.0] (10 items)'
    assert shown((1,)) == '(1,)'
    deep = []
    for _ in range(2000):   # nested deeper than the interpreter's recursion limit
        deep = [deep]
    assert len(shown(deep)) < 40
    assert len(shown('y' * 100000)) <= 160
    assert len(shown([['z' * 1000] * 3] * 3)) <= 200


def test_planning_error_is_a_value_error():
    assert issubclass(PlanningError, ValueError)


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=4),
       st.lists(st.floats(allow_nan=True, allow_infinity=True), min_size=0, max_size=4),
       st.floats(allow_nan=True, allow_infinity=True),
       st.lists(st.lists(st.floats(-1e6, 1e6), min_size=0, max_size=3), max_size=3))
def test_any_input_plans_or_raises_planning_error(start, goal, duration, vias):
    try:
        traj = plan(start, goal, duration, vias)
    except PlanningError:
        return
    samples = traj.position(np.linspace(0.0, traj.duration, 11))
    assert np.all(np.isfinite(samples))


@settings(max_examples=40, deadline=None, derandomize=True)
@given(movements(max_vias=1, min_gap=0.2))
def test_tau1_polynomial_roots_are_the_stationary_passage_times(movement):
    # For one via point the planner takes tau_1 from the roots of
    # tau1_polynomial, for any start state: each root must be a stationary
    # point of the independently computed cost, and nothing else may be.
    start, goal, duration, vias, v0, a0 = movement
    assume(len(vias) == 1)
    coefficients = tau1_polynomial(start, goal, vias[0], v0, a0, duration)
    # Negligible leading coefficients (goal almost at the start) would make
    # numpy's companion-matrix roots inaccurate.
    significant = np.flatnonzero(np.abs(coefficients) > 1e-12 * np.abs(coefficients).max())
    roots = Polynomial(coefficients[:significant[-1] + 1]).roots()
    roots = np.sort(roots[np.abs(roots.imag) < 1e-9].real)
    roots = roots[(roots > 0) & (roots < 1)]
    assert roots.size >= 1

    def cost(tau):
        return solve_fixed(start, goal, vias, [tau * duration], duration, v0, a0)[1]

    taus = np.linspace(0.002, 0.998, 200)
    costs = np.array([cost(tau) for tau in taus])
    # Sign changes of the cost's slope on the grid bracket stationary points.
    slope_changes = np.flatnonzero(np.diff(np.sign(np.diff(costs))))
    for root in roots:
        step = 1e-5
        slope = (cost(root + step) - cost(root - step)) / (2 * step)
        assert abs(slope) <= 1e-5 * (abs(cost(root)) / min(root, 1 - root))
    assert len(slope_changes) <= len(roots)
    # The grid's least cost, then a grid 10 times finer around it.
    coarse = taus[np.argmin(costs)]
    fine = np.clip(coarse + np.linspace(-0.005, 0.005, 21), 0.001, 0.999)
    best = fine[np.argmin([cost(tau) for tau in fine])]
    traj = plan(start, goal, duration, vias, start_velocity=v0, start_acceleration=a0)
    assert abs(traj.via_times[0] / duration - best) <= 0.0005 + 1e-9


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 3).flatmap(lambda dim: st.tuples(
    *[st.lists(st.floats(-1e300, 1e300), min_size=dim, max_size=dim) for _ in range(5)])),
    st.floats(1e-6, 1e300), st.integers(0, 3))
# Jerk and snap coefficients near the largest doubles overflow unless divided by the
# segment length first (curve.py divides first there).
@example(points=([0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 5.472299808918483e+144],
                 [0.0, 0.0]), duration=7.399412064093455e+80, vias=0)
def test_extreme_magnitudes_plan_or_raise_planning_error(points, duration, vias):
    # Whatever the magnitudes: a finite trajectory or a PlanningError (never a
    # numpy error or warning, never an inf or nan in the result).
    start, goal, *rest = points
    try:
        traj = plan(start, goal, duration, rest[:vias], start_velocity=rest[-1],
                    start_acceleration=rest[-2])
    except PlanningError:
        return
    samples = traj.velocity(np.linspace(0.0, traj.duration, 11))
    assert np.all(np.isfinite(samples)) and np.isfinite(traj.cost())


@pytest.mark.parametrize('layout', ['random', 'on a line', 'on a circle'])
def test_coinciding_via_points_among_many_are_refused(layout):
    # plan() looks for close pairs along one direction first and checks all
    # pairs only where two projections are that close: a close pair is
    # found wherever the points lie, and distinct ones pass.
    rng = np.random.default_rng(41)
    if layout == 'random':
        vias = rng.uniform(-1.0, 1.0, (60, 2))
    elif layout == 'on a line':   # perpendicular to any direction in turn
        vias = np.stack([np.full(60, 0.5), np.linspace(-1.0, 1.0, 60)], axis=1)
    else:
        angles = np.linspace(0.0, 2.0 * np.pi, 60, endpoint=False)
        vias = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    times = np.linspace(0.0, 2.0, 62)[1:-1]
    assert plan([0.0, 0.0], [0.0, 0.0], 2.0, vias, via_times=times).cost() > 0.0
    vias[41] = vias[13] + [4e-10, -3e-10]
    match = r'via_points\[41\] .* coincides with via_points\[13\]'
    with pytest.raises(PlanningError, match=match):
        plan([0.0, 0.0], [0.0, 0.0], 2.0, vias, via_times=times)
