"""
Figures of a minimum-jerk movement: the data behind them, and their drawing.

The data half (:func:`figure_data`, :func:`load_recorded`, :func:`align_recorded`)
is plain numpy: it samples a trajectory from :mod:`minjerk_ros.trajectory` and
returns the very arrays that the drawing half hands to matplotlib, so tests can
check them numerically. The drawing half (:func:`draw`, :func:`save_png`) uses
matplotlib's object API on the Agg canvas only: no pyplot, no display, no
global state.
"""

import csv
from dataclasses import dataclass, field
import math

import numpy as np

AXIS_NAMES = ('x', 'y', 'z')
AXIS_COLORS = ('tab:blue', 'tab:orange', 'tab:green')
FIGSIZE = (12.0, 5.0)
DPI = 100
SAMPLES = 501

# Columns written by minjerk_record, read back by load_recorded.
RECORD_COLUMNS = (
    'receive_time', 'stamp',
    'linear_x', 'linear_y', 'linear_z',
    'pose_stamp', 'position_x', 'position_y', 'position_z',
)
# With ``minjerk_record --actual``: the robot's measured velocity.
ACTUAL_COLUMNS = ('actual_stamp', 'actual_linear_x', 'actual_linear_y', 'actual_linear_z')


@dataclass(frozen=True)
class RecordedStream:
    """
    A recorded reference stream, as read from a ``minjerk_record`` CSV.

    ``time`` is the stamp of each velocity message where every row has one
    (or the file says ``align=stamp``), else its receive time (s, the
    recorder's clock). ``velocity`` is ``(n, 3)`` (m/s). ``pose_time`` and
    ``position`` hold the distinct poses received (``(m,)`` and ``(m, 3)``,
    m), empty when none were. ``actual_time`` and ``actual_velocity`` hold
    the robot's measured velocity (``minjerk_record --actual``) on the same
    time base as ``time``, empty when not recorded; ``alignment`` is that
    time base, as the file's header states ('' for a file without one).
    """

    time: np.ndarray
    velocity: np.ndarray
    pose_time: np.ndarray
    position: np.ndarray
    time_source: str
    actual_time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    actual_velocity: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    alignment: str = ''

    @property
    def has_actual(self):
        """Return whether the robot's measured velocity was recorded."""
        return len(self.actual_time) > 0


@dataclass(frozen=True)
class RecordedOverlay:
    """
    A recorded stream shifted onto the plan's time axis.

    ``t = recorded time - offset`` (s); ``velocity`` keeps the plan's
    ``dim`` columns. ``pose_t``/``position`` likewise (may be empty).
    ``velocity_rms`` is the root mean square of recorded minus planned
    velocity over the samples inside ``[0, duration]`` (m/s; nan if none).
    """

    t: np.ndarray
    velocity: np.ndarray
    offset: float
    pose_t: np.ndarray
    position: np.ndarray
    velocity_rms: float


@dataclass(frozen=True)
class FigureData:
    """
    Everything a movement's figure shows, as arrays.

    ``t`` is ``(n,)`` (s); ``position`` and ``velocity`` are ``(n, dim)``
    (m, m/s) and equal ``traj.position(t)`` and ``traj.velocity(t)``.
    ``path`` is the curve drawn in the path panel: ``position`` itself for
    2 and 3 axes, ``position`` against zero for one axis. ``via_points``
    is ``(k, dim)`` and ``via_times`` ``(k,)``; ``via_markers`` is the
    plan's position at ``via_times``, where the time panels mark the
    passages. ``taus`` is ``via_times / duration``.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    path: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    via_points: np.ndarray
    via_times: np.ndarray
    via_markers: np.ndarray
    taus: np.ndarray
    duration: float
    dim: int
    title: str
    reference_taus: tuple = ()
    recorded: RecordedOverlay = None


def _fmt_point(p):
    return '(' + ', '.join(f'{v:g}' for v in np.asarray(p, dtype=float)) + ')'


def movement_title(traj, reference_taus=(), caption=''):
    """Return the two-line title of a movement's figure: its parameters and tau values."""
    line1 = caption or 'Minimum-jerk movement'
    line1 += f' {_fmt_point(traj.start)} \u2192 {_fmt_point(traj.goal)}'
    vias = np.asarray(traj.via_points, dtype=float).reshape(-1, traj.dim)
    if len(vias):
        line1 += ' via ' + ', '.join(_fmt_point(v) for v in vias)
    line1 += f' in $t_f$ = {traj.duration:g} s'
    taus = np.asarray(traj.via_times, dtype=float) / traj.duration
    if not len(taus):
        return line1 + '\nstraight line: no via point'
    if len(taus) == 1:
        line2 = f'$\\tau_1$ = {taus[0]:.4f}'
    else:
        line2 = ', '.join(f'$\\tau_{i + 1}$ = {tau:.4f}' for i, tau in enumerate(taus))
    if reference_taus:
        line2 += ' (chapter: ' + ', '.join(f'{r:g}' for r in reference_taus) + ')'
    line2 += '   passage at $t$ = ' + ', '.join(f'{t:.3f}' for t in traj.via_times) + ' s'
    return line1 + '\n' + line2


