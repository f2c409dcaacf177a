"""Trajectory evaluation and exact peaks against independent evaluations."""

import math

from minjerk_ros.planning import curve
from minjerk_ros.trajectory import plan
import numpy as np
import pytest
from scipy.interpolate import BPoly, PPoly
from scipy.optimize import minimize_scalar


def previous_evaluate(traj, t, order):
    """Evaluate by Horner's rule in s, per call: an independent evaluation to compare with."""
    knots, coefficients = traj.breakpoints, traj.coefficients
    steps = knots[1:] - knots[:-1]
    times = np.atleast_1d(np.asarray(t, dtype=float))
    segment = np.clip(np.searchsorted(knots, times, side='right') - 1, 0, len(steps) - 1)
    step = steps[segment]
    local = np.clip((times - knots[segment]) / step, 0.0, 1.0)
    powers = np.arange(6 - order)
    falling = np.ones(6 - order)
    for i in range(order):
        falling = falling * (powers + order - i)
    c = coefficients[segment, order:, :] * falling[None, :, None]
    result = c[:, -1, :]
    for j in range(c.shape[1] - 2, -1, -1):
        result = result * local[:, None] + c[:, j, :]
    result = result / step[:, None] ** order
    after = times >= knots[-1]
    result[after] = traj.goal if order == 0 else 0.0
    return result[0] if np.ndim(t) == 0 else result


def ppoly(traj):
    """Return scipy's PPoly of the trajectory (local powers of t - breakpoint)."""
    steps = np.diff(traj.breakpoints)
    c = np.empty((6,) + traj.coefficients.shape[::2])
    for j in range(6):
        c[5 - j] = traj.coefficients[:, j, :] / steps[:, None] ** j
    return PPoly(c, traj.breakpoints)


def bpoly(traj):
    """Return BPoly.from_derivatives through the knot states read off the coefficients."""
    knots, coefficients = traj.breakpoints, traj.coefficients
    steps = np.diff(knots)
    states = [np.stack([c[0], c[1] / h, 2.0 * c[2] / h ** 2])
              for c, h in zip(coefficients, steps)]
    states.append(np.stack([traj.goal, np.zeros(traj.dim), np.zeros(traj.dim)]))
    return [BPoly.from_derivatives(knots, [s[:, axis] for s in states])
            for axis in range(traj.dim)]


def movements():
    """Return deterministic test movements: dims 1-3, 0-3 via points, rest or moving start."""
    rng = np.random.default_rng(20261214)
    result = []
    for dim in (1, 2, 3):
        for vias in (0, 1, 3):
            for moving in (False, True):
                kwargs = {}
                if moving:
                    kwargs = {'start_velocity': rng.uniform(-0.5, 0.5, dim),
                              'start_acceleration': rng.uniform(-2.0, 2.0, dim)}
                result.append(plan(rng.uniform(-0.5, 0.5, dim), rng.uniform(-0.5, 0.5, dim),
                                   float(rng.uniform(0.4, 3.0)),
                                   rng.uniform(-0.5, 0.5, (vias, dim)), **kwargs))
    result.append(plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]]))      # the chapter's
    result.append(plan([0.1], [0.2], 0.05, [[0.15]]))                    # short
    result.append(plan([0.0, 0.0, 0.0], [1.0, 2.0, 3.0], 600.0))         # long
    return result


MOVEMENTS = movements()
IDS = [repr(t) for t in MOVEMENTS]


def times_of(traj):
    """Return test times: a grid, the knots, just around them, before 0 and after the end."""
    knots = traj.breakpoints
    end = traj.duration
    return np.concatenate([np.linspace(0.0, end, 97), knots,
                           np.nextafter(knots, -np.inf), np.nextafter(knots, np.inf),
                           [-1.0, -1e-300, end * (1 + 1e-12), end + 5.0, 1e300, np.inf,
                            -np.inf]])


def assert_close(actual, expected, magnitude, rtol=1e-12):
    """Equal to round-off: within rtol of the derivative's magnitude over the movement."""
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * magnitude)


def magnitude(traj, order):
    return np.abs(previous_evaluate(traj, np.linspace(0.0, traj.duration, 401), order)).max() \
        + np.abs(previous_evaluate(traj, np.nextafter(traj.duration, 0.0), order)).max() \
        + 1e-300


