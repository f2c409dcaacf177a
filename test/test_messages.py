"""The plan message (~/plan): Trajectory -> MultiDOFJointTrajectory -> Trajectory, exactly."""

from builtin_interfaces.msg import Duration, Time
from hypothesis import given, settings, strategies as st
from minjerk_ros.planning import timegrid
from minjerk_ros.ros import messages
from minjerk_ros.trajectory import plan, PlanningError
import numpy as np
import pytest
from scipy.interpolate import BPoly
from trajectory_msgs.msg import MultiDOFJointTrajectory

EXACT = 1e-12  # relative, against the largest magnitude of each quantity on the grid
CHAPTER = {'start': [0.0, 0.0], 'goal': [0.0, 0.3], 'duration': 1.0,
           'via_points': [[0.1, 0.2]]}


def _moving_state(t=0.4):
    base = timegrid.on_nanosecond_grid(plan(**CHAPTER))
    return base.state(t)


def _replan():
    p, v, a = _moving_state()
    return plan(p, [0.2, 0.1], 1.5, [[0.1, 0.0]], start_velocity=v, start_acceleration=a)


def _smooth_stop(duration=0.2):
    p, v, a = _moving_state()
    goal = p + v * duration / 2.0 + a * duration ** 2 / 12.0
    return plan(p, goal, duration, start_velocity=v, start_acceleration=a)


CASES = {
    'straight': lambda: plan([0.0, 0.0], [0.3, 0.0], 1.0),
    'one_via': lambda: plan(**CHAPTER),
    'three_via': lambda: plan([0.0, 0.0, 0.0], [0.3, 0.1, 0.2], 2.0,
                              [[0.1, 0.05, 0.1], [0.2, -0.05, 0.15], [0.25, 0.1, 0.3]]),
    'replan_moving': _replan,
    'smooth_stop': _smooth_stop,
    'one_axis': lambda: plan([0.05], [0.25], 0.7, [[0.4]]),
}


def _case(name):
    return timegrid.on_nanosecond_grid(CASES[name]())


def _grid(trajectory, count=4001):
    duration = trajectory.duration
    inside = np.linspace(0.0, duration, count)
    return np.concatenate([[-0.1, 0.0], inside, trajectory.breakpoints, [duration * 1.1]])


def _relative_error(expected, actual):
    scale = np.abs(expected).max()
    return np.abs(actual - expected).max() / (scale if scale > 0.0 else 1.0)


def _assert_same_curve(expected, actual, tolerance=EXACT, conditioned=False):
    times = _grid(expected)
    values = [getattr(expected, name)(times) for name in ('position', 'velocity', 'acceleration')]
    shortest = float(np.diff(expected.breakpoints).min())
    for order, (name, a) in enumerate(zip(('position', 'velocity', 'acceleration'), values)):
        b = getattr(actual, name)(times)
        assert b.shape == a.shape, name
        error = _relative_error(a, b)
        if conditioned and error > tolerance:
            # The curve is rebuilt from each point's p, v, a: a quintic Hermite
            # segment of length h carries an error e in p into its acceleration
            # as up to 60 e / h^2 (the basis's second derivatives), e in v as
            # 36 e / h: round-off bounds the rebuild, not a fixed fraction.
            scales = [np.abs(x).max() for x in values[:order + 1]]
            bound = 1e-11 * np.abs(a).max() + 64.0 * np.finfo(float).eps * sum(
                60.0 * scale / shortest ** (order - j) for j, scale in enumerate(scales))
            error = np.abs(a - b).max()
            assert error <= bound, f'{name}: error {error:.3g} above {bound:.3g}'
            continue
        assert error <= tolerance, f'{name}: relative error {error:.3g}'


def _point_states(msg):
    def vec(v):
        return [v.x, v.y, v.z]
    times = np.array([messages.stamp_nanoseconds(p.time_from_start) for p in msg.points])
    positions = np.array([vec(p.transforms[0].translation) for p in msg.points])
    velocities = np.array([vec(p.velocities[0].linear) for p in msg.points])
    accelerations = np.array([vec(p.accelerations[0].linear) for p in msg.points])
    return times, positions, velocities, accelerations


