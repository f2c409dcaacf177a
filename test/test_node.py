"""In-process tests of the minjerk node through its ROS interface (one executor, a thread)."""

import math
import os
import time

from conftest import wait_until
from minjerk_ros.motion import params
import numpy as np
import pytest
from rcl_interfaces.msg import ParameterType
from rclpy.exceptions import InvalidParameterValueException
from rclpy.parameter import Parameter
import yaml

pytestmark = pytest.mark.timeout(60)

CONFIG = os.path.join(os.path.dirname(__file__), '..', 'config', 'minjerk.yaml')
CHAPTER_TAU1 = 0.553


def _stamp_ns(msg):
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _linear(msg):
    twist = msg.twist if hasattr(msg, 'twist') else msg
    return np.array([twist.linear.x, twist.linear.y, twist.linear.z])


def _pad(vector):
    out = np.zeros(3)
    out[:len(vector)] = vector
    return out


def _until_at_rest(h, before, moved=True, timeout=10.0):
    """
    Wait (bounded, checked) until the samples after ``before`` moved, then came to rest.

    The node's state says when the stream took its last sample; its arrival here
    (another thread, a loaded machine) can be later than any fixed sleep: this
    waits for the arrival of a zero (after a non-zero sample if ``moved``), and
    of the pose at the position the reference rests at.
    """
    def arrived():
        msgs = h.messages_after(before)
        state = h.node._reference.state
        if hasattr(state, 'trajectory') or not h.poses:  # still moving
            return False
        position = h.poses[-1].pose.position
        return (len(msgs) > 1 and np.all(_linear(msgs[-1]) == 0.0) and
                (not moved or any(np.any(_linear(m) != 0.0) for m in msgs)) and
                np.allclose([position.x, position.y, position.z], state.position,
                            rtol=0.0, atol=1e-12))
    assert wait_until(arrived, timeout), 'the final zero (and its pose) did not arrive'


def _run_movement(h, extra=0.0):
    """Call ~/start and wait until the movement ended; return response, motion, new msgs."""
    before = len(h.velocities)
    response = h.trigger('start')
    assert response.success, response.message
    motion = h.started()
    assert wait_until(lambda: h.node.running_motion is None,
                      timeout=motion.trajectory.duration + 5.0)
    _until_at_rest(h, before)
    time.sleep(extra)
    return response, motion, h.messages_after(before)


def test_parameters_declared_with_descriptors(harness):
    h = harness()
    node = h.node
    expected = {
        'goal': [0.0, 0.3], 'via_points': [0.1, 0.2], 'duration': 1.0, 'start': [],
        'initial_position': [0.0, 0.0], 'rate_hz': 100.0, 'frame_id': 'world',
        'publish_when_idle': True, 'stamped': False, 'stop_duration': 0.2,
    }
    for name, value in expected.items():
        parameter = node.get_parameter(name)
        assert parameter.value == value or list(parameter.value) == value, name
        descriptor = node.describe_parameter(name)
        assert descriptor.description, name
    for name in ('goal', 'via_points', 'start', 'initial_position'):
        assert node.describe_parameter(name).type == ParameterType.PARAMETER_DOUBLE_ARRAY
    for name in ('rate_hz', 'stamped', 'initial_position'):
        assert node.describe_parameter(name).read_only, name
    for name in ('goal', 'via_points', 'duration', 'start', 'frame_id', 'publish_when_idle'):
        assert not node.describe_parameter(name).read_only, name
    for name, low, high in (('duration', 0.0, 3600.0), ('rate_hz', 1.0, 2000.0),
                            ('stop_duration', 0.0, 10.0)):
        (fp_range,) = node.describe_parameter(name).floating_point_range
        assert (fp_range.from_value, fp_range.to_value) == (low, high)
    # The descriptors reach remote clients too.
    future = h.parameters.describe_parameters(['goal', 'rate_hz'])
    assert wait_until(future.done)
    goal, rate = future.result().descriptors
    assert 'metres' in goal.description and rate.read_only


def test_params_file_reproduces_the_chapter_example(ros_context):
    from minjerk_ros.ros.node import MinJerkNode
    with open(CONFIG) as stream:
        config = yaml.safe_load(stream)['/**']['ros__parameters']
    node = MinJerkNode(context=ros_context, cli_args=['--ros-args', '--params-file', CONFIG])
    try:
        for name, value in config.items():
            got = node.get_parameter(name).value
            assert (list(got) if isinstance(value, list) else got) == value, name
        trajectory = node.pending_trajectory
        assert trajectory.duration == 1.0
        assert trajectory.via_times[0] == pytest.approx(CHAPTER_TAU1, abs=5e-4)
        assert trajectory.goal.tolist() == [0.0, 0.3]
    finally:
        node.destroy_node()