def figure_data(traj, *, samples=SAMPLES, recorded=None, reference_taus=(),
                time_offset=None, caption=''):
    """
    Sample a trajectory into the arrays its figure shows.

    Parameters
    ----------
    traj : minjerk_ros.trajectory.Trajectory
        The planned movement.
    samples : int
        Number of evenly spaced times over ``[0, traj.duration]`` (>= 2).
    recorded : RecordedStream, optional
        A recorded stream to overlay, aligned with :func:`align_recorded`.
    time_offset : float, optional
        Recorded time (s) at which the plan starts; fitted when None.
    reference_taus : tuple of float
        Published values of tau shown next to the computed ones.
    caption : str
        Start of the title (default 'Minimum-jerk movement').

    Returns
    -------
    FigureData

    """
    samples = int(samples)
    if samples < 2:
        raise ValueError(f'samples must be >= 2, got {samples}')
    t = np.linspace(0.0, float(traj.duration), samples)
    position = np.asarray(traj.position(t), dtype=float).reshape(samples, traj.dim)
    velocity = np.asarray(traj.velocity(t), dtype=float).reshape(samples, traj.dim)
    if traj.dim == 1:
        path = np.column_stack([position[:, 0], np.zeros(samples)])
    else:
        path = position.copy()
    via_times = np.asarray(traj.via_times, dtype=float).reshape(-1)
    via_points = np.asarray(traj.via_points, dtype=float).reshape(-1, traj.dim)
    if len(via_times):
        via_markers = np.asarray(traj.position(via_times), dtype=float).reshape(-1, traj.dim)
    else:
        via_markers = np.zeros((0, traj.dim))
    overlay = None
    title = movement_title(traj, reference_taus, caption)
    if recorded is not None:
        overlay = align_recorded(recorded, traj, offset=time_offset)
        title += (f'\nrecorded: {len(overlay.t)} samples, velocity RMS error vs plan '
                  f'{overlay.velocity_rms:.2g} m/s')
    return FigureData(
        t=t, position=position, velocity=velocity, path=path,
        start=np.asarray(traj.start, dtype=float).reshape(traj.dim),
        goal=np.asarray(traj.goal, dtype=float).reshape(traj.dim),
        via_points=via_points, via_times=via_times, via_markers=via_markers,
        taus=via_times / float(traj.duration), duration=float(traj.duration),
        dim=int(traj.dim), title=title,
        reference_taus=tuple(reference_taus), recorded=overlay)


# --- recorded streams ---------------------------------------------------------------


def _column(rows, name, path, first_line=2):
    values = []
    for number, row in enumerate(rows, start=first_line):
        text = (row.get(name) or '').strip()
        if not text:
            values.append(math.nan)
            continue
        try:
            values.append(float(text))
        except ValueError:
            raise ValueError(
                f'{path}: line {number}: column {name!r} is {text!r}, not a number') from None
    return np.asarray(values, dtype=float)


def _read_header(lines, path):
    """Split off the leading '# ...' comment lines; return (alignment, number of them)."""
    alignment = ''
    skipped = 0
    for line in lines:
        if not line.startswith('#'):
            break
        skipped += 1
        for word in line[1:].split():
            if word.startswith('align='):
                alignment = word[len('align='):]
    if alignment not in ('', 'stamp', 'receive_time'):
        raise ValueError(f'{path}: header says align={alignment!r}, expected stamp or '
                         'receive_time')
    return alignment, skipped


