"""
Start-up: from starting the process to the first sample received, beside a bare publisher.

Run from the repository root (about a minute)::

    .venv/bin/python benchmarks/bench_startup.py [--repeats 10]

Alternately, in one run, it starts ``python -m minjerk_ros.ros.node`` (the
planner, which starts its stream node) and the bare rclpy Twist publisher
(benchmarks/baseline_publisher.py), each remapped to a topic of its own,
and times from ``Popen`` to the first ``reference_velocity`` message a
subscriber in this process receives; then the process is ended with SIGINT.
Figures: median and max per program, and the ratio of the medians. A
measurement, not a test. DDS is isolated (random domain, localhost).
"""

import argparse
import os
from pathlib import Path
import platform
import random
import subprocess
import sys
import threading
import time

REPO = Path(__file__).resolve().parents[1]
BASELINE = Path(__file__).resolve().with_name('baseline_publisher.py')


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--repeats', type=int, default=10)
    args = parser.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.SystemRandom().randint(0, 101)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    import numpy as np
    import rclpy
    from geometry_msgs.msg import Twist
    from rclpy.executors import SingleThreadedExecutor
    rclpy.init(args=[])
    node = rclpy.create_node('startup_bench')
    arrived = {}
    for name in ('node', 'bare'):
        node.create_subscription(
            Twist, f'/startup/{name}',
            lambda msg, name=name: arrived.setdefault(name, time.monotonic()), 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    done = threading.Event()
    spinner = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.05)
                                               for _ in iter(done.is_set, True)])
    spinner.start()
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        p for p in (str(REPO), os.environ.get('PYTHONPATH', '')) if p))
    commands = {
        'node': [sys.executable, '-m', 'minjerk_ros.ros.node', '--ros-args',
                 '--params-file', str(REPO / 'config' / 'minjerk.yaml'),
                 '-r', 'reference_velocity:=/startup/node', '-r', '__node:=startup_minjerk'],
        'bare': [sys.executable, str(BASELINE), '--ros-args',
                 '-r', 'reference_velocity:=/startup/bare'],
    }
    times = {'node': [], 'bare': []}
    for _ in range(args.repeats):
        for name, command in commands.items():
            arrived.pop(name, None)
            began = time.monotonic()
            process = subprocess.Popen(command, env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                                       stderr=subprocess.DEVNULL)
            deadline = began + 60.0
            while name not in arrived and time.monotonic() < deadline:
                time.sleep(0.001)
            if name in arrived:
                times[name].append(arrived[name] - began)
            process.send_signal(2)
            try:
                process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
            time.sleep(0.5)  # its participant leaves before the next one starts
    print(f'machine: {platform.node()}, {os.cpu_count()} CPUs, load average '
          f'{os.getloadavg()[0]:.2f}; {args.repeats} starts each, alternating\n')
    print('| program | n | median s | max s |')
    print('|---|---|---|---|')
    for name, label in (('bare', 'bare rclpy Twist publisher'),
                        ('node', 'minjerk_node (planner + stream node)')):
        values = np.array(times[name])
        print(f'| {label} | {len(values)} | {np.median(values):.3f} | {values.max():.3f} |')
    ratio = np.median(times['node']) / np.median(times['bare'])
    print(f'\nratio of the medians: {ratio:.2f} (the bound: 2.0)')
    done.set()
    spinner.join()
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.shutdown()


if __name__ == '__main__':
    main()
