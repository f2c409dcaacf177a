"""
The installed minjerk_node as a separate process, driven like a user would.

The executable is the one colcon installed into ``<prefix>/lib/minjerk_ros``
(what ``ros2 run minjerk_ros minjerk_node`` starts), with the package's
params file; the test talks to it only through ROS: parameter services,
``~/start``, and the published topics.
"""

import re
import signal
import subprocess
import threading
import time

from conftest import call_future, PACKAGE, REPO, wait_until
from geometry_msgs.msg import Twist, TwistStamped
from minjerk_ros.planning.timegrid import on_nanosecond_grid
from minjerk_ros.trajectory import plan
from nav_msgs.msg import Path
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_srvs.srv import Trigger

pytestmark = pytest.mark.timeout(120)

CONFIG = REPO / 'config' / 'minjerk.yaml'
DISCOVERY_TIMEOUT = 20.0


def _stamp_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _linear(msg):
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return np.array([twist.linear.x, twist.linear.y, twist.linear.z])


class NodeProcess:
    """The installed node in a subprocess, and a client node in this process."""

    def __init__(self, installed, context, spin_thread, tmp_path, *ros_args):
        executable = installed.prefix / 'lib' / PACKAGE / 'minjerk_node'
        self.stderr_path = tmp_path / 'minjerk_node.stderr'
        self._stderr = open(self.stderr_path, 'w')
        self.process = subprocess.Popen(
            [str(executable), '--ros-args', '--params-file', str(CONFIG),
             '-p', 'stream_priority:=0', *ros_args],  # (conftest.NORMAL_SCHEDULER)
            env=installed.env, stdout=subprocess.DEVNULL, stderr=self._stderr,
            cwd=installed.workspace)
        stamped = 'stamped:=true' in ros_args
        self.client = rclpy.create_node('minjerk_process_test', context=context)
        self.velocities = []
        self.paths = []
        self.velocity_subscription = self.client.create_subscription(
            TwistStamped if stamped else Twist, 'reference_velocity',
            lambda msg: self.velocities.append((time.monotonic(), msg)), 1000)
        self.client.create_subscription(
            Path, 'minjerk/path', self.paths.append,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.start = self.client.create_client(Trigger, 'minjerk/start')
        self.parameters = AsyncParameterClient(self.client, 'minjerk')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.client)
        self._spin_thread = spin_thread
        self._spinner = spin_thread(self.executor)
        assert self.start.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT), self.stderr()
        assert self.parameters.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT)
        # The stream comes from the node's publishing process: discovered on its own.
        if not any('reference_velocity:=' in arg for arg in ros_args):
            assert wait_until(lambda: self.velocity_subscription.get_publisher_count() > 0,
                              DISCOVERY_TIMEOUT), self.stderr()
        if 'publish_when_idle:=false' in ros_args:
            assert wait_until(lambda: self.paths, DISCOVERY_TIMEOUT), self.stderr()
        else:
            assert wait_until(lambda: len(self.velocities) > 5, DISCOVERY_TIMEOUT), \
                self.stderr()

    def drop_velocity_subscription(self):
        """Destroy the subscription to reference_velocity, with the spinning thread stopped."""
        # Destroyed under a spin_once in the spinning thread, its event handlers raised
        # InvalidHandle there (destruction requested while in the wait set), which
        # ended the thread: no reply completed after that.
        self._spinner.stop()
        self.client.destroy_subscription(self.velocity_subscription)
        self.velocity_subscription = None
        self._spinner = self._spin_thread(self.executor)

    def call(self, future, timeout=10.0):
        return call_future(future, timeout)

    def stderr(self):
        self._stderr.flush()
        return self.stderr_path.read_text()

    def finish(self, signum, timeout=10.0):
        """Send ``signum``; return the exit status and stderr."""
        self.process.send_signal(signum)
        status = self.process.wait(timeout=timeout)
        return status, self.stderr()

    def close(self):
        # This process's node first, while the node's process still runs: destroyed
        # right after that process is killed, while DDS removes its endpoints,
        # destroy_node() can crash with a segmentation fault. The spinning thread
        # before that: shutting the executor down under a spin_once raises
        # InvalidHandle (its guard condition destroyed mid-wait). A thread that does
        # not stop leaves the node alone (stop() raises).
        try:
            self._spinner.stop()
            self.executor.remove_node(self.client)
            self.executor.shutdown(timeout_sec=2.0)
            self.client.destroy_node()
        finally:
            if self.process.poll() is None:
                self.process.kill()
                self.process.wait(timeout=10.0)
            self._stderr.close()