def load_recorded(path):
    """
    Read a CSV written by ``minjerk_record`` (with or without ``--actual``).

    Reference rows are those with ``linear_x``; with actual columns, rows
    with ``actual_linear_x`` are the robot's. Raises ``ValueError`` naming
    the file (and line) when a required column (``receive_time``,
    ``linear_x``) is missing, a value is not a number, a stamp the header
    promises is missing, or there is no reference row.
    """
    with open(path, newline='') as f:
        lines = f.read().splitlines()
    alignment, skipped = _read_header(lines, path)
    reader = csv.DictReader(lines[skipped:])
    fields = reader.fieldnames or []
    rows = list(reader)
    for name in ('receive_time', 'linear_x'):
        if name not in fields:
            raise ValueError(f'{path}: no column {name!r} (columns: {", ".join(fields)})')
    first_line = skipped + 2
    n = len(rows)

    def col(name):
        if name not in fields:
            return np.full(n, math.nan)
        return _column(rows, name, path, first_line)

    receive = col('receive_time')
    linear_x = col('linear_x')
    is_reference = np.isfinite(linear_x)
    if 'actual_linear_x' in fields:
        is_actual = np.isfinite(col('actual_linear_x'))
    else:
        is_actual = np.zeros(n, dtype=bool)
    # A plain reference file: every row is a reference row (empty velocity = 0).
    if 'actual_linear_x' not in fields:
        is_reference = np.ones(n, dtype=bool)
    if not np.any(is_reference):
        raise ValueError(f'{path}: no data row' if n == 0 else
                         f'{path}: no reference_velocity row (linear_x empty everywhere)')
    if not np.all(np.isfinite(receive)):
        bad = int(np.flatnonzero(~np.isfinite(receive))[0]) + first_line
        raise ValueError(f'{path}: line {bad}: empty or non-finite receive_time')
    stamp = col('stamp')[is_reference]
    if alignment == 'stamp' or (alignment == '' and np.all(np.isfinite(stamp))):
        if not np.all(np.isfinite(stamp)):
            raise ValueError(f'{path}: header says align=stamp but a reference row has no '
                             'stamp')
        time, source = stamp, 'stamp'
    else:
        time, source = receive[is_reference], 'receive_time'
    velocity = np.column_stack(
        [np.nan_to_num(col(f'linear_{a}')[is_reference]) for a in AXIS_NAMES])
    pose_stamp = col('pose_stamp')[is_reference]
    position = np.column_stack([col(f'position_{a}')[is_reference] for a in AXIS_NAMES])
    keep = np.isfinite(pose_stamp) & np.all(np.isfinite(position[:, :1]), axis=1)
    pose_time, first = np.unique(pose_stamp[keep], return_index=True)
    position = np.nan_to_num(position[keep][first])
    if source == 'stamp' and np.any(is_actual):
        actual_time = col('actual_stamp')[is_actual]
        if not np.all(np.isfinite(actual_time)):
            raise ValueError(f'{path}: the reference is aligned by stamp but an actual row '
                             'has no actual_stamp')
    else:
        actual_time = receive[is_actual]
    actual_velocity = np.column_stack(
        [np.nan_to_num(col(f'actual_linear_{a}')[is_actual]) for a in AXIS_NAMES])
    return RecordedStream(time=time, velocity=velocity, pose_time=pose_time,
                          position=position.reshape(-1, 3), time_source=source,
                          actual_time=actual_time,
                          actual_velocity=actual_velocity.reshape(-1, 3),
                          alignment=alignment)


def _planned(traj, order, t):
    """Plan position (order 0) or velocity (1) at times t; outside [0, T] as the plan says."""
    t = np.asarray(t, dtype=float)
    values = traj.position(t) if order == 0 else traj.velocity(t)
    return np.asarray(values, dtype=float).reshape(len(t), traj.dim)


def _best_offset(times, values, model, lo, hi, steps=400):
    """Offset o in [lo, hi] minimising sum |values - model(times - o)|^2: grid, then refine."""
    def cost(o):
        return float(np.sum((values - model(times - o)) ** 2))

    for _ in range(4):
        grid = np.linspace(lo, hi, steps + 1)
        costs = np.array([cost(o) for o in grid])
        best = int(np.argmin(costs))
        step = (hi - lo) / steps
        lo, hi = grid[best] - step, grid[best] + step
        steps = 50
    return float(grid[best])


