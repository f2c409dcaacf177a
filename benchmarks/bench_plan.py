#!/usr/bin/env python3
"""
Time trajectory.plan() and trajectory evaluation; print a Markdown table.

    .venv/bin/python benchmarks/bench_plan.py [--repeats N] [--tree DIR | --only-tree DIR]
        [--max-vias N]

Each row plans random 2-axis movements (fixed seed, via points drawn in a
1 m box, start at rest unless stated) and reports the median and 95th
percentile wall time per plan() call, and the median CPU time of the
process (less disturbed when other programs share the cores). "crowded"
rows put a second via point 0.1 mm beside the first. Evaluation throughput is
position + velocity at 10 000 times, in samples per second. A second table
puts the fixed-passage-time rows beside scipy's ``make_interp_spline(k=5)``
on the same data (the same curve), timed in the same run.

``--tree DIR`` compares another checkout with this one (for a before/after
table: ``git archive <commit> | tar -x -C DIR``): both are imported into this
process and every case is planned by the two in turn (the order alternating
from case to case), so that both see the same machine load; the table then
gives both CPU medians and their ratio. ``--only-tree`` times that checkout
alone. Rows with more than ``--max-vias`` via points are skipped in the
other tree (the old search took seconds).
"""

import argparse
import importlib
import os
import platform
import sys
import time

import numpy as np


def _cases(rng, vias, count, moving=False, crowded=False):
    for _ in range(count):
        start = rng.uniform(-0.5, 0.5, 2)
        goal = rng.uniform(-0.5, 0.5, 2)
        points = rng.uniform(-0.5, 0.5, (vias, 2))
        if crowded:
            points[1] = points[0] + 1e-4 * rng.uniform(-1.0, 1.0, 2)
        kwargs = {}
        if moving:
            kwargs = {'start_velocity': rng.uniform(-0.3, 0.3, 2),
                      'start_acceleration': rng.uniform(-1.0, 1.0, 2)}
        yield start, goal, rng.uniform(0.5, 3.0), points, kwargs


def time_plans(plan, vias, repeats, moving=False, fixed_times=False, crowded=False):
    """Return wall and CPU times in seconds of ``repeats`` plan() calls."""
    rng = np.random.default_rng(2026 + vias)
    cases = list(_cases(rng, vias, repeats, moving, crowded))
    for start, goal, duration, points, kwargs in cases[:2]:  # warm caches
        plan(start, goal, duration, points, **kwargs)
    wall, cpu = [], []
    for start, goal, duration, points, kwargs in cases:
        if fixed_times:
            kwargs = dict(kwargs, via_times=np.linspace(0, duration, vias + 2)[1:-1])
        begin, begin_cpu = time.perf_counter(), time.process_time()
        plan(start, goal, duration, points, **kwargs)
        wall.append(time.perf_counter() - begin)
        cpu.append(time.process_time() - begin_cpu)
    return np.array(wall), np.array(cpu)


def time_pair(plans, vias, repeats, moving=False, fixed_times=False, crowded=False):
    """Return CPU times in seconds ``(2, repeats)`` of two plan()s, interleaved per case."""
    rng = np.random.default_rng(2026 + vias)
    cases = list(_cases(rng, vias, repeats, moving, crowded))
    for plan in plans:
        for start, goal, duration, points, kwargs in cases[:2]:  # warm caches
            plan(start, goal, duration, points, **kwargs)
    cpu = np.zeros((2, repeats))
    for index, (start, goal, duration, points, kwargs) in enumerate(cases):
        if fixed_times:
            kwargs = dict(kwargs, via_times=np.linspace(0, duration, vias + 2)[1:-1])
        for which in ((0, 1) if index % 2 else (1, 0)):
            begin = time.process_time()
            plans[which](start, goal, duration, points, **kwargs)
            cpu[which, index] = time.process_time() - begin
    return cpu


def time_splines(vias, repeats):
    """
    Return CPU times in seconds of scipy's ``make_interp_spline(k=5)`` on the fixed-times data.

    The same cases as ``time_plans(..., fixed_times=True)``: knots at the
    evenly spaced passage times, the start state and the goal at rest as
    end derivatives (the curve plan() computes for fixed passage times).
    """
    from scipy.interpolate import make_interp_spline

    rng = np.random.default_rng(2026 + vias)
    cases = list(_cases(rng, vias, repeats))
    cpu = []
    for index, (start, goal, duration, points, _) in enumerate(cases):
        knots = np.linspace(0, duration, vias + 2)
        data = np.vstack([start, points, goal])
        rest = np.zeros(2)
        begin = time.process_time()
        make_interp_spline(knots, data, k=5, bc_type=([(1, rest), (2, rest)],
                                                      [(1, rest), (2, rest)]))
        if index >= 2:   # (the first two warm caches, as in time_plans)
            cpu.append(time.process_time() - begin)
    return np.array(cpu)


