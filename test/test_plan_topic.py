"""~/plan and ~/plan_preview through ROS: received, rebuilt, compared with plan() to 1e-12."""

import re
import time

from conftest import wait_until
from minjerk_ros.planning.stopping import plan_stop
from minjerk_ros.ros import messages
from minjerk_ros.trajectory import plan
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = pytest.mark.timeout(90)

EXACT = 1e-12
PLAN_QOS = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _relative_error(expected, actual):
    scale = np.abs(expected).max()
    return np.abs(actual - expected).max() / (scale if scale > 0.0 else 1.0)


def _assert_same_curve(expected, actual, tolerance=EXACT):
    times = np.concatenate([[-0.1], np.linspace(0.0, expected.duration, 4001),
                            expected.breakpoints, [expected.duration + 0.1]])
    for name in ('position', 'velocity', 'acceleration'):
        error = _relative_error(getattr(expected, name)(times), getattr(actual, name)(times))
        assert error <= tolerance, f'{name}: relative error {error:.3g}'


class PlanListener:
    """Subscriptions to ~/plan and ~/plan_preview on a client node; messages kept in order."""

    def __init__(self, node, name='minjerk'):
        self.plans = []
        self.previews = []
        node.create_subscription(MultiDOFJointTrajectory, f'{name}/plan', self.plans.append,
                                 PLAN_QOS)
        node.create_subscription(MultiDOFJointTrajectory, f'{name}/plan_preview',
                                 self.previews.append, PLAN_QOS)

    def plan_stamped(self, stamp_ns, timeout=15.0):
        """Return the ~/plan message with this header stamp (waits, bounded)."""
        def find():
            return next((m for m in reversed(self.plans)
                         if messages.stamp_nanoseconds(m.header.stamp) == stamp_ns), None)
        assert wait_until(lambda: find() is not None, timeout), \
            f'no ~/plan stamped {stamp_ns} ns; got {[m.header.stamp for m in self.plans]}'
        return find()


def _started(h, listener, **values):
    if values:
        result = h.set_params_atomically(**values)
        assert result.successful, result.reason
    response = h.trigger('start')
    assert response.success, response.message
    running = h.started()
    msg = listener.plan_stamped(running.start_ns)
    assert f'~/plan stamp {running.start_ns // 10 ** 9}.{running.start_ns % 10 ** 9:09d} s' \
        in response.message
    return running, msg


def _check_against_plan(msg, running, start, goal, duration, via, v0=None, a0=None):
    dim = len(goal)
    rebuilt = messages.trajectory_from_message(msg, dim=dim)
    # 1. The node's own plan, the one it samples for the stream.
    _assert_same_curve(running.trajectory, rebuilt)
    # 2. plan() with the passage times the node chose (whole nanoseconds) ...
    expected = plan(start, goal, duration, via, via_times=rebuilt.via_times,
                    start_velocity=v0, start_acceleration=a0)
    _assert_same_curve(expected, rebuilt)
    # 3. ... which are the least-cost ones, rounded to the nanosecond.
    free = plan(start, goal, duration, via, start_velocity=v0, start_acceleration=a0)
    assert np.abs(rebuilt.via_times - free.via_times).max(initial=0.0) <= 0.5e-9 + 1e-15
    assert rebuilt.cost() == pytest.approx(free.cost(), rel=1e-12)
    assert msg.header.frame_id == 'world' and msg.joint_names == ['minjerk']
    assert messages.stamp_nanoseconds(msg.header.stamp) == running.start_ns != 0
    return rebuilt


@pytest.mark.parametrize('name, values, via', [
    ('straight', {'goal': [0.3, 0.0], 'via_points': []}, []),
    ('one_via', {'goal': [0.0, 0.3], 'via_points': [0.1, 0.2]}, [[0.1, 0.2]]),
    ('three_via', {'goal': [0.3, 0.1, 0.2], 'duration': 2.0,
                   'via_points': [0.1, 0.05, 0.1, 0.2, -0.05, 0.15, 0.25, 0.1, 0.3]},
     [[0.1, 0.05, 0.1], [0.2, -0.05, 0.15], [0.25, 0.1, 0.3]]),
])
def test_plan_message_is_the_plan(harness, name, values, via):
    h = harness()
    listener = PlanListener(h.client)
    running, msg = _started(h, listener, **values)
    goal = values['goal']
    start = [0.0] * len(goal)
    _check_against_plan(msg, running, start, goal, values.get('duration', 1.0), via)
    assert len(msg.points) == len(via) + 2