def align_recorded(recorded, traj, offset=None):
    """
    Shift a recorded stream onto the plan's time axis.

    With ``offset`` None the offset (s) is the one that best fits the
    recorded velocity to the planned velocity (least squares; outside
    ``[0, duration]`` the plan holds its start and goal states); the poses,
    stamped by the node, are then aligned the same way against the planned
    position, within a short window around the velocity's offset. Only the
    plan's ``dim`` axes are kept.
    """
    dim = traj.dim
    time = np.asarray(recorded.time, dtype=float)
    velocity = np.asarray(recorded.velocity, dtype=float)[:, :dim]
    duration = float(traj.duration)
    if offset is None:
        offset = _best_offset(time, velocity, lambda t: _planned(traj, 1, t),
                              time.min() - duration, time.max())
        pose_offset = None
    else:
        offset = float(offset)
        pose_offset = offset
    pose_time = np.asarray(recorded.pose_time, dtype=float)
    position = np.asarray(recorded.position, dtype=float).reshape(-1, 3)[:, :dim]
    if len(pose_time) and pose_offset is None:
        # Poses carry the node's sample stamp, velocities may carry receive times:
        # fit their offset on its own, near the velocity's (same movement).
        window = max(0.25 * duration, 0.1, 3.0 * _median_step(time))
        pose_offset = _best_offset(pose_time, position,
                                   lambda t: _planned(traj, 0, t),
                                   offset - window, offset + window)
    elif pose_offset is None:
        pose_offset = offset
    t = time - offset
    inside = (t >= 0.0) & (t <= duration)
    if np.any(inside):
        residual = velocity[inside] - _planned(traj, 1, t[inside])
        rms = float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))))
    else:
        rms = math.nan
    return RecordedOverlay(t=t, velocity=velocity, offset=float(offset),
                           pose_t=pose_time - pose_offset, position=position, velocity_rms=rms)


def _median_step(time):
    if len(time) < 2:
        return 0.0
    return float(np.median(np.diff(np.sort(time))))


# --- drawing ---------------------------------------------------------------------------