@pytest.mark.parametrize('overrides, match', [
    ({'goal': [0.1, 0.2, 0.3, 0.4]}, 'goal'),
    ({'via_points': [0.1, 0.2, 0.3]}, 'via_points'),
    ({'duration': 0.0, 'max_velocity': 0.0, 'max_acceleration': 0.0}, 'duration'),
    ({'duration': 0.015}, 'two sample periods'),
    ({'rate_hz': 50000.0}, 'rate_hz'),
    ({'initial_position': [0.1, 0.2]}, 'via_points'),
])
def test_invalid_startup_configuration_is_refused(ros_context, overrides, match):
    from minjerk_ros.ros.node import MinJerkNode
    with pytest.raises((ValueError, InvalidParameterValueException), match=match):
        MinJerkNode(context=ros_context,
                    parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])


def test_start_publishes_the_plan_at_its_times(harness):
    h = harness(stamped=True, rate_hz=200.0)
    response, motion, msgs = _run_movement(h)
    trajectory = motion.trajectory
    tau1 = trajectory.via_times[0] / trajectory.duration
    assert 'tau1=0.553' in response.message and 'passage times=[0.553' in response.message
    assert tau1 == pytest.approx(CHAPTER_TAU1, abs=5e-4)
    moving = [m for m in msgs if 0 <= _stamp_ns(m) - motion.start_ns <
              trajectory.duration * 1e9]
    # Samples on the grid of the start (stamps a whole number of periods apart; a
    # late stream skips instants, it does not shift the grid), the one at the start
    # instant the start state. Whether that instant was skipped is the machine's
    # load (printed); a stall of 1 s (200 periods) anywhere in the movement is not.
    stamps = np.array([_stamp_ns(m) for m in msgs])
    assert np.all((stamps - motion.start_ns) % 5_000_000 == 0) and np.all(np.diff(stamps) > 0)
    assert moving and _stamp_ns(moving[0]) >= motion.start_ns
    if _stamp_ns(moving[0]) == motion.start_ns:
        assert np.all(_linear(moving[0]) == 0.0)
    end_ns = motion.start_ns + round(trajectory.duration * 1e9)
    covering = np.diff([motion.start_ns - 5_000_000] + [_stamp_ns(m) for m in moving] + [end_ns])
    print(f'\n[minjerk] {len(moving)} moving samples of 200 instants, first '
          f'{(_stamp_ns(moving[0]) - motion.start_ns) // 5_000_000} periods after the start, '
          f'largest gap {covering.max() * 1e-6:.1f} ms')
    assert covering.max() < 1_000_000_000, covering.max()
    for msg in moving:
        t = (_stamp_ns(msg) - motion.start_ns) * 1e-9
        assert _linear(msg) == pytest.approx(_pad(trajectory.velocity(t)), abs=1e-12)
        assert msg.header.frame_id == 'world'
    # (Each received sample is the plan's velocity at its stamp, above; which samples
    # arrive is the machine's load: a loaded machine can lose those around the peak
    # speed, so the received peak is printed, not compared with the plan's.)
    peak = max(np.linalg.norm(_linear(m)) for m in moving)
    samples = trajectory.velocity(np.linspace(0.0, trajectory.duration, 2001))
    print(f'[minjerk] received peak speed {peak!r} m/s, planned '
          f'{np.linalg.norm(samples, axis=1).max()!r} m/s')
    # After the end: at rest at the goal, zero velocity.
    assert np.all(_linear(msgs[-1]) == 0.0)
    rest = [m for m in msgs if _stamp_ns(m) - motion.start_ns >= trajectory.duration * 1e9]
    assert rest and all(np.all(_linear(m) == 0.0) for m in rest)
    assert [h.poses[-1].pose.position.x, h.poses[-1].pose.position.y] == [0.0, 0.3]
    # Path republished on start, stamped with the passage times.
    path = h.paths[-1]
    assert _stamp_ns(path) == motion.start_ns
    assert _stamp_ns(path.poses[-1]) - motion.start_ns == pytest.approx(1e9, abs=1)
    assert path.poses[-1].pose.position.y == pytest.approx(0.3)


