"""The data behind the figures, checked against trajectory.plan; the drawing, as PNG."""

import csv

from matplotlib import image as mpimg
from minjerk_ros.tools import plotting
from minjerk_ros.tools.plot_cli import EXAMPLES
from minjerk_ros.trajectory import plan
import numpy as np
import pytest

CUSTOM_3D = ((0.0, 0.0, 0.0), (0.3, 0.2, 0.1), 1.5, ((0.1, 0.2, 0.3), (0.25, 0.1, 0.2)))
ONE_AXIS = ((0.0,), (0.3,), 1.0, ((0.4,),))


def _example(name):
    goal, vias, duration, taus, _ = EXAMPLES[name]
    return plan((0.0,) * len(goal), goal, duration, vias), taus


MOVEMENTS = {name: _example(name)[0] for name in EXAMPLES}
MOVEMENTS['custom_3d'] = plan(*CUSTOM_3D[:3], CUSTOM_3D[3])
MOVEMENTS['one_axis'] = plan(*ONE_AXIS[:3], ONE_AXIS[3])


@pytest.mark.parametrize('name', sorted(MOVEMENTS))
def test_figure_data_is_the_plan(name):
    traj = MOVEMENTS[name]
    data = plotting.figure_data(traj, samples=301)
    t = np.linspace(0.0, traj.duration, 301)
    np.testing.assert_array_equal(data.t, t)
    np.testing.assert_allclose(data.position, traj.position(t), rtol=0, atol=1e-12)
    np.testing.assert_allclose(data.velocity, traj.velocity(t), rtol=0, atol=1e-12)
    assert data.position.shape == data.velocity.shape == (301, traj.dim)
    if traj.dim == 1:
        np.testing.assert_array_equal(data.path[:, 0], data.position[:, 0])
        np.testing.assert_array_equal(data.path[:, 1], 0.0)
    else:
        np.testing.assert_array_equal(data.path, data.position)
    np.testing.assert_allclose(data.path[0, :traj.dim], traj.start, atol=1e-12)
    np.testing.assert_allclose(data.path[-1, :traj.dim], traj.goal, atol=1e-12)
    np.testing.assert_array_equal(data.via_times, traj.via_times)
    np.testing.assert_allclose(data.taus, traj.via_times / traj.duration)
    np.testing.assert_array_equal(data.via_points, np.reshape(traj.via_points, (-1, traj.dim)))
    # The passage markers sit on the via points: the plan passes them at via_times.
    np.testing.assert_allclose(data.via_markers, data.via_points, rtol=0, atol=1e-9)
    np.testing.assert_allclose(data.start, traj.start)
    np.testing.assert_allclose(data.goal, traj.goal)


@pytest.mark.parametrize('name', ['1', '2', '3', '4'])
def test_title_carries_computed_and_chapter_tau1(name):
    traj, taus = _example(name)
    data = plotting.figure_data(traj, reference_taus=taus)
    tau1 = traj.via_times[0] / traj.duration
    assert abs(tau1 - taus[0]) < 5e-4
    assert f'{tau1:.4f}' in data.title
    assert f'chapter: {taus[0]:g}' in data.title
    assert f'{traj.via_times[0]:.3f} s' in data.title


def test_title_of_straight_and_several_via_points():
    assert 'no via point' in plotting.figure_data(MOVEMENTS['straight']).title
    title = plotting.figure_data(MOVEMENTS['custom_3d']).title
    assert '\\tau_1' in title and '\\tau_2' in title


def test_figure_data_rejects_too_few_samples():
    with pytest.raises(ValueError, match='samples'):
        plotting.figure_data(MOVEMENTS['1'], samples=1)


@pytest.mark.parametrize('name', ['straight', '1', 'custom_3d', 'one_axis'])
@pytest.mark.parametrize('figsize,dpi', [(plotting.FIGSIZE, plotting.DPI), ((6.0, 3.0), 80)])
def test_png_is_valid_and_of_the_expected_size(tmp_path, name, figsize, dpi):
    path = tmp_path / f'{name}.png'
    plotting.save_png(plotting.figure_data(MOVEMENTS[name]), path, figsize=figsize, dpi=dpi)
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    pixels = mpimg.imread(path)
    assert pixels.shape[:2] == (round(figsize[1] * dpi), round(figsize[0] * dpi))
    # Not a blank canvas: a good share of the pixels is not white.
    assert np.mean(pixels[..., :3] < 0.9) > 0.02


def test_draw_hands_the_figure_data_to_matplotlib():
    traj = MOVEMENTS['1']
    data = plotting.figure_data(traj, samples=201)
    fig = plotting.draw(data)
    ax_path, ax_pos, ax_vel = fig.axes[:3]
    path_line = ax_path.get_lines()[0]
    np.testing.assert_array_equal(path_line.get_xdata(), data.path[:, 0])
    np.testing.assert_array_equal(path_line.get_ydata(), data.path[:, 1])
    for ax, values in ((ax_pos, data.position), (ax_vel, data.velocity)):
        for i in range(traj.dim):
            line = ax.get_lines()[i]
            np.testing.assert_array_equal(line.get_xdata(), data.t)
            np.testing.assert_array_equal(line.get_ydata(), values[:, i])
        passage = ax.get_lines()[traj.dim]
        np.testing.assert_allclose(passage.get_xdata(), [traj.via_times[0]] * 2)
    assert 'position (m)' == ax_pos.get_ylabel()
    assert 'velocity (m/s)' == ax_vel.get_ylabel()
    assert '(s)' in ax_vel.get_xlabel()
    assert ax_path.get_xlabel() == 'x (m)' and ax_path.get_ylabel() == 'y (m)'