@pytest.mark.parametrize('name', sorted(CASES))
def test_rebuild_reproduces_the_plan(name):
    trajectory = _case(name)
    msg = messages.plan_message(trajectory, 'world', 1_700_000_000_123_456_789)
    rebuilt = messages.trajectory_from_message(msg, dim=trajectory.dim)
    _assert_same_curve(trajectory, rebuilt)
    assert rebuilt.dim == trajectory.dim
    np.testing.assert_allclose(rebuilt.breakpoints, trajectory.breakpoints, rtol=1e-15, atol=0)
    np.testing.assert_array_equal(rebuilt.goal, trajectory.goal)
    np.testing.assert_array_equal(rebuilt.start, trajectory.start)
    np.testing.assert_allclose(rebuilt.via_points, trajectory.via_points, rtol=0, atol=1e-15)
    assert rebuilt.cost() == pytest.approx(trajectory.cost(), rel=EXACT)
    # The jerk too: the rebuilt polynomials are the same, not only close in value.
    times = _grid(trajectory)
    assert _relative_error(trajectory.jerk(times), rebuilt.jerk(times)) <= 1e-10


@pytest.mark.parametrize('name', sorted(CASES))
def test_hermite_rebuild_agrees_with_scipy_bpoly(name):
    # Independent of fixed_times.QUINTIC: scipy builds the quintic through each
    # pair of consecutive points from their (p, v, a).
    trajectory = _case(name)
    msg = messages.plan_message(trajectory, 'world', 0)
    times_ns, positions, velocities, accelerations = _point_states(msg)
    times = times_ns / 1e9
    grid = np.linspace(0.0, trajectory.duration, 3001)
    for axis in range(trajectory.dim):
        derivatives = np.stack([positions[:, axis], velocities[:, axis],
                                accelerations[:, axis]], axis=1)
        curve = BPoly.from_derivatives(times, derivatives)
        assert curve.c.shape[0] == 6  # quintic segments
        for order, name_ in enumerate(('position', 'velocity', 'acceleration')):
            expected = getattr(trajectory, name_)(grid)[:, axis]
            actual = curve(grid, nu=order)
            scale = np.abs(getattr(trajectory, name_)(grid)).max()
            assert np.abs(actual - expected).max() <= 1e-11 * scale, (axis, name_)


@pytest.mark.parametrize('name', sorted(CASES))
def test_message_fields_are_the_plan_at_its_breakpoints(name):
    trajectory = _case(name)
    stamp = Time(sec=1234, nanosec=567_890_123)
    msg = messages.plan_message(trajectory, 'base_link', stamp)
    assert isinstance(msg, MultiDOFJointTrajectory)
    assert msg.joint_names == ['minjerk']
    assert msg.header.frame_id == 'base_link'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1234, 567_890_123)
    knots = trajectory.breakpoints
    assert len(msg.points) == len(trajectory.via_points) + 2
    times_ns, positions, velocities, accelerations = _point_states(msg)
    assert times_ns.tolist() == [int(round(k * 1e9)) for k in knots]
    assert times_ns[-1] / 1e9 == trajectory.duration  # on the grid: exactly
    dim = trajectory.dim
    np.testing.assert_array_equal(positions[:, :dim], trajectory.position(knots))
    np.testing.assert_array_equal(velocities[:, :dim], trajectory.velocity(knots))
    np.testing.assert_array_equal(accelerations[:, :dim], trajectory.acceleration(knots))
    for unused in (positions, velocities, accelerations):
        assert not unused[:, dim:].any()
    np.testing.assert_array_equal(positions[0, :dim], trajectory.start)
    np.testing.assert_array_equal(positions[-1, :dim], trajectory.goal)
    np.testing.assert_allclose(positions[1:-1, :dim], trajectory.via_points, atol=1e-15)
    np.testing.assert_allclose(velocities[0, :dim], trajectory.start_velocity,
                               rtol=1e-13, atol=1e-15)
    assert not velocities[-1].any() and not accelerations[-1].any()
    # Continuous at via points: the state from the left equals the one sent.
    for k, t in enumerate(knots[1:-1], start=1):
        before = np.nextafter(t, -np.inf)
        left = np.stack(trajectory.state(before))
        sent = np.stack([positions[k, :dim], velocities[k, :dim], accelerations[k, :dim]])
        scale = np.abs(sent).max(axis=1, keepdims=True)
        assert (np.abs(left - sent) <= 1e-12 * np.maximum(scale, 1.0)).all()
    for point in msg.points:
        rotation = point.transforms[0].rotation
        assert (rotation.x, rotation.y, rotation.z, rotation.w) == (0.0, 0.0, 0.0, 1.0)
        for twist in (point.velocities[0], point.accelerations[0]):
            assert (twist.angular.x, twist.angular.y, twist.angular.z) == (0.0, 0.0, 0.0)