def test_rate_and_start_round_trip(harness, record_property):
    # Timing is measured here and printed, never asserted (benchmarks/bench_stream.py
    # measures it against a bare publisher); what is asserted holds on any load.
    rate = 100.0
    h = harness(stamped=True)
    began = len(h.velocities)
    time.sleep(2.0)  # the window measured (printed)
    assert wait_until(lambda: len(h.velocities) > began + 10, timeout=10.0)
    arrivals = np.array([t for t, _ in h.velocities[began:]])
    stamps = np.array([_stamp_ns(m) for _, m in h.velocities[began:]])
    measured = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    gaps = np.diff(arrivals)
    for _ in range(20):
        h.trigger('start')
        h.trigger('stop')
    trips = np.array([seconds for which, seconds in h.round_trips if which == 'start']) * 1e3
    record_property('publish_rate_hz', round(float(measured), 2))
    record_property('start_rtt_ms_p50', round(float(np.median(trips)), 3))
    print(f'\n[minjerk] in-process: publish rate {measured:.2f} Hz (nominal {rate:g}), '
          f'max gap {gaps.max() * 1e3:.1f} ms; ~/start round trip (re-planning) '
          f'p50 {np.median(trips):.2f} ms, max {trips.max():.2f} ms over {len(trips)} calls')
    assert len(stamps) > 10 and np.all(np.diff(stamps) > 0)
    assert np.all(np.diff(stamps) % 10_000_000 == 0)  # on the 100 Hz grid
    assert all(response.success for response in [h.trigger('start'), h.trigger('stop')])


def test_unstamped_twist_follows_the_velocity_profile(harness):
    h = harness()
    _, motion, msgs = _run_movement(h)
    trajectory = motion.trajectory
    curve = _pad_rows(trajectory.velocity(np.linspace(0.0, trajectory.duration, 20001)))
    distances = [np.min(np.linalg.norm(curve - _linear(m), axis=1)) for m in msgs]
    assert max(distances) < 2e-4
    assert all(m.angular.x == m.angular.y == m.angular.z == 0.0 for m in msgs)
    assert np.all(_linear(msgs[-1]) == 0.0)


def _pad_rows(rows):
    out = np.zeros((len(rows), 3))
    out[:, :rows.shape[1]] = rows
    return out


def test_parameters_through_services_replan_at_once(harness):
    h = harness()
    results = h.set_params(goal=[0.3, 0.0], via_points=[0.2, 0.2])
    assert all(r.successful for r in results), results
    trajectory = h.node.pending_trajectory
    assert trajectory.goal.tolist() == [0.3, 0.0]
    assert trajectory.via_times[0] / trajectory.duration == pytest.approx(0.5245, abs=5e-4)
    assert wait_until(lambda: h.paths and h.paths[-1].poses[-1].pose.position.x == 0.3)
    # Integers and [] from the command line are taken as doubles / double[].
    assert all(r.successful for r in h.set_params(duration=2, via_points=[]))
    assert h.node.get_parameter('duration').type_ == Parameter.Type.DOUBLE
    assert h.node.get_parameter('via_points').type_ == Parameter.Type.DOUBLE_ARRAY
    assert h.node.pending_trajectory.duration == 2.0
    assert len(h.node.pending_trajectory.via_times) == 0
    # Foreign parameters pass through untouched.
    assert h.set_params(use_sim_time=False)[0].successful


def test_atomic_change_of_dimension(harness):
    h = harness()
    (result,) = h.set_params(goal=[0.1, 0.2, 0.3])
    assert not result.successful and 'via_points' in result.reason
    result = h.set_params_atomically(goal=[0.1, 0.2, 0.3], via_points=[0.0, 0.2, 0.1])
    assert result.successful, result.reason
    trajectory = h.node.pending_trajectory
    assert trajectory.dim == 3 and trajectory.start.tolist() == [0.0, 0.0, 0.0]
    _, motion, msgs = _run_movement(h)
    assert h.poses[-1].pose.position.z == pytest.approx(0.3)
    assert max(abs(_linear(m)[2]) for m in msgs) > 0.0


