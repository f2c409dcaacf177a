"""
Timing benchmark of the reference stream: the minjerk node against a naive publisher.

Run from the repository root (one command, a few minutes)::

    .venv/bin/python benchmarks/bench_stream.py

For each rate (100, 500, 1000 Hz by default) it starts, one after the other
and each as its own process, the naive baseline (benchmarks/baseline_publisher.py,
a bare timer publishing a constant Twist) and the node
(``python -m minjerk_ros.node``), and measures from a subscriber in this
process:

* over ``--seconds`` (20) after a warm-up: the achieved rate at the
  subscriber and the inter-arrival jitter ``|dt - 1/rate|`` (p50, p99, max),
  with the node running a movement the whole time, so every tick evaluates
  the plan; the CPU time of the publishing process;
* then ``--starts`` (200) cycles of ``~/start`` at rest, ``~/start`` while
  moving (a re-plan from the moving state) and ``~/stop``: round-trip times
  (p50, p99) and the time from sending ``~/start`` to the first moving sample.

It prints a Markdown table (for BENCHMARKS.md). It is a measurement, not a
test: nothing fails on a slow machine. DDS is isolated like the tests: a
random ROS_DOMAIN_ID unless one is set, discovery limited to this machine.
"""

import argparse
import os
from pathlib import Path
import platform
import random
import subprocess
import sys
import tempfile
import threading
import time

REPO = Path(__file__).resolve().parents[1]
BASELINE = Path(__file__).resolve().with_name('baseline_publisher.py')
DISCOVERY_TIMEOUT = 20.0
WARMUP = 2.0


def _isolate_dds():
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(0, 101)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)