def test_off_grid_passage_times_are_why_plans_are_put_on_the_grid():
    # The optimal tau1 of the chapter's example is not a whole number of
    # nanoseconds; rounding it in time_from_start alone would move the rebuilt
    # curve by about 1e-9 of its size: far more than round-off.
    raw = plan(**CHAPTER)
    assert raw.via_times[0] * 1e9 % 1.0 > 1e-3
    rebuilt = messages.trajectory_from_message(messages.plan_message(raw, 'world', 0))
    error = _relative_error(raw.position(_grid(raw)), rebuilt.position(_grid(raw)))
    assert 1e-11 < error < 1e-8
    # On the grid: the passage time moves by at most half a nanosecond, the
    # cost (stationary at the optimum) by round-off only, and the message is exact.
    grid = timegrid.on_nanosecond_grid(raw)
    assert abs(grid.via_times[0] - raw.via_times[0]) <= 0.5e-9 + 1e-16
    assert (grid.via_times[0] * 1e9) == pytest.approx(round(raw.via_times[0] * 1e9), abs=1e-6)
    assert grid.duration == raw.duration
    assert grid.cost() == pytest.approx(raw.cost(), rel=1e-13)
    _assert_same_curve(raw, grid, tolerance=1e-8)
    np.testing.assert_allclose(grid.position(grid.via_times), raw.via_points, atol=1e-15)
    assert timegrid.on_nanosecond_grid(grid) is grid  # idempotent, no re-plan


def test_on_grid_rounds_the_duration_and_keeps_the_start_state():
    p, v, a = _moving_state()
    raw = plan(p, [0.2, 0.1], 1.2345678901234, [[0.1, 0.0], [0.15, 0.12]],
               start_velocity=v, start_acceleration=a)
    grid = timegrid.on_nanosecond_grid(raw)
    assert grid.duration == 1.234567890
    assert [timegrid.nanoseconds(t) for t in grid.breakpoints] == \
        [int(round(t * 1e9)) for t in raw.breakpoints]
    np.testing.assert_array_equal(grid.start_velocity, raw.start_velocity)
    np.testing.assert_array_equal(grid.start_acceleration, raw.start_acceleration)
    np.testing.assert_array_equal(grid.start, raw.start)
    np.testing.assert_array_equal(grid.goal, raw.goal)
    # The duration is rounded (the cost is not stationary in it): the result is
    # as good as the optimum for the rounded duration, whose passage times moved
    # with the duration by a fraction of a nanosecond too.
    optimum = plan(p, [0.2, 0.1], 1.23456789, [[0.1, 0.0], [0.15, 0.12]],
                   start_velocity=v, start_acceleration=a)
    assert grid.cost() == pytest.approx(optimum.cost(), rel=1e-13)
    assert np.abs(grid.via_times - optimum.via_times).max() <= 1.5e-9


def test_breakpoints_closer_than_a_nanosecond_are_refused():
    tight = plan([0.0], [1.0], 1e-4, [[0.4], [0.5]], via_times=[5e-5, 5e-5 + 2e-10])
    with pytest.raises(PlanningError, match='closer than 1 ns'):
        timegrid.on_nanosecond_grid(tight)


@pytest.mark.parametrize('duration', [0.01, 0.1, 0.3, 1.0, 1.5, 2.7, 3600.0])
def test_decimal_durations_survive_nanoseconds(duration):
    assert timegrid.seconds(timegrid.nanoseconds(duration)) == duration
    straight = plan([0.0, 0.0], [0.3, 0.0], duration)
    assert timegrid.on_nanosecond_grid(straight) is straight


