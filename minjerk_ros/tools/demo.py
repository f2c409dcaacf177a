"""
Demo: run the installed minjerk_node on the default config and drive it like a user.

Starts ``minjerk_node`` (found through the ament index, as ``ros2 run`` would)
with the package's params file and drives it with ``MinJerkClient``: one
``move`` sets the default movement atomically, calls ``~/start`` and returns
the plan the node published on ``~/plan`` (tau1 and the passage times come
from there; the demo plans nothing itself). It records the
``reference_velocity`` stream, prints a summary of what arrived against that
plan, then stops the node with SIGINT. Exit status 0 when every check holds.

Run ``python -m minjerk_ros.tools.demo`` in an environment where the package is
installed (``make demo`` does that).
"""

import argparse
from collections import namedtuple
import os
from pathlib import Path
import random
import subprocess
import sys
import threading
import time

from minjerk_ros.planning.timegrid import nanoseconds, seconds
from minjerk_ros.tools import plot_cli
from minjerk_ros.tools.processes import interrupt
import numpy as np

PACKAGE = 'minjerk_ros'
CHAPTER_TAU1 = 0.553
Sample = namedtuple('Sample', 'arrival vx vy vz')
DemoResult = namedtuple(
    'DemoResult', 'trajectory start_message start_round_trip start_ns samples poses '
    'exit_status node_log rate_hz max_velocity max_acceleration')


def _installed_paths():
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    executable = Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE / 'minjerk_node'
    params_file = Path(get_package_share_directory(PACKAGE)) / 'config' / 'minjerk.yaml'
    return executable, params_file


def _wait(predicate, timeout):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.002)
    return True


def _fmt(vector):
    return '[' + ', '.join(f'{float(v):.4g}' for v in vector) + ']'


def record_path(log_path):
    """Return where the demo's minjerk_record writes its CSV (beside the node log)."""
    return log_path.with_name('reference.csv')