def test_installed_node_streams_the_plan(node_process):
    proc = node_process('-p', 'stamped:=true')
    # The chapter's third example, set atomically through the parameter service.
    goal, via, duration = [0.3, 0.0], [0.2, 0.2], 1.0
    result = proc.call(proc.parameters.set_parameters_atomically([
        Parameter('goal', Parameter.Type.DOUBLE_ARRAY, goal),
        Parameter('via_points', Parameter.Type.DOUBLE_ARRAY, via)])).result
    assert result.successful, result.reason
    (refused,) = proc.call(proc.parameters.set_parameters([
        Parameter('duration', Parameter.Type.DOUBLE, -1.0)])).results
    assert not refused.successful and 'duration' in refused.reason

    # What the node runs: the plan with its passage times on whole nanoseconds.
    expected = on_nanosecond_grid(plan([0.0, 0.0], goal, duration, [via]))
    paths_before = len(proc.paths)
    count_before = len(proc.velocities)
    began = time.perf_counter()
    sent_ns = time.time_ns()  # the node's clock is this machine's system time
    response = proc.call(proc.start.call_async(Trigger.Request()))
    round_trip = time.perf_counter() - began
    assert response.success, response.message
    # Every number at full precision: the response gives tau1 exactly, as repr.
    tau1 = float(re.search(r'tau1=(\S+),', response.message).group(1))
    assert tau1 == expected.via_times[0] / expected.duration, response.message
    assert tau1 == pytest.approx(0.5245, abs=5e-5)
    # The path of the start (not the one of the accepted parameters, which may
    # arrive later than they were accepted): stamped with the start.
    assert wait_until(lambda: len(proc.paths) > paths_before and
                      _stamp_ns(proc.paths[-1].header.stamp) >= sent_ns)
    start_ns = _stamp_ns(proc.paths[-1].header.stamp)
    end_ns = start_ns + int(duration * 1e9)
    # Bounded wait on the effect: samples stamped 0.3 s past the end have arrived
    # (the stream goes on at rest), rather than a fixed sleep.
    assert wait_until(lambda: proc.velocities and
                      _stamp_ns(proc.velocities[-1][1].header.stamp) >= end_ns + 300_000_000,
                      timeout=duration + 20.0), proc.stderr()

    received = proc.velocities[count_before:]
    moving = [(arrival, msg) for arrival, msg in received
              if 0 <= _stamp_ns(msg.header.stamp) - start_ns < duration * 1e9]
    for _, msg in moving:
        t = (_stamp_ns(msg.header.stamp) - start_ns) * 1e-9
        assert _linear(msg)[:2] == pytest.approx(expected.velocity(t), abs=1e-9)
        assert msg.header.frame_id == 'world'
    arrivals = np.array([arrival for arrival, _ in received])
    rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    stamps = np.array([_stamp_ns(msg.header.stamp) for _, msg in received])
    gaps = np.diff(stamps)
    moving_stamps = np.array([_stamp_ns(msg.header.stamp) for _, msg in moving])
    print(f'\n[minjerk] out-of-process: publish rate {rate:.2f} Hz at the subscriber '
          f'(nominal 100), {len(moving)} moving samples of 100 grid instants, max stamp gap '
          f'{gaps.max() * 1e-6:.1f} ms; ~/start round trip {round_trip * 1e3:.2f} ms')
    # Timing is printed, not asserted (a loaded machine delays the stream: it then
    # skips instants, README). The stream contract, on any load: stamps strictly
    # increasing (no duplicate), on the 100 Hz grid of the start (a whole number of
    # periods apart), every sample counted once.
    assert np.all(gaps > 0), 'samples repeated or out of order'
    assert np.all((stamps - start_ns) % 10_000_000 == 0), 'samples off the grid of the start'
    assert len(np.unique(stamps)) == len(received)
    # The movement is covered: its samples span it up to at most a stall's gap at
    # either end. 1 s (100 periods) is a stalled stream, not scheduling delay on a
    # loaded machine (tens of ms); the sample stamped after the end is the goal.
    assert len(moving) > 0
    covering = np.concatenate(([start_ns - 10_000_000], moving_stamps, [end_ns]))
    assert np.diff(covering).max() < 1_000_000_000, np.diff(covering).max()
    rest = [msg for _, msg in received if _stamp_ns(msg.header.stamp) - start_ns >= duration * 1e9]
    assert rest and all(np.all(_linear(m) == 0.0) for m in rest)

    # Service overhead alone: ~/stop at rest does no planning.
    stop = proc.client.create_client(Trigger, 'minjerk/stop')
    assert stop.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
    trips = []
    for _ in range(20):
        began = time.perf_counter()
        assert proc.call(stop.call_async(Trigger.Request())).success
        trips.append(time.perf_counter() - began)
    print(f'[minjerk] out-of-process: ~/stop at rest round trip p50 '
          f'{np.median(trips) * 1e3:.2f} ms, max {np.max(trips) * 1e3:.2f} ms (20 calls)')

    status, stderr = proc.finish(signal.SIGINT)
    assert status == 0, stderr
    assert 'Traceback' not in stderr, stderr
    assert np.all(_linear(proc.velocities[-1][1]) == 0.0)


