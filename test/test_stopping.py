"""
stopping.plan_stop: never faster, never backwards, within the limits, least travel.

Every stop is checked independently of the closed form in ``stopping``: its
velocity is interpolated from the Trajectory itself (a polynomial of degree 4
per axis, from five samples) to find the exact extrema of the speed and of
``v(t) . v0``, which are evaluated together with 2001 evenly spaced times;
the family of stops it is the least-travel member of is rebuilt from the
boundary conditions by a linear solve and searched by brute force.
"""

import math
import re

from hypothesis import event, given, settings, strategies as st
from hypothesis.errors import InvalidArgument
from minjerk_ros.planning.stopping import braking, peak_factor, plan_stop, Stop
from minjerk_ros.planning.timegrid import ceil_nanoseconds, nanoseconds, seconds
from minjerk_ros.trajectory import plan, PlanningError
import numpy as np
from numpy.polynomial import polynomial as poly
import pytest

SAMPLES = 2001
SPEED_TOLERANCE = 1e-12
MOVEMENT = plan([0.0], [1.0], 2.0)   # the 1 m / 2 s movement
DEFAULTS = {'max_velocity': 1.0, 'max_acceleration': 6.0}   # config/minjerk.yaml


# --- the independent check ---------------------------------------------------

def _event(text):
    """Count ``text`` in Hypothesis' statistics (outside a Hypothesis test: nothing)."""
    try:
        event(text)
    except InvalidArgument:
        pass


def _velocity_polynomials(trajectory):
    """Return per axis the velocity's coefficients in u = t / T (degree 4, exact)."""
    nodes = 0.5 - 0.5 * np.cos(np.pi * (np.arange(5) + 0.5) / 5)
    values = trajectory.velocity(nodes * trajectory.duration)
    return [poly.polyfit(nodes, values[:, axis], 4) for axis in range(trajectory.dim)]


def _roots_in_unit(coefficients):
    coefficients = np.trim_zeros(np.asarray(coefficients), 'b')
    if len(coefficients) < 2:
        return np.empty(0)
    roots = poly.polyroots(coefficients)
    real = roots[np.abs(roots.imag) <= 1e-9].real
    return real[(real >= 0.0) & (real <= 1.0)]


def _check_times(trajectory, v0):
    """Return times: 2001 evenly spaced ones and the extrema of |v|^2 and v . v0."""
    polys = _velocity_polynomials(trajectory)
    speed_slope = sum(np.convolve(c, poly.polyder(c)) for c in polys)
    along_slope = sum(poly.polyder(c) * x for c, x in zip(polys, v0))
    u = np.concatenate([np.linspace(0.0, 1.0, SAMPLES), _roots_in_unit(speed_slope),
                        _roots_in_unit(along_slope)])
    return np.sort(u) * trajectory.duration


def _family(speed, duration, ks, qs=None):
    """
    Return (velocity coefficients, travel) of the quartic stops a0 = (-k e + q f) speed / T.

    The velocity is the cubic with v(0) = speed e, v'(0) = a0 and v(T) = v'(T)
    = 0, solved here from those conditions; coefficients have shape
    (members, 4, 2) (powers of t, components along e and f).
    """
    ks = np.asarray(ks, dtype=float)
    qs = np.zeros_like(ks) if qs is None else np.asarray(qs, dtype=float)
    t = duration
    conditions = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0],
                           [1.0, t, t * t, t ** 3], [0.0, 1.0, 2.0 * t, 3.0 * t * t]])
    rhs = np.zeros((4, 2 * len(ks)))
    rhs[0, 0::2] = speed
    rhs[1, 0::2] = -ks * speed / t
    rhs[1, 1::2] = qs * speed / t
    coefficients = np.linalg.solve(conditions, rhs).reshape(4, len(ks), 2).transpose(1, 0, 2)
    travel_vector = np.einsum('mjc,j->mc', coefficients,
                              t ** np.arange(1, 5) / np.arange(1, 5))
    return coefficients, np.hypot(travel_vector[:, 0], travel_vector[:, 1])


