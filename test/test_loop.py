"""
The whole loop through real processes: installed node, virtual robots, recorders, plot.

``python -m minjerk_ros.tools.loop`` runs against the colcon-installed package (the
``installed`` fixture) on this test session's DDS domain. The fixed-damping
trial is then replayed offline with :class:`minjerk_ros.tools.admittance.VirtualRobot`
from what the sim logged (its clock origin, the step and time at which the
operator started): every recorded robot sample must equal the model's.
"""

import os
import re
import signal
import subprocess
import sys
import time

from conftest import PACKAGE
from matplotlib import image as mpimg
from minjerk_ros.tools import plotting
from minjerk_ros.tools.admittance_sim import build_robot, PARAMETERS
from minjerk_ros.tools.loop import ADAPTATION, DURATION, GOAL, ROBOT, VIA
from minjerk_ros.tools.trial_metrics import trial_metrics
from minjerk_ros.trajectory import plan
import numpy as np
import pytest

pytestmark = pytest.mark.timeout(240)

# The start as the sim took it: at the sample's stamp, or on its arrival when the
# stamp is ahead of a sim running late (a loaded machine).
SKIP = re.compile(r'steps late at step (\d+); skipping (\d+) of them')
START = re.compile(r'(?:at its stamp|on arrival), simulation time (\S+) s, from step (\d+) '
                   r'\(step 0 at clock time (\d+) ns\)')


def _sim_values(adaptive):
    values = {name: spec[1] for name, spec in PARAMETERS.items()}
    values.update(ROBOT, goal=list(GOAL), via_points=list(VIA), duration=DURATION,
                  adaptation=adaptive)
    if adaptive:
        values.update(ADAPTATION)
    return values


def test_make_loop_runs_both_trials_through_real_processes(installed, tmp_path):
    out = tmp_path / 'loop'
    result = subprocess.run(
        [sys.executable, '-m', 'minjerk_ros.tools.loop', '--output', str(out), '--timeout', '40',
         '--domain-id', os.environ['ROS_DOMAIN_ID']],
        env=installed.env, cwd=installed.workspace, capture_output=True, text=True,
        timeout=200)
    assert result.returncode == 0, result.stdout + result.stderr
    assert 'Traceback' not in result.stdout + result.stderr
    ended = re.search(r'processes ended: (.*)', result.stdout).group(1)
    assert sorted(ended.split(', ')) == sorted(
        f'{name} 0' for name in ('minjerk_node', 'admittance_sim_fixed',
                                 'admittance_sim_adaptive', 'minjerk_record_fixed',
                                 'minjerk_record_adaptive'))
    traj = plan([0.0, 0.0], GOAL, DURATION, [VIA])
    png = out / 'loop.png'
    assert mpimg.imread(png).shape[:2] == (round(plotting.TRIAL_FIGSIZE[1] * plotting.DPI),
                                           round(plotting.TRIAL_FIGSIZE[0] * plotting.DPI))
    for name in ('fixed', 'adaptive'):
        rec = plotting.load_recorded(out / f'{name}.csv')
        assert rec.alignment == 'stamp' and rec.has_actual
        metrics = trial_metrics(rec, traj)
        # The numbers printed are those of the recording.
        assert f'{out / name}.csv: ' in result.stdout
        assert metrics.summary() in result.stdout
        # The reference recorded is the plan at the node's stamps.
        t = rec.time - metrics.offset
        np.testing.assert_allclose(rec.velocity[:, :2], traj.velocity(t), atol=1e-4)
        # How well the robot tracks depends on the CPU the sims got; what they
        # computed is checked below, by replaying the fixed trial.

    # Replay the fixed trial offline: the same model, started where the sim logged.
    log = (out / 'admittance_sim_fixed.log').read_text()
    start = START.search(log)
    assert start, log
    started_at, started_step, origin_ns = start.groups()
    started_at, started_step, origin_ns = float(started_at), int(started_step), int(origin_ns)
    robot, _ = build_robot(_sim_values(False))
    period_ns = int(round(1e9 / ROBOT['rate_hz']))
    rec = plotting.load_recorded(out / 'fixed.csv')
    # A sim more than MAX_CATCH_UP late skips clock time (logged): step s is stamped
    # origin + (s + the periods skipped before it) periods. The origin logged at the
    # start already has the skips before the start in it.
    skips = [(log[:found.start()].count('reference started moving') == 0, int(at), int(count))
             for found in SKIP.finditer(log) for at, count in [found.groups()]]
    origin_ns -= period_ns * sum(count for before, _, count in skips if before)
    offsets = np.round((rec.actual_time * 1e9 - origin_ns) / period_ns).astype(int)
    steps, skipped = offsets.copy(), 0
    for _, at, count in skips:
        skipped += count
        steps[offsets > at + skipped] -= count
    # Stamps are on the sim's grid (to the float precision of seconds in the CSV).
    np.testing.assert_allclose(origin_ns * 1e-9 + offsets * period_ns * 1e-9,
                               rec.actual_time, atol=1e-6)
    assert np.all(np.diff(steps) > 0) and steps.min() >= 0
    expected = {}
    for k in range(steps.max()):
        if k == started_step:
            robot.start_intention(started_at)
        robot.step()
        expected[robot.steps] = robot.velocity.copy()
    moving = 0
    for step, velocity in zip(steps, rec.actual_velocity):
        if step == 0:
            continue
        np.testing.assert_allclose(velocity[:2], expected[step], atol=1e-12)
        moving += bool(np.any(np.abs(velocity) > 0.05))
    assert moving > 100


def _sim_process(installed, tmp_path, *ros_args):
    executable = installed.prefix / 'lib' / PACKAGE / 'minjerk_admittance_sim'
    stderr = open(tmp_path / 'sim.log', 'w')
    proc = subprocess.Popen([str(executable), '--ros-args', *ros_args], env=installed.env,
                            stdout=subprocess.DEVNULL, stderr=stderr)
    return proc, stderr


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_installed_sim_ends_cleanly_on_a_signal(installed, tmp_path, sig):
    proc, stderr = _sim_process(installed, tmp_path, '-r', '__ns:=/signal_test')
    try:
        deadline = time.monotonic() + 30.0
        while 'virtual admittance robot' not in (tmp_path / 'sim.log').read_text():
            assert proc.poll() is None, (tmp_path / 'sim.log').read_text()
            assert time.monotonic() < deadline, 'the sim did not come up within 30 s'
            time.sleep(0.05)
        proc.send_signal(sig)
        assert proc.wait(timeout=15.0) == 0, (tmp_path / 'sim.log').read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        stderr.close()
    text = (tmp_path / 'sim.log').read_text()
    assert 'Traceback' not in text
    assert '/signal_test/actual_velocity' in text


def test_installed_sim_refuses_a_bad_configuration(installed, tmp_path):
    proc, stderr = _sim_process(installed, tmp_path, '-p', 'via_points:=[0.1]')
    try:
        assert proc.wait(timeout=30.0) == 1
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        stderr.close()
    text = (tmp_path / 'sim.log').read_text()
    assert 'invalid configuration: via_points=[0.1]: has 1 values, not a multiple of ' \
        'len(goal)=2' in text
    assert 'Traceback' not in text
