"""
``minjerk_plot``: draw minimum-jerk movements (path, position, velocity) as PNG files.

Examples::

    minjerk_plot --example all --output docs/figures
    minjerk_plot --goal 0 0.3 --via 0.1 0.2 --duration 1
    minjerk_plot --goal 0.3 0.2 0.1 --via 0.1 0.2 0.3 --via 0.25 0.1 0.2 --duration 1.5
    minjerk_plot --example 1 --recorded trial.csv --output out/
    minjerk_plot --example 1 --recorded fixed.csv --label fixed
        --recorded adaptive.csv --label adaptive

A ``--recorded`` file with the robot's velocity (``minjerk_record --actual``)
is drawn as reference against robot per axis with the error ``e(t)``, and its
trial metrics are printed (:mod:`minjerk_ros.tools.trial_metrics`); several such
files become the columns of one figure.
"""

import argparse
import math
import os
import sys

from minjerk_ros.tools import plotting, trial_metrics

PROG = 'minjerk_plot'

# The chapter's examples: start at the origin; (goal, via points, t_f, tau_1, figures).
EXAMPLES = {
    'straight': ((0.3, 0.0), (), 1.0, (), 'Fig. 5.2'),
    '1': ((0.0, 0.3), ((0.1, 0.2),), 1.0, (0.553,), 'Figs. 5.3\u20135.4'),
    '2': ((0.0, 0.4), ((0.1, 0.1),), 1.0, (0.4055,), 'Figs. 5.5\u20135.6'),
    '3': ((0.3, 0.0), ((0.2, 0.2),), 1.0, (0.5245,), 'Figs. 5.7\u20135.8'),
    '4': ((0.6, 0.0), ((0.1, 0.3),), 2.0, (0.4355,), 'Figs. 5.9\u20135.10'),
}


def _finite_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not a number') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not a finite number')
    return value


def _positive_int(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'{text!r} is not an integer') from None
    if value < 1:
        raise argparse.ArgumentTypeError(f'{text!r} must be >= 1')
    return value