def run_demo(executable, params_file, log_path, timeout=20.0):
    """Run the node and the scripted client; return a DemoResult."""
    from geometry_msgs.msg import PoseStamped, Twist
    from minjerk_ros.ros.client import MinJerkClient, MinJerkError
    from minjerk_ros.ros.messages import stamp_nanoseconds
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient
    from rclpy.signals import SignalHandlerOptions

    log_path.parent.mkdir(parents=True, exist_ok=True)
    log = open(log_path, 'w')
    process = subprocess.Popen(
        [str(executable), '--ros-args', '--params-file', str(params_file)],
        stdout=log, stderr=subprocess.STDOUT)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('minjerk_demo_client')
    samples, poses = [], []
    recorder = None
    node.create_subscription(
        Twist, 'reference_velocity',
        lambda m: samples.append(Sample(time.monotonic(), m.linear.x, m.linear.y, m.linear.z)),
        1000)
    node.create_subscription(PoseStamped, 'reference_pose', poses.append, 1000)
    client = MinJerkClient(node, 'minjerk')
    parameters = AsyncParameterClient(node, 'minjerk')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()

    def spin():
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()

    def call(future):
        if not _wait(future.done, timeout):
            raise RuntimeError(f'no response from the node within {timeout} s')
        return future.result()

    try:
        if not parameters.wait_for_services(timeout_sec=timeout):
            raise RuntimeError(f'minjerk_node did not come up within {timeout} s '
                               f'(see {log_path})')
        names = ['goal', 'via_points', 'duration', 'initial_position', 'rate_hz',
                 'max_velocity', 'max_acceleration']
        for _ in range(4):  # a first reply right after discovery can be lost: ask again
            future = parameters.get_parameters(names)
            if _wait(future.done, timeout / 4):
                break
        values = dict(zip(names, (parameter_value_to_python(v) for v in call(future).values)))
        goal, duration = list(values['goal']), float(values['duration'])
        dim = len(goal)
        flat = list(values['via_points'])
        via = [flat[i:i + dim] for i in range(0, len(flat), dim)]
        print(f'movement (from {params_file.name}): start {_fmt(values["initial_position"])} m'
              + ''.join(f' -> via {_fmt(p)} m' for p in via)
              + f' -> goal {_fmt(goal)} m in {duration:g} s, published at '
              f'{values["rate_hz"]:g} Hz; limits {values["max_velocity"]:g} m/s, '
              f'{values["max_acceleration"]:g} m/s^2 (0 = none)')
        # minjerk_record logs the stream as a user would beside a controller (figures below).
        recorder = subprocess.Popen(
            [str(executable.with_name('minjerk_record')), '--duration', '120',
             '--output', str(record_path(log_path))], stdout=subprocess.DEVNULL, stderr=log)
        if not _wait(lambda: len(record_path(log_path).read_text().splitlines()) > 20
                     if record_path(log_path).exists() else False, timeout):
            raise RuntimeError(f'minjerk_record recorded nothing within {timeout} s')
        # Both of this client's subscriptions matched and receiving: they are discovered
        # one by one, and on a loaded machine one can match seconds after the other.
        if not _wait(lambda: samples and poses, timeout):
            raise RuntimeError(f'no reference_velocity and reference_pose received within '
                               f'{timeout} s (see {log_path})')
        count_before = len(samples)
        began = time.perf_counter()
        try:
            # The movement from the params file, set in one atomic request and started;
            # the result is the plan the node published on ~/plan, rebuilt exactly.
            moved = client.move(goal, via, duration, timeout=timeout)
        except MinJerkError as error:
            raise RuntimeError(f'the node refused the default movement: {error}') from None
        round_trip = time.perf_counter() - began
        trajectory, start_ns = moved.trajectory, moved.start_time.nanoseconds
        if not client.wait_until_done(trajectory.duration + timeout):
            raise RuntimeError('the movement did not end on the node clock in time')
        # Until a pose stamped after the end has arrived (at rest the node keeps
        # publishing; config/minjerk.yaml: publish_when_idle), bounded.
        end_ns = start_ns + nanoseconds(trajectory.duration)
        _wait(lambda: poses and stamp_nanoseconds(poses[-1].header.stamp) > end_ns, timeout)
        # ... and the velocity at rest after it (its own subscription), bounded.
        _wait(lambda: len(samples) > count_before and
              not any((samples[-1].vx, samples[-1].vy, samples[-1].vz)), timeout)
        received = samples[count_before:]
        pose_list = list(poses)
    finally:
        stop.set()
        spinner.join(timeout=5.0)
        if recorder is not None:
            interrupt(recorder)
        exit_status = interrupt(process)
        log.close()
        executor.shutdown(timeout_sec=2.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return DemoResult(trajectory, moved.message, round_trip, start_ns, received,
                      pose_list, exit_status, log_path, float(values['rate_hz']),
                      float(values['max_velocity']), float(values['max_acceleration']))


def summarize(result):
    """Print the summary of a DemoResult; return the list of failed checks."""
    from minjerk_ros.ros.messages import stamp_nanoseconds
    trajectory = result.trajectory
    rate_hz = result.rate_hz
    failed = []
    print(f'MinJerkClient.move (parameters, ~/start, ~/plan) took '
          f'{result.start_round_trip * 1e3:.1f} ms; ~/start said "{result.start_message}"')
    times = trajectory.via_times
    if len(times):
        tau1 = times[0] / trajectory.duration
        print(f'from ~/plan: tau1 = {tau1:.4f} (chapter: {CHAPTER_TAU1}); passage time'
              f'{"s" if len(times) > 1 else ""} '
              + ', '.join(f'{t:.4f} s' for t in times))
        if not result.poses:
            failed.append('no reference_pose received')
        elif result.start_ns is not None:
            for point, t in zip(trajectory.via_points, times):
                near = min(result.poses, key=lambda p: np.linalg.norm(np.array(
                    [p.pose.position.x, p.pose.position.y, p.pose.position.z])[:len(point)]
                    - point))
                seen = seconds(stamp_nanoseconds(near.header.stamp) - result.start_ns)
                print(f'  reference_pose passed via point {_fmt(point)} m at t = '
                      f'{seen:.3f} s (planned {t:.3f} s)')
                if abs(seen - t) > 2.0 / rate_hz:
                    failed.append('passage time')
    samples = result.samples
    speeds = np.array([np.linalg.norm([s.vx, s.vy, s.vz]) for s in samples])
    moving = [s for s, v in zip(samples, speeds) if v > 0.0]
    arrivals = np.array([s.arrival for s in samples])
    rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0]) if len(arrivals) > 1 else 0.0
    # The arrival rate is this machine's scheduling as much as the node's: shown,
    # not checked (a loaded machine delivers late; BENCHMARKS.md measures the stream).
    print(f'reference_velocity: {len(samples)} Twist messages, {len(moving)} while moving; '
          f'arrival rate here {rate:.1f} Hz (nominal {rate_hz:g} Hz, not checked)')
    if not moving:
        failed.append('no moving sample received')
    planned = trajectory.peak_speed()  # exact, of the plan rebuilt from ~/plan
    peak = speeds.max() if len(speeds) else 0.0
    print(f'peak speed {peak:.4f} m/s received, {planned:.4f} m/s planned '
          f'({(peak - planned) / planned * 100.0:+.2f} %, sampled at {rate_hz:g} Hz); '
          f'peak acceleration {trajectory.peak_acceleration():.4f} m/s^2 planned')
    if abs(peak - planned) > 0.02 * planned:
        failed.append('peak speed')
    for name, value, limit in (('max_velocity', planned, result.max_velocity),
                               ('max_acceleration', trajectory.peak_acceleration(),
                                result.max_acceleration)):
        if limit and value > limit:
            failed.append(name)
    final = samples[-1] if samples else None
    at_rest = final is not None and final.vx == final.vy == final.vz == 0.0
    last = result.poses[-1].pose.position if result.poses else None
    print(f'final velocity {_fmt([final.vx, final.vy, final.vz]) if final else "none"} m/s'
          f'{" (at rest)" if at_rest else ""}; final reference_pose '
          f'{_fmt([last.x, last.y, last.z]) if last else "none"} m')
    if not at_rest:
        failed.append('final velocity')
    if last is None or not np.allclose([last.x, last.y, last.z][:trajectory.dim],
                                       trajectory.goal, atol=1e-9):
        failed.append('final pose')
    print(f'minjerk_node stopped by SIGINT with exit status {result.exit_status} '
          f'(log: {result.node_log})')
    if result.exit_status != 0:
        failed.append('exit status')
    return failed