def test_sigterm_mid_movement_exits_cleanly_with_a_final_zero(node_process):
    proc = node_process('-p', 'publish_when_idle:=false')
    assert proc.velocities == []
    response = proc.call(proc.start.call_async(Trigger.Request()))
    assert response.success and 'tau1=0.5531' in response.message
    expected = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    curve = expected.velocity(np.linspace(0.0, 1.0, 20001))

    def moving_samples():
        return [_linear(msg)[:2] for _, msg in list(proc.velocities)
                if np.any(_linear(msg) != 0.0)]

    # Mid-movement: a bounded wait for moving samples, not a fixed sleep (a loaded
    # machine may deliver fewer than a nominal count in a fixed time).
    assert wait_until(lambda: len(moving_samples()) >= 10, timeout=10.0), proc.stderr()
    moving = moving_samples()
    assert max(np.min(np.linalg.norm(curve - v, axis=1)) for v in moving) < 2e-4
    count = len(proc.velocities)
    status, stderr = proc.finish(signal.SIGTERM)
    assert status == 0, stderr
    assert 'Traceback' not in stderr, stderr
    assert wait_until(lambda: len(proc.velocities) > count and
                      np.all(_linear(proc.velocities[-1][1]) == 0.0), timeout=10.0)


CLIENTS = 5
CALLS_PER_CLIENT = 60


def test_five_concurrent_clients_get_every_reply(node_process, ros_context):
    # Five clients at once, each with its own node and executor thread, calling
    # ~/start, ~/stop and set_parameters one after the other; every second
    # Trigger call comes from a client created just before it (a client that has
    # just appeared is what rmw may not have matched yet when the reply is sent).
    proc = node_process('-p', 'stop_duration:=0.05')
    lost, answered, errors = [], [], []

    def client(k):
        node = rclpy.create_node(f'concurrent_client_{k}', context=ros_context)
        executor = SingleThreadedExecutor(context=ros_context)
        executor.add_node(node)
        stop = threading.Event()
        spinner = threading.Thread(target=lambda: [
            executor.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)])
        spinner.start()
        try:
            parameters = AsyncParameterClient(node, 'minjerk')
            assert parameters.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT)
            kept = {name: node.create_client(Trigger, f'minjerk/{name}')
                    for name in ('start', 'stop')}
            for i in range(CALLS_PER_CLIENT):
                kind = ('start', 'stop', 'duration')[i % 3]
                fresh = None
                if kind == 'duration':
                    future = parameters.set_parameters(
                        [Parameter('duration', Parameter.Type.DOUBLE, 0.5 + 0.1 * (i % 4))])
                else:
                    trigger = kept[kind]
                    if i % 2:
                        trigger = fresh = node.create_client(Trigger, f'minjerk/{kind}')
                    assert trigger.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
                    future = trigger.call_async(Trigger.Request())
                done = threading.Event()
                future.add_done_callback(lambda _: done.set())
                # Late is not lost: a generous bound for a loaded machine.
                if future.done() or done.wait(15.0):
                    answered.append(kind)
                else:
                    lost.append((k, i, kind))
                if fresh is not None:
                    node.destroy_client(fresh)
        except Exception as error:  # reported below, the test fails there
            errors.append(error)
        finally:
            stop.set()
            spinner.join(timeout=5.0)
            executor.shutdown(timeout_sec=2.0)
            node.destroy_node()

    threads = [threading.Thread(target=client, args=(k,)) for k in range(CLIENTS)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout=120.0)
    assert not any(thread.is_alive() for thread in threads)
    assert errors == []
    print(f'\n[minjerk] {CLIENTS} concurrent clients: {len(answered)} replies, '
          f'{len(lost)} lost')
    assert lost == [], lost
    assert len(answered) == CLIENTS * CALLS_PER_CLIENT
    assert proc.process.poll() is None, proc.stderr()
    status, stderr = proc.finish(signal.SIGINT)
    assert status == 0 and 'Traceback' not in stderr, stderr
    assert 'reply not delivered' not in stderr, stderr


def test_the_start_up_log_names_resolved_topics_and_services(node_process):
    proc = node_process('-p', 'publish_when_idle:=false',
                        '-r', 'reference_velocity:=/arm/reference_twist',
                        '-r', 'reference_pose:=arm/reference_pose')
    assert wait_until(lambda: 'publishing' in proc.stderr(), DISCOVERY_TIMEOUT)
    # The stream node names what it publishes (the remaps reached it) and its plan
    # topic; the planner its services, topics and stream node.
    (line,) = [line for line in proc.stderr().splitlines() if 'publishing' in line]
    for name in ('[minjerk_stream]', '/arm/reference_twist (Twist)', '/arm/reference_pose',
                 'running plans from /minjerk/plan', '/minjerk_stream/stop'):
        assert name in line, line
    (line,) = [line for line in proc.stderr().splitlines() if 'plans on' in line]
    for name in ('[minjerk]', '/minjerk/plan', '/minjerk/path', 'stream node /minjerk_stream',
                 '/minjerk/start', '/minjerk/stop', 'stream_transport udp'):
        assert name in line, line
    status, stderr = proc.finish(signal.SIGINT)
    assert status == 0 and 'Traceback' not in stderr, stderr
