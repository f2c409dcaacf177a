"""
Timing benchmark of the reference stream: the minjerk node beside a bare publisher, in one run.

Run from the repository root (one command, about two minutes)::

    .venv/bin/python benchmarks/bench_stream.py

For each rate (100, 500, 1000 Hz by default) it starts, at the same time and
each as its own process, the bare baseline (benchmarks/baseline_publisher.py,
a timer publishing a constant Twist, remapped to ``baseline_velocity``) and
the node (``python -m minjerk_ros.ros.node``, its real ``main()``, running one
long movement so that every sample is an evaluation of the plan). One
subscriber in this process receives both streams at the same time and
records arrival times, over two windows of ``--seconds`` (10) each:

* idle: nothing else happens;
* burst: another process (this script with ``--burst``) sends parameter
  sets (single and atomic), ``get_parameters`` and ``~/start`` (re-plans
  from the moving state) to the node, ``--in-flight`` (8) at a time, as
  fast as they are answered.

Per stream: achieved rate, inter-arrival jitter ``|dt - 1/rate|`` (p50,
p99, max), the largest gap in periods; per rate and window, the node's
figures against the baseline's (rate ratio, p99 jitter ratio, largest-gap
ratio), and the CPU used by the node's two processes (requests and the
publishing process). ``--priority N`` runs the node with ``stream_priority``
N (0: the publishing process on the normal scheduler). It prints Markdown
tables (for BENCHMARKS.md) with the machine and its load average. A
measurement, not a test: nothing fails on a slow machine. DDS is isolated
like the tests: a random ROS_DOMAIN_ID unless one is set, discovery limited
to this machine.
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
GOALS = ([0.0, 0.3], [0.3, 0.0], [0.2, 0.25], [0.05, 0.3])


def _isolate_dds():
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(0, 101)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)


def _children(pid):
    """Return the ids of the child processes of ``pid`` (Linux /proc)."""
    found = []
    for task in Path(f'/proc/{pid}/task').glob('*/children'):
        try:
            found += [int(c) for c in task.read_text().split()]
        except OSError:
            pass
    return found


def _cpu_seconds(pid):
    """Return user + system CPU seconds of process ``pid`` and its children (Linux /proc)."""
    total = 0.0
    for one in [pid] + _children(pid):
        try:
            fields = Path(f'/proc/{one}/stat').read_text().rsplit(')', 1)[1].split()
        except OSError:
            return float('nan')
        total += (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    return total


def load_average():
    """Return the 1, 5 and 15 minute load averages as text."""
    return ', '.join(f'{v:.2f}' for v in os.getloadavg())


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
    return (f'{os.cpu_count()} CPUs (nproc), {model}, Python {platform.python_version()}, '
            f'{platform.system()} {platform.release()}')


def _wait(future, timeout=10.0):
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    if not (future.done() or done.wait(timeout)):
        raise RuntimeError('no response within timeout')
    return future.result()


class Subscriber:
    """The measuring side: one node in this process receiving both streams."""

    def __init__(self):
        from geometry_msgs.msg import Twist
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter_client import AsyncParameterClient
        from std_srvs.srv import Trigger

        self._trigger = Trigger
        self.node = rclpy.create_node('bench_stream_subscriber')
        self.arrivals = {'minjerk': [], 'baseline': []}
        for name, topic in (('minjerk', 'reference_velocity'), ('baseline', 'baseline_velocity')):
            self.node.create_subscription(
                Twist, topic, lambda msg, a=self.arrivals[name]: a.append(time.perf_counter_ns()),
                1000)
        self.start_client = self.node.create_client(Trigger, 'minjerk/start')
        self.parameters = AsyncParameterClient(self.node, 'minjerk')
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def start(self):
        response = _wait(self.start_client.call_async(self._trigger.Request()))
        if not response.success:
            raise RuntimeError(response.message)

    def set_parameters(self, **values):
        from rclpy.parameter import Parameter
        result = _wait(self.parameters.set_parameters_atomically(
            [Parameter(k, value=v) for k, v in values.items()])).result
        if not result.successful:
            raise RuntimeError(result.reason)

    def wait_for_streams(self, count=20, timeout=DISCOVERY_TIMEOUT):
        deadline = time.monotonic() + timeout
        before = {k: len(v) for k, v in self.arrivals.items()}
        while any(len(self.arrivals[k]) < before[k] + count for k in before):
            if time.monotonic() > deadline:
                raise RuntimeError(f'no stream: {before} -> '
                                   f'{ {k: len(v) for k, v in self.arrivals.items()} }')
            time.sleep(0.01)

    def window(self, seconds):
        """Return the arrivals of both streams during the next ``seconds``."""
        first = {k: len(v) for k, v in self.arrivals.items()}
        time.sleep(seconds)
        return {k: list(v[first[k]:]) for k, v in self.arrivals.items()}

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
    }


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


def node_command(rate, priority=None):
    """Return the command that starts the node at ``rate`` (``priority``: stream_priority)."""
    ros_args = ['--ros-args', '-p', f'rate_hz:={rate!r}', '-p', 'stop_duration:=0.0',
                '-p', 'max_velocity:=0.0', '-p', 'max_acceleration:=0.0']
    if priority is not None:
        ros_args += ['-p', f'stream_priority:={priority:d}']
    return [sys.executable, '-m', 'minjerk_ros.ros.node', *ros_args]


def run_rate(sub, rate, seconds, in_flight, command):
    """Measure node and baseline side by side at ``rate``, idle then under a burst."""
    baseline = _spawn([sys.executable, str(BASELINE), '--rate', repr(rate), '--ros-args',
                       '-r', 'reference_velocity:=baseline_velocity'])
    node = _spawn(command)
    results = {}
    try:
        if not sub.start_client.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT):
            raise RuntimeError('minjerk/start not found: ' + _log(node))
        if not sub.parameters.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT):
            raise RuntimeError('minjerk parameter services not found')
        sub.wait_for_streams()
        # One long movement: every sample is an evaluation of the plan.
        sub.set_parameters(duration=2 * seconds + 3 * WARMUP + 20.0)
        sub.start()
        time.sleep(WARMUP)
        cpu0, wall0 = _cpu_seconds(node.pid), time.monotonic()
        results['idle'] = sub.window(seconds)
        results['idle_cpu'] = 100.0 * (_cpu_seconds(node.pid) - cpu0) / (time.monotonic() - wall0)
        burst = _spawn([sys.executable, str(Path(__file__).resolve()), '--burst',
                        '--seconds', repr(seconds + 2 * WARMUP), '--in-flight', str(in_flight)])
        try:
            time.sleep(WARMUP)
            cpu0, wall0 = _cpu_seconds(node.pid), time.monotonic()
            results['burst'] = sub.window(seconds)
            results['burst_cpu'] = \
                100.0 * (_cpu_seconds(node.pid) - cpu0) / (time.monotonic() - wall0)
            burst.wait(timeout=seconds + 60.0)
            results['calls'] = _log(burst).strip().splitlines()[-1:]
        finally:
            _end(burst)
    finally:
        _end(node)
        _end(baseline)
    return results


def burst_client(seconds, in_flight):
    """Send requests to the node for ``seconds``, ``in_flight`` at a time; print a count."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    from std_srvs.srv import Trigger

    rclpy.init()
    node = rclpy.create_node('bench_stream_burst')
    start = node.create_client(Trigger, 'minjerk/start')
    parameters = AsyncParameterClient(node, 'minjerk')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()
    spinner = threading.Thread(
        target=lambda: [executor.spin_once(timeout_sec=0.05) for _ in iter(stop.is_set, True)],
        daemon=True)
    spinner.start()
    counts = {}
    try:
        start.wait_for_service(timeout_sec=DISCOVERY_TIMEOUT)
        parameters.wait_for_services(timeout_sec=DISCOVERY_TIMEOUT)
        deadline = time.monotonic() + seconds
        pending = []
        i = 0
        while time.monotonic() < deadline:
            while len(pending) >= in_flight:
                _wait(pending.pop(0))
            kind = i % 5
            goal = GOALS[(i // 5) % len(GOALS)]
            if kind == 0:
                future = parameters.set_parameters(
                    [Parameter('goal', Parameter.Type.DOUBLE_ARRAY, goal)])
            elif kind == 1:
                future = parameters.set_parameters(
                    [Parameter('duration', Parameter.Type.DOUBLE, 30.0 + i % 7)])
            elif kind == 2:
                future = parameters.set_parameters_atomically([
                    Parameter('goal', Parameter.Type.DOUBLE_ARRAY, goal),
                    Parameter('via_points', Parameter.Type.DOUBLE_ARRAY, [0.12, 0.21])])
            elif kind == 3:
                future = parameters.get_parameters(['goal', 'via_points', 'duration'])
            else:
                future = start.call_async(Trigger.Request())
            counts[kind] = counts.get(kind, 0) + 1
            pending.append(future)
            i += 1
        for future in pending:
            _wait(future)
    finally:
        stop.set()
        spinner.join(timeout=5.0)
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    names = ('goal', 'duration', 'atomic', 'get', 'start')
    print(f'{sum(counts.values())} calls in {seconds:g} s: '
          + ', '.join(f'{names[k]} {n}' for k, n in sorted(counts.items())),
          file=sys.stderr, flush=True)
    return 0


HEADER = (
    '| rate (Hz) | window | publisher | achieved (Hz) | jitter p50 / p99 / max (ms) '
    '| largest gap (periods) | rate vs baseline | p99 jitter ratio | largest gap ratio '
    '| node CPU % |\n'
    '|---|---|---|---|---|---|---|---|---|---|')


def rows(rate, window, node, baseline, cpu):
    """Format the two rows of one rate and window."""
    out = []
    for name, stats in (('baseline', baseline), ('minjerk', node)):
        cells = [f'{rate:g}', window, name, f'{stats["rate"]:.2f}',
                 f'{stats["jitter_p50"]:.3f} / {stats["jitter_p99"]:.3f} / '
                 f'{stats["jitter_max"]:.2f}', f'{stats["max_gap_periods"]:.2f}']
        if name == 'baseline':
            cells += ['-', '-', '-', '-']
        else:
            cells += [f'{100.0 * stats["rate"] / baseline["rate"]:.2f} %',
                      f'{stats["jitter_p99"] / baseline["jitter_p99"]:.2f}',
                      f'{stats["max_gap_periods"] / baseline["max_gap_periods"]:.2f}',
                      f'{cpu:.0f}']
        out.append('| ' + ' | '.join(cells) + ' |')
    return out


def main(argv=None):
    """Run the benchmark and print the tables; return the exit status."""
    parser = argparse.ArgumentParser(description='Timing benchmark of the reference stream.')
    parser.add_argument('--rates', type=float, nargs='+', default=[100.0, 500.0, 1000.0])
    parser.add_argument('--seconds', type=float, default=10.0,
                        help='each measured window (idle, burst) per rate (default 10)')
    parser.add_argument('--in-flight', type=int, default=8,
                        help='requests outstanding at once in the burst (default 8)')
    parser.add_argument('--priority', type=int, default=None,
                        help="the node's stream_priority (default: its own, 50; 0 = the "
                             'normal scheduler)')
    parser.add_argument('--burst', action='store_true', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    _isolate_dds()
    sys.path.insert(0, str(REPO))
    if args.burst:
        return burst_client(args.seconds, args.in_flight)
    import rclpy

    print(f'machine: {machine()}', flush=True)
    print(f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}, windows of {args.seconds:g} s, '
          f'{args.in_flight} requests in flight in the burst; node: '
          f'{" ".join(node_command(0.0, args.priority)[1:])}',
          flush=True)
    rclpy.init()
    sub = Subscriber()
    table = []
    loads = []
    try:
        for rate in args.rates:
            loads.append(f'{rate:g} Hz: {load_average()}')
            print(f'... {rate:g} Hz (load average {load_average()})', flush=True)
            command = node_command(rate, args.priority)
            results = run_rate(sub, rate, args.seconds, args.in_flight, command)
            for window in ('idle', 'burst'):
                arrivals = results[window]
                table += rows(rate, window, stream_stats(arrivals['minjerk'], rate),
                              stream_stats(arrivals['baseline'], rate), results[window + '_cpu'])
            print(f'    burst: {" ".join(results["calls"])}', flush=True)
    finally:
        sub.close()
        rclpy.try_shutdown()
    print()
    print(f'load average (1, 5, 15 min) before each rate: {"; ".join(loads)}')
    print()
    print(HEADER)
    print('\n'.join(table))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
