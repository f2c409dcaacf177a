"""MinJerkClient against the real node: who spins the caller's node, refusals, a vanished node."""

import signal
import threading
import time

from conftest import wait_until
from minjerk_ros.ros.client import MinJerkClient, MinJerkError
from minjerk_ros.trajectory import plan
import numpy as np
import pytest
import rclpy
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

pytestmark = pytest.mark.timeout(90)

EXACT = 1e-12


def _relative_error(expected, actual):
    scale = np.abs(expected).max()
    return np.abs(actual - expected).max() / (scale if scale > 0.0 else 1.0)


def _assert_same_curve(expected, actual, tolerance=EXACT):
    times = np.concatenate([np.linspace(0.0, expected.duration, 2001), expected.breakpoints])
    for name in ('position', 'velocity', 'acceleration'):
        error = _relative_error(getattr(expected, name)(times), getattr(actual, name)(times))
        assert error <= tolerance, f'{name}: relative error {error:.3g}'


def _running(h):
    return h.node.running_motion


def _check_chapter_result(h, result):
    # The node's own running plan, and plan() with the passage time the node chose.
    running = h.started()
    assert result.start_time.nanoseconds == running.start_ns
    _assert_same_curve(running.trajectory, result.trajectory)
    expected = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]],
                    via_times=result.passage_times)
    _assert_same_curve(expected, result.trajectory)
    # ... which is the least-cost one, rounded to the nanosecond.
    free = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    assert abs(result.passage_times[0] - free.via_times[0]) <= 0.5e-9 + 1e-15
    assert result.duration == 1.0
    np.testing.assert_allclose(result.tau, result.passage_times / 1.0, rtol=0, atol=0)
    assert result.tau[0] == pytest.approx(0.5531, abs=5e-5)
    assert 'started' in result.message


def test_move_with_the_node_spun_in_another_thread(harness):
    h = harness()
    # h.client is in the harness's executor, spun by its thread: the client only waits.
    client = MinJerkClient(h.client, 'minjerk')
    assert h.client.executor is h.executor
    result = client.move([0.0, 0.3], [[0.1, 0.2]], 1.0)
    _check_chapter_result(h, result)
    assert client.wait_until_done(timeout=15.0)
    assert wait_until(lambda: _running(h) is None, timeout=10.0)


def test_move_without_an_executor_spins_the_node_itself(harness, ros_context):
    h = harness()
    bare = rclpy.create_node('bare_caller', context=ros_context)
    try:
        assert bare.executor is None
        client = MinJerkClient(bare, 'minjerk')
        result = client.move([0.0, 0.3], [[0.1, 0.2]], 1.0)
        _check_chapter_result(h, result)
        assert client.wait_until_done(timeout=15.0)
        # A second movement from where the first ended, straight.
        again = client.move([0.3, 0.0], (), 1.0)
        np.testing.assert_array_equal(again.trajectory.start, [0.0, 0.3])
        assert len(again.passage_times) == 0
        client.destroy()
    finally:
        bare.destroy_node()


def test_move_from_a_callback_of_a_multithreaded_executor(harness, ros_context):
    h = harness()
    caller = rclpy.create_node('callback_caller', context=ros_context)
    executor = MultiThreadedExecutor(num_threads=2, context=ros_context)
    executor.add_node(caller)
    client = MinJerkClient(caller, 'minjerk')
    outcome = {}
    done = threading.Event()

    def once():
        timer.cancel()
        try:
            outcome['result'] = client.move([0.0, 0.3], [[0.1, 0.2]], 1.0)
        except Exception as error:  # reported below
            outcome['error'] = error
        done.set()

    timer = caller.create_timer(0.01, once)
    stop = threading.Event()
    thread = threading.Thread(
        target=lambda: [executor.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)],
        daemon=True)
    thread.start()
    try:
        assert done.wait(10.0)
        assert 'error' not in outcome, outcome.get('error')
        _check_chapter_result(h, outcome['result'])
    finally:
        stop.set()
        thread.join(5.0)
        executor.shutdown(timeout_sec=2.0)
        caller.destroy_node()


def test_refusals_raise_with_the_node_reason_and_change_nothing(harness):
    h = harness()
    client = MinJerkClient(h.client, 'minjerk')
    first = client.move([0.0, 0.3], [[0.1, 0.2]], 1.0)
    state = h.node._reference.state
    pending = h.node.pending_trajectory
    with pytest.raises(MinJerkError, match=r'via_points.*coincides|coincides'):
        client.move([0.0, 0.3], [[0.0, 0.3]], 1.0)
    with pytest.raises(MinJerkError, match='duration'):
        client.move([0.0, 0.3], (), -1.0)
    assert h.node._reference.state is state
    assert h.node.pending_trajectory is pending
    assert client.latest_plan is first.plan


