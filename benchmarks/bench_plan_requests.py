#!/usr/bin/env python3
"""
Time what the node's requests add for ~/plan and the limits; print a Markdown table.

    .venv/bin/python benchmarks/bench_plan_requests.py [--repeats N]

ROS-free: the same calls node.py makes, on the chapter's first example
(one via point) and a three-via movement, with the shipped limits
(1 m/s, 6 m/s^2). Rows: plain plan(); plan() put on the nanosecond grid
(timegrid.on_nanosecond_grid: one fixed-time solve more); the limit check
of an accepted plan (limits.violation); duration 0 from rest and from a
moving state (limits.shortest_duration + timegrid.shortest_on_grid);
the stop (stopping.plan_stop, as the stream node computes it);
plan_message and trajectory_from_message. Median and 95th percentile.
"""

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from minjerk_ros.planning.limits import Limits, shortest_duration, violation  # noqa: E402, I100
from minjerk_ros.planning.stopping import plan_stop  # noqa: E402
from minjerk_ros.planning.timegrid import on_nanosecond_grid, shortest_on_grid  # noqa: E402
from minjerk_ros.ros.messages import plan_message, trajectory_from_message  # noqa: E402
from minjerk_ros.trajectory import plan  # noqa: E402

LIMITS = Limits(1.0, 6.0)
CASES = {
    '1 via': ([0.0, 0.0], [0.0, 0.3], [[0.1, 0.2]]),
    '3 via': ([0.0, 0.0], [0.3, 0.1], [[0.1, 0.05], [0.2, -0.05], [0.25, 0.1]]),
}


def _timed(function, repeats):
    times = []
    for _ in range(repeats):
        began = time.perf_counter()
        function()
        times.append(time.perf_counter() - began)
    return np.median(times) * 1e3, np.percentile(times, 95) * 1e3


def rows(repeats):
    """Yield (case, what, median ms, p95 ms)."""
    for name, (start, goal, via) in CASES.items():
        def grid_plan(duration, p=start, v=None, a=None):
            return on_nanosecond_grid(plan(p, goal, duration, via, start_velocity=v,
                                           start_acceleration=a))

        accepted = grid_plan(2.0)
        p, v, a = accepted.state(0.8)
        yield name, 'plan()', *_timed(lambda: plan(start, goal, 2.0, via), repeats)
        yield name, 'plan() on the ns grid', *_timed(lambda: grid_plan(2.0), repeats)
        yield name, 'violation() of an accepted plan (fresh)', *_timed(
            lambda: violation(grid_plan(2.0), LIMITS), repeats)
        yield name, 'duration 0 from rest', *_timed(lambda: shortest_on_grid(
            grid_plan, shortest_duration(start, goal, via, limits=LIMITS), LIMITS), repeats)

        def moving(duration):
            return grid_plan(duration, p, v, a)

        yield name, 'duration 0 from a moving state', *_timed(
            lambda: shortest_on_grid(moving, shortest_duration(
                p, goal, via, limits=LIMITS, start_velocity=v, start_acceleration=a),
                LIMITS), repeats)

        yield name, 'the stop (plan_stop)', *_timed(
            lambda: plan_stop(p, v, a, 0.2, LIMITS.max_velocity, LIMITS.max_acceleration),
            repeats)
        yield name, 'plan_message()', *_timed(
            lambda: plan_message(accepted, 'world', 1), repeats)
        msg = plan_message(accepted, 'world', 1)
        yield name, 'trajectory_from_message()', *_timed(
            lambda: trajectory_from_message(msg, dim=2), repeats)


def main(argv=None):
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--repeats', type=int, default=30)
    args = parser.parse_args(argv)
    print(f'{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, '
          f'Python {platform.python_version()}, numpy {np.__version__}, '
          f'load {os.getloadavg()[0]:.1f}; {args.repeats} repeats\n')
    print('| movement | request part | median (ms) | p95 (ms) |')
    print('|---|---|---|---|')
    for case, what, median, p95 in rows(args.repeats):
        print(f'| {case} | {what} | {median:.3f} | {p95:.3f} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
