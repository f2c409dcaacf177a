"""
minjerk_record against a live publisher: rows, stamps, SIGINT, timeout; CSV into overlay.

The publisher here is a test-local node that plays a planned movement at
100 Hz on ``reference_velocity`` / ``reference_pose``, exactly as the values
are known in advance, so the recorded CSV can be compared value by value.
"""

import contextlib
import csv
import os
import random
import signal
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
import minjerk_ros
from minjerk_ros import plotting
from minjerk_ros.plot_cli import EXAMPLES
from minjerk_ros.trajectory import plan
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

# DDS isolation when run without the shared conftest (which sets these first).
os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

PACKAGE_ROOT = os.path.dirname(os.path.dirname(os.path.abspath(minjerk_ros.__file__)))
RATE = 100.0
STAMP_ORIGIN = 5000.0
WAIT = 60.0


def _example_plan(name='1'):
    goal, vias, duration, _, _ = EXAMPLES[name]
    return plan((0.0,) * len(goal), goal, duration, vias)


class ReferenceSource(Node):
    """Publishes rest, then on start() the samples of a plan, then rest at the goal."""

    def __init__(self, traj, *, stamped=False, velocity_topic='reference_velocity',
                 pose_topic='reference_pose', **kwargs):
        super().__init__('reference_source', **kwargs)
        self.traj = traj
        self.stamped = stamped
        self.tick = 0
        self.start_tick = None
        self.published = []
        self._lock = threading.Lock()
        self.velocity_pub = self.create_publisher(
            TwistStamped if stamped else Twist, velocity_topic, 100)
        self.pose_pub = self.create_publisher(PoseStamped, pose_topic, 100)
        self.timer = self.create_timer(1.0 / RATE, self._publish)

    def start(self):
        with self._lock:
            self.start_tick = self.tick

    def _sample(self):
        dim = self.traj.dim
        if self.start_tick is None:
            return np.zeros(3), np.r_[self.traj.start, np.zeros(3 - dim)]
        local = (self.tick - self.start_tick) / RATE
        v = self.traj.velocity(local) if local <= self.traj.duration else np.zeros(dim)
        return np.r_[v, np.zeros(3 - dim)], np.r_[self.traj.position(local), np.zeros(3 - dim)]

    def _publish(self):
        with self._lock:
            velocity, position = self._sample()
            stamp_s = STAMP_ORIGIN + self.tick / RATE
            self.tick += 1
        sec = int(stamp_s)
        nanosec = int(round((stamp_s - sec) * 1e9))
        twist = Twist()
        twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in velocity)
        if self.stamped:
            msg = TwistStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
            msg.header.frame_id = 'world'
            msg.twist = twist
        else:
            msg = twist
        pose = PoseStamped()
        pose.header.stamp.sec, pose.header.stamp.nanosec = sec, nanosec
        pose.header.frame_id = 'world'
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (
            float(p) for p in position)
        pose.pose.orientation.w = 1.0
        self.published.append(tuple(float(v) for v in velocity))
        self.velocity_pub.publish(msg)
        self.pose_pub.publish(pose)


@pytest.fixture
def ros():
    """Own context and an executor spun in a thread; always cleaned up."""
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    nodes = []
    stop = threading.Event()

    def spin():
        while not stop.is_set() and context.ok():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)

    def add(node):
        nodes.append(node)
        executor.add_node(node)
        if not thread.is_alive():
            thread.start()
        return node

    try:
        yield context, add
    finally:
        stop.set()
        thread.join(timeout=10.0)
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown(timeout_sec=5.0)
        rclpy.try_shutdown(context=context)


@contextlib.contextmanager
def recorder(*args):
    """Run minjerk_record with ``args``; killed on the way out if still running."""
    proc = start_recorder(*args)
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def start_recorder(*args):
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (PACKAGE_ROOT, env.get('PYTHONPATH')) if p)
    return subprocess.Popen(
        [sys.executable, '-m', 'minjerk_ros.record', *args], env=env,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for(condition, what, proc=None, timeout=WAIT):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f'recorder exited ({proc.returncode}) before {what}:\n{err}')
        time.sleep(0.02)
    pytest.fail(f'timed out after {timeout} s waiting for {what}')


def data_rows(path):
    if not os.path.exists(path):
        return []
    with open(path, newline='') as f:
        lines = f.read().splitlines()
    return [line for line in lines[1:] if line]