def test_via_times_reach_the_node_and_are_cleared_by_the_next_move(harness):
    h = harness()
    client = MinJerkClient(h.client, 'minjerk')
    # A recorded demonstration's own timing: the via point passed at 0.3 s, exactly.
    fixed = client.move([0.0, 0.3], [[0.1, 0.2]], 1.0, via_times=[0.3])
    assert h.node.get_parameter('via_times').value.tolist() == [0.3]
    assert fixed.trajectory.via_times.tolist() == [0.3]
    expected = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]], via_times=[0.3])
    times = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(fixed.trajectory.position(times), expected.position(times),
                               rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(fixed.trajectory.position(0.3), [0.1, 0.2])
    assert client.wait_until_done(timeout=15.0)
    # Refused with the reason, nothing changed: one time for two via points.
    with pytest.raises(MinJerkError, match=r'via_times=\[0\.3\]: has 1 times for 2 via'):
        client.move([0.0, 0.0], [[0.1, 0.2], [0.2, 0.1]], 1.0, via_times=[0.3])
    # None: chosen by the node again (the chapter's tau1 from the goal back at the origin).
    back = client.move([0.0, 0.0], [[0.1, 0.2]], 1.0)
    assert list(h.node.get_parameter('via_times').value) == []
    chosen = plan([0.0, 0.3], [0.0, 0.0], 1.0, [[0.1, 0.2]])
    assert back.trajectory.via_times[0] == pytest.approx(chosen.via_times[0], abs=1e-9)


def test_no_node_raises_within_the_timeout(ros_context, spin_thread):
    lonely = rclpy.create_node('lonely_caller', context=ros_context)
    try:
        client = MinJerkClient(lonely, 'nobody_here')
        began = time.monotonic()
        with pytest.raises(MinJerkError, match='not available'):
            client.move([0.0, 0.3], timeout=0.5)
        assert time.monotonic() - began < 5.0
    finally:
        lonely.destroy_node()


def test_stop_returns_where_it_comes_to_rest(harness):
    # A 10 s movement: the next request must come while it runs, and on a loaded
    # machine a round trip can take most of a second.
    h = harness(stop_duration=0.2)
    client = MinJerkClient(h.client, 'minjerk')
    moved = client.move([0.0, 0.3], [[0.1, 0.2]], 10.0)
    time.sleep(0.3)
    stopped = client.stop()
    assert stopped.trajectory is not None
    state = h.node._reference.state  # the stop, or its Rest if it has ended already
    running = state if hasattr(state, 'trajectory') else state.after
    assert running.kind == 'stopping'
    _assert_same_curve(running.trajectory, stopped.trajectory)
    assert stopped.start_time.nanoseconds == running.start_ns
    np.testing.assert_array_equal(stopped.position, stopped.trajectory.goal)
    # It continues the movement's position and velocity from its start instant
    # (its acceleration brakes at once: stopping.plan_stop).
    t = (stopped.start_time.nanoseconds - moved.start_time.nanoseconds) * 1e-9
    for a, b in zip(moved.trajectory.state(t)[:2], stopped.trajectory.state(0.0)[:2]):
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12)
    assert client.wait_until_done(timeout=15.0)
    again = client.stop()
    assert again.trajectory is None and 'rest' in again.message