# --- evaluation ------------------------------------------------------------------

@pytest.mark.parametrize('traj', MOVEMENTS, ids=IDS)
def test_every_order_matches_the_previous_implementation(traj):
    t = times_of(traj)
    for order in range(6):
        scale = magnitude(traj, order)
        expected = previous_evaluate(traj, t, order)
        assert_close(traj.derivative(t, order), expected, scale)
        assert_close(traj.derivative(list(t), order), expected, scale)
        for i in range(0, len(t), 7):
            assert_close(traj.derivative(float(t[i]), order), expected[i], scale)
            assert_close(traj.derivative(t[i], order), expected[i], scale)        # np.float64
            assert_close(traj.derivative(np.array(t[i]), order), expected[i], scale)  # 0-d
    named = (traj.position, traj.velocity, traj.acceleration, traj.jerk)
    for order, method in enumerate(named):
        np.testing.assert_array_equal(method(t), traj.derivative(t, order))


@pytest.mark.parametrize('traj', MOVEMENTS, ids=IDS)
def test_every_order_matches_scipy_ppoly_and_bpoly_from_the_knot_states(traj):
    end = traj.duration
    t = times_of(traj)
    inside = t[(t >= 0.0) & (t < end)]
    poly = ppoly(traj)
    hermite = bpoly(traj)
    for order in range(6):
        scale = magnitude(traj, order)
        ours = traj.derivative(inside, order)
        assert_close(ours, poly(inside, nu=order), scale)
        if order <= 4:
            # Rebuilt from positions, velocities and accelerations alone;
            # the fifth derivative (which jumps at via points) is left out.
            # Relative to the magnitude of the order, the rebuild's own
            # round-off grows with the order (1e-12 up to the jerk).
            expected = np.stack([h(inside, nu=order) for h in hermite], axis=1)
            assert_close(ours, expected, scale, rtol=1e-12 if order <= 3 else 1e-11)
    # Before 0: the start state; from the end on: the goal at rest.
    for order in range(6):
        np.testing.assert_array_equal(traj.derivative([-3.0, -1e-9], order),
                                      [traj.derivative(0.0, order)] * 2)
        expected = traj.goal if order == 0 else np.zeros(traj.dim)
        np.testing.assert_array_equal(traj.derivative([end, end + 1.0, np.inf], order),
                                      [expected] * 3)
        np.testing.assert_array_equal(traj.derivative(end, order), expected)
    assert_close(traj.position(0.0), traj.start, np.abs(traj.start).max() + 1.0, 1e-14)
    assert_close(traj.velocity(0.0), traj.start_velocity, magnitude(traj, 1))
    assert_close(traj.acceleration(0.0), traj.start_acceleration, magnitude(traj, 2))


@pytest.mark.parametrize('traj', MOVEMENTS, ids=IDS)
def test_one_time_and_array_paths_are_bit_identical(traj):
    t = times_of(traj)
    arrays = [traj.derivative(t, order) for order in range(6)]
    sample_p, sample_v = traj.sample(t)
    state = traj.state(t)
    np.testing.assert_array_equal(sample_p, arrays[0])
    np.testing.assert_array_equal(sample_v, arrays[1])
    for k in range(3):
        np.testing.assert_array_equal(state[k], arrays[k])
    for i, time in enumerate(t):
        p, v = traj.sample(float(time))
        assert type(p) is tuple and type(v) is tuple and len(p) == len(v) == traj.dim
        assert all(type(x) is float for x in p + v)
        assert p == tuple(arrays[0][i]) or np.isnan(time)
        assert v == tuple(arrays[1][i]) or np.isnan(time)
        assert traj.state_at(time) == (p, v, tuple(arrays[2][i]))
        assert traj.sample(np.array(time)) == (p, v)
        for order in range(6):
            np.testing.assert_array_equal(traj.derivative(time, order), arrays[order][i])
        one = traj.state(float(time))
        for k in range(3):
            np.testing.assert_array_equal(one[k], arrays[k][i])


