"""
Bad input through the ROS interface never disturbs the running movement.

For every parameter a table of bad values (NaN, +-inf, wrong type, wrong
length, mixed dimensions, zero/negative/huge duration, via points on the
start, on the goal, duplicated, out-of-range and read-only rate) is sent
through the parameter services while a movement runs. The node runs on a
test-driven /clock (reliability_support.SimClock), so the disturbed run can
be compared sample by sample, bit for bit, with an undisturbed run of the
same movement and with ``trajectory.plan`` at the same times.
"""

import math

from conftest import call_future
from minjerk_ros.motion import params
from minjerk_ros.trajectory import plan
import numpy as np
import pytest
from rclpy.parameter import Parameter
from reliability_support import linear, pad3, position, sim_harness, stamp_ns

pytestmark = pytest.mark.timeout(90)

NAN, INF = math.nan, math.inf
RATE = 100.0
# The movement that runs during every disturbance: the chapter's first example,
# always from the origin (explicit start, so both runs are the same movement).
GOAL, VIA, DURATION, START = [0.0, 0.3], [0.1, 0.2], 1.0, [0.0, 0.0]

# parameter -> [(value, names the reason must contain)], sent one at a time.
SINGLE = {
    'goal': [
        ([NAN, 0.3], ('goal',)), ([INF, 0.3], ('goal',)), ([0.0, -INF], ('goal',)),
        ('[0.3, 0]', ('goal',)), (True, ('goal',)), (0.3, ('goal',)), (3, ('goal',)),
        ([], ('goal',)), ([0.1, 0.2, 0.3, 0.4], ('goal',)), (['0.1', '0.2'], ('goal',)),
        ([True, False], ('goal',)),
        # Mixed dimensions: a 3-D goal with the 2-D via point.
        ([0.1, 0.2, 0.3], ('via_points', 'goal')),
        # A 1-D goal: the via point list no longer fits either.
        ([0.2], ('goal',)),
        # The goal on the via point.
        ([0.1, 0.2], ('goal',)),
        # (The goal on the start is plannable: a loop through the via point, or,
        # straight, a movement that stays at rest.) Huge: not representable.
        ([1e308, -1e308], ('goal',)),
    ],
    'via_points': [
        ([NAN, 0.2], ('via_points',)), ([0.1, INF], ('via_points',)),
        ([-INF, 0.0], ('via_points',)), ('[0.1, 0.2]', ('via_points',)),
        (True, ('via_points',)), (0.1, ('via_points',)), ([0.1], ('via_points',)),
        ([0.1, 0.2, 0.3], ('via_points', 'goal')), (['a', 'b'], ('via_points',)),
        # On the start, on the goal, duplicated.
        ([0.0, 0.0], ('via_points',)), ([0.0, 0.3], ('via_points',)),
        ([0.1, 0.2, 0.1, 0.2], ('via_points',)),
        ([1e308, 1e308], ('via_points',)),
    ],
    'duration': [
        (0.0, ('duration',)), (0, ('duration',)), (-1.0, ('duration',)),
        (-INF, ('duration',)), (INF, ('duration',)), (NAN, ('duration',)),
        (1e9, ('duration',)), (3600.5, ('duration',)), (0.009, ('duration',)),
        ('fast', ('duration',)), ('1.0', ('duration',)), (True, ('duration',)),
        ([1.0], ('duration',)),
    ],
    'start': [
        ([NAN, 0.0], ('start',)), ([0.0, INF], ('start',)), ([0.1], ('start',)),
        ([0.1, 0.2, 0.3], ('start',)), ([0.1] * 4, ('start',)), ('x', ('start',)),
        (True, ('start',)), (0.0, ('start',)),
        # The start on the via point.
        ([0.1, 0.2], ('start',)),
    ],
    'rate_hz': [
        (0.0, ('rate_hz',)), (-5.0, ('rate_hz',)), (0.5, ('rate_hz',)),
        (1e6, ('rate_hz',)), (NAN, ('rate_hz',)), (INF, ('rate_hz',)),
        ('fast', ('rate_hz',)),
        # In range, but read-only: the rate cannot change while publishing.
        (500.0, ('rate_hz',)),
    ],
    'other': [
        # Not movement parameters, refused all the same and never disturbing.
        ('', ('frame_id',)), ('a b', ('frame_id',)), (3, ('frame_id',)),
        (1, ('publish_when_idle',)), ('yes', ('publish_when_idle',)),
        (-0.1, ('stop_duration',)), (10.5, ('stop_duration',)), (NAN, ('stop_duration',)),
        (True, ('stamped',)), ([0.1, 0.1], ('initial_position',)),
        # Control characters in a frame id.
        ('arm\x01base', ('frame_id',)), ('arm\tbase', ('frame_id',)),
    ],
}
OTHER_NAMES = ['frame_id', 'frame_id', 'frame_id', 'publish_when_idle', 'publish_when_idle',
               'stop_duration', 'stop_duration', 'stop_duration', 'stamped',
               'initial_position', 'frame_id', 'frame_id']