REJECTIONS = [
    ('goal', Parameter('goal', Parameter.Type.DOUBLE_ARRAY, [math.nan, 0.3]), 'goal'),
    ('goal', Parameter('goal', Parameter.Type.DOUBLE_ARRAY, [math.inf, 0.3]), 'goal'),
    ('goal', Parameter('goal', Parameter.Type.STRING, '[0.3, 0]'), 'goal'),
    ('goal', Parameter('goal', Parameter.Type.DOUBLE_ARRAY, []), 'goal'),
    ('goal', Parameter('goal', Parameter.Type.DOUBLE_ARRAY, [0.1] * 4), 'goal'),
    ('goal', Parameter('goal', Parameter.Type.DOUBLE_ARRAY, [0.1, 0.2, 0.3]), 'via_points'),
    ('goal', Parameter('goal', Parameter.Type.DOUBLE_ARRAY, [0.1, 0.2]), 'goal'),
    ('via_points', Parameter('via_points', Parameter.Type.DOUBLE_ARRAY, [0.1]), 'via_points'),
    ('via_points', Parameter('via_points', Parameter.Type.DOUBLE_ARRAY, [0.0, 0.3]),
     'via_points'),
    ('via_points', Parameter('via_points', Parameter.Type.DOUBLE_ARRAY, [-math.inf, 0.0]),
     'via_points'),
    ('via_points', Parameter('via_points', Parameter.Type.BOOL, True), 'via_points'),
    ('duration', Parameter('duration', Parameter.Type.DOUBLE, 0.0), 'duration'),
    ('duration', Parameter('duration', Parameter.Type.DOUBLE, -1.0), 'duration'),
    ('duration', Parameter('duration', Parameter.Type.DOUBLE, 1e9), 'duration'),
    ('duration', Parameter('duration', Parameter.Type.DOUBLE, math.nan), 'duration'),
    ('duration', Parameter('duration', Parameter.Type.STRING, 'fast'), 'duration'),
    ('start', Parameter('start', Parameter.Type.DOUBLE_ARRAY, [0.0]), 'start'),
    ('start', Parameter('start', Parameter.Type.DOUBLE_ARRAY, [0.1, 0.2]), 'start'),
    ('rate_hz', Parameter('rate_hz', Parameter.Type.DOUBLE, 500.0), 'rate_hz'),
    ('stamped', Parameter('stamped', Parameter.Type.BOOL, True), 'stamped'),
    ('initial_position', Parameter('initial_position', Parameter.Type.DOUBLE_ARRAY,
                                   [0.1, 0.1]), 'initial_position'),
    ('frame_id', Parameter('frame_id', Parameter.Type.STRING, ''), 'frame_id'),
    ('frame_id', Parameter('frame_id', Parameter.Type.INTEGER, 3), 'frame_id'),
    ('publish_when_idle', Parameter('publish_when_idle', Parameter.Type.INTEGER, 1),
     'publish_when_idle'),
    ('stop_duration', Parameter('stop_duration', Parameter.Type.DOUBLE, -0.1),
     'stop_duration'),
]


def test_rejections_leave_plan_and_stream_untouched(harness):
    h = harness(stamped=True)
    before = h.node.pending_trajectory
    values = {name: h.node.get_parameter(name).value for name in params.SPECS}
    before_count = len(h.velocities)
    response = h.trigger('start')
    assert response.success
    motion = h.started()
    for name, parameter, named in REJECTIONS:
        future = h.parameters.set_parameters([parameter])
        assert wait_until(future.done)
        (result,) = future.result().results
        assert not result.successful, (name, parameter.value)
        assert named in result.reason, (parameter.value, result.reason)
        assert h.node.pending_trajectory is before
        assert h.started() is motion  # not replaced (it may have ended)
        assert h.node.describe_parameter(name).type == \
            h.node.get_parameter(name).type_.value
    for name, value in values.items():
        assert h.node.get_parameter(name).value == value, name
    assert wait_until(lambda: h.node.running_motion is None, timeout=15.0)
    trajectory = motion.trajectory
    for msg in h.messages_after(before_count):
        t = (_stamp_ns(msg) - motion.start_ns) * 1e-9
        if t >= 0.0:
            assert _linear(msg) == pytest.approx(_pad(trajectory.velocity(t)), abs=1e-12)


