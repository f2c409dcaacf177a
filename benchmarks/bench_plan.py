#!/usr/bin/env python3
"""
Time trajectory.plan() and trajectory evaluation; print a Markdown table.

    .venv/bin/python benchmarks/bench_plan.py [--repeats N]

Each row plans random 2-axis movements (fixed seed, via points drawn in a
1 m box, start at rest unless stated) and reports the median and 95th
percentile wall time per plan() call. Evaluation throughput is
position + velocity at 10 000 times, in samples per second.
"""

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from minjerk_ros.trajectory import plan  # noqa: E402, I100


def _cases(rng, vias, count, moving=False):
    for _ in range(count):
        start = rng.uniform(-0.5, 0.5, 2)
        goal = rng.uniform(-0.5, 0.5, 2)
        points = rng.uniform(-0.5, 0.5, (vias, 2))
        kwargs = {}
        if moving:
            kwargs = {'start_velocity': rng.uniform(-0.3, 0.3, 2),
                      'start_acceleration': rng.uniform(-1.0, 1.0, 2)}
        yield start, goal, rng.uniform(0.5, 3.0), points, kwargs


def time_plans(vias, repeats, moving=False, fixed_times=False):
    """Return wall times in seconds of ``repeats`` plan() calls."""
    rng = np.random.default_rng(2026 + vias)
    cases = list(_cases(rng, vias, repeats, moving))
    for start, goal, duration, points, kwargs in cases[:5]:  # warm caches
        plan(start, goal, duration, points, **kwargs)
    times = []
    for start, goal, duration, points, kwargs in cases:
        if fixed_times:
            kwargs = dict(kwargs, via_times=np.linspace(0, duration, vias + 2)[1:-1])
        begin = time.perf_counter()
        plan(start, goal, duration, points, **kwargs)
        times.append(time.perf_counter() - begin)
    return np.array(times)


def evaluation_rate(vias, repeats=50):
    """Return samples per second of position + velocity on 10 000 times."""
    traj = plan([0.0, 0.0], [0.3, 0.1], 2.0, np.random.default_rng(1).uniform(0, 0.3, (vias, 2)))
    t = np.linspace(0.0, 2.0, 10000)
    median = []
    for _ in range(repeats):
        begin = time.perf_counter()
        traj.position(t)
        traj.velocity(t)
        median.append(time.perf_counter() - begin)
    return len(t) / np.median(median)


def main(argv=None):
    """Run the benchmark and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=400,
                        help='plan() calls per row (default 400; 10 via points use a tenth)')
    args = parser.parse_args(argv)
    rows = [('0 (straight)', 0, False, False), ('1', 1, False, False),
            ('1, moving start', 1, True, False), ('1, fixed time', 1, False, True),
            ('3', 3, False, False), ('3, fixed times', 3, False, True),
            ('10', 10, False, False)]
    print(f'python {platform.python_version()}, numpy {np.__version__}, '
          f'{os.cpu_count()} cores, {platform.processor() or platform.machine()}')
    print()
    print('| via points | plan() median | plan() p95 | evaluation (pos+vel) |')
    print('|---|---:|---:|---:|')
    for label, vias, moving, fixed in rows:
        repeats = max(20, args.repeats // 10) if vias >= 10 else args.repeats
        times = time_plans(vias, repeats, moving, fixed) * 1e6
        rate = evaluation_rate(vias) if not (moving or fixed) else None
        rate_text = f'{rate / 1e6:.1f} M samples/s' if rate else ''
        print(f'| {label} | {np.median(times):,.0f} µs | {np.percentile(times, 95):,.0f} µs '
              f'| {rate_text} |')


if __name__ == '__main__':
    main()