@pytest.mark.parametrize('traj', [MOVEMENTS[0], MOVEMENTS[5], MOVEMENTS[17]], ids=repr)
def test_every_array_gather_agrees(traj, monkeypatch):
    # Sorted times take runs of columns, unsorted ones a one-hot product, or
    # take() above _ONE_HOT_LIMIT: all three give the same bits.
    t = np.linspace(-0.2, traj.duration + 0.2, 5001)
    order = np.random.default_rng(4).permutation(t.size)
    runs = [traj.derivative(t, k) for k in range(6)]
    for limit in (curve._ONE_HOT_LIMIT, 0):
        monkeypatch.setattr(curve, '_ONE_HOT_LIMIT', limit)
        for k in range(6):
            np.testing.assert_array_equal(traj.derivative(t[order], k), runs[k][order])
        p, v = traj.sample(t[order])
        np.testing.assert_array_equal(p, runs[0][order])
        np.testing.assert_array_equal(v, runs[1][order])
    # A sorted grid inside [0, duration] (no clamping) and times repeated.
    inside = np.repeat(np.linspace(0.0, traj.duration, 301), 2)
    np.testing.assert_array_equal(traj.velocity(inside), previous_velocity_bits(traj, inside))


def previous_velocity_bits(traj, t):
    """Return the velocities of an unsorted evaluation, put back in order."""
    order = np.arange(t.size)[::-1]
    return traj.velocity(t[order])[::-1]


def test_shapes_nan_and_bad_times():
    traj = plan([0.0, 0.0, 0.0], [0.3, 0.2, 0.1], 2.0, [[0.2, 0.0, 0.1]])
    assert traj.position(0.3).shape == (3,)
    assert traj.position([]).shape == (0, 3)
    assert traj.sample(np.array([]))[0].shape == (0, 3)
    assert traj.state([0.1, 0.2])[2].shape == (2, 3)
    assert traj.state(np.array(0.1))[0].shape == (3,)
    assert traj.position(1).tolist() == traj.position(1.0).tolist()
    assert traj.position(np.float32(0.25)).shape == (3,)
    assert traj.position(np.float32(0.25)).tolist() == traj.position(0.25).tolist()
    assert traj.state(np.float32(0.25))[1].shape == (3,)
    assert np.isnan(traj.position(np.nan)).all()
    assert np.isnan(traj.velocity([0.5, np.nan])[1]).all()
    assert all(math.isnan(x) for x in traj.sample(math.nan)[1])
    with pytest.raises(ValueError, match='1-D array'):
        traj.position([[0.1, 0.2]])
    with pytest.raises(ValueError, match='order must be'):
        traj.derivative(0.1, 6)


def test_results_are_new_arrays():
    traj = MOVEMENTS[3]
    first = traj.position([0.1, 0.2])
    first[...] = 99.0
    assert not (traj.position([0.1, 0.2]) == 99.0).any()
    value = traj.position(0.1)
    value[...] = 99.0
    assert not (traj.position(0.1) == 99.0).any()


# --- exact peaks -------------------------------------------------------------------

def left_limit_norms(traj, t, order):
    """Norms at t, and at the end the value reached from the left (the last segment's end)."""
    norms = np.linalg.norm(traj.derivative(t, order), axis=1)
    c = traj.coefficients[-1, order:, :]
    falling = np.array([math.perm(j, order) for j in range(order, 6)], dtype=float)
    end_value = (c * falling[:, None]).sum(axis=0) / np.diff(traj.breakpoints)[-1] ** order
    return np.append(norms, np.linalg.norm(end_value))


@pytest.mark.parametrize('traj', MOVEMENTS, ids=IDS)
def test_peaks_bound_a_dense_evaluation_tightly(traj):
    t = np.linspace(0.0, traj.duration, 200001)
    for order in range(1, 6):
        value, when = traj.peak(order)
        dense = left_limit_norms(traj, t, order)
        assert dense.max() <= value * (1.0 + 1e-12)
        # Sampling 1/200000 of the duration misses the maximum by at most
        # about |second derivative of the norm| * spacing^2 / 8.
        assert dense.max() >= value * (1.0 - 1e-7)
        assert 0.0 <= when <= traj.duration
    assert traj.peak_speed() == traj.peak(1)[0]
    assert traj.peak_acceleration() == traj.peak(2)[0]


