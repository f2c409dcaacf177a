"""
Safe defaults, clock jumps and signals through the real node (issue cases, no timing asserted).

* Without a params file the node has the limits of config/minjerk.yaml, and
  a movement shorter than two sample periods is refused.
* A backwards jump of the node clock ends the movement at rest where the
  reference is, with a warning naming the jump; nothing replays, and the
  stream goes on at rest on the new time.
* SIGINT, SIGTERM and SIGHUP end the installed node with a final zero, and
  its stream process with it.
"""

import os
import re
import signal

from conftest import wait_until
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from reliability_support import linear, NS, position, sim_harness, stamp_ns
from std_srvs.srv import Trigger

pytestmark = pytest.mark.timeout(180)


def test_without_a_params_file_the_limits_hold_and_two_periods_are_the_least(harness):
    h = harness(code_defaults=True)
    assert (h.node.get_parameter('max_velocity').value,
            h.node.get_parameter('max_acceleration').value) == (1.0, 6.0)
    # 0.3 m in 0.05 s peaks at 5.6 m/s: refused by the default max_velocity.
    result = h.set_params_atomically(goal=[0.3, 0.0], via_points=[], duration=0.05)
    assert not result.successful and 'max_velocity=1.0' in result.reason, result.reason
    # 0.3 m in 0.015 s: one sample between zeros at 100 Hz, refused whatever the limits.
    result = h.set_params_atomically(goal=[0.3, 0.0], via_points=[], duration=0.015,
                                     max_velocity=0.0, max_acceleration=0.0)
    assert not result.successful and 'shorter than two sample periods' in result.reason, \
        result.reason
    # The limits can be switched off, deliberately.
    result = h.set_params_atomically(goal=[0.3, 0.0], via_points=[], duration=0.05,
                                     max_velocity=0.0, max_acceleration=0.0)
    assert result.successful, result.reason


def test_a_clock_jump_back_rests_where_the_reference_is_and_nothing_replays(harness):
    h, clock = sim_harness(harness, publish_when_idle=True)
    logged = []
    h.client.create_subscription(Log, '/rosout', logged.append, 100)
    assert h.trigger('start').success
    start_ns = h.node.running_motion.start_ns
    for _ in range(40):
        msg = clock.tick()
    assert np.any(linear(msg) != 0.0)
    held = position(clock.pose_at(clock.now_ns))
    # Back by 5 s: the next sample is at rest there, on the new time.
    back_ns = clock.now_ns - 5 * NS
    clock.set_time(back_ns)
    pose = clock.pose_at(back_ns)
    np.testing.assert_array_equal(position(pose), held)
    assert wait_until(lambda: any(
        'the clock jumped back by' in m.msg and m.level == Log.WARN for m in logged), 20.0), \
        [m.msg for m in logged]
    # (The planner learns it from the stream's ~/active_plan, another topic than /rosout.)
    assert wait_until(lambda: h.node.running_motion is None, 20.0)
    response = h.trigger('stop')
    assert response.success and response.message.startswith('already at rest at'), \
        response.message
    # The clock catches up past the old movement's end: the reference stays at rest.
    since = len(h.velocities)
    for _ in range(10):
        clock.tick()
    clock.set_time(start_ns + 2 * NS)
    clock.tick()
    later = [msg for _, msg in h.velocities[since:]]
    assert later and all(np.all(linear(msg) == 0.0) for msg in later)
    assert all(stamp_ns(msg) > back_ns for msg in later)
    np.testing.assert_array_equal(position(h.poses[-1]), held)


def _stream_pid(proc):
    pattern = re.compile(r'run by stream node \S+ \(process (\d+)')
    assert wait_until(lambda: pattern.search(proc.stderr()), 20.0), proc.stderr()
    return int(pattern.search(proc.stderr()).group(1))


