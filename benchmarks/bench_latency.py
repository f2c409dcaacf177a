"""
Stop and start latency through the planner and its stream node, per situation.

Run from the repository root (about four minutes)::

    .venv/bin/python benchmarks/bench_latency.py [--rates 100 1000] [--repeats 30]

The planner (``MinJerkNode``, spun as its ``main()`` spins it: a
MultiThreadedExecutor, the interpreter's switch interval set as ``main()``
sets it) runs in this process; its stream node is its own
process, started by it as always. A recorder node here receives
``reference_pose`` (stamped with each sample's grid instant) and the stream's
``~/active_plan`` (the plan in force, stamped with its start).

* **stop**: from the ``~/stop`` request leaving this process to the first
  published sample of the stop (the sample stamped with the stop's start
  instant, as received here), per situation: ``idle`` (a movement runs,
  nothing else), ``planning`` (a 100-via-point parameter set is being
  planned), ``burst`` (another process sends parameter sets and starts as
  fast as they are answered), ``handover`` (right after a re-plan's reply).
* **start**: from the end of planning (measured inside the planner) to the
  first sample of the new movement as received here, ``at rest`` and
  ``moving`` (a re-plan).

Figures: p50 / p99 / max in ms, and against the bound the issue sets,
2 sample periods + 5 ms. A measurement, not a test: nothing fails on a slow
machine. DDS is isolated like the tests (random domain, localhost).
"""

import argparse
import os
from pathlib import Path
import platform
import random
import signal
import subprocess
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
NS = 1_000_000_000


def _isolate_dds():
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(0, 101)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)


def _wait(predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.0005)
    return True


class Rig:
    """The planner in this process, its stream node, and a recorder."""

    def __init__(self, rate_hz):
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from minjerk_ros.ros.node import MinJerkNode
        from minjerk_ros.ros.program import MultiThreadedExecutor
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from rclpy.parameter_client import AsyncParameterClient
        from rclpy.qos import DurabilityPolicy, QoSProfile
        from std_srvs.srv import Trigger
        from trajectory_msgs.msg import MultiDOFJointTrajectory
        self.Trigger, self.Parameter = Trigger, Parameter
        self.period_ns = int(round(NS / rate_hz))
        self.node = MinJerkNode(parameter_overrides=[
            Parameter('rate_hz', value=float(rate_hz)),
            Parameter('publish_when_idle', value=True),
            Parameter('duration', value=5.0), Parameter('goal', value=[0.0, 0.3]),
            Parameter('via_points', value=[0.1, 0.2])])
        self.finished = []  # wall ns at which the planner finished planning a start
        self.attempts = []  # plans made per measured start
        plain = self.node._plan_within_limits

        def timed(values, start, velocity=None, acceleration=None):
            trajectory = plain(values, start, velocity, acceleration)
            self.finished.append(time.time_ns())
            return trajectory

        self.node._plan_within_limits = timed
        self.node_executor = MultiThreadedExecutor(num_threads=6)
        self.node_executor.add_node(self.node)
        self.recorder = rclpy.create_node('latency_recorder')
        self.received = {}  # pose stamp ns -> wall ns at receipt
        self.active = []  # (wall ns at receipt, start stamp ns, points)
        self.recorder.create_subscription(PoseStamped, 'reference_pose', self._on_pose, 1000)
        self.recorder.create_subscription(
            MultiDOFJointTrajectory, f'{self.node.stream_name}/active_plan', self._on_active,
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.start_client = self.recorder.create_client(Trigger, 'minjerk/start')
        self.stop_client = self.recorder.create_client(Trigger, 'minjerk/stop')
        self.parameters = AsyncParameterClient(self.recorder, 'minjerk')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.recorder)
        self._threads = [threading.Thread(target=e.spin, daemon=True)
                         for e in (self.node_executor, self.executor)]
        for thread in self._threads:
            thread.start()
        assert self.node.wait_for_stream(30.0)
        assert self.start_client.wait_for_service(20.0)
        assert self.stop_client.wait_for_service(20.0)
        assert self.parameters.wait_for_services(20.0)
        assert _wait(lambda: self.received, 20.0)

    def _on_pose(self, msg):
        self.received[msg.header.stamp.sec * NS + msg.header.stamp.nanosec] = time.time_ns()

    def _on_active(self, msg):
        self.active.append((time.time_ns(), msg.header.stamp.sec * NS + msg.header.stamp.nanosec,
                            len(msg.points)))

    def call(self, client, timeout=30.0):
        done = threading.Event()
        future = client.call_async(self.Trigger.Request())
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), 'no reply'
        return future.result()

    def set_params(self, **values):
        done = threading.Event()
        future = self.parameters.set_parameters_atomically(
            [self.Parameter(k, value=v) for k, v in values.items()])
        future.add_done_callback(lambda _: done.set())
        return future, done

    def first_sample_after(self, stamp_ns, timeout=5.0):
        """Return the wall ns at which the sample stamped ``stamp_ns`` was received."""
        if not _wait(lambda: stamp_ns in self.received, timeout):
            print(f'  (no sample stamped {stamp_ns} received: replaced before it was due)')
            return None
        return self.received[stamp_ns]

    def at_rest(self):
        return self.node.running_motion is None

    def close(self):
        self.node_executor.shutdown(timeout_sec=2.0)
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        self.recorder.destroy_node()