# --- recorded streams ---------------------------------------------------------------


def _write_record(path, rows):
    with open(path, 'w', newline='') as f:
        f.write(','.join(plotting.RECORD_COLUMNS) + '\n')
        for row in rows:
            f.write(','.join('' if v is None else repr(float(v)) for v in row) + '\n')


def _synthetic_rows(traj, start_time, *, rate=100.0, idle=0.3, stamped=True, latency=0.0):
    """Rows as minjerk_record writes them for a node that starts traj at start_time."""
    n = int(round((idle + traj.duration + idle) * rate)) + 1
    sample_times = start_time - idle + np.arange(n) / rate
    local = sample_times - start_time
    velocity = np.where((local < 0)[:, None], 0.0, traj.velocity(local))
    position = traj.position(local)
    rows = []
    for k in range(n):
        v = list(velocity[k]) + [0.0] * (3 - traj.dim)
        p = list(position[k]) + [0.0] * (3 - traj.dim)
        stamp = sample_times[k] if stamped else None
        rows.append([sample_times[k] + latency, stamp, *v, sample_times[k], *p])
    return rows


@pytest.mark.parametrize('stamped', [True, False])
def test_recorded_csv_round_trips_into_the_overlay(tmp_path, stamped):
    traj = MOVEMENTS['1']
    start_time = 1700000000.25
    latency = 0.0 if stamped else 0.002
    rows = _synthetic_rows(traj, start_time, stamped=stamped, latency=latency)
    path = tmp_path / 'rec.csv'
    _write_record(path, rows)
    rec = plotting.load_recorded(path)
    assert rec.time_source == ('stamp' if stamped else 'receive_time')
    assert len(rec.time) == len(rows)
    np.testing.assert_array_equal(rec.velocity, np.array([r[2:5] for r in rows]))
    data = plotting.figure_data(traj, recorded=rec)
    overlay = data.recorded
    assert overlay.offset == pytest.approx(start_time + latency, abs=1e-5)
    assert overlay.velocity_rms < 1e-4
    np.testing.assert_allclose(overlay.velocity, traj.velocity(overlay.t), atol=1e-3)
    # Poses carry the sample stamp: aligned on their own, exactly.
    np.testing.assert_allclose(overlay.pose_t[0], -0.3, atol=1e-5)
    np.testing.assert_allclose(overlay.position, traj.position(overlay.pose_t), atol=1e-6)


def test_explicit_time_offset_is_used(tmp_path):
    traj = MOVEMENTS['3']
    rows = _synthetic_rows(traj, 50.0)
    path = tmp_path / 'rec.csv'
    _write_record(path, rows)
    data = plotting.figure_data(traj, recorded=plotting.load_recorded(path), time_offset=49.0)
    assert data.recorded.offset == 49.0
    np.testing.assert_allclose(data.recorded.t, np.array([r[1] for r in rows]) - 49.0)


def test_overlay_keeps_plan_axes_and_is_drawn(tmp_path):
    traj = MOVEMENTS['1']
    path = tmp_path / 'rec.csv'
    _write_record(path, _synthetic_rows(traj, 10.0))
    data = plotting.figure_data(traj, recorded=plotting.load_recorded(path))
    assert data.recorded.velocity.shape[1] == traj.dim
    fig = plotting.draw(data)
    ax_vel = fig.axes[2]
    recorded_x = [line for line in ax_vel.get_lines()
                  if len(line.get_xdata()) == len(data.recorded.t)]
    assert len(recorded_x) == traj.dim
    np.testing.assert_array_equal(recorded_x[0].get_ydata(), data.recorded.velocity[:, 0])
    out = tmp_path / 'overlay.png'
    fig.savefig(out)
    assert out.read_bytes()[:4] == b'\x89PNG'


def test_record_without_poses(tmp_path):
    path = tmp_path / 'rec.csv'
    with open(path, 'w', newline='') as f:
        writer = csv.writer(f)
        writer.writerow(plotting.RECORD_COLUMNS)
        writer.writerow(['1.0', '', '0.1', '0.0', '0.0', '', '', '', ''])
        writer.writerow(['1.01', '', '0.2', '0.0', '0.0', '', '', '', ''])
    rec = plotting.load_recorded(path)
    assert rec.time_source == 'receive_time'
    assert rec.position.shape == (0, 3) and rec.pose_time.shape == (0,)
    data = plotting.figure_data(MOVEMENTS['straight'], recorded=rec)
    assert len(data.recorded.pose_t) == 0


@pytest.mark.parametrize('content,match', [
    ('', 'no column'),
    ('a,b\n1,2\n', "no column 'receive_time'"),
    (','.join(plotting.RECORD_COLUMNS) + '\n', 'no data row'),
    (','.join(plotting.RECORD_COLUMNS) + '\n1.0,,fast,0,0,,,,\n', "line 2: column 'linear_x'"),
])
def test_bad_recorded_files_are_refused_with_a_reason(tmp_path, content, match):
    path = tmp_path / 'bad.csv'
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        plotting.load_recorded(path)