def test_start_while_moving_replans_continuously(harness):
    # A 10 s movement: the next request must come while it runs, and on a loaded
    # machine a round trip can take most of a second.
    h = harness(stamped=True, rate_hz=500.0, duration=10.0)
    before = len(h.velocities)
    assert h.trigger('start').success
    time.sleep(0.4)
    assert all(r.successful for r in h.set_params(goal=[0.3, 0.0], via_points=[],
                                                  duration=1.0))
    response = h.trigger('start')
    assert response.success and 're-planned' in response.message
    second = h.started()
    assert wait_until(lambda: h.node.running_motion is None, timeout=15.0)
    _until_at_rest(h, before)
    msgs = h.messages_after(before)
    velocities = np.array([_linear(m) for m in msgs])
    stamps = np.array([_stamp_ns(m) for m in msgs]) * 1e-9
    # No jump: each sample-to-sample change is what the plans' acceleration allows
    # over the time between the two samples (a late tick is not a jump).
    steps = np.linalg.norm(np.diff(velocities, axis=0), axis=1)
    times = np.linspace(0.0, 1.0, 2001)
    bound = max(np.linalg.norm(second.trajectory.acceleration(times), axis=1).max(),
                np.linalg.norm(h.node.pending_trajectory.acceleration(times), axis=1).max())
    assert np.all(steps <= 1.05 * bound * np.diff(stamps) + 1e-9)
    assert np.all(velocities[-1] == 0.0)
    assert h.poses[-1].pose.position.x == pytest.approx(0.3)
    assert h.poses[-1].pose.position.y == pytest.approx(0.0)


@pytest.mark.parametrize('stop_duration', [0.0, 0.2])
def test_stop_brings_the_reference_to_rest(harness, stop_duration):
    # A 10 s movement: the next request must come while it runs, and on a loaded
    # machine a round trip can take most of a second.
    h = harness(stop_duration=stop_duration, duration=10.0)
    assert h.trigger('start').success
    time.sleep(0.4)
    before = len(h.velocities)
    response = h.trigger('stop')
    assert response.success
    if stop_duration == 0.0:
        assert 'stopped at' in response.message and h.node.running_motion is None
    else:
        assert 'stopping in 0.2 s' in response.message
    assert wait_until(lambda: h.node.running_motion is None, timeout=10.0)
    _until_at_rest(h, before, moved=False)
    # Five samples at rest (publish_when_idle): a bounded wait for them to arrive.
    at_rest = len(h.velocities)
    assert wait_until(lambda: len(h.velocities) >= at_rest + 5, timeout=10.0)
    msgs = h.messages_after(before)
    assert np.all(_linear(msgs[-1]) == 0.0)
    speeds = [np.linalg.norm(_linear(m)) for m in msgs]
    assert speeds[-5:] == [0.0] * 5
    rest = h.poses[-1].pose.position
    assert 0.0 < rest.y < 0.3
    # The next start goes on from where the reference rests.
    response = h.trigger('start')
    assert response.success
    assert h.started().trajectory.start.tolist() == pytest.approx([rest.x, rest.y])
    assert h.trigger('stop').success
    assert h.trigger('stop').message.startswith(('already at rest', 'stop'))


def test_publish_when_idle_false_sends_one_zero_at_the_end(harness):
    h = harness(publish_when_idle=False)
    time.sleep(0.3)
    assert h.velocities == []
    _, motion, msgs = _run_movement(h)
    count = len(h.velocities)
    time.sleep(0.3)
    assert len(h.velocities) == count
    assert np.all(_linear(msgs[-1]) == 0.0)
    assert not np.all(_linear(msgs[-2]) == 0.0)
    assert h.set_params(publish_when_idle=True)[0].successful
    assert wait_until(lambda: len(h.velocities) > count + 5)


def test_explicit_start_position(harness):
    h = harness()
    assert h.set_params(start=[0.05, 0.0])[0].successful
    assert h.node.pending_trajectory.start.tolist() == [0.05, 0.0]
    response, motion, _ = _run_movement(h)
    # What runs is the plan rebuilt from its message: the pending plan to round-off.
    pending = h.node.pending_trajectory
    times = np.linspace(0.0, pending.duration, 101)
    np.testing.assert_allclose(motion.trajectory.position(times), pending.position(times),
                               rtol=0.0, atol=1e-12)
    assert motion.trajectory.start.tolist() == [0.05, 0.0]
    assert h.set_params(start=[])[0].successful
    assert h.node.get_parameter('start').type_ == Parameter.Type.DOUBLE_ARRAY


def _slow_planner(node, seconds):
    """Make the node's planner take ``seconds`` longer (an injected delay), through ROS."""
    original = node._plan_within_limits

    def slow(*args, **kwargs):
        time.sleep(seconds)
        return original(*args, **kwargs)

    node._plan_within_limits = slow