def _print_splines(fixed_cpu, repeats):
    """Print the fixed-passage-time rows' CPU medians (ms) beside scipy's on the same data."""
    print()
    print('| fixed passage times, via points | plan() CPU median '
          '| scipy make_interp_spline(k=5) CPU median | ratio |')
    print('|---|---:|---:|---:|')
    for vias, plan_cpu in fixed_cpu.items():
        spline = np.median(time_splines(vias, max(12, repeats // 10))) * 1e3
        print(f'| {vias} | {plan_cpu:,.3f} ms | {spline:,.3f} ms | {plan_cpu / spline:.1f} |',
              flush=True)


def load_plan(tree):
    """Import ``minjerk_ros.trajectory.plan`` from checkout ``tree`` (modules then forgotten)."""
    def forget():
        for name in [m for m in sys.modules if m.split('.')[0] == 'minjerk_ros']:
            del sys.modules[name]
    forget()
    sys.path.insert(0, os.path.abspath(tree))
    try:
        return importlib.import_module('minjerk_ros.trajectory').plan
    finally:
        sys.path.pop(0)
        forget()


def evaluation_rate(plan, vias, repeats=50):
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


ROWS = [  # label, via points, moving start, fixed times, crowded, repeats divisor
    ('0 (straight)', 0, False, False, False, 1),
    ('0, moving start (a stop)', 0, True, False, False, 1), ('1', 1, False, False, False, 1),
    ('1, moving start', 1, True, False, False, 1), ('1, fixed time', 1, False, True, False, 1),
    ('2', 2, False, False, False, 1), ('2, crowded (0.1 mm pair)', 2, False, False, True, 1),
    ('3', 3, False, False, False, 1), ('3, fixed times', 3, False, True, False, 1),
    ('10', 10, False, False, False, 10), ('20', 20, False, False, False, 20),
    ('100', 100, False, False, False, 40), ('100, fixed times', 100, False, True, False, 10),
]


def main(argv=None):
    """Run the benchmark and print the table."""
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=400,
                        help='plan() calls per row (default 400; fewer for many via points)')
    parser.add_argument('--tree', default=None,
                        help='another checkout to compare with this one, case by case')
    parser.add_argument('--only-tree', default=None, help='time this checkout alone')
    parser.add_argument('--max-vias', type=int, default=1000,
                        help='skip rows with more via points than this in the other tree')
    args = parser.parse_args(argv)
    header = (f'python {platform.python_version()}, numpy {np.__version__}, '
              f'{os.cpu_count()} cores, {platform.processor() or platform.machine()}, '
              f'load average {os.getloadavg()[0]:.1f}')
    if args.tree is None:
        tree = args.only_tree or here
        plan = load_plan(tree)
        print(f'{header}, tree {os.path.abspath(tree)}')
        print()
        print('| via points | plan() median | plan() p95 | CPU median | evaluation (pos+vel) |')
        print('|---|---:|---:|---:|---:|')
        fixed_cpu = {}
        for label, vias, moving, fixed, crowded, divisor in ROWS:
            if vias > args.max_vias:
                continue
            repeats = max(5, args.repeats // divisor)
            wall, cpu = time_plans(plan, vias, repeats, moving, fixed, crowded)
            wall, cpu = wall * 1e3, cpu * 1e3
            rate = evaluation_rate(plan, vias) if not (moving or fixed or crowded) else None
            rate_text = f'{rate / 1e6:.1f} M samples/s' if rate else ''
            print(f'| {label} | {np.median(wall):,.2f} ms | {np.percentile(wall, 95):,.2f} ms '
                  f'| {np.median(cpu):,.2f} ms | {rate_text} |', flush=True)
            if fixed and vias >= 3:
                fixed_cpu[vias] = np.median(cpu)
        _print_splines(fixed_cpu, args.repeats)
        return
    plans = (load_plan(args.tree), load_plan(here))
    print(f'{header}; before = {os.path.abspath(args.tree)}, now = {os.path.abspath(here)}, '
          f'interleaved case by case')
    print()
    print('| via points | before: CPU median | now: CPU median | now / before '
          '| now: CPU p95 |')
    print('|---|---:|---:|---:|---:|')
    fixed_cpu = {}
    for label, vias, moving, fixed, crowded, divisor in ROWS:
        repeats = max(5, args.repeats // divisor)
        if vias > args.max_vias:
            cpu = time_plans(plans[1], vias, repeats, moving, fixed, crowded)[1][None] * 1e3
            before = '—'
            ratio = ''
        else:
            cpu = time_pair(plans, vias, repeats, moving, fixed, crowded) * 1e3
            before = f'{np.median(cpu[0]):,.2f} ms'
            ratio = f'{np.median(cpu[-1]) / np.median(cpu[0]):.2f}'
        print(f'| {label} | {before} | {np.median(cpu[-1]):,.2f} ms | {ratio} '
              f'| {np.percentile(cpu[-1], 95):,.2f} ms |', flush=True)
        if fixed and vias >= 3:
            fixed_cpu[vias] = np.median(cpu[-1])
    _print_splines(fixed_cpu, args.repeats)
    print()
    print(f'load average after: {os.getloadavg()[0]:.1f}')


if __name__ == '__main__':
    main()
