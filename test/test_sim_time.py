"""With use_sim_time the stream follows a test-published /clock, and pauses with it."""

import time

from conftest import wait_until
from minjerk_ros.trajectory import plan
import numpy as np
import pytest
from reliability_support import linear, NS, pad3, position, sim_harness, stamp_ns

pytestmark = pytest.mark.timeout(60)

RATE = 100.0
CHAPTER = {'start': [0.0, 0.0], 'goal': [0.0, 0.3], 'duration': 1.0, 'via_points': [[0.1, 0.2]]}


def test_stream_follows_the_clock_sample_by_sample(harness):
    h, clock = sim_harness(harness, RATE)
    expected = plan(**CHAPTER)
    response = h.trigger('start')
    assert response.success, response.message
    start_ns = clock.now_ns
    assert h.node.running_motion.start_ns == start_ns
    assert wait_until(lambda: h.paths and stamp_ns(h.paths[-1]) == start_ns)
    steps = int(round(expected.duration * RATE))
    for k in range(1, steps):
        msg = clock.tick()
        t = (stamp_ns(msg) - start_ns) * 1e-9  # the node's own arithmetic
        assert stamp_ns(msg) == start_ns + k * clock.period_ns
        # Sampled at the sim time itself: exactly the plan, bit for bit.
        assert np.array_equal(linear(msg), pad3(expected.velocity(t))[0]), k
        assert np.array_equal(position(clock.pose_at(clock.now_ns)),
                              pad3(expected.position(t))[0]), k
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
    start_ns = clock.now_ns
    for _ in range(30):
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
    assert h.trigger('start').success
    clock.tick()
    # Ten seconds of sim time in one message: one sample, at rest at the goal.
    final = clock.tick(periods=1000)
    assert np.all(linear(final) == 0.0)
    assert np.array_equal(position(clock.pose_at(clock.now_ns)), [0.0, 0.3, 0.0])
    assert h.node.running_motion is None
    # A new movement back to the origin starts from there, at the new sim time.
    assert h.set_params_atomically(goal=[0.0, 0.0], via_points=[]).successful
    assert h.trigger('start').success
    assert h.node.running_motion.start_ns == clock.now_ns
    back = plan([0.0, 0.3], [0.0, 0.0], 1.0)
    start_ns = clock.now_ns
    msg = clock.tick(periods=25)
    t = (stamp_ns(msg) - start_ns) * 1e-9
    assert np.array_equal(linear(msg), pad3(back.velocity(t))[0])
    assert clock.now_ns == 10 * NS + 1026 * clock.period_ns