def test_node_left_in_an_idle_executor_raises_saying_so(harness, ros_context):
    # A node in a SingleThreadedExecutor that nobody spins while move() waits: the
    # client must not spin someone else's executor, nor hang; it reports the timeout
    # and why.
    h = harness()
    idle = rclpy.create_node('idle_caller', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(idle)
    try:
        client = MinJerkClient(idle, 'minjerk')
        began = time.monotonic()
        with pytest.raises(MinJerkError, match=r"no answer.*'idle_caller'.*nobody spun"):
            client.move([0.0, 0.3], [[0.1, 0.2]], 1.0, timeout=1.0)
        assert time.monotonic() - began < 5.0
        assert _running(h) is None
        assert executor.get_nodes() == [idle]
    finally:
        executor.shutdown(timeout_sec=1.0)
        idle.destroy_node()


@pytest.mark.parametrize('spun_by', ['rclpy.spin_once', 'spin_until_future_complete',
                                     'an executor it was removed from'])
def test_move_after_the_caller_spun_its_node_itself(harness, ros_context, spun_by):
    # rclpy leaves node.executor set after spinning a node that was in no
    # executor: nobody spins it afterwards, so the client must.
    h = harness()
    caller = rclpy.create_node('spun_caller', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    try:
        client = MinJerkClient(caller, 'minjerk')
        if spun_by == 'rclpy.spin_once':
            rclpy.spin_once(caller, executor=executor, timeout_sec=0.0)
        elif spun_by == 'spin_until_future_complete':
            ready = rclpy.task.Future()
            ready.set_result(None)
            rclpy.spin_until_future_complete(caller, ready, executor=executor, timeout_sec=1.0)
        else:
            executor.add_node(caller)
            executor.spin_once(timeout_sec=0.0)
            executor.remove_node(caller)
        assert caller.executor is executor and caller not in executor.get_nodes()
        result = client.move([0.0, 0.3], [[0.1, 0.2]], 1.0, timeout=20.0)
        _check_chapter_result(h, result)
        assert client.wait_until_done(timeout=20.0)
        # ... and the caller can spin it again in between.
        rclpy.spin_once(caller, executor=executor, timeout_sec=0.0)
        again = client.move([0.3, 0.0], (), 1.0, timeout=20.0)
        np.testing.assert_array_equal(again.trajectory.start, [0.0, 0.3])
        client.destroy()
    finally:
        executor.shutdown(timeout_sec=1.0)
        caller.destroy_node()


def test_several_clients_on_one_node_nobody_spins(harness, ros_context):
    h = harness(stop_duration=0.2)
    caller = rclpy.create_node('shared_caller', context=ros_context)
    try:
        first, second = MinJerkClient(caller, 'minjerk'), MinJerkClient(caller, 'minjerk')
        _check_chapter_result(h, first.move([0.0, 0.3], [[0.1, 0.2]], 1.0, timeout=20.0))
        assert first.wait_until_done(timeout=20.0)
        back = second.move([0.0, 0.0], (), 1.0, timeout=20.0)
        np.testing.assert_array_equal(back.trajectory.start, [0.0, 0.3])
        assert second.wait_until_done(timeout=20.0)
        # From two threads at once: one waits for a long movement to end while the
        # other stops it; whichever spins the node serves both.
        first.move([0.0, 0.3], (), 30.0, timeout=20.0)
        outcome = {}

        def wait():
            try:
                outcome['done'] = first.wait_until_done(timeout=60.0)
            except Exception as error:  # reported below
                outcome['error'] = error

        waiter = threading.Thread(target=wait, daemon=True)
        waiter.start()
        stopped = second.stop(timeout=20.0)
        assert stopped.trajectory is not None
        waiter.join(70.0)
        assert not waiter.is_alive()
        assert outcome == {'done': True}
        assert first.latest_plan == stopped.plan
        first.destroy()
        second.destroy()
    finally:
        caller.destroy_node()


def test_several_clients_on_a_node_spun_in_another_thread(harness):
    h = harness()
    first, second = MinJerkClient(h.client, 'minjerk'), MinJerkClient(h.client, 'minjerk')
    _check_chapter_result(h, first.move([0.0, 0.3], [[0.1, 0.2]], 1.0, timeout=20.0))
    assert second.wait_until_done(timeout=20.0)
    assert second.latest_plan == first.latest_plan
    back = second.move([0.0, 0.0], (), 1.0, timeout=20.0)
    np.testing.assert_array_equal(back.trajectory.start, [0.0, 0.3])
    assert h.client.executor is h.executor and h.client in h.executor.get_nodes()


@pytest.mark.parametrize('call, name', [
    (lambda c: c.move([0.0, 0.3], duration='abc'), 'duration'),
    (lambda c: c.move([0.0, 0.3], duration=True), 'duration'),
    (lambda c: c.move([0.0, 0.3], duration=[1.0]), 'duration'),
    (lambda c: c.move('abc'), 'goal'),
    (lambda c: c.move(['0.1', '0.2']), 'goal'),
    (lambda c: c.move([[0.0, 0.3]]), 'goal'),
    (lambda c: c.move(None), 'goal'),
    (lambda c: c.move([0.0, 0.3], [[0.1, 'x']]), 'via_points'),
    (lambda c: c.move([0.0, 0.3], [[0.1, 0.2], [0.1]]), 'via_points'),
    (lambda c: c.move([0.0, 0.3], [[0.1, 0.2, 0.3]]), 'via_points'),
    (lambda c: c.move([0.0, 0.3], start='here'), 'start'),
    (lambda c: c.move([0.0, 0.3], via_times='soon'), 'via_times'),
    (lambda c: c.move([0.0, 0.3], timeout='5'), 'timeout'),
    (lambda c: c.move([0.0, 0.3], timeout=-1.0), 'timeout'),
    (lambda c: c.move([0.0, 0.3], timeout=float('nan')), 'timeout'),
    (lambda c: c.stop(timeout=None), 'timeout'),
    (lambda c: c.wait_until_done('soon'), 'timeout'),
])
def test_bad_arguments_raise_naming_the_argument(ros_context, call, name):
    lonely = rclpy.create_node('argument_caller', context=ros_context)
    try:
        client = MinJerkClient(lonely, 'nobody_here')
        with pytest.raises(ValueError, match=rf'^{name} must be') as raised:
            call(client)
        assert not isinstance(raised.value, MinJerkError)
    finally:
        lonely.destroy_node()


def test_bad_constructor_arguments_raise_naming_the_argument(ros_context):
    lonely = rclpy.create_node('constructor_caller', context=ros_context)
    try:
        with pytest.raises(ValueError, match='^node must be'):
            MinJerkClient('my_node')
        with pytest.raises(ValueError, match='^name must be'):
            MinJerkClient(lonely, 5)
        with pytest.raises(ValueError, match='^name must be'):
            MinJerkClient(lonely, '')
    finally:
        lonely.destroy_node()


def test_a_refusal_reads_once(harness):
    h = harness()
    client = MinJerkClient(h.client, 'minjerk')
    with pytest.raises(MinJerkError) as raised:
        client.move([0.0, 0.3], (), -1.0, timeout=20.0)
    text = str(raised.value)
    assert text == raised.value.reason
    assert 'duration' in text and not text.lower().startswith('refused')
    # The README's handler prints it behind its own 'refused: '.
    assert f'refused: {raised.value}'.count('refused') == 1 + text.count('refused')
    assert _running(h) is None


def test_readme_client_snippet_runs_as_shown(node_process, installed, tmp_path):
    import subprocess
    import sys
    from test_readme_snippets import snippet

    node_process()  # the installed node with config/minjerk.yaml (limits 1 m/s, 6 m/s^2)
    (tmp_path / 'program.py').write_text(snippet('### Move from Python with MinJerkClient'))
    result = subprocess.run([sys.executable, 'program.py'], env=installed.env, cwd=tmp_path,
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].startswith('tau1=0.5245, passage at 0.5245 s, starts at '), lines
    expected = plan([0.0, 0.0], [0.3, 0.0], 1.0, [[0.2, 0.2]]).velocity(0.25)
    printed = np.array(lines[1].strip('[]').split(), dtype=float)
    np.testing.assert_allclose(printed, expected, rtol=1e-6)
    assert lines[2] == 'back in 0.5625 s', lines  # straight 0.3 m at 1 m/s: 1.875 * 0.3
    assert lines[3].startswith('refused: ') and 'exceeds max_velocity=1.0 m/s' in lines[3]
    assert not lines[3].startswith('refused: refused'), lines[3]
    assert 'Traceback' not in result.stderr


def test_wait_until_done_reports_a_node_that_shut_down_mid_movement(node_process):
    proc = node_process()
    client = MinJerkClient(proc.client, 'minjerk')  # spun by the fixture's thread
    client.move([0.0, 0.3], (), 20.0, timeout=20.0)
    status, stderr = proc.finish(signal.SIGTERM)
    assert status == 0, stderr
    with pytest.raises(MinJerkError, match=r"'minjerk' has disappeared.*no publisher"):
        client.wait_until_done(timeout=60.0)
    with pytest.raises(MinJerkError, match='not available'):
        client.move([0.0, 0.0], timeout=1.0)


def test_wait_until_done_is_not_true_for_a_killed_node(node_process, ros_context):
    # Killed outright, the node stays in the graph until DDS drops it (Fast DDS:
    # its 20 s participant lease); the plan ends on the clock meanwhile, and only
    # the node's silence tells it did not go on running.
    proc = node_process()
    caller = rclpy.create_node('killed_caller', context=ros_context)  # in no executor
    try:
        client = MinJerkClient(caller, 'minjerk')
        client.move([0.0, 0.3], (), 1.0, timeout=20.0)
        proc.process.kill()
        proc.process.wait(timeout=10.0)
        try:
            done = client.wait_until_done(timeout=10.0)
        except MinJerkError as error:  # DDS dropped it within the 10 s
            assert 'disappeared' in str(error)
        else:
            assert done is False
        client.destroy()
    finally:
        caller.destroy_node()