def _stamp_of(message):
    import re
    found = re.search(r'~/plan stamp (\d+)\.(\d{9}) s', message)
    return int(found.group(1)) * NS + int(found.group(2))


def measure_stop(rig, situation):
    """Run one movement, stop it in ``situation``; return (stamp latency, receipt latency) ns."""
    started = rig.call(rig.start_client)
    if not started.success:
        print(f'  (start refused: {started.message})')
        return None
    time.sleep(0.15)
    load = None
    if situation == 'planning':
        import numpy as np
        angles = np.linspace(0.0, 2 * np.pi, 102)[1:-1]
        via = np.column_stack([0.1 * np.sin(angles), 0.3 - 0.1 * np.cos(angles)]).ravel()
        load = rig.set_params(via_points=[float(v) for v in via])
        time.sleep(0.01)
    elif situation == 'handover':
        assert rig.call(rig.start_client).success  # a re-plan: the stop follows its reply
    sent = time.time_ns()
    reply = rig.call(rig.stop_client)
    if load is not None:  # back to the movement's one via point, whatever the stop says
        load[1].wait(30.0)
        rig.set_params(via_points=[0.1, 0.2])[1].wait(30.0)
    assert reply.success, reply.message
    if reply.message.startswith('already at rest'):
        return None
    stamp = _stamp_of(reply.message)
    received = rig.first_sample_after(stamp)
    if received is None:
        return None
    if situation == 'burst':
        time.sleep(0.3)  # the burst starts movements of its own: no rest to wait for
    else:
        assert _wait(rig.at_rest, 10.0)
    return stamp - sent, received - sent


def measure_start(rig, moving):
    """
    Start at rest or while moving; return (stamp latency, receipt latency) from planning.

    ``rig.attempts`` gets the plans made for the start measured (more than one:
    planning overran its prediction or the stream refused the plan).
    """
    if moving:
        assert rig.call(rig.start_client).success
        time.sleep(0.15)
    before = len(rig.finished)
    began = time.time_ns()
    reply = rig.call(rig.start_client)
    if not reply.success:
        print(f'  (start refused: {reply.message})')
        rig.call(rig.stop_client)
        assert _wait(rig.at_rest, 10.0)
        return None
    finished = rig.finished[-1] if len(rig.finished) > before else began
    rig.attempts.append(len(rig.finished) - before)
    stamp = _stamp_of(reply.message)
    received = rig.first_sample_after(stamp)
    rig.call(rig.stop_client)
    if received is None:
        assert _wait(rig.at_rest, 10.0)
        return None
    assert _wait(rig.at_rest, 10.0)
    return stamp - finished, received - finished


class Burst:
    """Parameter sets and starts as fast as they are answered, from a process of its own."""

    def __init__(self, rig):
        # Its own process, as a client on another computer or node would be: it
        # shares neither the planner's interpreter nor its GIL.
        self.process = subprocess.Popen([sys.executable, __file__, '--burst-client'])

    def close(self):
        self.process.send_signal(signal.SIGINT)
        try:
            self.process.wait(10.0)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(10.0)


