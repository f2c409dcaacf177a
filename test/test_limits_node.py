"""max_velocity, max_acceleration and duration 0 through the node's ROS interface."""

import re
import time

from conftest import wait_until
from minjerk_ros.planning.stopping import plan_stop
from minjerk_ros.ros import messages
from minjerk_ros.ros.client import MinJerkClient, MinJerkError
from minjerk_ros.trajectory import plan
import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from test_plan_topic import PlanListener

pytestmark = pytest.mark.timeout(120)

LIMITS = {'max_velocity': 1.0, 'max_acceleration': 6.0}
CHAPTER = ([0.0, 0.0], [0.0, 0.3], [[0.1, 0.2]])


def _independent_peak(trajectory, order):
    """Peak of |d^order x/dt^order| by a dense scan refined by a bounded optimiser."""
    def norm(t):
        return float(np.linalg.norm(trajectory.derivative(t, order)))
    times = np.linspace(0.0, trajectory.duration, 20001)
    values = np.linalg.norm(trajectory.derivative(times, order), axis=1)
    k = int(np.argmax(values))
    low, high = times[max(k - 1, 0)], times[min(k + 1, len(times) - 1)]
    best = minimize_scalar(lambda t: -norm(t), bounds=(low, high), method='bounded',
                           options={'xatol': 1e-13})
    return max(values[k], -best.fun)


def _number(pattern, text):
    match = re.search(pattern, text)
    assert match, (pattern, text)
    return float(match.group(1))


def _shortest_from_rest(start, goal, via, max_velocity, max_acceleration):
    # From rest the peaks scale as 1/T and 1/T^2 (independent of the node's search).
    unit = plan(start, goal, 1.0, via)
    needed = []
    if max_velocity:
        needed.append(_independent_peak(unit, 1) / max_velocity)
    if max_acceleration:
        needed.append(np.sqrt(_independent_peak(unit, 2) / max_acceleration))
    return max(needed)


def _untouched(h, running):
    """Return True if the reference still runs ``running`` or rests after it on its own."""
    state = h.node._reference.state
    return state is running or getattr(state, 'after', None) is running


def _stream_matches(h, movement, count):
    for msg in h.messages_after(count):
        stamp = msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec
        t = (stamp - movement.start_ns) * 1e-9
        if 0.0 <= t < movement.trajectory.duration:
            velocity = np.array([msg.twist.linear.x, msg.twist.linear.y])
            np.testing.assert_array_equal(velocity, movement.trajectory.velocity(t))


def test_parameter_refusal_names_limit_peak_and_shortest_duration(harness):
    h = harness(stamped=True, **LIMITS)
    count = len(h.velocities)
    assert h.trigger('start').success
    running = h.started()
    pending = h.node.pending_trajectory
    (result,) = h.set_params(duration=0.3)
    assert not result.successful
    reason = result.reason
    assert 'max_velocity=1.0 m/s' in reason and 'max_acceleration=6.0 m/s^2' in reason, reason
    # While a movement runs, the next one starts at its goal: a round trip here.
    start, goal, via = [0.0, 0.3], [0.0, 0.3], [[0.1, 0.2]]
    fast = plan(start, goal, 0.3, via)
    peak = _number(r'peak speed ([0-9.e+-]+) m/s', reason)
    assert peak == pytest.approx(_independent_peak(fast, 1), rel=1e-9)
    acceleration = _number(r'peak acceleration ([0-9.e+-]+) m/s\^2', reason)
    assert acceleration == pytest.approx(_independent_peak(fast, 2), rel=1e-9)
    shortest = _number(r'the shortest duration within the limits is ([0-9.e+-]+) s', reason)
    assert shortest == pytest.approx(_shortest_from_rest(start, goal, via, **LIMITS), rel=1e-8)
    # Refused: nothing changed, the running movement is the same object, stream exact.
    assert h.node.get_parameter('duration').value == 1.0
    assert h.node.pending_trajectory is pending
    assert _untouched(h, running)
    # The duration the reason names is accepted, and is the limit within round-off.
    (accepted,) = h.set_params(duration=shortest)
    assert accepted.successful, accepted.reason
    chosen = h.node.pending_trajectory
    assert chosen.duration == shortest
    assert _independent_peak(chosen, 2) <= 6.0 < _independent_peak(chosen, 2) * (1 + 1e-8)
    assert _untouched(h, running)
    assert wait_until(lambda: h.node.running_motion is None, timeout=15.0)
    _stream_matches(h, running, count)


