"""Trial metrics against hand-computed values, and a recorded CSV round trip."""

import math

from minjerk_ros.tools import plotting
from minjerk_ros.tools.trial_metrics import error_statistics, jerk_cost, time_to_goal, \
    trial_metrics, velocity_error
from minjerk_ros.trajectory import plan
import numpy as np
import pytest


def test_velocity_error_interpolates_the_reference_at_the_robot_times():
    reference_t = np.array([0.0, 1.0, 2.0])
    reference_v = np.array([[0.0, 1.0], [1.0, 1.0], [3.0, 0.0]])
    actual_t = np.array([-0.5, 0.5, 1.5, 2.0, 2.5])
    actual_v = np.array([[9.0, 9.0], [0.25, 0.0], [1.0, 1.0], [3.0, 0.0], [9.0, 9.0]])
    t, e = velocity_error(reference_t, reference_v, actual_t, actual_v)
    # Only robot samples within the reference's span; reference at 0.5 is (0.5, 1),
    # at 1.5 it is (2, 0.5).
    np.testing.assert_array_equal(t, [0.5, 1.5, 2.0])
    np.testing.assert_allclose(e, [[0.25, 1.0], [1.0, -0.5], [0.0, 0.0]])


def test_error_statistics_by_hand():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    error = np.array([[3.0, 4.0], [0.0, 0.0], [0.0, 2.0], [6.0, 8.0], [0.0, 1.0]])
    # |e| = 5, 0, 2, 10, 1; window [0, 2] -> sqrt((25 + 0 + 4) / 3), peak 5 at 0.
    rms, peak, at = error_statistics(t, error, (0.0, 2.0))
    assert rms == pytest.approx(math.sqrt(29.0 / 3.0))
    assert (peak, at) == (5.0, 0.0)
    rms, peak, at = error_statistics(t, error, (0.0, 10.0))
    assert rms == pytest.approx(math.sqrt(130.0 / 5.0))
    assert (peak, at) == (10.0, 3.0)
    assert all(math.isnan(v) for v in error_statistics(t, error, (5.0, 6.0)))


def test_jerk_cost_of_a_quadratic_velocity_is_exact():
    # v = a t^2 -> jerk = 2 a, cost over [0, T] = 4 a^2 T; per axis, summed.
    t = np.linspace(0.0, 2.0, 201)
    v = np.column_stack([1.5 * t ** 2, -0.5 * t ** 2])
    # Second differences at the interior points: 199 steps of h = 0.01.
    expected = (4 * 1.5 ** 2 + 4 * 0.5 ** 2) * 199 * 0.01
    assert jerk_cost(t, v) == pytest.approx(expected, rel=1e-9)
    assert jerk_cost(t, v, (0.0, 1.0)) == pytest.approx((4 * 1.5 ** 2 + 4 * 0.25) * 0.99,
                                                        rel=1e-9)
    # A linear velocity has no jerk.
    assert jerk_cost(t, np.column_stack([t, 2 * t])) == pytest.approx(0.0, abs=1e-12)
    assert math.isnan(jerk_cost(t[:2], v[:2]))


def test_jerk_cost_approaches_the_plans_exact_cost():
    traj = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    t = np.linspace(-0.2, 1.5, 3401)
    assert jerk_cost(t, traj.velocity(t)) == pytest.approx(traj.cost(), rel=2e-3)


def test_time_to_goal_by_hand():
    # v jumps from 0 to 0.1 m/s between t = -0.01 and 0 (that trapezoid adds
    # 0.0005 m), so at the samples t >= 0, x = 0.0005 + 0.1 t until t = 3.5.
    t = np.round(np.arange(0, 501) * 0.01 - 1.0, 12)
    v = np.where((t >= 0.0) & (t <= 3.5), 0.1, 0.0)[:, None]
    assert time_to_goal(t, v, [0.0], [0.3005], tolerance=1e-9) == pytest.approx(3.0)
    # Within 5 mm of 0.3: first sample with x >= 0.295 is t = 2.945 -> 2.95.
    assert time_to_goal(t, v, [0.0], [0.3], tolerance=0.005) == pytest.approx(2.95)
    assert math.isnan(time_to_goal(t, v, [0.0], [1.0]))
    # Never before t = 0, even when already near the goal there.
    assert time_to_goal(t, v, [0.0], [0.0], tolerance=0.01) == 0.0
    # Two axes: the distance is Euclidean; x = y = 0.0005 + 0.1 t, goal (0.2, 0.2):
    # distance sqrt(2) (0.1995 - 0.1 t) <= 0.0015 for t >= 1.98439 -> 1.99 (per axis
    # alone, 1.98 would do).
    v2 = np.column_stack([v[:, 0], v[:, 0]])
    assert time_to_goal(t, v2, [0.0, 0.0], [0.2, 0.2], tolerance=0.0015) == pytest.approx(1.99)