def _admissible(coefficients, speed, duration, max_acceleration, samples=SAMPLES):
    """Return which family members never speed up, never turn back and keep within max_a."""
    t = np.linspace(0.0, duration, samples)
    powers = t[:, None] ** np.arange(4)
    velocity = np.einsum('tj,mjc->mtc', powers, coefficients)
    slope = np.einsum('tj,mjc->mtc', powers[:, :3] * np.arange(1, 4), coefficients[:, 1:])
    ok = (np.hypot(velocity[..., 0], velocity[..., 1]).max(axis=1)
          <= speed * (1.0 + SPEED_TOLERANCE))
    ok &= velocity[..., 0].min(axis=1) >= -1e-12 * speed
    # Exactly along e. v_e(T) = v_e'(T) = 0, so v_e(t) = (T - t)^2 l(t) with l
    # linear: it never turns back when l(T) = c2 + 3 T c3 >= 0 (a reversal
    # just before T is too small for samples to see). And it does not speed
    # up at once when v_e'(0) = c1 <= 0.
    c1, c2, c3 = (coefficients[:, j, 0] for j in (1, 2, 3))
    ok &= c2 + 3.0 * duration * c3 >= -1e-9 * speed / duration ** 2
    ok &= c1 <= 1e-12 * speed / duration
    # The peak of v_e': the ends and the vertex of the quadratic.
    with np.errstate(divide='ignore', invalid='ignore'):
        vertex = np.clip(np.where(c3 != 0.0, -c2 / (3.0 * c3), 0.0), 0.0, duration)
    along = np.maximum.reduce([np.abs(c1), np.abs(c1 + 2 * c2 * duration + 3 * c3 * duration ** 2),
                               np.abs(c1 + 2 * c2 * vertex + 3 * c3 * vertex ** 2)])
    if max_acceleration:
        ok &= along <= max_acceleration
        ok &= np.hypot(slope[..., 0], slope[..., 1]).max(axis=1) <= max_acceleration
    return ok


def _least_braking_time(speed, max_acceleration):
    """Return (least k, T): T * max_a / speed = min over the family at T = 1 (brute force)."""
    ks = np.linspace(0.0, 3.0, 3001)
    coefficients, _ = _family(1.0, 1.0, ks)
    t = np.linspace(0.0, 1.0, SAMPLES)
    slope = np.einsum('tj,mj->mt', t[:, None] ** np.arange(3) * np.arange(1, 4),
                      coefficients[:, 1:, 0])
    peaks = np.abs(slope).max(axis=1)
    best = int(np.argmin(peaks))
    return ks[best], peaks[best] * speed / max_acceleration


