"""
The closed loop on one machine: reference, virtual robot, recording, figure.

Starts the installed ``minjerk_node`` (stamped reference, the chapter's first
curved example), two ``minjerk_admittance_sim`` robots in the namespaces
``/fixed`` and ``/adaptive`` that both follow the one ``/reference_velocity``
(the same simulated operator and noise seed; fixed damping, and the bounded
damping adaptation), and one ``minjerk_record --actual actual_velocity`` per
robot; calls ``/minjerk/start`` once, waits until both recordings hold the
movement and as long again, stops every process with SIGINT, then draws both
trials side by side with ``minjerk_plot`` and prints their metrics. Every
process is stopped on the way out (killed if SIGINT does not end it within
10 s), and every wait is bounded.

All of it runs on a DDS domain of its own (``--domain-id``, default a random
one from 0 to 101) with discovery limited to this machine, so another
``/reference_velocity`` on the network cannot start the robots.

Run ``python -m minjerk_ros.tools.loop [--output DIR]`` where the package is
installed (``make loop`` does that). Exit status 0 when every process ended
cleanly and both trials were recorded.
"""

import argparse
import csv
import os
from pathlib import Path
import random
import subprocess
import sys
import time

from minjerk_ros.tools import plot_cli
from minjerk_ros.tools.processes import interrupt

PACKAGE = 'minjerk_ros'
GOAL = (0.0, 0.3)
VIA = (0.1, 0.2)
DURATION = 1.0
# The simulated operator and robot of both trials (admittance_sim's defaults, spelt out).
ROBOT = {'mass': 3.0, 'damping': 25.0, 'operator_stiffness': 300.0, 'operator_damping': 15.0,
         'reaction_delay': 0.08, 'noise_std': 0.1, 'seed': 1, 'rate_hz': 200.0}
ADAPTATION = {'adaptation_gain': 400.0, 'damping_min': 5.0, 'damping_max': 60.0,
              'damping_rate_max': 100.0}
TRIALS = (('fixed', False), ('adaptive', True))


def _installed():
    from ament_index_python.packages import get_package_prefix, get_package_share_directory
    lib = Path(get_package_prefix(PACKAGE)) / 'lib' / PACKAGE
    return lib, Path(get_package_share_directory(PACKAGE)) / 'config' / 'minjerk.yaml'


def _wait(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f'timed out after {timeout:g} s waiting for {what}')
        time.sleep(0.02)


def _list(values):
    return '[' + ','.join(repr(float(v)) for v in values) + ']'


def _rows(path):
    """Return (reference stamps, actual stamps) written to a recorder's CSV so far."""
    if not path.exists():
        return [], []
    with open(path, newline='') as f:
        lines = [line for line in f.read().splitlines() if not line.startswith('#')]
    reference, actual = [], []
    for row in csv.DictReader(lines):
        if row.get('stamp'):
            reference.append(float(row['stamp']))
        elif row.get('actual_stamp'):
            actual.append(float(row['actual_stamp']))
    return reference, actual


class Processes:
    """Started subprocesses, each with its log; ``stop()`` ends all of them."""

    def __init__(self, log_dir):
        self.log_dir = log_dir
        self.started = []

    def start(self, name, command):
        log = open(self.log_dir / f'{name}.log', 'w')
        # A process that does not end on SIGINT gets SIGABRT: its Python stacks go to the log.
        env = dict(os.environ, PYTHONFAULTHANDLER='1')
        proc = subprocess.Popen([str(c) for c in command], stdout=log,
                                stderr=subprocess.STDOUT, env=env)
        self.started.append((name, proc, log))
        return proc

    def check_running(self):
        for name, proc, _ in self.started:
            if proc.poll() is not None:
                raise RuntimeError(f'{name} exited with status {proc.returncode} '
                                   f'(see {self.log_dir / name}.log)')

    def stop(self, timeout=10.0):
        """
        SIGINT every process, one after the other; return {name: exit status}.

        The recorders go first (their publishers still running), then the
        others in reverse order of start, each waited for before the next.
        """
        def recorders_first(item):
            return not item[0].startswith('minjerk_record')

        newest_first = list(reversed(self.started))
        order = sorted(newest_first, key=recorders_first)
        statuses = {}
        for name, proc, log in order:
            status = interrupt(proc, timeout)
            statuses[name] = f'aborted after {timeout:g} s (see {name}.log)' \
                if status is None else status
            log.close()
        self.started = []
        return statuses