@settings(max_examples=60, deadline=None)
@given(dim=st.integers(1, 3), n=st.integers(0, 4), seed=st.integers(0, 2 ** 32 - 1),
       duration=st.floats(0.05, 20.0), moving=st.booleans())
def test_rebuild_of_random_plans(dim, n, seed, duration, moving):
    rng = np.random.default_rng(seed)
    start = rng.uniform(-0.5, 0.5, dim)
    goal = rng.uniform(-0.5, 0.5, dim)
    via = rng.uniform(-0.5, 0.5, (n, dim))
    extra = {}
    if moving:
        extra = {'start_velocity': rng.uniform(-1, 1, dim) * 0.5,
                 'start_acceleration': rng.uniform(-1, 1, dim) * 2.0}
    try:
        trajectory = timegrid.on_nanosecond_grid(plan(start, goal, duration, via, **extra))
    except PlanningError:
        return  # e.g. a random via point next to another one
    rebuilt = messages.trajectory_from_message(
        messages.plan_message(trajectory, 'world', 0), dim=dim)
    _assert_same_curve(trajectory, rebuilt, tolerance=1e-11, conditioned=True)


def test_dimension_is_inferred_or_given():
    two = _case('one_via')
    msg = messages.plan_message(two, 'world', 0)
    assert messages.trajectory_from_message(msg).dim == 2
    assert messages.trajectory_from_message(msg, dim=3).dim == 3
    with pytest.raises(ValueError, match='axis y is not zero'):
        messages.trajectory_from_message(msg, dim=1)
    # A 2-D movement along x only is inferred as 1-D: pass dim to keep it 2-D.
    along_x = messages.plan_message(plan([0.0, 0.0], [0.3, 0.0], 1.0), 'world', 0)
    assert messages.trajectory_from_message(along_x).dim == 1
    assert messages.trajectory_from_message(along_x, dim=2).dim == 2


def test_stamp_as_nanoseconds_and_bad_stamps():
    msg = messages.plan_message(_case('straight'), 'world', 3 * 10 ** 9 + 7)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 7)
    for bad in (1.5, -1, 'now', True):
        with pytest.raises(TypeError, match='start_stamp'):
            messages.plan_message(_case('straight'), 'world', bad)


def _broken(change):
    msg = messages.plan_message(_case('three_via'), 'world', 0)
    change(msg)
    return msg


def _set_time(index, ns):
    def change(msg):
        msg.points[index].time_from_start = Duration(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)
    return change


@pytest.mark.parametrize('change, match', [
    (lambda m: setattr(m, 'joint_names', ['a', 'b']), 'one joint'),
    (lambda m: setattr(m, 'points', m.points[:1]), 'at least 2 points'),
    (lambda m: m.points[1].velocities.clear(), r'points\[1\] must carry'),
    (_set_time(0, 5), r'points\[0\].time_from_start must be 0'),
    (_set_time(2, 100), r'points\[2\].time_from_start \(100 ns\) must be later'),
    (lambda m: setattr(m.points[-1].velocities[0].linear, 'x', 0.1), 'at rest'),
    (lambda m: setattr(m.points[1].transforms[0].translation, 'x', float('nan')), 'finite'),
])
def test_malformed_messages_are_refused(change, match):
    with pytest.raises(ValueError, match=match):
        messages.trajectory_from_message(_broken(change))


def test_bad_dim_is_refused():
    with pytest.raises(ValueError, match='dim must be 1, 2 or 3'):
        messages.trajectory_from_message(messages.plan_message(_case('straight'), 'w', 0),
                                         dim=4)


def test_hold_message_is_one_point_at_rest():
    msg = messages.hold_message([0.1, 0.2], 'world', 5 * 10 ** 9)
    assert msg.joint_names == ['minjerk'] and msg.header.frame_id == 'world'
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (5, 0)
    (point,) = msg.points
    translation = point.transforms[0].translation
    assert (translation.x, translation.y, translation.z) == (0.1, 0.2, 0.0)
    assert point.transforms[0].rotation.w == 1.0
    assert messages.stamp_nanoseconds(point.time_from_start) == 0
    assert point.velocities[0].linear.x == 0.0 and point.accelerations[0].linear.y == 0.0
    with pytest.raises(ValueError, match='at least 2 points'):
        messages.trajectory_from_message(msg)