def check_stop(p, v, a, stop_duration, max_velocity, max_acceleration):
    """Plan the stop and check it independently; return the Stop."""
    result = plan_stop(p, v, a, stop_duration, max_velocity, max_acceleration)
    assert isinstance(result, Stop)
    trajectory, note, reason = result
    v0 = np.asarray(v, dtype=float)
    speed = float(np.linalg.norm(v0))
    duration = trajectory.duration
    # The goal's coordinates' resolution (m).
    resolution = 2.0 * np.spacing(np.abs(p).max() + speed * duration)
    # plan_stop keeps this much below max_acceleration (round-off and the resolution).
    guarded = max_acceleration * (1.0 - 1e-11) - 8.0 * resolution / duration ** 2
    # On whole nanoseconds, never shorter than asked.
    assert seconds(nanoseconds(duration)) == duration
    assert duration >= stop_duration
    if nanoseconds(duration) == ceil_nanoseconds(stop_duration):
        _event('stop_duration used')
        assert note.startswith(f'stop_duration {duration!r} s'), note
    else:
        _event('longer: the shortest within max_acceleration')
        assert max_acceleration and speed
        assert note == (f'{duration!r} s, the shortest within max_acceleration='
                        f'{float(max_acceleration)!r} m/s^2 (stop_duration '
                        f'{float(stop_duration)!r} s is shorter)')
        # 1 ns shorter, no member of the family keeps within max_acceleration.
        shorter = seconds(nanoseconds(duration) - 1)
        ks = np.concatenate([np.linspace(0.0, 3.0, 601), np.linspace(0.99, 1.01, 201)])
        coefficients, _ = _family(speed, shorter, ks)
        # (To round-off and the coordinates' resolution, see plan_stop.)
        assert not _admissible(coefficients, speed, shorter, guarded).any()
    times = _check_times(trajectory, v0)
    velocity = trajectory.velocity(times)
    speeds = np.linalg.norm(velocity, axis=1)
    assert speeds.max() <= speed * (1.0 + SPEED_TOLERANCE)
    assert (velocity @ v0).min() >= -1e-12 * speed * speed
    # At rest at the end, and from then on.
    end = trajectory.state(duration)
    scale = speed + 1e-300
    assert np.abs(end[1]).max() <= 1e-10 * scale
    assert np.abs(end[2]).max() <= 1e-10 * scale / duration
    assert np.array_equal(end[0], trajectory.goal)
    np.testing.assert_array_equal(trajectory.velocity(duration * 2.0), 0.0)
    # Within max_acceleration (the exact peak).
    if max_acceleration:
        assert trajectory.peak_acceleration() <= max_acceleration
    # The travel: a straight path along v0, the least over the admissible family.
    travel = float(np.linalg.norm(trajectory.goal - np.asarray(p, dtype=float)))
    # (goal - p is known to an ulp of the coordinates only.)
    slack = 1e-9 * travel + 8.0 * float(np.spacing(np.abs(trajectory.goal).max()))
    # Against the family within max_acceleration itself: a stop planned a
    # relative m below it can travel up to |v| T sqrt(m) / 6 more (at the
    # shortest duration the peak is 4/3 + (k - 1)^2 / 3 near k = 1).
    if max_acceleration:
        below = 1.0 - guarded / max_acceleration
        slack_family = slack + speed * duration * math.sqrt(max(below, 0.0)) / 3.0
    else:
        slack_family = slack
    positions = trajectory.position(np.linspace(0.0, duration, SAMPLES))
    path = float(np.linalg.norm(np.diff(positions, axis=0), axis=1).sum())
    assert path == pytest.approx(travel, rel=1e-9, abs=SAMPLES * slack)
    if speed:
        direction = (trajectory.goal - np.asarray(p, dtype=float)) / max(travel, 1e-300)
        np.testing.assert_allclose(direction, v0 / speed, atol=1e-9 + slack / travel)
        k = -float(trajectory.start_acceleration @ v0) * duration / speed ** 2
        _event('k = 3' if k == 3.0 else 'k in [1.5, 3)' if k >= 1.5 else 'k in [1, 1.5)')
        ks = np.concatenate([np.linspace(0.0, 3.3, 661), k + np.linspace(-1e-3, 1e-3, 201)])
        coefficients, travels = _family(speed, duration, ks)
        ok = _admissible(coefficients, speed, duration, max_acceleration)
        assert ok.any()
        assert travels[ok].min() >= travel - slack_family
        assert travel <= travels[ok].min() + 1e-3 * speed * duration
        if len(v0) > 1:
            # Across the velocity no start acceleration travels less (brute force).
            kq = np.array([(x, y) for x in np.linspace(0.0, 3.0, 31)
                           for y in np.linspace(-6.0, 6.0, 25)])
            coefficients, travels = _family(speed, duration, kq[:, 0], kq[:, 1])
            ok = _admissible(coefficients, speed, duration, max_acceleration, samples=401)
            assert ok.any()
            assert travels[ok].min() >= travel - slack_family
    else:
        assert travel == 0.0
    # A limit exceeded anyway: only max_velocity, only when the request is above it.
    if max_velocity and speed > max_velocity:
        _event('above max_velocity at the request')
        match = re.fullmatch(r'the speed at the request, (\S+) m/s, already exceeds '
                             rf'max_velocity={float(max_velocity)!r} m/s; the stop never '
                             r'speeds up and is within it from t=(\S+) s on', reason)
        assert match, reason
        assert float(match.group(1)) == pytest.approx(speed, rel=1e-15)
        back = float(match.group(2))
        assert 0.0 < back <= duration
        later = np.linspace(back, duration, 201)
        # (The plan's velocity is known to round-off of the start speed and
        # to the resolution of the goal over the duration.)
        blur = 1e-12 * speed + 4.0 * resolution / duration
        assert np.linalg.norm(trajectory.velocity(later), axis=1).max() <= (
            max_velocity * (1.0 + 1e-9) + blur)
        assert np.linalg.norm(trajectory.velocity(back * (1.0 - 1e-6))) > max_velocity - blur
    else:
        assert reason == ''
    return result