def test_duration_zero_is_the_shortest_within_the_limits(harness):
    h = harness(**LIMITS)
    listener = PlanListener(h.client)
    assert h.set_params_atomically(goal=[0.3, 0.0], via_points=[0.2, 0.2],
                                   duration=0.0).successful
    pending = h.node.pending_trajectory
    expected = _shortest_from_rest([0.0, 0.0], [0.3, 0.0], [[0.2, 0.2]], **LIMITS)
    assert pending.duration == pytest.approx(expected, rel=1e-8)
    assert pending.duration >= expected * (1 - 1e-12)  # rounded up to the ns, not down
    assert pending.peak_acceleration() <= 6.0 and pending.peak_speed() <= 1.0
    # The preview and ~/plan say which duration was chosen.
    assert wait_until(lambda: listener.previews and messages.stamp_nanoseconds(
        listener.previews[-1].points[-1].time_from_start) == round(pending.duration * 1e9))
    response = h.trigger('start')
    assert response.success
    assert f'duration={pending.duration!r} s' in response.message
    assert 'duration 0: the shortest within max_velocity=1.0 m/s and ' \
        'max_acceleration=6.0 m/s^2' in response.message, response.message
    running = h.started()
    msg = listener.plan_stamped(running.start_ns)
    rebuilt = messages.trajectory_from_message(msg, dim=2)
    assert rebuilt.duration == pending.duration
    # Only max_velocity: the speed limit decides (straight 0.3 m: T = 1.875 * 0.3 / v).
    assert wait_until(lambda: h.node.running_motion is None, timeout=15.0)
    assert h.set_params_atomically(goal=[0.0, 0.0], via_points=[], max_acceleration=0.0,
                                   max_velocity=0.5).successful
    assert h.node.pending_trajectory.duration == pytest.approx(1.875 * 0.3 / 0.5, rel=1e-9)


def test_duration_zero_without_a_limit_is_refused(harness):
    h = harness()
    (result,) = h.set_params(duration=0.0)
    assert not result.successful
    assert 'duration=0.0 s' in result.reason and 'no limit' in result.reason
    (result,) = h.set_params(duration=0.005)
    assert not result.successful and 'from 0.01' in result.reason
    # Removing the last limit while duration is 0 is refused too.
    assert h.set_params_atomically(max_velocity=1.0, duration=0.0).successful
    (result,) = h.set_params(max_velocity=0.0)
    assert not result.successful and 'no limit' in result.reason


def test_start_while_moving_beyond_the_limits_is_refused(harness):
    # A 3 s movement (faster than 0.02 m/s from t = 0.185 s to 2.812 s), so that
    # slow planning on a loaded machine cannot outlast it.
    h = harness(stamped=True, duration=3.0, **LIMITS)
    count = len(h.velocities)
    assert h.trigger('start').success
    running = h.started()
    time.sleep(0.5)
    # The next movement from rest at the running goal is a zero-length one, within any
    # limit: accepted. From the moving reference, which is faster than the new limit,
    # no duration works.
    assert h.set_params_atomically(via_points=[], max_velocity=0.02).successful
    response = h.trigger('start')
    assert not response.success
    assert response.message.startswith('not started: ') and \
        'exceeds max_velocity=0.02 m/s' in response.message, response.message
    assert 'no duration satisfies the limits: the start speed' in response.message
    assert _untouched(h, running)
    assert wait_until(lambda: h.node.running_motion is None, timeout=10.0)
    _stream_matches(h, running, count)


def _check_stop(stopped, v0, max_velocity, max_acceleration):
    """Assert the stop never speeds up or turns back, ends at rest, keeps max_acceleration."""
    times = np.linspace(0.0, stopped.duration, 4001)
    velocity = stopped.velocity(times)
    speed0 = float(np.linalg.norm(v0))
    assert np.all(np.linalg.norm(velocity, axis=1) <= speed0 * (1 + 1e-12))
    assert np.all(velocity @ v0 >= -1e-15)
    np.testing.assert_array_equal(stopped.velocity(stopped.duration), 0.0)
    if max_acceleration:
        assert _independent_peak(stopped, 2) <= max_acceleration