def _csv(path, traj, start, lag, gain=1.0, rate=100.0, actual_rate=200.0, stamped=True):
    """Write a recording: reference from start, robot = gain * reference delayed by lag."""
    ref_t = start - 0.2 + np.arange(int(2.5 * rate)) / rate
    act_t = start - 0.2 + np.arange(int(2.5 * actual_rate)) / actual_rate + 0.0013

    def v(t):
        local = t - start
        return np.where((local < 0)[:, None], 0.0, traj.velocity(local))

    rows = []
    for t, vel in zip(ref_t, v(ref_t)):
        rows.append((t + 0.001, t if stamped else '', *vel, 0.0, '', '', '', '', '', '', '',
                     '', ''))
    for t, vel in zip(act_t, gain * v(act_t - lag)):
        rows.append((t + 0.001, '', '', '', '', '', '', '', '', t if stamped else '', *vel,
                     0.0))
    rows.sort(key=lambda r: r[0])
    with open(path, 'w') as f:
        align = 'stamp' if stamped else 'receive_time'
        f.write(f'# minjerk_record: align={align} reference=/r:x actual=/a:y\n')
        f.write(','.join(plotting.RECORD_COLUMNS + plotting.ACTUAL_COLUMNS) + '\n')
        for row in rows:
            f.write(','.join('' if v == '' else repr(float(v)) for v in row) + '\n')
    return ref_t, act_t


@pytest.mark.parametrize('stamped', [True, False])
def test_trial_metrics_of_a_recording(tmp_path, stamped):
    traj = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    start, lag = 1000.0, 0.05
    path = tmp_path / 'trial.csv'
    ref_t, act_t = _csv(path, traj, start, lag, stamped=stamped)
    rec = plotting.load_recorded(path)
    assert rec.has_actual and rec.alignment == ('stamp' if stamped else 'receive_time')
    m = trial_metrics(rec, traj)
    shift = 0.0 if stamped else 0.001
    assert m.offset == pytest.approx(start + shift, abs=1e-4)
    # Independent: e at the robot's times, the plan as the reference (linear
    # interpolation of 100 Hz samples differs from it by < 1e-3 m/s).
    local = act_t - start
    inside = (local >= 0.0) & (local <= 2.0)
    expected_e = traj.velocity(local[inside]) - traj.velocity(local[inside] - lag) * (
        (local[inside] - lag) >= 0)[:, None]
    norm = np.linalg.norm(expected_e, axis=1)
    assert m.rms_error == pytest.approx(np.sqrt(np.mean(norm ** 2)), rel=5e-3)
    assert m.peak_error == pytest.approx(norm.max(), rel=5e-3)
    # The robot's movement is the plan delayed: the same jerk cost, up to the
    # estimate's O(h) error where the jerk jumps (start and end), h = 5 ms.
    assert m.jerk_cost == pytest.approx(traj.cost(), rel=2e-2)
    assert m.plan_jerk_cost == traj.cost()
    position = traj.position(local - lag)
    near = np.linalg.norm(position - traj.goal, axis=1) <= 0.005
    assert m.time_to_goal == pytest.approx(local[np.argmax(near & (local >= 0))], abs=0.006)
    assert 'RMS |e|' in m.summary() and 'goal (within 5 mm) reached at' in m.summary()


def test_trial_metrics_needs_the_actual_stream(tmp_path):
    path = tmp_path / 'ref.csv'
    path.write_text(','.join(plotting.RECORD_COLUMNS) + '\n1.0,,0.1,0,0,,,,\n2.0,,0,0,0,,,,\n')
    with pytest.raises(ValueError, match='no actual velocity'):
        trial_metrics(plotting.load_recorded(path), plan([0.0], [0.3], 1.0))


def test_readme_loop_table_is_what_the_committed_recordings_give():
    from pathlib import Path
    import re
    repo = Path(__file__).resolve().parents[1]
    text = (repo / 'README.md').read_text()
    rows = re.findall(r'^\| (fixed|adaptive)[^|]* \| (\S+) \| (\S+) \| (\S+) \| (\S+) s \|$',
                      text, flags=re.M)
    assert [r[0] for r in rows] == ['fixed', 'adaptive']
    traj = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    assert 'plan 290.5' in text and f'{traj.cost():.1f}' == '290.5'
    for name, rms, peak, jerk, reached in rows:
        m = trial_metrics(plotting.load_recorded(repo / 'docs' / 'figures' /
                                                 f'loop_{name}.csv'), traj)
        assert (f'{m.rms_error:.3f}', f'{m.peak_error:.3f}', f'{m.jerk_cost:.0f}',
                f'{m.time_to_goal:.3f}') == (rms, peak, jerk, reached)