def _gone(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    # A zombie child of the exited node is reaped by init; it no longer runs.
    try:
        with open(f'/proc/{pid}/stat') as stat:
            return stat.read().split(') ')[1].startswith('Z')
    except OSError:
        return True


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_signals_end_the_node_and_its_stream_with_a_final_zero(node_process, signum):
    proc = node_process('-p', 'publish_when_idle:=false', '-p', 'duration:=5.0')
    pid = _stream_pid(proc)
    response = proc.call(proc.start.call_async(Trigger.Request()))
    assert response.success, response.message
    assert wait_until(lambda: any(np.any(linear(m) != 0.0) for _, m in proc.velocities),
                      timeout=20.0), proc.stderr()
    count = len(proc.velocities)
    status, stderr = proc.finish(signum)
    assert status == 0, stderr
    assert 'Traceback' not in stderr, stderr
    assert wait_until(lambda: len(proc.velocities) > count and
                      np.all(linear(proc.velocities[-1][1]) == 0.0), timeout=10.0)
    assert wait_until(lambda: _gone(pid), timeout=10.0), f'stream process {pid} still runs'


# The real main(), its planner wrapped to say when it plans and then take a minute.
SLOW_MAIN = """
import sys, threading, time
from minjerk_ros.ros import node
plain = node.MinJerkNode._plan_within_limits

def slow(self, values, start, velocity=None, acceleration=None):
    if velocity is not None:  # a re-plan from the moving reference
        print('planning', flush=True)
        time.sleep(60.0)
    return plain(self, values, start, velocity, acceleration)

node.MinJerkNode._plan_within_limits = slow
sys.exit(node.main())
"""


def _distinct(messages):
    """Return ``messages`` without consecutive repeats."""
    kept = []
    for msg in list(messages):
        if not kept or msg != kept[-1]:
            kept.append(msg)
    return kept


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_plan_being_computed_at_a_signal_never_starts(
        installed, ros_context, spin_thread, tmp_path, signum):
    import subprocess
    import sys
    import rclpy
    from conftest import call_future
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    from trajectory_msgs.msg import MultiDOFJointTrajectory
    from rclpy.qos import DurabilityPolicy, QoSProfile
    log = tmp_path / 'node.stderr'
    with open(log, 'w') as stderr:
        process = subprocess.Popen(
            [sys.executable, '-c', SLOW_MAIN, '--ros-args', '-p', 'duration:=10.0',
             '-p', 'publish_when_idle:=false'],
            env=installed.env, stdout=subprocess.PIPE, stderr=stderr, text=True)
    client = rclpy.create_node('slow_main_test', context=ros_context)
    velocities, active = [], []
    client.create_subscription(Twist, 'reference_velocity', velocities.append, 1000)
    client.create_subscription(
        MultiDOFJointTrajectory, 'minjerk_stream/active_plan', active.append,
        QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
    start = client.create_client(Trigger, 'minjerk/start')
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(client)
    spinner = spin_thread(executor)
    try:
        assert start.wait_for_service(timeout_sec=20.0), log.read_text()
        assert wait_until(lambda: active, 20.0), log.read_text()
        assert call_future(start.call_async(Trigger.Request())).success
        assert wait_until(lambda: len(active) >= 2, 20.0), log.read_text()
        # (The stream says the plan in force again when the planner republishes it
        # restamped with the instant it runs from: the same plan, not a new one.)
        plans = len(_distinct(active))
        start.call_async(Trigger.Request())  # the re-plan: it takes a minute
        assert process.stdout.readline() == 'planning\n', log.read_text()
        process.send_signal(signum)
        # It exits without waiting for the planning (which would take a minute).
        status = process.wait(timeout=20.0)
        assert status == 0, log.read_text()
        text = log.read_text()
        assert 'Traceback' not in text, text
        assert wait_until(lambda: velocities and np.all(linear(velocities[-1]) == 0.0), 10.0)
        assert len(_distinct(active)) == plans, ('a plan ran after the signal', [
            (m.header.stamp.sec, m.header.stamp.nanosec, len(m.points)) for m in active])
        pid = int(re.search(r'run by stream node \S+ \(process (\d+)', text).group(1))
        assert wait_until(lambda: _gone(pid), timeout=10.0), f'stream process {pid} runs'
    finally:
        spinner.stop()
        executor.shutdown(timeout_sec=2.0)
        client.destroy_node()
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10.0)


def test_a_stop_comes_before_a_start_being_planned_which_never_runs(harness):
    import threading
    from conftest import call_future
    h = harness(duration=10.0)
    planning, release = threading.Event(), threading.Event()
    plain = h.node._plan_within_limits

    def slow(values, start, velocity=None, acceleration=None):
        if velocity is not None:  # the re-plan from the moving reference
            planning.set()
            release.wait(30.0)
        return plain(values, start, velocity, acceleration)

    h.node._plan_within_limits = slow
    assert h.trigger('start').success
    moving = h.started()
    replan = h.start_client.call_async(Trigger.Request())
    assert planning.wait(20.0), 'the re-plan did not begin'
    stopped = h.trigger('stop')  # answered while the start is still planning
    assert stopped.success and stopped.message.startswith('stopping in'), stopped.message
    assert not replan.done()
    release.set()
    response = call_future(replan)
    assert not response.success and response.message == 'not started: cancelled by ~/stop'
    state = h.node._reference.state
    stop = state if hasattr(state, 'trajectory') else state.after
    assert stop.kind == 'stopping' and stop.start_ns >= moving.start_ns
    # Nothing after the stop: the reference comes to rest where the stop said.
    assert wait_until(lambda: h.node.running_motion is None, timeout=15.0)
    assert h.node._reference.state.after is stop


def test_a_stop_does_not_wait_for_a_plan_in_flight_which_never_runs(harness):
    # The re-plan is "sent" but never reaches the stream (its publication swallowed
    # here: a plan still on its way). The stop does not wait for its confirmation;
    # once the stream has stopped, the plan sent before it is cancelled (the stream
    # refuses a plan written before a stop it has carried out), and the start says so.
    import threading
    from conftest import call_future
    h = harness(duration=10.0)
    assert h.trigger('start').success
    moving = h.started()
    # Under way: a re-plan before the movement's first instant can be the same plan,
    # confirmed by the echo of the one in force.
    assert wait_until(lambda: any(np.any(linear(m) != 0.0) for _, m in h.velocities),
                      timeout=10.0)
    publish = h.node._plan_pub.publish
    swallowed = threading.Event()

    def in_flight(msg):
        if msg.points and h.node._sent is not None and h.node._sent.msg is msg:
            swallowed.set()  # sent, never arrives
            return
        publish(msg)

    h.node._plan_pub.publish = in_flight
    replan = h.start_client.call_async(Trigger.Request())
    assert swallowed.wait(20.0), 'the re-plan was not sent'
    stopped = h.trigger('stop')
    assert stopped.success and stopped.message.startswith('stopping in'), stopped.message
    response = call_future(replan)
    assert not response.success and response.message == 'not started: cancelled by ~/stop', \
        response.message
    assert h.node._sent is None
    state = h.node._reference.state
    stop = state if hasattr(state, 'trajectory') else state.after
    assert stop.kind == 'stopping' and stop.start_ns >= moving.start_ns


def test_a_plan_sent_as_something_else_comes_in_force_is_refused_by_its_repetition(harness):
    # A start's plan is on its way when another plan comes in force first (a stop
    # asked meanwhile): the stream's refusal of the plan repeats that one, which is
    # then taken as the refusal (the start plans again from the new state), not as
    # nothing, which left the start waiting 2 s for a confirmation.
    from minjerk_ros.ros.messages import hold_message, plan_message
    from minjerk_ros.ros.node import _Sent
    from minjerk_ros.trajectory import plan
    h = harness()
    assert wait_until(lambda: h.node._echo is not None, timeout=10.0)
    frame_id = h.node._values['frame_id']
    mine = plan_message(plan([0.0, 0.0], [0.1, 0.0], 1.0), frame_id, h.node._now_ns() + NS)
    sent = _Sent(mine, h.node._echo, 0, h.node._now_ns())
    other = hold_message([0.05, 0.0], frame_id, h.node._now_ns())
    with h.node._command_lock:
        h.node._sent = sent
    h.node._on_echo(other, {})
    assert sent.result is None   # the plan may still be taken after it
    h.node._on_echo(other, {})   # the stream says again what runs: refused
    assert sent.result is False and h.node._sent is None