def finish(proc, timeout=WAIT):
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f'recorder did not exit within {timeout} s:\n{err}')
    return proc.returncode, out, err


def read_csv(path):
    with open(path, newline='') as f:
        reader = csv.DictReader(f)
        return reader.fieldnames, list(reader)


def _record_movement(ros, tmp_path, *, stamped, count, source_kwargs, recorder_args):
    context, add = ros
    traj = _example_plan('1')
    source = add(ReferenceSource(traj, stamped=stamped, context=context, **source_kwargs))
    out = tmp_path / 'trial.csv'
    with recorder('--count', str(count), '--output', str(out),
                  *(['--stamped'] if stamped else []), *recorder_args) as proc:
        wait_for(lambda: source.velocity_pub.get_subscription_count() >= 1
                 and source.pose_pub.get_subscription_count() >= 1,
                 'the recorder to subscribe', proc)
        wait_for(lambda: len(data_rows(out)) >= 10, 'the first rows', proc)
        source.start()
        rc, _, err = finish(proc)
    assert rc == 0, err
    assert 'Traceback' not in err
    assert f'{count} rows to {out}' in err
    return traj, source, out


def test_records_count_rows_of_a_stamped_stream(ros, tmp_path):
    count = 220
    traj, source, out = _record_movement(
        ros, tmp_path, stamped=True, count=count,
        source_kwargs={'velocity_topic': '/robot/ref_vel', 'pose_topic': '/robot/ref_pose'},
        recorder_args=['--ros-args', '-r', 'reference_velocity:=/robot/ref_vel',
                       '-r', 'reference_pose:=/robot/ref_pose'])
    fields, rows = read_csv(out)
    assert tuple(fields) == plotting.RECORD_COLUMNS
    assert len(rows) == count
    stamps = np.array([float(r['stamp']) for r in rows])
    assert np.all(np.diff(stamps) > 0)
    np.testing.assert_allclose(np.diff(stamps), 1.0 / RATE, atol=1e-6)
    # Values exactly as published, in order (the tick of each row from its stamp).
    ticks = np.round((stamps - STAMP_ORIGIN) * RATE).astype(int)
    for row, tick in zip(rows, ticks):
        expected = source.published[tick]
        assert (float(row['linear_x']), float(row['linear_y']), float(row['linear_z'])) \
            == expected
    # Round trip into the overlay: the fit finds the movement's start stamp.
    data = plotting.figure_data(traj, recorded=plotting.load_recorded(out))
    overlay = data.recorded
    assert overlay.offset == pytest.approx(STAMP_ORIGIN + source.start_tick / RATE, abs=1e-5)
    assert overlay.velocity_rms < 1e-5
    inside = (overlay.t > -1e-4) & (overlay.t < traj.duration + 1e-4)
    assert np.count_nonzero(inside) == round(traj.duration * RATE) + 1
    np.testing.assert_allclose(overlay.velocity, traj.velocity(overlay.t), atol=1e-5)
    assert len(overlay.pose_t) > 100
    np.testing.assert_allclose(overlay.position, traj.position(overlay.pose_t), atol=1e-5)


def test_records_a_plain_twist_stream_in_a_namespace(ros, tmp_path):
    count = 200
    context, _ = ros
    traj, source, out = _record_movement(
        ros, tmp_path, stamped=False, count=count,
        source_kwargs={'namespace': 'trial'},
        recorder_args=['--ros-args', '-r', '__ns:=/trial'])
    fields, rows = read_csv(out)
    assert len(rows) == count
    assert all(r['stamp'] == '' for r in rows)
    receive = np.array([float(r['receive_time']) for r in rows])
    assert np.all(np.diff(receive) >= 0)
    recorded = [(float(r['linear_x']), float(r['linear_y']), float(r['linear_z']))
                for r in rows]
    moving = [v for v in recorded if any(v)]
    published_moving = [v for v in source.published if any(v)]
    assert moving == published_moving and len(moving) == round(traj.duration * RATE) - 1
    assert any(r['pose_stamp'] for r in rows)
    rec = plotting.load_recorded(out)
    assert rec.time_source == 'receive_time'
    data = plotting.figure_data(traj, recorded=rec)
    np.testing.assert_array_equal(data.recorded.velocity, np.array(recorded)[:, :2])
    assert np.isfinite(data.recorded.velocity_rms)
    plotting.save_png(data, tmp_path / 'overlay.png')
    assert (tmp_path / 'overlay.png').read_bytes()[:4] == b'\x89PNG'


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_signal_ends_cleanly_and_keeps_the_rows(ros, tmp_path, sig):
    context, add = ros
    add(ReferenceSource(_example_plan('straight'), context=context, namespace='sigint'))
    out = tmp_path / 'trial.csv'
    with recorder('--duration', '300', '--output', str(out),
                  '--ros-args', '-r', '__ns:=/sigint') as proc:
        wait_for(lambda: len(data_rows(out)) >= 5, 'the first rows', proc)
        proc.send_signal(sig)
        rc, _, err = finish(proc)
    assert rc == 0, err
    assert 'Traceback' not in err
    rows = data_rows(out)
    assert f'{len(rows)} rows to {out} (interrupted)' in err
    assert len(plotting.load_recorded(out).time) == len(rows)