@pytest.mark.parametrize('stop_duration, chosen', [
    (2.0, 'stop_duration 2.0 s'),  # within the limits: as asked
    (0.02, 'the shortest within max_acceleration=6.0 m/s^2'),  # the limit needs longer
])
def test_stop_takes_stop_duration_unless_the_limits_need_longer(harness, stop_duration, chosen):
    h = harness(stop_duration=stop_duration, duration=3.0, **LIMITS)
    listener = PlanListener(h.client)
    assert h.trigger('start').success
    moving = h.started()
    time.sleep(0.6)
    response = h.trigger('stop')
    assert response.success
    assert chosen in response.message, (response.message, h.round_trips[-1])
    state = h.node._reference.state
    stop = state if state is not moving and hasattr(state, 'trajectory') else state.after
    assert stop.kind == 'stopping'
    msg = listener.plan_stamped(stop.start_ns)
    stopped = messages.trajectory_from_message(msg, dim=2)
    t = (stop.start_ns - moving.start_ns) * 1e-9
    p, v, a = moving.trajectory.state(t)
    assert f'at rest at {stopped.goal.tolist()!r} m' in response.message
    # What stopping.plan_stop makes of the state at the stop's start instant.
    expected = plan_stop(p, v, a, stop_duration, **LIMITS).trajectory
    assert stopped.duration == expected.duration
    times = np.linspace(0.0, expected.duration, 201)
    np.testing.assert_allclose(stopped.position(times), expected.position(times),
                               rtol=0.0, atol=1e-12)
    if stop_duration == 2.0:
        assert stopped.duration == 2.0
    else:  # the shortest within the limit: 4 |v| / (3 max_acceleration), on the ns grid
        assert stopped.duration == pytest.approx(4 * np.linalg.norm(v) / 18.0, abs=2e-9)
    _check_stop(stopped, v, **LIMITS)


def test_stop_above_a_lowered_limit_never_speeds_up_and_says_why(harness):
    h = harness(duration=10.0, **LIMITS)
    assert h.trigger('start').success
    time.sleep(0.5)
    # A limit below the reference's speed now (the next movement is a zero-length one,
    # within any limit, so the parameters are accepted).
    assert h.set_params_atomically(via_points=[], max_velocity=0.001).successful
    moving = h.started()
    response = h.trigger('stop')
    assert response.success
    stop = h.started()
    assert stop is not moving and stop.kind == 'stopping', response.message
    t = (stop.start_ns - moving.start_ns) * 1e-9
    v = moving.trajectory.velocity(t)
    speed = float(np.linalg.norm(v))
    assert speed > 0.001
    said = _number(r'the speed at the request, (\S+) m/s, already exceeds max_velocity=0\.001',
                   response.message)
    assert said == pytest.approx(speed, rel=1e-12)
    _check_stop(stop.trajectory, v, 0.001, LIMITS['max_acceleration'])


def test_client_duration_zero_and_refusal(harness):
    h = harness(**LIMITS)
    client = MinJerkClient(h.client, 'minjerk')
    with pytest.raises(MinJerkError, match=r'max_velocity=1\.0 m/s.*shortest duration'):
        client.move([0.0, 0.3], [[0.1, 0.2]], 0.3)
    assert h.node.running_motion is None
    result = client.move([0.0, 0.3], [[0.1, 0.2]], 0.0)
    assert result.duration == pytest.approx(_shortest_from_rest(*CHAPTER, **LIMITS), rel=1e-8)
    assert result.trajectory.peak_acceleration() <= 6.0
    assert 'duration 0: the shortest' in result.message
    assert result.start_time.nanoseconds == h.started().start_ns


def test_duration_zero_while_moving_is_the_shortest_from_the_moving_state(harness):
    h = harness(duration=3.0, **LIMITS)
    listener = PlanListener(h.client)
    assert h.trigger('start').success
    first = h.started()
    time.sleep(0.6)
    assert h.set_params_atomically(goal=[0.3, 0.0], via_points=[], duration=0.0).successful
    response = h.trigger('start')
    assert response.success and 're-planned' in response.message, response.message
    assert 'duration 0: the shortest within' in response.message
    second = h.started()
    rebuilt = messages.trajectory_from_message(listener.plan_stamped(second.start_ns), dim=2)
    p, v, a = first.trajectory.state((second.start_ns - first.start_ns) * 1e-9)
    duration = rebuilt.duration
    assert f'duration={duration!r} s' in response.message
    # Within the limits (independent peaks), and a plan 0.1 % shorter from the same
    # moving state is not: nothing scales here, unlike a start at rest.
    assert _independent_peak(rebuilt, 1) <= 1.0 and _independent_peak(rebuilt, 2) <= 6.0
    shorter = plan(p, [0.3, 0.0], duration * 0.999, start_velocity=v, start_acceleration=a)
    assert _independent_peak(shorter, 1) > 1.0 or _independent_peak(shorter, 2) > 6.0
