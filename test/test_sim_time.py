"""
With use_sim_time the stream follows a test-published /clock, and pauses with it.

A movement starts at the grid instant of the first sample due after ~/start
has planned it: with the clock paused at ``now`` (whose sample has been
taken), that is ``now + period``, and its first sample is its start state.
"""

import time

from conftest import wait_until
from minjerk_ros.planning.timegrid import on_nanosecond_grid
from minjerk_ros.trajectory import plan as _plan
import numpy as np
import pytest
from reliability_support import linear, NS, pad3, position, sim_harness, stamp_ns

pytestmark = pytest.mark.timeout(60)

RATE = 100.0


def plan(*args, **kwargs):
    """Return the plan as the node runs it: passage times on whole nanoseconds."""
    return on_nanosecond_grid(_plan(*args, **kwargs))


CHAPTER = {'start': [0.0, 0.0], 'goal': [0.0, 0.3], 'duration': 1.0, 'via_points': [[0.1, 0.2]]}


def test_stream_follows_the_clock_sample_by_sample(harness):
    h, clock = sim_harness(harness, RATE)
    expected = plan(**CHAPTER)
    response = h.trigger('start')
    assert response.success, response.message
    start_ns = h.node.running_motion.start_ns
    assert start_ns == clock.now_ns + clock.period_ns
    assert wait_until(lambda: h.paths and stamp_ns(h.paths[-1]) == start_ns)
    steps = int(round(expected.duration * RATE))
    for k in range(steps):
        msg = clock.tick()
        assert stamp_ns(msg) == start_ns + k * clock.period_ns
        t = (stamp_ns(msg) - start_ns) * 1e-9  # the node's own arithmetic
        # Sampled at the sim time itself: exactly the plan, bit for bit.
        assert np.array_equal(linear(msg), pad3(expected.velocity(t))[0]), k
        assert np.array_equal(position(clock.pose_at(clock.now_ns)),
                              pad3(expected.position(t))[0]), k
        if k == 0:  # the first sample is the start state
            assert np.all(linear(msg) == 0.0)
            assert np.array_equal(position(clock.pose_at(clock.now_ns)), [0.0, 0.0, 0.0])
    # The end: one zero sample at the goal, then silence (publish_when_idle false).
    final = clock.tick()
    assert np.all(linear(final) == 0.0)
    assert np.array_equal(position(clock.pose_at(clock.now_ns)), [0.0, 0.3, 0.0])
    assert h.node.running_motion is None
    count = len(h.velocities)
    for _ in range(3):
        clock.tick(expect_sample=False)
    time.sleep(0.1)
    assert len(h.velocities) == count


def test_stream_pauses_when_the_clock_pauses(harness):
    h, clock = sim_harness(harness, RATE)
    expected = plan(**CHAPTER)
    assert h.trigger('start').success
    start_ns = h.node.running_motion.start_ns
    for _ in range(31):
        clock.tick()
    # Clock paused: wall time passes, no sample is published, the movement is frozen.
    count = len(h.velocities)
    time.sleep(0.5)
    assert len(h.velocities) == count
    assert h.node.running_motion is not None
    # Resumed: the stream goes on where it paused, in sim time.
    msg = clock.tick()
    assert stamp_ns(msg) == start_ns + 31 * clock.period_ns
    t = (stamp_ns(msg) - start_ns) * 1e-9
    assert np.array_equal(linear(msg), pad3(expected.velocity(t))[0])
    # Idle stream pauses too.
    assert h.set_params(publish_when_idle=True)[0].successful
    for _ in range(int(RATE * expected.duration)):
        clock.tick()
    assert h.node.running_motion is None
    msg = clock.tick()
    assert np.all(linear(msg) == 0.0)
    count = len(h.velocities)
    time.sleep(0.5)
    assert len(h.velocities) == count
    assert np.all(linear(clock.tick()) == 0.0)


def test_a_clock_jump_past_the_end_lands_at_the_goal_at_rest(harness):
    h, clock = sim_harness(harness, RATE)
    from rcl_interfaces.msg import Log
    logged = []  # what the stream node logged, from /rosout
    h.client.create_subscription(Log, '/rosout', lambda msg: logged.append(msg), 100)
    assert h.trigger('start').success
    start_ns = h.node.running_motion.start_ns
    clock.tick()  # the first sample, at start_ns
    # Ten seconds of sim time in one message: one sample, at rest at the goal.
    final = clock.tick(periods=1000)
    assert np.all(linear(final) == 0.0)
    assert np.array_equal(position(clock.pose_at(clock.now_ns)), [0.0, 0.3, 0.0])
    assert h.node.running_motion is None
    # ... with a warning that names the jump.
    jump = f'the clock jumped forward by {10.0!r} s (from {start_ns / NS!r} s to ' \
        f'{clock.now_ns / NS!r} s), past the end of the movement'
    # Logged by the stream node, a warning: waited for on /rosout.
    assert wait_until(lambda: any(jump in msg.msg and msg.level == Log.WARN and
                                  msg.name == 'minjerk_stream' for msg in logged), 20.0), \
        [msg.msg for msg in logged]
    # A new movement back to the origin starts from there, at the new sim time.
    assert h.set_params_atomically(goal=[0.0, 0.0], via_points=[]).successful
    assert h.trigger('start').success
    start_ns = h.node.running_motion.start_ns
    assert start_ns == clock.now_ns + clock.period_ns
    back = plan([0.0, 0.3], [0.0, 0.0], 1.0)
    msg = clock.tick(periods=25)
    t = (stamp_ns(msg) - start_ns) * 1e-9
    assert t == pytest.approx(0.24)
    assert np.array_equal(linear(msg), pad3(back.velocity(t))[0])
    assert clock.now_ns == 10 * NS + 1026 * clock.period_ns


def test_start_before_the_first_clock_is_refused(harness):
    h = harness(use_sim_time=True, stamped=True, rate_hz=RATE, publish_when_idle=False)
    response = h.trigger('start')
    assert not response.success
    assert 'use_sim_time' in response.message and '/clock' in response.message
    assert h.node.running_motion is None
    # No clock: no grid, no sample, even when idle publishing is on.
    assert h.set_params(publish_when_idle=True)[0].successful
    time.sleep(0.3)
    assert h.velocities == []
    # Once a clock arrives the stream starts there, and so can a movement.
    from reliability_support import SimClock
    clock = SimClock(h, RATE)
    clock.set_time(1000 * NS)
    assert wait_until(lambda: h.velocities, 10.0)
    assert stamp_ns(h.velocities[0][1]) == 1000 * NS
    response = h.trigger('start')
    assert response.success, response.message
    assert h.node.running_motion.start_ns == 1000 * NS + clock.period_ns
    msg = clock.tick()
    assert np.all(linear(msg) == 0.0)  # the start state, not a movement already over
    msg = clock.tick(periods=30)
    assert np.any(linear(msg) != 0.0)
