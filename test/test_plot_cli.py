"""minjerk_plot: PNG files per movement, clear errors for bad arguments."""

import os
import pathlib
import subprocess
import sys

from matplotlib import image as mpimg
import minjerk_ros
from minjerk_ros.tools import plot_cli, plotting
import numpy as np
import pytest

# The package as imported here, also for child interpreters started elsewhere.
PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(minjerk_ros.__file__)))

EXPECTED_SHAPE = (round(plotting.FIGSIZE[1] * plotting.DPI),
                  round(plotting.FIGSIZE[0] * plotting.DPI))


def run_cli(*args, cwd=None):
    """Run minjerk_plot in a fresh interpreter, as a user would; return the result."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in (PACKAGE_ROOT, env.get('PYTHONPATH')) if p)
    return subprocess.run(
        [sys.executable, '-m', 'minjerk_ros.tools.plot_cli', *args], cwd=cwd, env=env,
        capture_output=True, text=True, timeout=120)


def _check_png(path):
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == b'\x89PNG\r\n\x1a\n'
    assert len(data) > 10000
    assert mpimg.imread(path).shape[:2] == EXPECTED_SHAPE


def test_all_examples_one_png_each(tmp_path):
    result = run_cli('--example', 'all', '--output', str(tmp_path / 'figs'))
    assert result.returncode == 0, result.stderr
    for name in plot_cli.EXAMPLES:
        _check_png(tmp_path / 'figs' / f'example_{name}.png')
    assert sorted(os.listdir(tmp_path / 'figs')) == sorted(
        f'example_{name}.png' for name in plot_cli.EXAMPLES)
    # The summary names the computed and the chapter's tau_1.
    assert 'tau1 = 0.5531 (chapter 0.553)' in result.stdout
    for tau in ('0.4055', '0.5245', '0.4355'):
        assert f'(chapter {tau})' in result.stdout


@pytest.mark.parametrize('name', list(plot_cli.EXAMPLES))
def test_each_example_in_process(tmp_path, name, capsys):
    assert plot_cli.main(['--example', name, '--output', str(tmp_path)]) == 0
    _check_png(tmp_path / f'example_{name}.png')
    assert f'example_{name}.png' in capsys.readouterr().out


def test_custom_three_axis_movement_defaults_to_cwd(tmp_path):
    result = run_cli('--goal', '0.3', '0.2', '0.1', '--via', '0.1', '0.2', '0.3',
                     '--via', '0.25', '0.1', '0.2', '--duration', '1.5', cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    _check_png(tmp_path / 'movement.png')
    assert 'tau1 = ' in result.stdout and 'tau2 = ' in result.stdout


def test_custom_movement_with_start_and_name(tmp_path):
    assert plot_cli.main(['--goal', '0.5', '0.5', '--start', '0.1', '0.0', '--duration', '2',
                          '--name', 'diag', '--output', str(tmp_path), '--dpi', '50']) == 0
    path = tmp_path / 'diag.png'
    assert mpimg.imread(path).shape[:2] == (round(plotting.FIGSIZE[1] * 50),
                                            round(plotting.FIGSIZE[0] * 50))


def test_recorded_overlay(tmp_path):
    from minjerk_ros.trajectory import plan
    goal, vias, duration, _, _ = plot_cli.EXAMPLES['1']
    traj = plan((0.0, 0.0), goal, duration, vias)
    times = 100.0 + np.arange(0, 161) / 100.0
    local = times - 100.3
    velocity = np.where((local < 0)[:, None], 0.0, traj.velocity(local))
    csv_path = tmp_path / 'trial.csv'
    with open(csv_path, 'w') as f:
        f.write(','.join(plotting.RECORD_COLUMNS) + '\n')
        for t, v in zip(times, velocity):
            f.write(f'{float(t)!r},,{float(v[0])!r},{float(v[1])!r},0.0,,,,\n')
    result = run_cli('--example', '1', '--recorded', str(csv_path), '--output', str(tmp_path))
    assert result.returncode == 0, result.stderr
    _check_png(tmp_path / 'example_1.png')
    assert 'recorded 161 samples' in result.stdout
    assert 'plan starts 0.300 s into the recording' in result.stdout


@pytest.mark.parametrize('args,message', [
    ([], 'one of the arguments --example --goal is required'),
    (['--example', '5'], "invalid choice: '5'"),
    (['--goal', '0', '0.3'], '--goal needs --duration'),
    (['--goal', '1', '2', '3', '4', '--duration', '1'], '--goal takes 1 to 3 values'),
    (['--goal', '0', '0.3', '--via', '0.1', '--duration', '1'],
     '--via number 1 has 1 values but --goal has 2'),
    (['--goal', '0', '0.3', '--start', '0', '0', '0', '--duration', '1'],
     '--start has 3 values but --goal has 2'),
    (['--goal', '0', 'abc', '--duration', '1'], "'abc' is not a number"),
    (['--goal', '0', 'nan', '--duration', '1'], "'nan' is not a finite number"),
    (['--goal', '0', '0.3', '--duration', '-1'], 'cannot plan the movement: duration'),
    (['--goal', '0', '0.3', '--duration', '0'], 'cannot plan the movement: duration'),
    (['--goal', '0', '0.3', '--via', '0', '0', '--duration', '1'],
     'cannot plan the movement: via points must differ'),
    (['--example', '1', '--via', '0.1', '0.2'], 'go with --goal, not --example'),
    (['--example', '1', '2', '--recorded', 'x.csv'], '--recorded overlays one movement'),
    (['--example', '1', '--time-offset', '3'], '--time-offset goes with --recorded'),
    (['--example', '1', '--dpi', '0'], "'0' must be >= 1"),
])
def test_bad_arguments_exit_2_with_a_clear_message(tmp_path, args, message):
    result = run_cli(*args, '--output', str(tmp_path / 'out'))
    assert result.returncode == 2
    assert message in result.stderr
    assert result.stderr.count('minjerk_plot: error:') == 1
    assert 'Traceback' not in result.stderr
    assert not (tmp_path / 'out').exists() or not os.listdir(tmp_path / 'out')


@pytest.mark.parametrize('content,message', [
    (None, 'No such file'),
    ('time,speed\n1,2\n', "no column 'receive_time'"),
])
def test_bad_recorded_file_exits_1_with_a_clear_message(tmp_path, content, message):
    path = tmp_path / 'trial.csv'
    if content is not None:
        path.write_text(content)
    result = run_cli('--example', '1', '--recorded', str(path), '--output', str(tmp_path))
    assert result.returncode == 1
    assert 'minjerk_plot: error: cannot read --recorded' in result.stderr
    assert message in result.stderr
    assert 'Traceback' not in result.stderr


def test_unwritable_output_exits_1(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('not a directory')
    result = run_cli('--example', '1', '--output', str(blocker / 'sub'))
    assert result.returncode == 1
    assert 'minjerk_plot: error: cannot create --output' in result.stderr
    assert 'Traceback' not in result.stderr


def test_committed_chapter_figures_are_complete():
    figures = os.path.join(PACKAGE_ROOT, 'docs', 'figures')
    for name in plot_cli.EXAMPLES:
        _check_png(pathlib.Path(figures) / f'example_{name}.png')


def test_trial_arguments_replan_the_same_movement(tmp_path):
    from minjerk_ros.trajectory import plan
    traj = plan((0.05, 0.0, 0.0), (0.3, 0.2, 0.1), 1.5, [(0.1, 0.2, 0.3)])
    csv_path = tmp_path / 'trial.csv'
    with open(csv_path, 'w') as f:
        f.write(','.join(plotting.RECORD_COLUMNS) + '\n')
        for t in np.linspace(0.0, 1.5, 31):
            v = traj.velocity(t)
            f.write(f'{10.0 + float(t)!r},,{float(v[0])!r},{float(v[1])!r},{float(v[2])!r},,,,\n')
    args = plot_cli.trial_arguments(traj, csv_path, tmp_path, name='trial')
    parsed = plot_cli.build_parser().parse_args(args)
    assert parsed.start == list(traj.start) and parsed.goal == list(traj.goal)
    assert parsed.via == [list(traj.via_points[0])] and parsed.duration == traj.duration
    assert plot_cli.main(args) == 0
    _check_png(tmp_path / 'trial.png')


def test_installed_console_scripts(installed, tmp_path):
    # What `ros2 run minjerk_ros minjerk_plot|minjerk_record` starts, from a colcon install.
    lib = installed.prefix / 'lib' / 'minjerk_ros'
    result = subprocess.run([str(lib / 'minjerk_plot'), '--example', '2', '--output',
                             str(tmp_path)], env=installed.env, cwd=tmp_path,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    _check_png(tmp_path / 'example_2.png')
    result = subprocess.run([str(lib / 'minjerk_record'), '--count', '0'], env=installed.env,
                            cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert 'minjerk_record: error: --count must be >= 1' in result.stderr
    assert 'Traceback' not in result.stderr


def _trial_csv(path, lag, gain=1.0):
    """Write a minjerk_record --actual file: example 1, the robot delayed by lag."""
    from test_trial_metrics import _csv
    from minjerk_ros.trajectory import plan
    goal, vias, duration, _, _ = plot_cli.EXAMPLES['1']
    traj = plan((0.0, 0.0), goal, duration, vias)
    _csv(path, traj, 500.0, lag, gain=gain)
    return traj


def test_trials_with_the_robot_velocity_print_metrics_and_one_figure(tmp_path, capsys):
    from minjerk_ros.tools.trial_metrics import trial_metrics
    traj = _trial_csv(tmp_path / 'fixed.csv', 0.08)
    _trial_csv(tmp_path / 'adaptive.csv', 0.03, gain=0.95)
    status = plot_cli.main(['--example', '1', '--recorded', str(tmp_path / 'fixed.csv'),
                            '--label', 'fixed', '--recorded', str(tmp_path / 'adaptive.csv'),
                            '--label', 'adaptive', '--output', str(tmp_path)])
    out = capsys.readouterr().out
    assert status == 0, out
    for name in ('fixed', 'adaptive'):
        expected = trial_metrics(plotting.load_recorded(tmp_path / f'{name}.csv'), traj)
        assert f'{tmp_path / name}.csv: {name}: {expected.summary()}' in out
    png = tmp_path / 'example_1.png'
    assert png.is_file()
    assert mpimg.imread(png).shape[:2] == (round(plotting.TRIAL_FIGSIZE[1] * plotting.DPI),
                                           round(plotting.TRIAL_FIGSIZE[0] * plotting.DPI))


def test_draw_trials_shows_reference_robot_and_error(tmp_path):
    from minjerk_ros.tools.trial_metrics import trial_metrics
    traj = _trial_csv(tmp_path / 'a.csv', 0.05)
    rec = plotting.load_recorded(tmp_path / 'a.csv')
    metrics = trial_metrics(rec, traj)
    fig = plotting.draw_trials(traj, [(rec, metrics)], labels=['lagging'])
    ax_v, ax_e = fig.axes[:2]
    robot = [line for line in ax_v.get_lines() if line.get_label().startswith('robot')]
    assert [line.get_label() for line in robot] == ['robot x', 'robot y']
    np.testing.assert_array_equal(robot[1].get_ydata(), rec.actual_velocity[:, 1])
    np.testing.assert_allclose(robot[1].get_xdata(), rec.actual_time - metrics.offset)
    norm = [line for line in ax_e.get_lines() if line.get_label() == '|e|'][0]
    np.testing.assert_allclose(norm.get_ydata(), np.linalg.norm(metrics.error, axis=1))
    assert 'lagging' in ax_v.get_title() and f'{metrics.rms_error:.3f}' in ax_v.get_title()


@pytest.mark.parametrize('extra,message', [
    (['--label', 'a', '--label', 'b'], '--label given 2 times for 1 --recorded files'),
    (['--goal-tolerance', '0'], '--goal-tolerance must be > 0'),
    (['--recorded', 'PLAIN'], "several --recorded files need the robot's velocity"),
])
def test_bad_trial_arguments_exit_2(tmp_path, extra, message):
    _trial_csv(tmp_path / 'a.csv', 0.05)
    plain = tmp_path / 'plain.csv'
    plain.write_text(','.join(plotting.RECORD_COLUMNS) + '\n1.0,,0.1,0,0,,,,\n')
    extra = [str(plain) if e == 'PLAIN' else e for e in extra]
    result = run_cli('--example', '1', '--recorded', str(tmp_path / 'a.csv'), *extra,
                     '--output', str(tmp_path))
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and 'Traceback' not in result.stderr