def test_no_stream_times_out_with_status_1(tmp_path):
    out = tmp_path / 'trial.csv'
    proc = start_recorder('--count', '5', '--timeout', '1', '--output', str(out),
                          '--ros-args', '-r', '__ns:=/nobody_publishes_here')
    rc, _, err = finish(proc)
    assert rc == 1
    assert 'no reference_velocity message for 1 s' in err
    assert 'Traceback' not in err
    assert data_rows(out) == []


@pytest.mark.parametrize('args,message', [
    ([], 'give --count N and/or --duration S'),
    (['--count', '0'], '--count must be >= 1'),
    (['--count', 'many'], "invalid int value: 'many'"),
    (['--duration', '-1'], '--duration must be a finite number >= 0'),
    (['--duration', 'nan'], '--duration must be a finite number >= 0'),
    (['--count', '3', '--timeout', 'inf'], '--timeout must be a finite number >= 0'),
])
def test_bad_arguments_exit_2_without_traceback(args, message):
    proc = start_recorder(*args)
    rc, _, err = finish(proc)
    assert rc == 2
    assert message in err and 'minjerk_record: error:' in err
    assert 'Traceback' not in err


@pytest.mark.parametrize('stamped', [False, True])
def test_records_the_real_node(harness, tmp_path, stamped):
    h = harness(stamped=stamped)
    node = h.node
    values = {name: node.get_parameter(name).value
              for name in ('goal', 'via_points', 'duration', 'initial_position')}
    dim = len(values['goal'])
    vias = np.reshape(values['via_points'], (-1, dim))
    traj = plan(values['initial_position'], values['goal'], values['duration'], vias)
    count = 200
    out = tmp_path / 'trial.csv'
    with recorder('--count', str(count), '--output', str(out),
                  *(['--stamped'] if stamped else [])) as proc:
        # The harness' own client is one subscriber already; wait for the recorder too.
        wait_for(lambda: node.count_subscribers('/reference_velocity') >= 2
                 and node.count_subscribers('/reference_pose') >= 2,
                 'the recorder to subscribe', proc)
        wait_for(lambda: len(data_rows(out)) >= 10, 'the first rows', proc)
        response = h.trigger('start')
        assert response.success, response.message
        start_ns = node.running_motion.start_ns
        rc, _, err = finish(proc)
    assert rc == 0, err
    assert f'{count} rows to {out}' in err
    _, rows = read_csv(out)
    assert len(rows) == count
    assert all(bool(r['stamp']) == stamped for r in rows)
    rec = plotting.load_recorded(out)
    overlay = plotting.figure_data(traj, recorded=rec).recorded
    moving = np.any(overlay.velocity != 0.0, axis=1)
    assert np.count_nonzero(moving) >= 0.9 * traj.duration * RATE
    # Poses carry the node's sample stamps: they fall exactly on the plan.
    np.testing.assert_allclose(overlay.position, traj.position(overlay.pose_t), atol=1e-5)
    assert overlay.pose_t.min() < 0.0 < traj.duration < overlay.pose_t.max()
    if stamped:
        assert overlay.offset == pytest.approx(start_ns * 1e-9, abs=1e-5)
        assert overlay.velocity_rms < 1e-4
        np.testing.assert_allclose(overlay.velocity, traj.velocity(overlay.t), atol=1e-4)
    plotting.save_png(plotting.figure_data(traj, recorded=rec), tmp_path / 'trial.png')