def draw(data, *, figsize=FIGSIZE, dpi=DPI):
    """
    Draw a movement's figure from :class:`FigureData`; return a matplotlib Figure.

    Left: the path (x-y plane; a 3D view for three axes; the line for one
    axis) with start, via point(s) and goal marked. Right: position and
    velocity of each axis against time, via passage times marked, the
    recorded stream (if any) overlaid.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=dpi, layout='constrained')
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, 2, width_ratios=(1.0, 1.35))
    if data.dim == 3:
        ax_path = fig.add_subplot(grid[:, 0], projection='3d')
    else:
        ax_path = fig.add_subplot(grid[:, 0])
    ax_pos = fig.add_subplot(grid[0, 1])
    ax_vel = fig.add_subplot(grid[1, 1], sharex=ax_pos)
    _draw_path(ax_path, data)
    rec = data.recorded
    _draw_time(ax_pos, data, data.position, 'position (m)', markers=True,
               recorded=None if rec is None else (rec.pose_t, rec.position))
    _draw_time(ax_vel, data, data.velocity, 'velocity (m/s)', markers=False,
               recorded=None if rec is None else (rec.t, rec.velocity))
    ax_pos.tick_params(labelbottom=False)
    ax_vel.set_xlabel('time $t$ (s)')
    top = ax_pos.secondary_xaxis('top', functions=(lambda t: t / data.duration,
                                                   lambda tau: tau * data.duration))
    top.set_xlabel(r'normalised time $\tau = t / t_f$')
    fig.suptitle(data.title, fontsize='medium')
    return fig


def _time_limits(data):
    # A recorded stream shows a little of the rest before and after the movement.
    pad = (0.06 if data.recorded is not None else 0.02) * data.duration
    return -pad, data.duration + pad


def _draw_time(ax, data, values, ylabel, *, markers, recorded):
    for i in range(data.dim):
        ax.plot(data.t, values[:, i], color=AXIS_COLORS[i], lw=1.8, label=AXIS_NAMES[i],
                zorder=3)
    for k, tv in enumerate(data.via_times):
        label = None
        if k == 0:
            label = 'via passage' if len(data.via_times) == 1 else 'via passages'
        ax.axvline(tv, color='0.35', ls='--', lw=1.0, label=label)
    if markers:
        for i in range(data.dim):
            ax.plot(data.via_times, data.via_markers[:, i], 'D', color=AXIS_COLORS[i],
                    mec='k', mew=0.6, ms=6)
    if recorded is not None and len(recorded[0]):
        rt, rv = recorded
        for i in range(data.dim):
            ax.plot(rt, rv[:, i], 'o', color=AXIS_COLORS[i], mfc='none', ms=3.5, mew=0.7,
                    alpha=0.6, zorder=2)
        ax.plot([], [], 'o', color='0.3', mfc='none', ms=3.5, label='recorded')
    ax.set_ylabel(ylabel)
    ax.set_xlim(_time_limits(data))
    ax.grid(True, alpha=0.35)
    if markers or recorded is not None:
        ax.legend(loc='best', fontsize='small', framealpha=0.85)


def _draw_path(ax, data):
    if data.dim == 3:
        ax.plot(data.path[:, 0], data.path[:, 1], data.path[:, 2], color='k', lw=1.8,
                label='planned path')
        points = [(data.start, 'o', 'tab:green', 'start'),
                  (data.goal, 's', 'tab:red', 'goal')]
        for p, m, c, lab in points:
            ax.scatter(*p, marker=m, color=c, s=60, edgecolors='k', label=lab, depthshade=False)
        if len(data.via_points):
            ax.scatter(data.via_points[:, 0], data.via_points[:, 1], data.via_points[:, 2],
                       marker='D', color='tab:purple', s=50, edgecolors='k',
                       label='via point', depthshade=False)
        if data.recorded is not None and len(data.recorded.pose_t):
            p = data.recorded.position
            ax.plot(p[:, 0], p[:, 1], p[:, 2], '.', color='0.4', ms=3, label='recorded')
        ax.set_xlabel('x (m)')
        ax.set_ylabel('y (m)')
        ax.set_zlabel('z (m)')
        ax.locator_params(nbins=5)
        ax.legend(loc='upper left', fontsize='small')
        return
    ax.plot(data.path[:, 0], data.path[:, 1], color='k', lw=1.8, label='planned path')
    # Dots every tenth of the duration: their spacing shows the speed along the path.
    ticks = np.linspace(0, len(data.t) - 1, 11).round().astype(int)
    ax.plot(data.path[ticks, 0], data.path[ticks, 1], '.', color='0.45', ms=5,
            label='every $t_f$/10')
    if data.recorded is not None and len(data.recorded.pose_t):
        p = data.recorded.position
        y = p[:, 1] if data.dim > 1 else np.zeros(len(p))
        ax.plot(p[:, 0], y, '.', color='tab:cyan', ms=3, alpha=0.7, label='recorded')
    start = _plane(data.start)
    goal = _plane(data.goal)
    ax.plot(*start, 'o', color='tab:green', ms=9, mec='k', label='start', zorder=5)
    ax.plot(*goal, 's', color='tab:red', ms=9, mec='k', label='goal', zorder=5)
    for k, via in enumerate(data.via_points):
        v = _plane(via)
        ax.plot(*v, 'D', color='tab:purple', ms=8, mec='k', zorder=5,
                label='via point' if k == 0 else None)
        offset, ha, va = _label_offset(data, v)
        ax.annotate(f'$t_{k + 1}$ = {data.via_times[k]:.3f} s', v, xytext=offset,
                    ha=ha, va=va, textcoords='offset points', fontsize='small',
                    bbox={'boxstyle': 'round,pad=0.15', 'fc': 'white', 'ec': 'none',
                          'alpha': 0.8})
    ax.set_xlabel('x (m)')
    ax.set_ylabel('y (m)' if data.dim > 1 else '')
    if data.dim == 1:
        ax.set_yticks([])
    ax.set_aspect('equal', adjustable='datalim')
    ax.grid(True, alpha=0.35)
    ax.legend(loc='best', fontsize='small', framealpha=0.85)


def _label_offset(data, point):
    """Place a via label outward from the path's centre, off the curve: offset, ha, va."""
    if data.dim == 1:
        return (0.0, 9.0), 'center', 'bottom'
    direction = np.asarray(point) - data.path[:, :2].mean(axis=0)
    norm = np.linalg.norm(direction)
    if norm == 0.0:
        return (8.0, 6.0), 'left', 'bottom'
    dx, dy = 10.0 * direction / norm
    return (dx, dy), 'left' if dx >= 0 else 'right', 'bottom' if dy >= 0 else 'top'


def _plane(p):
    p = np.asarray(p, dtype=float)
    return (p[0], p[1] if len(p) > 1 else 0.0)