def burst_client():
    """Send parameter sets and starts to /minjerk as fast as they are answered, until SIGINT."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from std_srvs.srv import Trigger
    rclpy.init(args=['--ros-args', '-r', '__node:=latency_burst'])
    node = rclpy.create_node('latency_burst')
    parameters = AsyncParameterClient(node, 'minjerk')
    start = node.create_client(Trigger, 'minjerk/start')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    goals = ([0.0, 0.3], [0.05, 0.3], [0.02, 0.28])
    sent = 0
    try:
        parameters.wait_for_services(20.0)
        start.wait_for_service(20.0)
        while rclpy.ok():
            sent += 1
            future = parameters.set_parameters_atomically(
                [Parameter('goal', value=goals[sent % 3])])
            executor.spin_until_future_complete(future, timeout_sec=5.0)
            if sent % 4 == 0:
                executor.spin_until_future_complete(start.call_async(Trigger.Request()),
                                                    timeout_sec=5.0)
    except KeyboardInterrupt:
        pass
    finally:
        print(f'  (burst: {sent} parameter sets, {sent // 4} starts)', flush=True)
        node.destroy_node()
        rclpy.try_shutdown()


def _row(name, values, bound_ms):
    import numpy as np
    if not values:
        return f'| {name} | 0 | - | - | - | {bound_ms:.1f} | - |'
    ms = np.array(values) / 1e6
    within = float(np.mean(ms <= bound_ms)) * 100.0
    return (f'| {name} | {len(ms)} | {np.percentile(ms, 50):.2f} | {np.percentile(ms, 99):.2f} '
            f'| {ms.max():.2f} | {bound_ms:.1f} | {within:.0f} % |')


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 1000.0])
    parser.add_argument('--repeats', type=int, default=30)
    parser.add_argument('--burst-client', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args()
    _isolate_dds()
    if args.burst_client:
        return burst_client()
    import rclpy
    from minjerk_ros.ros import node
    # As the planner's main() runs it: a stop's thread gets the interpreter within
    # node.SWITCH_INTERVAL of asking while another thread plans (Python's default: 5 ms).
    sys.setswitchinterval(node.SWITCH_INTERVAL)
    sys.argv = sys.argv[:1]
    rclpy.init()
    print(f'machine: {platform.node()}, {os.cpu_count()} CPUs, load average '
          f'{os.getloadavg()[0]:.2f} at the start')
    print('\n| situation | n | p50 ms | p99 ms | max ms | bound ms | within |')
    print('|---|---|---|---|---|---|---|')
    for rate in args.rates:
        rig = Rig(rate)
        bound = 2 * 1000.0 / rate + 5.0
        try:
            for situation in ('idle', 'planning', 'burst', 'handover'):
                burst = None
                if situation == 'burst':
                    burst = Burst(rig)
                    time.sleep(2.0)  # its node up and sending
                stamped, received = [], []
                for _ in range(args.repeats):
                    got = measure_stop(rig, situation)
                    if got is not None:
                        stamped.append(got[0])
                        received.append(got[1])
                if burst is not None:
                    burst.close()
                print(_row(f'{rate:g} Hz stop, {situation} (first stop sample received)',
                           received, bound))
                print(_row(f'{rate:g} Hz stop, {situation} (its stamp)', stamped, bound))
            for moving in (False, True):
                stamped, received = [], []
                refused, rig.attempts = rig.node._lead.refusals, []
                for _ in range(args.repeats):
                    got = measure_start(rig, moving)
                    if got is not None:
                        stamped.append(got[0])
                        received.append(got[1])
                what = 'moving' if moving else 'at rest'
                print(_row(f'{rate:g} Hz start, {what} (first sample received, from '
                           f'planning done)', received, bound))
                print(_row(f'{rate:g} Hz start, {what} (its first instant, from planning '
                           f'done)', stamped, bound))
                counts = {n: rig.attempts.count(n) for n in sorted(set(rig.attempts))}
                print(f'  ({rate:g} Hz start, {what}: plans per start {counts}, refused by the '
                      f'stream {rig.node._lead.refusals - refused}; lead now '
                      f'{rig.node._lead.lead_ns * 1e-6:.2f} ms)')
        finally:
            rig.close()
    print(f'\nload average {os.getloadavg()[0]:.2f} at the end')
    rclpy.shutdown()


if __name__ == '__main__':
    main()