# Several parameters at once (set_parameters_atomically): refused as a whole.
ATOMIC = [
    # Mixed dimensions.
    ({'goal': [0.1, 0.2, 0.3], 'via_points': [0.1, 0.2]}, ('via_points',)),
    ({'goal': [0.1, 0.2], 'start': [0.0, 0.0, 0.0]}, ('start',)),
    ({'goal': [0.1, 0.2, 0.3], 'via_points': [0.1, 0.2, NAN]}, ('via_points',)),
    # Via point on the start, on the goal, duplicated, with a new start or goal.
    ({'start': [0.05, 0.05], 'via_points': [0.05, 0.05]}, ('start', 'via_points')),
    ({'goal': [0.2, 0.2], 'via_points': [0.2, 0.2]}, ('goal', 'via_points')),
    ({'goal': [0.2, 0.2], 'via_points': [0.1, 0.1, 0.1, 0.1]}, ('goal', 'via_points')),
    # One good change with one bad one: nothing of it is stored.
    ({'goal': [0.3, 0.0], 'duration': -1.0}, ('duration',)),
    ({'via_points': [], 'rate_hz': 5000.0}, ('rate_hz',)),
    ({'duration': 2.0, 'start': [NAN, 0.0]}, ('start',)),
    # A dimension change without its via points: the stored 2-D via point would be
    # read as two 1-D points.
    ({'goal': [0.3], 'start': [0.0]}, ('goal', 'via_points')),
]


def _record_run(h, clock, disturb=None):
    """Start the movement, tick to its end; return [(t_ns, velocity, position)]."""
    response = h.trigger('start')
    assert response.success, response.message
    start_ns = h.node.running_motion.start_ns  # the next sample's instant
    samples = []
    steps = int(round(DURATION * RATE))
    for k in range(steps + 1):  # the first tick is the start, the last (t = duration) zero
        if disturb is not None:
            disturb(k)
        msg = clock.tick()
        samples.append((stamp_ns(msg) - start_ns, linear(msg),
                        position(clock.pose_at(stamp_ns(msg)))))
    assert h.node.running_motion is None
    return samples


def _snapshot(node):
    return {name: node.get_parameter(name).value for name in params.SPECS}


def _assert_refused(result, value, names):
    assert not result.successful, f'accepted {value!r}'
    # The reason names the parameter at fault (for a pair, at least one of the two).
    assert any(name in result.reason for name in names), (value, result.reason)


def _requests(group):
    if group == 'atomic':
        return [('atomic', values, names) for values, names in ATOMIC]
    if group == 'other':
        return [(name, value, names)
                for name, (value, names) in zip(OTHER_NAMES, SINGLE['other'])]
    return [(group, value, names) for value, names in SINGLE[group]]


@pytest.mark.parametrize('group', [*SINGLE, 'atomic'])
def test_bad_input_is_refused_and_the_stream_is_untouched(harness, group):
    h, clock = sim_harness(harness, RATE, goal=GOAL, via_points=VIA, duration=DURATION,
                           start=START)
    expected = plan(START, GOAL, DURATION, [VIA])
    pending = h.node.pending_trajectory
    before = _snapshot(h.node)
    undisturbed = _record_run(h, clock)

    requests = _requests(group)
    refusals = []

    def disturb(k):
        # Two bad requests between consecutive samples, while the movement runs.
        for name, value, names in requests[2 * (k - 1):2 * k]:
            if name == 'atomic':
                result = h.parameters.set_parameters_atomically(
                    [Parameter(n, value=v) for n, v in value.items()])
                result = call_future(result).result
            else:
                (result,) = call_future(h.parameters.set_parameters(
                    [Parameter(name, value=value)])).results
            _assert_refused(result, value, names)
            refusals.append(result.reason)
            assert h.node.pending_trajectory is pending, value
            assert _snapshot(h.node) == before, value

    disturbed = _record_run(h, clock, disturb)
    assert len(refusals) == len(requests)
    assert h.node.pending_trajectory is pending
    assert _snapshot(h.node) == before
    for name in params.SPECS:  # descriptors still announce the stored types
        assert h.node.describe_parameter(name).type == h.node.get_parameter(name).type_.value
    # Identical to the undisturbed run, sample for sample, and to the plan.
    assert len(disturbed) == len(undisturbed)
    for (t_a, v_a, p_a), (t_b, v_b, p_b) in zip(undisturbed, disturbed):
        assert t_a == t_b
        assert np.array_equal(v_a, v_b) and np.array_equal(p_a, p_b), t_a
        t = t_a * 1e-9
        # The node's own plan, bit for bit; that plan is the independent one to 1e-9
        # (the node may move passage times onto whole nanoseconds, < 0.5 ns).
        assert np.array_equal(v_a, pad3(pending.velocity(t))[0]), t
        assert np.array_equal(p_a, pad3(pending.position(t))[0]), t
        assert v_a[:2] == pytest.approx(expected.velocity(t), abs=1e-9), t
        assert p_a[:2] == pytest.approx(expected.position(t), abs=1e-9), t
    # Ends at the goal at rest.
    assert np.all(disturbed[-1][1] == 0.0)
    assert np.array_equal(disturbed[-1][2], [0.0, 0.3, 0.0])