def test_replan_while_moving_and_smooth_stop(harness):
    # A 10 s movement: the next request must come while it runs, and on a loaded
    # machine a round trip can take most of a second.
    h = harness(stop_duration=0.2, duration=10.0)
    listener = PlanListener(h.client)
    first, first_msg = _started(h, listener)
    old = messages.trajectory_from_message(first_msg, dim=2)
    time.sleep(0.3)
    assert h.set_params_atomically(goal=[0.2, 0.1], via_points=[0.1, 0.0],
                                   duration=6.0).successful
    second, msg = _started(h, listener)
    # The re-plan starts from the old plan's state at its start instant, exactly.
    t = (second.start_ns - first.start_ns) * 1e-9
    p, v, a = old.state(t)
    rebuilt = _check_against_plan(msg, second, p, [0.2, 0.1], 6.0, [[0.1, 0.0]], v, a)
    for expected, got in zip((p, v, a), rebuilt.state(0.0)):
        np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-15)
    time.sleep(0.3)
    response = h.trigger('stop')
    assert response.success and 'stopping' in response.message, response.message
    state = h.node._reference.state  # the stop, or its Rest if it has ended already
    stop = state if hasattr(state, 'trajectory') else state.after
    assert stop.kind == 'stopping'
    stop_msg = listener.plan_stamped(stop.start_ns)
    assert f'{stop.start_ns % 10 ** 9:09d} s' in response.message
    t = (stop.start_ns - second.start_ns) * 1e-9
    p, v, a = rebuilt.state(t)
    stopped = messages.trajectory_from_message(stop_msg, dim=2)
    _assert_same_curve(stop.trajectory, stopped)
    _assert_same_curve(plan_stop(p, v, a, 0.2).trajectory, stopped)
    assert len(stop_msg.points) == 2


def test_immediate_stop_publishes_a_hold(harness):
    # A 10 s movement: the next request must come while it runs, and on a loaded
    # machine a round trip can take most of a second.
    h = harness(stop_duration=0.0, duration=10.0)
    listener = PlanListener(h.client)
    _started(h, listener)
    time.sleep(0.2)
    response = h.trigger('stop')
    assert response.success and 'stopped at' in response.message
    state = h.node._reference.state
    msg = listener.plan_stamped(state.start_ns)
    (point,) = msg.points
    translation = point.transforms[0].translation
    assert [translation.x, translation.y] == list(state.position[:2])
    assert point.velocities[0].linear.x == point.velocities[0].linear.y == 0.0


def test_a_frame_change_publishes_the_running_plan_again_in_the_new_frame(harness):
    h = harness()
    listener = PlanListener(h.client)
    running, msg = _started(h, listener)
    count = len(listener.plans)
    (result,) = h.set_params(frame_id='odom')
    assert result.successful, result.reason
    assert wait_until(lambda: len(listener.plans) > count, timeout=15.0)
    again = listener.plans[-1]
    assert again.header.frame_id == 'odom'
    assert messages.stamp_nanoseconds(again.header.stamp) == running.start_ns
    _assert_same_curve(running.trajectory, messages.trajectory_from_message(again, dim=2))
    # A late joiner (transient local) gets the plan in the new frame.
    late = PlanListener(h.client)
    assert wait_until(lambda: late.plans, timeout=15.0)
    assert late.plans[-1].header.frame_id == 'odom'
    assert messages.stamp_nanoseconds(late.plans[-1].header.stamp) == running.start_ns


def test_preview_follows_accepted_parameters_with_stamp_zero(harness):
    h = harness()
    listener = PlanListener(h.client)
    assert wait_until(lambda: listener.previews, timeout=15.0)  # transient local, from setup
    first = listener.previews[-1]
    assert messages.stamp_nanoseconds(first.header.stamp) == 0
    _assert_same_curve(h.node.pending_trajectory, messages.trajectory_from_message(first, 2))
    count = len(listener.previews)
    result = h.set_params_atomically(goal=[0.3, 0.0], via_points=[0.2, 0.2])
    assert result.successful
    assert wait_until(lambda: len(listener.previews) > count, timeout=15.0)
    preview = listener.previews[-1]
    assert messages.stamp_nanoseconds(preview.header.stamp) == 0
    rebuilt = messages.trajectory_from_message(preview, dim=2)
    _assert_same_curve(h.node.pending_trajectory, rebuilt)
    expected = plan([0.0, 0.0], [0.3, 0.0], 1.0, [[0.2, 0.2]], via_times=rebuilt.via_times)
    _assert_same_curve(expected, rebuilt)
    # A refusal publishes nothing; the running plan is not touched by a preview.
    count = len(listener.previews)
    (refused,) = h.set_params(via_points=[0.1])
    assert not refused.successful
    time.sleep(0.2)
    assert len(listener.previews) == count
    assert not listener.plans  # nothing started