def run_loop(output, lib, params_file, timeout=30.0):
    """Run both trials; return ({trial: csv path}, {process: exit status})."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from std_srvs.srv import Trigger

    output.mkdir(parents=True, exist_ok=True)
    processes = Processes(output)
    movement = ['-p', f'goal:={_list(GOAL)}', '-p', f'via_points:={_list(VIA)}',
                '-p', f'duration:={DURATION!r}']
    csvs = {name: output / f'{name}.csv' for name, _ in TRIALS}
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('minjerk_loop_client')
    statuses = {}
    try:
        processes.start('minjerk_node', [lib / 'minjerk_node', '--ros-args', '--params-file',
                                         params_file, '-p', 'stamped:=true', *movement])
        for name, adaptive in TRIALS:
            values = dict(ROBOT, adaptation=adaptive, **(ADAPTATION if adaptive else {}))
            sim_args = [item for key, value in values.items()
                        for item in ('-p', f'{key}:={str(value).lower()}'
                                     if isinstance(value, bool) else f'{key}:={value!r}')]
            remap = ['-r', f'__ns:=/{name}', '-r', 'reference_velocity:=/reference_velocity']
            processes.start(f'admittance_sim_{name}', [
                lib / 'minjerk_admittance_sim', '--ros-args', *remap, *movement, *sim_args,
                '-p', 'reference_type:=stamped'])
            processes.start(f'minjerk_record_{name}', [
                lib / 'minjerk_record', '--stamped', '--actual', 'actual_velocity',
                '--actual-type', 'stamped', '--duration', '120', '--output', csvs[name],
                '--ros-args', *remap, '-r', 'reference_pose:=/reference_pose'])
        start = node.create_client(Trigger, '/minjerk/start')
        if not start.wait_for_service(timeout_sec=timeout):
            processes.check_running()
            raise RuntimeError(f'/minjerk/start not available within {timeout:g} s')

        def recording_both():
            processes.check_running()
            return all(min(len(r) for r in _rows(path)) >= 20 for path in csvs.values())

        _wait(recording_both, timeout, 'both recorders to receive reference and robot')
        future = start.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        if not future.done() or not future.result().success:
            raise RuntimeError(f'/minjerk/start failed: {future.result()}')
        print(f'/minjerk/start: {future.result().message}')
        started = time.time()
        end = started + 2.0 * DURATION + 0.3

        def recorded_both():
            processes.check_running()
            return all(r and a and r[-1] > end and a[-1] > end
                       for r, a in (_rows(path) for path in csvs.values()))

        _wait(recorded_both, timeout + 3.0 * DURATION, 'the recordings to cover the trial')
    finally:
        statuses = processes.stop()
        node.destroy_node()
        rclpy.try_shutdown()
    return csvs, statuses


def main(argv=None):
    """Run the loop and draw its figure; return the exit status."""
    parser = argparse.ArgumentParser(prog='python -m minjerk_ros.tools.loop', description=__doc__)
    parser.add_argument('--output', default='out/loop', help='directory for CSVs, logs, PNG')
    parser.add_argument('--timeout', type=float, default=30.0,
                        help='longest wait for each step, s (default 30)')
    parser.add_argument('--domain-id', type=int, choices=range(0, 102), metavar='ID',
                        default=random.SystemRandom().randint(0, 101),
                        help='ROS_DOMAIN_ID of every process of the loop (default: random)')
    args = parser.parse_args(argv)
    # Before rclpy.init here and inherited by every process started.
    os.environ['ROS_DOMAIN_ID'] = str(args.domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ.pop('ROS_LOCALHOST_ONLY', None)
    print(f'ROS_DOMAIN_ID={args.domain_id}, discovery on this machine only')
    output = Path(args.output)
    lib, params_file = _installed()
    try:
        csvs, statuses = run_loop(output, lib, params_file, timeout=args.timeout)
    except RuntimeError as error:
        print(f'loop: error: {error}', file=sys.stderr)
        return 1
    bad = {name: status for name, status in statuses.items() if status != 0}
    print('processes ended: ' + ', '.join(f'{n} {s}' for n, s in statuses.items()))
    plot_args = ['--goal', *map(repr, GOAL), '--via', *map(repr, VIA),
                 '--duration', repr(DURATION), '--output', str(output), '--name', 'loop']
    for name, adaptive in TRIALS:
        label = (f'adaptive damping (from {ROBOT["damping"]:g} N s/m, in '
                 f'[{ADAPTATION["damping_min"]:g}, {ADAPTATION["damping_max"]:g}])'
                 if adaptive else f'fixed damping D = {ROBOT["damping"]:g} N s/m')
        plot_args += ['--recorded', str(csvs[name]), '--label', label]
    print('minjerk_plot ' + ' '.join(plot_args))
    status = plot_cli.main(plot_args)
    if bad:
        print(f'loop: error: processes did not end cleanly: {bad}', file=sys.stderr)
        return 1
    return status


if __name__ == '__main__':
    sys.exit(main())