@pytest.mark.parametrize('traj', MOVEMENTS, ids=IDS)
def test_peaks_match_a_bounded_optimiser_per_segment(traj):
    knots = traj.breakpoints
    for order in (1, 2):
        value, when = traj.peak(order)
        best = 0.0
        for a, b in zip(knots[:-1], knots[1:]):
            # The segment's own polynomial, without the rest convention at its end.
            piece = ppoly(traj).derivative(order)

            def negative(t):
                return -np.linalg.norm(piece(min(max(t, a), b)))
            edges = np.linspace(a, b, 9)
            for lo, hi in zip(edges[:-1], edges[1:]):
                result = minimize_scalar(negative, bounds=(lo, hi), method='bounded',
                                         options={'xatol': 1e-12 * (b - a)})
                best = max(best, -result.fun, -negative(lo), -negative(hi))
        assert value == pytest.approx(best, rel=1e-10)
        # The time given is where the value is reached.
        reached = np.linalg.norm(ppoly(traj).derivative(order)(when))
        assert reached == pytest.approx(value, rel=1e-10)


def test_peaks_of_the_straight_movement_are_the_closed_forms():
    # x = p0 + D (10 s^3 - 15 s^4 + 6 s^5): |v| peaks at s = 1/2 with 15/8 D/T,
    # |a| at s = 1/2 - sqrt(3)/6 with 10 sqrt(3)/3 D/T^2.
    distance, duration = math.hypot(0.3, 0.4), 1.7
    traj = plan([0.1, 0.1], [0.4, 0.5], duration)
    speed, when = traj.peak(1)
    assert speed == pytest.approx(15.0 / 8.0 * distance / duration, rel=1e-14)
    assert when == pytest.approx(duration / 2.0, rel=1e-9)
    acceleration, when = traj.peak(2)
    assert acceleration == pytest.approx(10.0 * math.sqrt(3.0) / 3.0 * distance / duration ** 2,
                                         rel=1e-14)
    assert when == pytest.approx(duration * (0.5 - math.sqrt(3.0) / 6.0), rel=1e-9)


def test_peak_of_a_quartic_stop_and_of_no_movement():
    # A stop is a quartic: the quintic's top coefficient is round-off, so the
    # squared speed's top coefficients are trimmed before the roots are found.
    p, v, a, duration = np.array([0.1, 0.0]), np.array([0.6, -0.2]), np.array([2.0, 1.0]), 0.4
    goal = p + v * duration / 2 + a * duration ** 2 / 12
    traj = plan(p, goal, duration, start_velocity=v, start_acceleration=a)
    t = np.linspace(0.0, duration, 400001)
    for order in (1, 2, 3):
        value, _ = traj.peak(order)
        dense = left_limit_norms(traj, t, order).max()
        assert dense <= value * (1 + 1e-12) and dense >= value * (1 - 1e-8)
    still = plan([0.2, 0.2], [0.2, 0.2], 1.0)
    assert still.peak(1) == (0.0, 0.0) and still.peak(2)[0] == 0.0


def test_peaks_are_cached_and_orders_checked():
    traj = MOVEMENTS[4]
    assert traj.peak(1) is traj.peak(1)
    with pytest.raises(ValueError, match='order must be'):
        traj.peak(7)


@pytest.mark.parametrize('reverse', [False, True])
def test_tied_peaks_give_the_first_instant_whatever_the_root_order(reverse, monkeypatch):
    # The two acceleration peaks of a straight movement (s = 1/2 -+ sqrt(3)/6)
    # have equal values up to round-off; the root finder's order of the
    # candidates (which differs between CPUs) must not choose between them.
    from minjerk_ros.planning import curve
    real = curve._real_parts_of_roots

    def ordered(slope):
        roots = np.sort(real(slope), axis=1)
        return roots[:, ::-1] if reverse else roots
    monkeypatch.setattr(curve, '_real_parts_of_roots', ordered)
    for duration in (0.3, 1.0, 1.7, 12.5):
        traj = plan([0.1, 0.1, -0.2], [0.4, 0.5, 0.3], duration)
        _, when = traj.peak(2)
        assert when == pytest.approx(duration * (0.5 - math.sqrt(3.0) / 6.0), rel=1e-9)
        # Jerk: 60 D (1 - 6 s + 6 s^2) / T^3 peaks at both ends; the first is t = 0.
        assert traj.peak(3)[1] == 0.0