def test_installed_node_plan_message_and_a_refusal(node_process):
    # The colcon-installed minjerk_node with config/minjerk.yaml (limits 1 m/s, 6 m/s^2).
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    proc = node_process('-p', 'stamped:=true')
    listener = PlanListener(proc.client)
    assert wait_until(lambda: listener.previews, timeout=10.0)
    start, goal, via = [0.0, 0.0], [0.0, 0.3], [[0.1, 0.2]]
    preview = messages.trajectory_from_message(listener.previews[-1], dim=2)
    assert messages.stamp_nanoseconds(listener.previews[-1].header.stamp) == 0
    _assert_same_curve(plan(start, goal, 1.0, via, via_times=preview.via_times), preview)

    def set_duration(value):
        (result,) = proc.call(proc.parameters.set_parameters([
            Parameter('duration', Parameter.Type.DOUBLE, value)])).results
        return result

    refused = set_duration(0.3)
    assert not refused.successful
    assert 'exceeds max_velocity=1.0 m/s' in refused.reason, refused.reason
    assert 'the shortest duration within the limits is' in refused.reason

    count = len(proc.velocities)
    response = proc.call(proc.start.call_async(Trigger.Request()))
    assert response.success, response.message
    match = re.search(r'~/plan stamp (\d+)\.(\d{9}) s', response.message)
    assert match, response.message
    stamp_ns = int(match.group(1)) * 10 ** 9 + int(match.group(2))
    msg = listener.plan_stamped(stamp_ns, timeout=10.0)
    rebuilt = messages.trajectory_from_message(msg, dim=2)
    _assert_same_curve(plan(start, goal, 1.0, via, via_times=rebuilt.via_times), rebuilt)
    free = plan(start, goal, 1.0, via)
    assert abs(rebuilt.via_times[0] - free.via_times[0]) <= 0.5e-9 + 1e-15
    # A refusal while it runs changes nothing: no new plan, the stream is this plan.
    plans = len(listener.plans)
    assert not set_duration(0.2).successful
    assert wait_until(lambda: any(
        (m.header.stamp.sec * 10 ** 9 + m.header.stamp.nanosec - stamp_ns) * 1e-9 > 1.2
        for _, m in proc.velocities[count:]), timeout=10.0)
    assert len(listener.plans) == plans
    moving = []
    received = proc.velocities[count:]
    stamps = np.array([messages.stamp_nanoseconds(m.header.stamp) for _, m in received])
    for _, sample in received:
        t = (messages.stamp_nanoseconds(sample.header.stamp) - stamp_ns) * 1e-9
        if 0.0 <= t < rebuilt.duration:
            moving.append(messages.stamp_nanoseconds(sample.header.stamp))
            velocity = [sample.twist.linear.x, sample.twist.linear.y]
            assert velocity == pytest.approx(rebuilt.velocity(t).tolist(), rel=1e-12,
                                             abs=1e-15)
    # How many samples arrive in the movement depends on the machine's load (a late
    # stream skips instants): printed, not asserted. Asserted: stamps strictly
    # increasing on the 100 Hz grid of the start, and the movement covered with no
    # gap of 1 s (100 periods: a stalled stream, not scheduling delay).
    print(f'\n[minjerk] {len(moving)} moving samples of {round(rebuilt.duration * 100)} '
          f'grid instants; largest stamp gap {np.diff(stamps).max() * 1e-6:.1f} ms')
    assert np.all(np.diff(stamps) > 0)
    assert np.all((stamps - stamp_ns) % 10_000_000 == 0)
    end_ns = stamp_ns + round(rebuilt.duration * 1e9)
    covering = np.diff(np.concatenate(([stamp_ns - 10_000_000], moving, [end_ns])))
    assert moving and covering.max() < 1_000_000_000, covering.max()