def _cpu_seconds(pid):
    """Return user + system CPU seconds of process ``pid`` (Linux /proc)."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return float('nan')
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def machine():
    """Return a one-line description of this machine."""
    model = platform.processor() or 'unknown CPU'
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    return (f'{os.cpu_count()} CPUs (nproc), {model}, Python {platform.python_version()}, '
            f'{platform.system()} {platform.release()}; load average before the run {load}')


class Subscriber:
    """The measuring side: one node in this process, spun in a background thread."""

    def __init__(self):
        from geometry_msgs.msg import Twist
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        from std_srvs.srv import Trigger

        self._trigger = Trigger
        self.node = rclpy.create_node('bench_stream_subscriber')
        self.arrivals = []  # (perf_counter_ns, moving)
        self.node.create_subscription(Twist, 'reference_velocity', self._on_twist, 1000)
        self.start_client = self.node.create_client(Trigger, 'minjerk/start')
        self.stop_client = self.node.create_client(Trigger, 'minjerk/stop')
        self.parameters = AsyncParameterClient(self.node, 'minjerk')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on_twist(self, msg):
        linear = msg.linear
        self.arrivals.append(
            (time.perf_counter_ns(), linear.x != 0.0 or linear.y != 0.0 or linear.z != 0.0))

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def wait(self, future, timeout=10.0):
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        if not (future.done() or done.wait(timeout)):
            raise RuntimeError('no response within timeout')
        return future.result()

    def trigger(self, client):
        began = time.perf_counter_ns()
        response = self.wait(client.call_async(self._trigger.Request()))
        if not response.success:
            raise RuntimeError(response.message)
        return began, time.perf_counter_ns() - began

    def set_parameters(self, **values):
        from rclpy.parameter import Parameter
        result = self.wait(self.parameters.set_parameters_atomically(
            [Parameter(k, value=v) for k, v in values.items()])).result
        if not result.successful:
            raise RuntimeError(result.reason)

    def wait_for_stream(self, count=20, timeout=DISCOVERY_TIMEOUT):
        deadline = time.monotonic() + timeout
        before = len(self.arrivals)
        while len(self.arrivals) < before + count:
            if time.monotonic() > deadline:
                raise RuntimeError('no reference_velocity stream')
            time.sleep(0.01)

    def close(self):
        self._stop.set()
        self._thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()


def _percentile(values, q):
    import numpy as np
    return float(np.percentile(values, q)) if len(values) else float('nan')


def stream_stats(arrivals_ns, rate):
    """Return achieved rate and jitter statistics (ms) of arrival times."""
    import numpy as np
    times = np.asarray(arrivals_ns, dtype=float) * 1e-9
    intervals = np.diff(times)
    period = 1.0 / rate
    jitter = np.abs(intervals - period) * 1e3
    return {
        'count': len(times),
        'rate': (len(times) - 1) / (times[-1] - times[0]),
        'jitter_p50': _percentile(jitter, 50),
        'jitter_p99': _percentile(jitter, 99),
        'jitter_max': float(jitter.max()),
        'max_gap_periods': float(intervals.max() / period),
        'gaps_over_3': int(np.sum(intervals >= 3 * period)),
    }


def measure_window(sub, process, seconds):
    """Collect ``seconds`` of arrivals after the warm-up; return stats inputs and CPU."""
    time.sleep(WARMUP)
    first = len(sub.arrivals)
    cpu0, wall0 = _cpu_seconds(process.pid), time.monotonic()
    time.sleep(seconds)
    cpu1, wall1 = _cpu_seconds(process.pid), time.monotonic()
    window = [t for t, _ in sub.arrivals[first:]]
    return window, 100.0 * (cpu1 - cpu0) / (wall1 - wall0)


def _spawn(command):
    # The node logs every start; a file, not a pipe nobody reads, takes it.
    log = tempfile.TemporaryFile(mode='w+')
    process = subprocess.Popen(command, cwd=REPO, stdout=subprocess.DEVNULL, stderr=log)
    process.log = log
    return process


def _log(process):
    process.log.seek(0)
    return process.log.read()[-2000:]


def _end(process):
    if process.poll() is None:
        process.send_signal(2)
        try:
            process.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10.0)
    process.log.close()


def run_baseline(sub, rate, seconds):
    """Measure the naive publisher at ``rate``."""
    process = _spawn([sys.executable, str(BASELINE), '--rate', repr(rate)])
    try:
        sub.wait_for_stream()
        window, cpu = measure_window(sub, process, seconds)
    finally:
        _end(process)
    stats = stream_stats(window, rate)
    stats['cpu'] = cpu
    return stats


def _first_moving_after(sub, began_ns, timeout=5.0):
    deadline = time.monotonic() + timeout
    index = 0
    while time.monotonic() < deadline:
        arrivals = sub.arrivals
        for index in range(max(index, len(arrivals) - 2000), len(arrivals)):
            arrival, moving = arrivals[index]
            if moving and arrival > began_ns:
                return arrival - began_ns
        time.sleep(0.0005)
    raise RuntimeError('no moving sample after ~/start')


def run_node(sub, rate, seconds, starts):
    """Measure the minjerk node at ``rate``: the stream while moving, then ~/start."""
    process = _spawn([sys.executable, '-m', 'minjerk_ros.node', '--ros-args',
                      '-p', f'rate_hz:={rate!r}', '-p', 'stop_duration:=0.0'])
    try:
        if not sub.start_client.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT):
            raise RuntimeError('minjerk/start not found: ' + _log(process))
        if not sub.parameters.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT):
            raise RuntimeError('minjerk parameter services not found')
        sub.wait_for_stream()
        # One long movement: every sample in the window is an evaluation of the plan.
        sub.set_parameters(duration=seconds + WARMUP + 10.0)
        sub.trigger(sub.start_client)
        window, cpu = measure_window(sub, process, seconds)
        sub.trigger(sub.stop_client)
        stats = stream_stats(window, rate)
        stats['cpu'] = cpu
        sub.set_parameters(duration=1.0)
        at_rest, replan, first_moving = [], [], []
        for _ in range(starts):
            began, trip = sub.trigger(sub.start_client)
            at_rest.append(trip)
            first_moving.append(_first_moving_after(sub, began))
            time.sleep(0.02)
            replan.append(sub.trigger(sub.start_client)[1])
            sub.trigger(sub.stop_client)
            time.sleep(0.01)
    finally:
        _end(process)
    for name, values in (('start', at_rest), ('replan', replan), ('first', first_moving)):
        ms = [v * 1e-6 for v in values]
        stats[name + '_p50'] = _percentile(ms, 50)
        stats[name + '_p99'] = _percentile(ms, 99)
    return stats


HEADER = (
    '| rate (Hz) | publisher | achieved (Hz) | err % | jitter p50 / p99 / max (ms) '
    '| p99 ratio | max gap (periods) | CPU % | ~/start p50 / p99 (ms) '
    '| re-plan start p50 / p99 (ms) | start to first moving sample p50 / p99 (ms) |\n'
    '|---|---|---|---|---|---|---|---|---|---|---|')


def row(rate, name, stats, baseline):
    """Format one table row; ``baseline`` is the baseline's stats at the same rate."""
    err = 100.0 * (stats['rate'] - rate) / rate
    ratio = stats['jitter_p99'] / baseline['jitter_p99'] if baseline else 1.0
    cells = [f'{rate:g}', name, f'{stats["rate"]:.2f}', f'{err:+.2f}',
             f'{stats["jitter_p50"]:.3f} / {stats["jitter_p99"]:.3f} / '
             f'{stats["jitter_max"]:.2f}',
             f'{ratio:.2f}', f'{stats["max_gap_periods"]:.1f}', f'{stats["cpu"]:.0f}']
    if 'start_p50' in stats:
        cells += [f'{stats[k + "_p50"]:.2f} / {stats[k + "_p99"]:.2f}'
                  for k in ('start', 'replan', 'first')]
    else:
        cells += ['-', '-', '-']
    return '| ' + ' | '.join(cells) + ' |'


def main(argv=None):
    """Run the benchmark and print the table; return the exit status."""
    parser = argparse.ArgumentParser(description='Timing benchmark of the reference stream.')
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 500.0, 1000.0])
    parser.add_argument('--seconds', type=float, default=20.0,
                        help='measured stream window per rate and publisher (default 20)')
    parser.add_argument('--starts', type=int, default=200,
                        help='~/start cycles per rate (default 200)')
    args = parser.parse_args(argv)
    _isolate_dds()
    sys.path.insert(0, str(REPO))
    import rclpy

    print(f'machine: {machine()}', flush=True)
    print(f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}, window {args.seconds:g} s per run, '
          f'{args.starts} start cycles per rate', flush=True)
    rclpy.init()
    sub = Subscriber()
    rows = []
    try:
        for rate in args.rates:
            print(f'... {rate:g} Hz: baseline', flush=True)
            baseline = run_baseline(sub, rate, args.seconds)
            print(f'... {rate:g} Hz: minjerk node', flush=True)
            node = run_node(sub, rate, args.seconds, args.starts)
            rows += [row(rate, 'baseline', baseline, None),
                     row(rate, 'minjerk', node, baseline)]
    finally:
        sub.close()
        rclpy.try_shutdown()
    print()
    print(HEADER)
    print('\n'.join(rows))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