# --- random states -------------------------------------------------------------

@st.composite
def states(draw):
    dim = draw(st.integers(1, 3))
    unit = st.floats(-1.0, 1.0)
    direction = np.array(draw(st.lists(unit, min_size=dim, max_size=dim)))
    if np.linalg.norm(direction) < 1e-3:
        direction = np.eye(dim)[0]
    speed = 10.0 ** draw(st.floats(-6.0, 1.0))
    v = direction / np.linalg.norm(direction) * speed
    a = np.array(draw(st.lists(st.floats(-100.0, 100.0), min_size=dim, max_size=dim)))
    p = np.array(draw(st.lists(st.floats(-10.0, 10.0), min_size=dim, max_size=dim)))
    stop_duration = 10.0 ** draw(st.floats(-2.0, 1.0))
    max_velocity = draw(st.one_of(st.just(0.0), st.floats(1e-6, 20.0)))
    max_acceleration = draw(st.one_of(st.just(0.0), st.floats(0.05, 100.0)))
    return p, v, a, stop_duration, max_velocity, max_acceleration


@settings(max_examples=150, derandomize=True, deadline=None)
@given(states())
def test_random_states(state):
    check_stop(*state)


@settings(max_examples=60, derandomize=True, deadline=None)
@given(states(), st.floats(1.0, 1.5))
def test_limits_that_bind(state, factor):
    # max_acceleration near the least a stop of stop_duration needs: the
    # shortest-duration branch and the sqrt branch of braking() are both hit.
    p, v, a, stop_duration, max_velocity, _ = state
    speed = float(np.linalg.norm(v))
    check_stop(p, v, a, stop_duration, max_velocity,
               factor * 4.0 * speed / (3.0 * stop_duration))


# --- the closed form ------------------------------------------------------------

def test_the_least_peak_is_four_thirds_at_k_one():
    k, ratio = _least_braking_time(1.0, 1.0)
    assert k == pytest.approx(1.0, abs=2e-3)
    assert ratio == pytest.approx(4.0 / 3.0, rel=1e-6)
    assert peak_factor(1.0) == 4.0 / 3.0


@pytest.mark.parametrize('k', np.linspace(0.0, 3.0, 61))
def test_peak_factor_is_the_peak_of_the_family(k):
    coefficients, travels = _family(1.0, 1.0, [k])
    t = np.linspace(0.0, 1.0, 200001)
    c1, c2, c3 = coefficients[0, 1:, 0]
    slope = c1 + 2 * c2 * t + 3 * c3 * t * t
    assert np.abs(slope).max() == pytest.approx(peak_factor(k), rel=1e-9)
    assert travels[0] == pytest.approx((6.0 - k) / 12.0, rel=1e-12)


@pytest.mark.parametrize('ratio', [4.0 / 3.0, 1.35, 1.4, 1.45, 1.5, 2.0, 2.9, 3.0])
def test_braking_is_the_largest_k_within_the_ratio(ratio):
    k = braking(ratio)
    assert peak_factor(k) == pytest.approx(ratio, rel=1e-12)
    ks = np.linspace(0.0, 3.0, 30001)
    within = [x for x in ks if peak_factor(x) <= ratio]
    assert k >= max(within) - 1e-12
    assert braking(100.0) == 3.0 and braking(math.inf) == 3.0


# --- the cases from the issue ---------------------------------------------------

def _state(t):
    return MOVEMENT.position(t), MOVEMENT.velocity(t), MOVEMENT.acceleration(t)


def test_no_acceleration_limit_long_stop_duration_stays_near():
    # A stop must not travel far beyond where the movement is, nor speed up on the way.
    p, v, a = _state(0.8)
    stop = check_stop(p, v, a, 10.0, 0.0, 0.0)
    assert stop.trajectory.duration == 10.0
    assert stop.duration_note == 'stop_duration 10.0 s'
    # k = 3: the least travel, v T / 4.
    assert stop.trajectory.goal[0] == pytest.approx(p[0] + v[0] * 2.5, rel=1e-12)
    assert stop.trajectory.goal[0] < 2.5