def save_png(data, path, *, figsize=FIGSIZE, dpi=DPI):
    """Draw ``data`` and write it as a PNG of ``figsize * dpi`` pixels to ``path``."""
    fig = draw(data, figsize=figsize, dpi=dpi)
    fig.savefig(path, format='png', dpi=dpi)
    return path


# --- trials: the robot's velocity against the reference --------------------------------

TRIAL_FIGSIZE = (12.0, 7.0)


def draw_trials(traj, trials, *, labels=None, caption='', figsize=TRIAL_FIGSIZE, dpi=DPI):
    """
    Draw recorded trials of ``traj`` side by side; return a matplotlib Figure.

    ``trials`` is a list of ``(RecordedStream, TrialMetrics)`` (the recording
    and :func:`minjerk_ros.tools.trial_metrics.trial_metrics` of it), one column
    each. Top: per axis the planned reference velocity (solid) and the
    robot's (dashed), in the plan's time. Bottom: the velocity error ``e``
    per axis and ``|e|`` (black), with the statistics window shaded. Each
    column's title carries its metrics.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    if not trials:
        raise ValueError('draw_trials needs at least one trial')
    labels = list(labels) if labels else [f'trial {k + 1}' for k in range(len(trials))]
    fig = Figure(figsize=figsize, dpi=dpi, layout='constrained')
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(2, len(trials), height_ratios=(1.4, 1.0))
    dim = traj.dim
    t_plan = np.linspace(0.0, float(traj.duration), SAMPLES)
    v_plan = _planned(traj, 1, t_plan)
    first = None
    for col, ((rec, metrics), label) in enumerate(zip(trials, labels)):
        ax_v = fig.add_subplot(grid[0, col], sharey=first)
        ax_e = fig.add_subplot(grid[1, col], sharex=ax_v, sharey=None if first is None
                               else fig.axes[1])
        first = first or ax_v
        t_lo, t_hi = -0.1 * traj.duration, metrics.window[1]
        t_plot = np.r_[t_lo, t_plan, t_hi]
        v_plot = np.vstack([v_plan[:1] * 0.0, v_plan, v_plan[-1:] * 0.0])
        actual_t = np.asarray(rec.actual_time, dtype=float) - metrics.offset
        actual_v = np.asarray(rec.actual_velocity, dtype=float)[:, :dim]
        for i in range(dim):
            ax_v.plot(t_plot, v_plot[:, i], color=AXIS_COLORS[i], lw=1.8,
                      label=f'reference {AXIS_NAMES[i]}')
            ax_v.plot(actual_t, actual_v[:, i], '--', color=AXIS_COLORS[i], lw=1.4,
                      label=f'robot {AXIS_NAMES[i]}')
            ax_e.plot(metrics.t, metrics.error[:, i], color=AXIS_COLORS[i], lw=1.2,
                      label=f'$e_{AXIS_NAMES[i]}$')
        ax_e.plot(metrics.t, np.linalg.norm(metrics.error, axis=1), color='k', lw=1.4,
                  label='|e|')
        ax_e.axvspan(*metrics.window, color='0.9', zorder=0)
        if np.isfinite(metrics.time_to_goal):
            for ax in (ax_v, ax_e):
                ax.axvline(metrics.time_to_goal, color='tab:red', ls=':', lw=1.2,
                           label='goal reached' if ax is ax_v else None)
        ax_v.set_xlim(t_lo, t_hi)
        ax_v.set_ylabel('velocity (m/s)')
        ax_e.set_ylabel('error $e = v_{ref} - v$ (m/s)')
        ax_e.set_xlabel('time $t$ (s), plan time')
        ax_v.tick_params(labelbottom=False)
        for ax in (ax_v, ax_e):
            ax.grid(True, alpha=0.35)
            ax.legend(loc='best', fontsize='x-small', framealpha=0.85, ncol=2)
        reached = (f'goal at {metrics.time_to_goal:.2f} s'
                   if np.isfinite(metrics.time_to_goal) else 'goal not reached')
        ratio = metrics.jerk_cost / metrics.plan_jerk_cost
        ax_v.set_title(f'{label}\nRMS |e| = {metrics.rms_error:.3f} m/s, peak '
                       f'{metrics.peak_error:.3f} m/s, {reached}\njerk cost '
                       f'{metrics.jerk_cost:.3g} (plan {metrics.plan_jerk_cost:.3g}, '
                       f'\u00d7{ratio:.2g})', fontsize='medium')
    fig.suptitle(movement_title(traj, caption=caption).split('\n')[0], fontsize='medium')
    return fig
