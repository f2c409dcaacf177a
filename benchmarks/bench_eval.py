#!/usr/bin/env python3
"""
Time trajectory evaluation against a plain Horner loop and scipy PPoly; print Markdown.

    .venv/bin/python benchmarks/bench_eval.py [--repeats N] [--before COMMIT]

For movements with 0, 1 and 3 via points (2 axes; and 1 via point in 1 and
3 axes) it times, in one process and interleaved round by round so that a
load change hits every column alike:

- one time, position + velocity: a plain-Python Horner evaluation of the
  same piecewise quintic (segment by bisect, normalised time, Horner per
  axis, Python floats), scipy ``PPoly`` (a PPoly and its derivative PPoly
  built once), ``Trajectory.position(t)`` + ``velocity(t)`` before (the
  implementation of commit ``--before``, default 3a09f29, loaded with
  ``git show``) and now, and now ``Trajectory.sample(t)``;
- 1000 times in one array, position + velocity: PPoly, before, now
  (``position`` + ``velocity``), now ``sample`` (both from one gather).

Each cell is the least over rounds (200; each 200 calls for one time, 10
for 1000 times) of the mean time per call in a round (microseconds; the
least is what a call costs when nothing else runs on the core, and is the
steadiest figure on a shared machine: short rounds, many of them); the ratio
columns divide by the plain Horner loop (one time) and by PPoly (1000
times).
"""

import argparse
import bisect
import importlib.util
import os
import platform
import subprocess
import sys
import tempfile
import timeit

import numpy as np
from scipy.interpolate import PPoly

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
sys.path.insert(0, ROOT)

from minjerk_ros.trajectory import plan  # noqa: E402, I100


def load_before(commit):
    """Return the Trajectory class of the curve module at ``commit``, or None."""
    for path in ('minjerk_ros/planning/curve.py', 'minjerk_ros/curve.py'):  # where it was
        try:
            source = subprocess.run(['git', 'show', f'{commit}:{path}'], cwd=ROOT, check=True,
                                    capture_output=True, text=True).stdout
            break
        except (OSError, subprocess.CalledProcessError):
            continue
    else:
        return None
    with tempfile.TemporaryDirectory() as folder:
        copy = os.path.join(folder, 'curve_before.py')
        with open(copy, 'w') as stream:
            stream.write(source)
        spec = importlib.util.spec_from_file_location('curve_before', copy)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    return module.Trajectory


def plain_horner(trajectory):
    """Return f(t) -> (position list, velocity list): plain Python, no numpy."""
    via = trajectory.via_times.tolist()
    knots = trajectory.breakpoints.tolist()
    steps = [b - a for a, b in zip(knots[:-1], knots[1:])]
    pieces = [[tuple(axis) for axis in segment.T.tolist()] for segment in trajectory.coefficients]
    goal = trajectory.goal.tolist()
    rest = [0.0] * len(goal)
    end = knots[-1]

    def evaluate(t):
        if t >= end:
            return goal, rest
        k = bisect.bisect_right(via, t)
        h = steps[k]
        s = max((t - knots[k]) / h, 0.0)
        position, velocity = [], []
        for c0, c1, c2, c3, c4, c5 in pieces[k]:
            position.append(c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * c5)))))
            velocity.append((c1 + s * (2 * c2 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)))) / h)
        return position, velocity
    return evaluate


def ppoly_pair(trajectory):
    """Return (PPoly, its derivative) of the trajectory, in scipy's local-power basis."""
    steps = np.diff(trajectory.breakpoints)
    coefficients = trajectory.coefficients
    c = np.empty((6,) + coefficients.shape[::2])
    for j in range(6):
        c[5 - j] = coefficients[:, j, :] / steps[:, None] ** j
    poly = PPoly(c, trajectory.breakpoints)
    return poly, poly.derivative()


def cases():
    """Yield (label, trajectory) of the benchmarked movements."""
    rng = np.random.default_rng(9)
    for dim, vias in ((2, 0), (2, 1), (2, 3), (1, 1), (3, 1)):
        start = rng.uniform(-0.5, 0.5, dim)
        goal = rng.uniform(-0.5, 0.5, dim)
        points = rng.uniform(-0.5, 0.5, (vias, dim))
        yield f'{vias} via, {dim}-D', plan(start, goal, 2.0, points)


def measure(functions, rounds, number):
    """Return the least over rounds of seconds per call, each function in turn per round."""
    times = {name: [] for name in functions}
    for _ in range(rounds):
        for name, function in functions.items():
            times[name].append(timeit.timeit(function, number=number) / number)
    return {name: float(np.min(values)) for name, values in times.items()}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--repeats', type=int, default=200, help='rounds per cell')
    parser.add_argument('--before', default='3a09f29', help='commit of the "before" column')
    args = parser.parse_args()
    before_class = load_before(args.before)
    print(f'Python {platform.python_version()}, numpy {np.__version__}, '
          f'{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; '
          f'"before" = {args.before if before_class else "(not available)"}\n')
    print('| movement | Horner 1 t | PPoly 1 t | before 1 t | now pos+vel 1 t | '
          'now sample 1 t | now / Horner | PPoly 1000 | before 1000 | now pos+vel 1000 | '
          'now sample 1000 | now / PPoly |')
    print('|---|' + '---:|' * 11)
    times = np.linspace(0.0, 2.0, 1000)
    for label, trajectory in cases():
        horner = plain_horner(trajectory)
        poly, speed = ppoly_pair(trajectory)
        t = 0.7371
        one = {'horner': lambda: horner(t),
               'ppoly': lambda: (poly(t), speed(t)),
               'now': lambda: (trajectory.position(t), trajectory.velocity(t)),
               'sample': lambda: trajectory.sample(t)}
        many = {'ppoly': lambda: (poly(times), speed(times)),
                'now': lambda: (trajectory.position(times), trajectory.velocity(times)),
                'sample': lambda: trajectory.sample(times)}
        if before_class is not None:
            before = before_class(trajectory.breakpoints, trajectory.coefficients,
                                  trajectory.cost(), trajectory.start, trajectory.goal,
                                  trajectory.via_points, trajectory.start_velocity,
                                  trajectory.start_acceleration)
            one['before'] = lambda: (before.position(t), before.velocity(t))
            many['before'] = lambda: (before.position(times), before.velocity(times))
        single = measure(one, args.repeats, 200)
        array = measure(many, args.repeats, 10)

        def cell(values, name):
            return f'{values[name] * 1e6:.2f}' if name in values else '-'
        print(f'| {label} | {cell(single, "horner")} | {cell(single, "ppoly")} | '
              f'{cell(single, "before")} | {cell(single, "now")} | {cell(single, "sample")} | '
              f'{single["now"] / single["horner"]:.2f} (sample '
              f'{single["sample"] / single["horner"]:.2f}) | '
              f'{cell(array, "ppoly")} | {cell(array, "before")} | {cell(array, "now")} | '
              f'{cell(array, "sample")} | {array["now"] / array["ppoly"]:.2f} (sample '
              f'{array["sample"] / array["ppoly"]:.2f}) |')
    print(f'\nload average after: {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