def test_asked_while_braking_never_reverses():
    # Asked while the movement decelerates: the stop must keep going forward, never faster.
    p, v, a = _state(1.6)
    assert a[0] < 0.0
    for limits in ((1.0, 0.0), (0.0, 0.0), (1.0, 6.0)):
        for stop_duration in (10.0, 2.0, 0.2):
            stop = check_stop(p, v, a, stop_duration, *limits)
            speeds = stop.trajectory.velocity(np.linspace(0.0, stop.trajectory.duration, 2001))
            assert speeds.min() >= -1e-12 and speeds.max() <= v[0] * (1.0 + 1e-12)
            assert stop.trajectory.goal[0] > p[0]


def test_default_config_uses_stop_duration():
    # The default stop takes stop_duration, not a few samples with a velocity step each.
    for t in (0.1, 0.3, 0.8):
        p, v, a = _state(t)
        stop = check_stop(p, v, a, 0.2, **DEFAULTS)
        assert stop.trajectory.duration == 0.2
        assert stop.duration_note == 'stop_duration 0.2 s'
        steps = np.diff(stop.trajectory.velocity(np.arange(0.0, 0.21, 0.01))[:, 0])
        assert np.abs(steps).max() <= 6.0 * 0.01


def test_default_config_fast_request_needs_longer():
    p, v, a = _state(1.0)   # 0.9375 m/s: 4 |v| / (3 * 6) = 0.2083 s > 0.2 s
    stop = check_stop(p, v, a, 0.2, **DEFAULTS)
    assert stop.trajectory.duration == seconds(ceil_nanoseconds(4 * 0.9375 / 18.0))
    assert stop.duration_note == ('0.208333334 s, the shortest within max_acceleration=6.0 '
                                  'm/s^2 (stop_duration 0.2 s is shorter)')
    assert stop.trajectory.peak_acceleration() == pytest.approx(6.0, rel=1e-9)


def test_lowered_max_velocity_is_reported():
    p, v, a = _state(1.0)
    stop = check_stop(p, v, a, 0.2, 0.5, 6.0)
    assert 'already exceeds max_velocity=0.5 m/s' in stop.reason


def test_acceleration_across_the_velocity_is_not_kept():
    # Keeping it would speed the stop up (and turn it); the stop drops it.
    p, v, a = [0.0, 0.0], [1.0, 0.0], [0.0, 50.0]
    kept = plan(p, np.add(p, np.multiply(v, 0.5)) + np.multiply(a, 1.0 / 12.0), 1.0,
                start_velocity=v, start_acceleration=a)
    assert kept.peak_speed() > 1.5
    stop = check_stop(p, v, a, 1.0, 0.0, 0.0)
    np.testing.assert_allclose(stop.trajectory.goal, [0.25, 0.0])


def test_rest_at_once():
    p, v, a = _state(1.0)
    stop = plan_stop(p, v, a, 0.0, 1.0, 6.0)
    assert stop.trajectory is None
    assert stop.duration_note.startswith('stop_duration 0 s: at rest at once')
    assert stop.reason == ('stopping at once steps the speed from 0.9375 m/s to zero, beyond '
                           'max_acceleration=6.0 m/s^2 (the shortest stop within it lasts '
                           '0.208333334 s)')
    assert plan_stop(p, v, a, 0, 1.0).reason == ''
    assert plan_stop(p, [0.0], a, 0.0, 1.0, 6.0).reason == ''


def test_at_rest_holds_the_position():
    stop = check_stop([1.0, 2.0], [0.0, 0.0], [3.0, -4.0], 0.2, 1.0, 6.0)
    assert stop.trajectory.duration == 0.2
    np.testing.assert_array_equal(stop.trajectory.goal, [1.0, 2.0])
    assert stop.trajectory.peak_acceleration() == 0.0