def main(argv=None):
    """Run the demo; return 0 when every check holds."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--params-file', type=Path, help='default: the installed config')
    parser.add_argument('--output', type=Path, default=Path('out') / 'demo',
                        help='directory for the node log (default: out/demo)')
    args = parser.parse_args(argv)
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if 'ROS_DOMAIN_ID' not in os.environ:
        os.environ['ROS_DOMAIN_ID'] = str(random.SystemRandom().randint(0, 101))
    try:
        executable, params_file = _installed_paths()
    except (KeyError, LookupError, OSError) as error:
        print(f'minjerk_ros is not installed where AMENT_PREFIX_PATH points ({error}); '
              f'run `make demo`, or `colcon build` and source install/setup.bash',
              file=sys.stderr)
        return 2
    params_file = args.params_file or params_file
    print(f'minjerk demo: {executable} --ros-args --params-file {params_file} '
          f'(ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]})')
    try:
        result = run_demo(executable, params_file, args.output / 'minjerk_node.log')
    except RuntimeError as error:
        print(f'demo failed: {error}', file=sys.stderr)
        return 1
    failed = summarize(result)
    plot_args = plot_cli.trial_arguments(result.trajectory, record_path(result.node_log),
                                         args.output, name='demo_movement')
    print('figure of the plan with the recorded stream: minjerk_plot ' + ' '.join(plot_args))
    if plot_cli.main(plot_args) != 0:
        failed.append('figure')
    print('all checks passed' if not failed else f'FAILED: {", ".join(failed)}')
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