def build_parser():
    """Return the argument parser of ``minjerk_plot``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Write one PNG per minimum-jerk movement: the path with start, via '
                    'point(s) and goal, and position and velocity of each axis against '
                    'time with the via passage times marked.')
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument('--example', nargs='+', metavar='NAME',
                      choices=[*EXAMPLES, 'all'],
                      help="the chapter's examples: straight, 1, 2, 3, 4, or all")
    what.add_argument('--goal', nargs='+', type=_finite_float, metavar='X',
                      help='goal position, 1 to 3 values (m)')
    parser.add_argument('--via', nargs='+', type=_finite_float, action='append', default=[],
                        metavar='X', help='a via point (m), as many values as the goal; '
                        'repeat for several, in the order they are passed')
    parser.add_argument('--duration', type=_finite_float, metavar='T',
                        help='duration t_f of the movement (s), with --goal')
    parser.add_argument('--start', nargs='+', type=_finite_float, metavar='X',
                        help='start position (m), default the origin')
    parser.add_argument('--output', default='.', metavar='DIR',
                        help='directory for the PNG files, created if missing '
                        '(default: the current directory)')
    parser.add_argument('--name', metavar='STEM',
                        help='file name of a --goal movement without .png (default: movement)')
    parser.add_argument('--recorded', metavar='FILE.csv', action='append',
                        help='a CSV written by minjerk_record, overlaid on the plan; with '
                        "the robot's velocity (--actual), repeatable: one column each")
    parser.add_argument('--label', action='append', metavar='TEXT',
                        help='name of the --recorded file of the same position (default: '
                        'the file name)')
    parser.add_argument('--goal-tolerance', type=_finite_float, metavar='M',
                        default=trial_metrics.GOAL_TOLERANCE,
                        help='distance to the goal (m) that counts as reached (default '
                        f'{trial_metrics.GOAL_TOLERANCE:g})')
    parser.add_argument('--time-offset', type=_finite_float, metavar='S',
                        help='recorded time (s) at which the plan starts; default: fitted')
    parser.add_argument('--samples', type=_positive_int, default=plotting.SAMPLES,
                        metavar='N', help=f'time samples per curve (default {plotting.SAMPLES})')
    parser.add_argument('--dpi', type=_positive_int, default=plotting.DPI,
                        help=f'resolution (default {plotting.DPI}; the PNG is '
                        f'{plotting.FIGSIZE[0]:g} x {plotting.FIGSIZE[1]:g} inches)')
    return parser


def _movements(args, parser):
    """Yield (file stem, plan arguments, chapter taus, caption) for each requested movement."""
    if args.example is not None:
        if args.via or args.start is not None or args.duration is not None:
            parser.error('--via, --start and --duration go with --goal, not --example')
        if args.name is not None:
            parser.error('--name goes with --goal; examples are named example_<NAME>.png')
        names = list(EXAMPLES) if 'all' in args.example else list(dict.fromkeys(args.example))
        for name in names:
            goal, vias, duration, taus, figs = EXAMPLES[name]
            label = 'straight-line example' if name == 'straight' else f'curved example {name}'
            caption = f"Chapter's {label} ({figs}):"
            yield (f'example_{name}', ((0.0,) * len(goal), goal, duration, vias), taus,
                   caption)
        return
    dim = len(args.goal)
    if dim > 3:
        parser.error(f'--goal takes 1 to 3 values (x [y [z]]), got {dim}')
    if args.duration is None:
        parser.error('--goal needs --duration T (s)')
    start = tuple(args.start) if args.start is not None else (0.0,) * dim
    if len(start) != dim:
        parser.error(f'--start has {len(start)} values but --goal has {dim}')
    for k, via in enumerate(args.via, start=1):
        if len(via) != dim:
            parser.error(f'--via number {k} has {len(via)} values but --goal has {dim}')
    stem = args.name or 'movement'
    if not stem or os.sep in stem or stem in ('.', '..'):
        parser.error(f'--name {stem!r} must be a plain file name')
    yield stem, (start, tuple(args.goal), args.duration, tuple(map(tuple, args.via))), (), ''


def main(argv=None):
    """Run ``minjerk_plot``; return the exit status (0 ok, 1 I/O error, 2 bad arguments)."""
    from minjerk_ros.trajectory import plan, PlanningError

    parser = build_parser()
    args = parser.parse_args(argv)
    movements = list(_movements(args, parser))
    if args.recorded is not None and len(movements) != 1:
        parser.error('--recorded overlays one movement: give one --example or a --goal')
    if args.time_offset is not None and args.recorded is None:
        parser.error('--time-offset goes with --recorded')
    if args.label is not None and len(args.label) != len(args.recorded or ()):
        parser.error(f'--label given {len(args.label)} times for '
                     f'{len(args.recorded or ())} --recorded files')
    if not args.goal_tolerance > 0.0:
        parser.error(f'--goal-tolerance must be > 0, got {args.goal_tolerance:g}')

    recordings = []
    for name in args.recorded or ():
        try:
            recordings.append(plotting.load_recorded(name))
        except (OSError, ValueError) as e:
            print(f'{PROG}: error: cannot read --recorded: {e}', file=sys.stderr)
            return 1
    with_actual = [rec.has_actual for rec in recordings]
    if len(recordings) > 1 and not all(with_actual):
        missing = [n for n, has in zip(args.recorded, with_actual) if not has]
        parser.error("several --recorded files need the robot's velocity in each "
                     f'(minjerk_record --actual); {", ".join(missing)} has none')
    recorded = recordings[0] if recordings and not with_actual[0] else None

    planned = []
    for stem, (start, goal, duration, vias), taus, caption in movements:
        try:
            traj = plan(start, goal, duration, vias)
        except PlanningError as e:
            print(f'{PROG}: error: cannot plan the movement: {e}', file=sys.stderr)
            return 2
        planned.append((stem, traj, taus, caption))

    try:
        os.makedirs(args.output, exist_ok=True)
    except OSError as e:
        print(f'{PROG}: error: cannot create --output {args.output}: {e}', file=sys.stderr)
        return 1
    for stem, traj, taus, caption in planned:
        path = os.path.join(args.output, stem + '.png')
        if recordings and recorded is None:
            status = _draw_trials(args, traj, recordings, caption, path)
            if status:
                return status
            continue
        data = plotting.figure_data(traj, samples=max(args.samples, 2), recorded=recorded,
                                    reference_taus=taus, time_offset=args.time_offset,
                                    caption=caption)
        try:
            plotting.save_png(data, path, dpi=args.dpi)
        except OSError as e:
            print(f'{PROG}: error: cannot write {path}: {e}', file=sys.stderr)
            return 1
        print(f'{path}: {_summary(data)}')
    return 0


def _draw_trials(args, traj, recordings, caption, path):
    """Print the metrics of each recorded trial and draw them into one PNG; return status."""
    labels = args.label or [os.path.basename(name) for name in args.recorded]
    trials = []
    for name, label, rec in zip(args.recorded, labels, recordings):
        metrics = trial_metrics.trial_metrics(rec, traj, offset=args.time_offset,
                                              goal_tolerance=args.goal_tolerance)
        trials.append((rec, metrics))
        print(f'{name}: {label}: {metrics.summary()}')
    fig = plotting.draw_trials(traj, trials, labels=labels, caption=caption, dpi=args.dpi)
    try:
        fig.savefig(path, format='png', dpi=args.dpi)
    except OSError as e:
        print(f'{PROG}: error: cannot write {path}: {e}', file=sys.stderr)
        return 1
    print(f'{path}: {len(trials)} trial(s) against the plan')
    return 0


def trial_arguments(traj, recorded, output, name='trial'):
    """
    Return the ``minjerk_plot`` arguments that draw ``traj`` with a recorded CSV overlaid.

    ``traj`` is replanned from its start, goal, via points and duration, so
    it must be a movement from rest (what ``~/start`` runs from rest).
    """
    def values(point):
        return [repr(float(v)) for v in point]

    args = ['--start', *values(traj.start), '--goal', *values(traj.goal)]
    for via in traj.via_points:
        args += ['--via', *values(via)]
    args += ['--duration', repr(float(traj.duration)), '--recorded', str(recorded),
             '--output', str(output), '--name', name]
    return args


def _summary(data):
    if len(data.taus):
        text = ', '.join(f'tau{i + 1} = {tau:.4f}' for i, tau in enumerate(data.taus))
        if data.reference_taus:
            text += ' (chapter ' + ', '.join(f'{r:g}' for r in data.reference_taus) + ')'
        text += ', passage at ' + ', '.join(f'{t:.3f}' for t in data.via_times) + ' s'
    else:
        text = 'straight line'
    if data.recorded is not None:
        rec = data.recorded
        text += (f'; recorded {len(rec.t)} samples, plan starts {-rec.t.min():.3f} s into the '
                 f'recording, velocity RMS error {rec.velocity_rms:.2g} m/s')
    return text


if __name__ == '__main__':
    sys.exit(main())