def test_durations_are_whole_nanoseconds():
    stop = plan_stop([0.0], [1.0], [0.0], 0.2000000001234)
    assert stop.trajectory.duration == seconds(200000001)


# Magnitudes far outside any robot's (the node accepts max_acceleration down to
# the smallest positive double): a stop, checked as above, or a PlanningError.
EXTREME = [5e-324, 1e-300, 1e-12, 1.0, 1e300, 1.7e308]


@pytest.mark.parametrize('max_acceleration', [0.0, *EXTREME])
@pytest.mark.parametrize('speed', [5e-324, 1e-300, 1e-3, 1.0, 1e300])
@pytest.mark.parametrize('stop_duration', [0.0, 5e-324, 1e-9, 0.5, 3600.0])
def test_extreme_magnitudes_give_a_checked_stop_or_a_planning_error(
        max_acceleration, speed, stop_duration):
    p, v, a = [0.0, 0.3], [speed, 0.0], [0.0, 0.0]
    try:
        result = plan_stop(p, v, a, stop_duration, 0.0, max_acceleration)
    except PlanningError as error:
        _event('refused')
        assert 'raise max_acceleration' in str(error) or 'represent' in str(error) or \
            'not finite' in str(error), str(error)
        return
    if result.trajectory is None:
        assert stop_duration == 0.0
        return
    if speed * result.trajectory.duration < 1e-250:  # (too small for check_stop's slack)
        times = np.linspace(0.0, result.trajectory.duration, 11)
        speeds = np.linalg.norm(result.trajectory.velocity(times), axis=1)
        assert speeds.max() <= speed * (1.0 + SPEED_TOLERANCE)
        return
    check_stop(p, v, a, stop_duration, 0.0, max_acceleration)


def test_a_limit_too_small_for_any_stop_is_named():
    with pytest.raises(PlanningError, match=r'max_acceleration=1e-300 m/s\^2 lasts 3600.0 s '
                                            r'or less: raise max_acceleration'):
        plan_stop([0.0], [1.0], [0.0], 0.2, 0.0, 1e-300)
    with pytest.raises(PlanningError, match='stop_duration must be at most 3600.0 s'):
        plan_stop([0.0], [1.0], [0.0], 1e300)


@pytest.mark.parametrize('arguments, match', [
    (([0.0, 0.0], [1.0], [0.0], 0.2), 'same number of coordinates'),
    (([0.0], [1.0], [0.0], -0.1), 'stop_duration must be finite and >= 0'),
    (([0.0], [1.0], [0.0], math.nan), 'stop_duration must be finite'),
    (([0.0], [1.0], [0.0], True), 'stop_duration must be a number'),
    (([0.0], [math.inf], [0.0], 0.2), 'velocity must be finite'),
    ((np.zeros(1), np.array([math.nan]), np.zeros(1), 0.2), 'velocity must be finite'),
    (([0.0], [1.0], np.zeros((1, 1)), 0.2), 'acceleration must be 1 to 3 numbers'),
    (([0.0] * 4, [1.0] * 4, [0.0] * 4, 0.2), 'position must be 1 to 3 numbers'),
    (([0.0], [1j], [0.0], 0.2), 'velocity must be 1 to 3 real numbers'),
    (([0.0], [1.0], [0.0], 0.2, -1.0), 'max_velocity must be finite and >= 0'),
    (([0.0], [1.0], [0.0], 0.2, 0.0, math.inf), 'max_acceleration must be finite'),
])
def test_malformed_arguments_are_refused(arguments, match):
    with pytest.raises(PlanningError, match=match):
        plan_stop(*arguments)


def test_lists_and_arrays_give_the_same_stop():
    state = ([0.1, 2, -0.3], [0.5, -0.2, 1], [-1.0, 0.4, -0.2])
    from_lists = plan_stop(*state, 0.2, 1.0, 6.0)
    from_arrays = plan_stop(*(np.array(x, dtype=float) for x in state), np.float64(0.2),
                            1, np.float64(6.0))
    assert from_lists.duration_note == from_arrays.duration_note
    assert from_lists.reason == from_arrays.reason
    np.testing.assert_array_equal(from_lists.trajectory.coefficients,
                                  from_arrays.trajectory.coefficients)