def _no_velocity_step(msgs, trajectories):
    """Assert each sample-to-sample change is within the plans' acceleration times dt."""
    velocities = np.array([_linear(m) for m in msgs])
    stamps = np.array([_stamp_ns(m) for m in msgs]) * 1e-9
    times = np.linspace(0.0, 1.0, 4001)
    bound = max(np.linalg.norm(t.acceleration(times * t.duration), axis=1).max()
                for t in trajectories)
    steps = np.linalg.norm(np.diff(velocities, axis=0), axis=1)
    assert np.all(steps <= 1.02 * bound * np.diff(stamps) + 1e-12), \
        (steps.max(), bound * np.diff(stamps)[steps.argmax()])


def test_a_slow_plan_at_rest_starts_with_its_start_state(harness):
    # The second ~/start after a movement has ended plans from where it rests;
    # the plan takes 0.25 s longer: the movement starts after it, no step.
    h = harness(stamped=True)
    _run_movement(h, extra=0.1)
    _slow_planner(h.node, 0.25)
    before = len(h.velocities)
    sent_ns = h.node.get_clock().now().nanoseconds
    response = h.trigger('start')
    assert response.success, response.message
    motion = h.started()
    assert motion.start_ns >= sent_ns + 250_000_000  # timed from after planning
    assert wait_until(lambda: h.node.running_motion is None, timeout=10.0)
    _until_at_rest(h, before)
    msgs = h.messages_after(before)
    first = [m for m in msgs if _stamp_ns(m) >= motion.start_ns][0]
    # On the grid of the start; the start state at the start instant (unless a late
    # stream skipped that instant: the load's, not the node's; the step check below
    # then still sees any jump from rest).
    assert (_stamp_ns(first) - motion.start_ns) % 10_000_000 == 0
    if _stamp_ns(first) == motion.start_ns:
        assert np.all(_linear(first) == 0.0)
    _no_velocity_step(msgs, [motion.trajectory])


def test_a_slow_replan_while_moving_is_continuous(harness):
    # A 10 s movement: the next request must come while it runs, and on a loaded
    # machine a round trip can take most of a second.
    h = harness(stamped=True, rate_hz=200.0)
    assert h.set_params(duration=10.0)[0].successful
    before = len(h.velocities)
    assert h.trigger('start').success
    first = h.started()
    time.sleep(0.5)
    assert h.set_params_atomically(goal=[0.3, 0.0], via_points=[], duration=1.0).successful
    _slow_planner(h.node, 0.25)  # 50 periods: the first prediction is overrun
    response = h.trigger('start')
    assert response.success and 're-planned' in response.message, response.message
    second = h.started()
    # Planned from the first movement's state at the instant the second starts.
    p, v, a = first.trajectory.state((second.start_ns - first.start_ns) * 1e-9)
    assert second.trajectory.start.tolist() == p.tolist()
    assert second.trajectory.start_velocity.tolist() == v.tolist()
    assert second.trajectory.start_acceleration.tolist() == a.tolist()
    assert wait_until(lambda: h.node.running_motion is None, timeout=10.0)
    _until_at_rest(h, before)
    _no_velocity_step(h.messages_after(before), [first.trajectory, second.trajectory])
    assert h.poses[-1].pose.position.x == pytest.approx(0.3)


def test_with_publish_when_idle_false_a_stop_at_rest_sends_nothing(harness):
    # A 10 s movement: the next request must come while it runs, and on a loaded
    # machine a round trip can take most of a second.
    h = harness(publish_when_idle=False, stop_duration=0.0, duration=10.0)
    response = h.trigger('stop')
    assert response.success and response.message == 'already at rest at [0.0, 0.0] m'
    time.sleep(0.3)
    assert h.velocities == []
    # An immediate stop while moving sends its one zero, and nothing after it.
    assert h.trigger('start').success
    time.sleep(0.3)
    response = h.trigger('stop')
    assert response.message.startswith('stopped at [')
    assert wait_until(lambda: h.node.running_motion is None, timeout=10.0)
    _until_at_rest(h, 0)
    count = len(h.velocities)
    assert np.all(_linear(h.velocities[-1][1]) == 0.0)
    assert not np.all(_linear(h.velocities[-2][1]) == 0.0)
    # At rest it says where, with the movement's two axes, numbers as repr.
    rest = h.poses[-1].pose.position
    assert h.trigger('stop').message == f'already at rest at [{rest.x!r}, {rest.y!r}] m'
    time.sleep(0.3)
    assert len(h.velocities) == count
