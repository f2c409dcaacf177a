"""
minjerk_record against a live publisher: rows, stamps, SIGINT, timeout; CSV into overlay.

The publisher here is a test-local node that plays a planned movement at
100 Hz on ``reference_velocity`` / ``reference_pose``, exactly as the values
are known in advance, so the recorded CSV can be compared value by value.
"""

import contextlib
import csv
import math
import os
import random
import signal
import subprocess
import sys
import threading
import time

from conftest import wait_until
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
import minjerk_ros
from minjerk_ros.tools import plotting
from minjerk_ros.tools.plot_cli import EXAMPLES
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
# Ticks of rest a self-starting source publishes before the movement.
START_AFTER = 30
WAIT = 60.0


def _example_plan(name='1'):
    goal, vias, duration, _, _ = EXAMPLES[name]
    return plan((0.0,) * len(goal), goal, duration, vias)


class ReferenceSource(Node):
    """Publishes rest, then on start() the samples of a plan, then rest at the goal."""

    def __init__(self, traj, *, stamped=False, velocity_topic='reference_velocity',
                 pose_topic='reference_pose', start_after=None, **kwargs):
        super().__init__('reference_source', **kwargs)
        self.traj = traj
        self.stamped = stamped
        self.tick = 0
        self.start_tick = None
        # With start_after=N the source starts by itself N ticks after both its
        # publishers first saw a subscriber: in the stream's own time, so a slow
        # test thread cannot move the start toward the end of a recording.
        self.start_after = start_after
        self.matched_tick = None
        self.stopped = False
        self.published = []
        self._lock = threading.Lock()
        self.velocity_pub = self.create_publisher(
            TwistStamped if stamped else Twist, velocity_topic, 100)
        self.pose_pub = self.create_publisher(PoseStamped, pose_topic, 100)
        self.timer = self.create_timer(1.0 / RATE, self._publish)

    def start(self):
        with self._lock:
            self.start_tick = self.tick

    def stop(self):
        """Publish nothing more; return the tick of the last message published."""
        with self._lock:
            self.stopped = True
            return self.tick - 1

    def _sample(self):
        dim = self.traj.dim
        if self.start_tick is None:
            return np.zeros(3), np.r_[self.traj.start, np.zeros(3 - dim)]
        local = (self.tick - self.start_tick) / RATE
        v = self.traj.velocity(local) if local <= self.traj.duration else np.zeros(dim)
        return np.r_[v, np.zeros(3 - dim)], np.r_[self.traj.position(local), np.zeros(3 - dim)]

    def _publish(self):
        with self._lock:
            if self.stopped:
                return
            if self.start_after is not None and self.start_tick is None:
                if self.matched_tick is None and self.velocity_pub.get_subscription_count() \
                        and self.pose_pub.get_subscription_count():
                    self.matched_tick = self.tick
                if self.matched_tick is not None \
                        and self.tick >= self.matched_tick + self.start_after:
                    self.start_tick = self.tick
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
        [sys.executable, '-m', 'minjerk_ros.tools.record', *args], env=env,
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
    source = add(ReferenceSource(traj, stamped=stamped, context=context,
                                 start_after=START_AFTER, **source_kwargs))
    out = tmp_path / 'trial.csv'
    with recorder('--count', str(count), '--output', str(out),
                  *(['--stamped'] if stamped else []), *recorder_args) as proc:
        rc, _, err = finish(proc)
    assert rc == 0, err
    assert 'Traceback' not in err
    assert f'{count} rows to {out}' in err
    assert source.start_tick is not None, 'the source never saw the recorder subscribe'
    return traj, source, out


def test_records_count_rows_of_a_stamped_stream(ros, tmp_path):
    count = 300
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
    count = 300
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
    (['--count', '3', '--actual-type', 'twist'], '--actual-type goes with --actual TOPIC'),
    (['--count', '3', '--actual', ' '], '--actual needs a topic name'),
    (['--count', '3', '--actual', 'a', '--actual-type', 'wrench'], "invalid choice: 'wrench'"),
])
def test_bad_arguments_exit_2_without_traceback(args, message):
    proc = start_recorder(*args)
    rc, _, err = finish(proc)
    assert rc == 2
    assert message in err and 'minjerk_record: error:' in err
    assert 'Traceback' not in err


def _stamp_s(msg):
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _linear(msg):
    twist = msg.twist if isinstance(msg, TwistStamped) else msg
    return (twist.linear.x, twist.linear.y, twist.linear.z)


def _pose_stamps(path):
    """Return the pose stamps of the rows written so far (rows without a pose skipped)."""
    if not os.path.exists(path):
        return []
    with open(path, newline='') as f:
        return [float(r['pose_stamp']) for r in csv.DictReader(f) if r.get('pose_stamp')]


@pytest.mark.parametrize('stamped', [False, True])
def test_records_the_real_node(harness, tmp_path, stamped):
    h = harness(stamped=stamped)
    node = h.node
    values = {name: node.get_parameter(name).value
              for name in ('goal', 'via_points', 'duration', 'initial_position')}
    dim = len(values['goal'])
    vias = np.reshape(values['via_points'], (-1, dim))
    traj = plan(values['initial_position'], values['goal'], values['duration'], vias)
    out = tmp_path / 'trial.csv'
    with recorder('--duration', '120', '--output', str(out),
                  *(['--stamped'] if stamped else [])) as proc:
        # Poses arrive on their own subscription, which may match later than the
        # velocity's: start only once the file holds rows with poses at rest.
        wait_for(lambda: len(_pose_stamps(out)) >= 10, 'the first rows with a pose', proc)
        response = h.trigger('start')
        assert response.success, response.message
        start = h.started().start_ns * 1e-9
        end = start + traj.duration
        # ...and end once the file holds poses from after the movement.
        wait_for(lambda: any(p > end + 0.2 for p in _pose_stamps(out)),
                 'rows after the end of the movement', proc)
        proc.send_signal(signal.SIGINT)
        rc, _, err = finish(proc)
    assert rc == 0, err
    _, rows = read_csv(out)
    assert f'{len(rows)} rows to {out} (interrupted)' in err
    assert all(bool(r['stamp']) == stamped for r in rows)
    pose_stamps = np.array(_pose_stamps(out))
    # What this run observed: poses before the start and after the end.
    assert pose_stamps.min() < start and pose_stamps.max() > end + 0.2
    rec = plotting.load_recorded(out)
    overlay = plotting.figure_data(traj, recorded=rec).recorded
    # The file holds the moving samples: at least as many as the harness' own
    # subscriber received (a subscriber in this process, starved on a loaded
    # machine, may lose a third of them from its queue), and
    # no more than the plan has grid instants inside the movement (how many
    # the node managed to publish on a loaded machine is not for this test to say).
    assert wait_until(lambda: any(_stamp_s(p) > end + 0.2 for p in h.poses), timeout=WAIT), \
        'the harness received no pose after the movement'
    received = [_linear(msg) for _, msg in h.velocities]
    published_moving = sum(1 for v in received if any(v))
    moving = np.count_nonzero(np.any(overlay.velocity != 0.0, axis=1))
    rate = node.get_parameter('rate_hz').value
    inside = math.ceil(round(traj.duration * rate, 6)) - 1  # grid instants k / rate in (0, T)
    assert published_moving <= moving <= inside and moving > 10, (published_moving, moving)
    # Poses carry the node's sample stamps: they fall exactly on the plan, and
    # their fitted offset is the movement's start.
    np.testing.assert_allclose(overlay.position, traj.position(overlay.pose_t), atol=1e-5)
    np.testing.assert_allclose(overlay.pose_t, rec.pose_time - start, atol=1e-5)
    if stamped:
        assert overlay.offset == pytest.approx(start, abs=1e-5)
        assert overlay.velocity_rms < 1e-4
        np.testing.assert_allclose(overlay.velocity, traj.velocity(overlay.t), atol=1e-4)
    plotting.save_png(plotting.figure_data(traj, recorded=rec), tmp_path / 'trial.png')


# --- the robot's measured velocity beside the reference (--actual) ----------------------


class ActualSource(Node):
    """
    Publishes a known velocity on ``topic``: tick k has linear (k, -2k, 0.5) mm/s.

    Stamped messages carry ``STAMP_ORIGIN + offset + k / rate``; with ``limit``
    the source stops after that many messages.
    """

    def __init__(self, topic, *, stamped=True, rate=RATE, offset=0.0, limit=None, **kwargs):
        super().__init__('actual_source', **kwargs)
        self.stamped = stamped
        self.rate = rate
        self.offset = offset
        self.limit = limit
        self.tick = 0
        self.published = []
        self.pub = self.create_publisher(TwistStamped if stamped else Twist, topic, 100)
        self.timer = self.create_timer(1.0 / rate, self._publish)

    def _publish(self):
        if self.limit is not None and self.tick >= self.limit:
            return
        if not self.pub.get_subscription_count():
            return  # nobody records yet: what is published is what can be recorded
        k = self.tick
        self.tick += 1
        twist = Twist()
        twist.linear.x, twist.linear.y, twist.linear.z = 1e-3 * k, -2e-3 * k, 0.5
        stamp_s = STAMP_ORIGIN + self.offset + k / self.rate
        if self.stamped:
            msg = TwistStamped()
            msg.header.stamp.sec = int(stamp_s)
            msg.header.stamp.nanosec = int(round((stamp_s - int(stamp_s)) * 1e9))
            msg.twist = twist
        else:
            msg = twist
        self.published.append((stamp_s, twist.linear.x, twist.linear.y, twist.linear.z))
        self.pub.publish(msg)


def _rows_with(path, column):
    if not os.path.exists(path):
        return []
    with open(path, newline='') as f:
        lines = [line for line in f.read().splitlines() if not line.startswith('#')]
    return [r for r in csv.DictReader(lines) if r.get(column)]


@pytest.mark.parametrize('actual_stamped', [True, False])
def test_actual_beside_a_stamped_reference_with_known_offsets(ros, tmp_path, actual_stamped):
    context, add = ros
    ns = f'align_{int(actual_stamped)}'
    add(ReferenceSource(_example_plan('straight'), stamped=True, context=context,
                        namespace=ns, start_after=START_AFTER))
    # The robot at half the rate, its stamps 3.7 ms after the reference's grid.
    actual = add(ActualSource(f'/{ns}/measured', stamped=actual_stamped, rate=RATE / 2,
                              offset=0.0037, context=context))
    out = tmp_path / 'trial.csv'
    with recorder('--count', '200', '--stamped', '--actual', 'measured', '--output', str(out),
                  '--ros-args', '-r', f'__ns:=/{ns}') as proc:
        rc, _, err = finish(proc)
    assert rc == 0, err
    assert 'Traceback' not in err
    with open(out) as f:
        comment, columns = f.readline().strip(), f.readline().strip()
    kind = 'TwistStamped' if actual_stamped else 'Twist'
    align = 'stamp' if actual_stamped else 'receive_time'
    assert comment == (f'# minjerk_record: align={align} reference=/{ns}/reference_velocity:'
                       f'geometry_msgs/msg/TwistStamped actual=/{ns}/measured:'
                       f'geometry_msgs/msg/{kind}')
    assert tuple(columns.split(',')) == plotting.RECORD_COLUMNS + plotting.ACTUAL_COLUMNS
    reference_rows = _rows_with(out, 'linear_x')
    actual_rows = _rows_with(out, 'actual_linear_x')
    assert len(reference_rows) == 200
    assert f'200 rows and {len(actual_rows)} actual rows to {out}' in err
    # A row is one message: never both streams in one row.
    assert not any(r['actual_linear_x'] for r in reference_rows)
    assert not any(r['linear_x'] or r['stamp'] for r in actual_rows)
    # Every actual message, exactly as published, in order.
    assert len(actual_rows) >= 50
    k0 = int(round(float(actual_rows[0]['actual_linear_x']) * 1e3))
    expected = actual.published[k0:k0 + len(actual_rows)]
    got = [(float(r['actual_stamp']) if r['actual_stamp'] else None,
            float(r['actual_linear_x']), float(r['actual_linear_y']),
            float(r['actual_linear_z'])) for r in actual_rows]
    assert [g[1:] for g in got] == [e[1:] for e in expected]
    rec = plotting.load_recorded(out)
    assert rec.alignment == align and rec.has_actual
    np.testing.assert_array_equal(rec.actual_velocity, np.array([g[1:] for g in got]))
    if actual_stamped:
        # Aligned by stamp: the actual samples sit 3.7 ms after the reference's grid.
        np.testing.assert_allclose(rec.actual_time, [e[0] for e in expected], atol=1e-9)
        phase = np.mod(rec.actual_time - STAMP_ORIGIN, 1.0 / RATE)
        np.testing.assert_allclose(phase, 0.0037, atol=1e-6)
        np.testing.assert_allclose(np.mod(rec.time - STAMP_ORIGIN + 1e-4, 1.0 / RATE), 1e-4,
                                   atol=1e-6)
    else:
        # Aligned by receive time: both streams on the recorder's clock.
        assert rec.time_source == 'receive_time'
        np.testing.assert_array_equal(
            rec.actual_time, [float(r['receive_time']) for r in actual_rows])
        np.testing.assert_array_equal(
            rec.time, [float(r['receive_time']) for r in reference_rows])
        assert all(r['actual_stamp'] == '' for r in actual_rows)


def test_nothing_is_lost_when_the_actual_stream_stops_early(ros, tmp_path):
    context, add = ros
    add(ReferenceSource(_example_plan('straight'), context=context, namespace='early'))
    actual = add(ActualSource('/early/actual_velocity', limit=40, context=context))
    out = tmp_path / 'trial.csv'
    with recorder('--duration', '300', '--actual', 'actual_velocity', '--actual-type',
                  'stamped', '--output', str(out), '--ros-args', '-r', '__ns:=/early') as proc:
        wait_for(lambda: len(_rows_with(out, 'actual_linear_x')) >= 40, 'the 40 actual rows',
                 proc)
        # The reference goes on: wait for 30 more of its rows after the last actual one.
        wait_for(lambda: len(_rows_with(out, 'linear_x')) >= 30 + _reference_before_last(out),
                 'reference rows after the actual stream stopped', proc)
        proc.send_signal(signal.SIGINT)
        rc, _, err = finish(proc)
    assert rc == 0, err
    actual_rows = _rows_with(out, 'actual_linear_x')
    reference_rows = _rows_with(out, 'linear_x')
    assert f'{len(reference_rows)} rows and 40 actual rows to {out} (interrupted)' in err
    assert [(float(r['actual_stamp']), float(r['actual_linear_x'])) for r in actual_rows] == \
        [(pytest.approx(p[0], abs=1e-9), p[1]) for p in actual.published]
    rec = plotting.load_recorded(out)
    assert len(rec.actual_time) == 40 and len(rec.time) == len(reference_rows)
    assert rec.alignment == 'receive_time'


def _reference_before_last(path):
    """Return how many reference rows precede the last actual row in the file."""
    with open(path, newline='') as f:
        lines = [line for line in f.read().splitlines() if not line.startswith('#')]
    count = last = 0
    for row in csv.DictReader(lines):
        if row.get('linear_x'):
            count += 1
        elif row.get('actual_linear_x'):
            last = count
    return last


def test_nothing_is_lost_when_the_reference_stops_early(ros, tmp_path):
    context, add = ros
    source = add(ReferenceSource(_example_plan('straight'), stamped=True, context=context,
                                 namespace='ref'))
    add(ActualSource('/ref/actual_velocity', context=context))
    out = tmp_path / 'trial.csv'

    def last_reference_stamp():
        rows = _rows_with(out, 'stamp')
        return float(rows[-1]['stamp']) if rows else None

    with recorder('--count', '1000', '--stamped', '--actual', 'actual_velocity',
                  '--output', str(out), '--ros-args', '-r', '__ns:=/ref') as proc:
        wait_for(lambda: len(_rows_with(out, 'linear_x')) >= 20, 'reference rows', proc)
        last_tick = source.stop()
        last_stamp = STAMP_ORIGIN + last_tick / RATE
        wait_for(lambda: last_reference_stamp() is not None
                 and abs(last_reference_stamp() - last_stamp) < 1e-6,
                 'the last reference message', proc)
        after = len(_rows_with(out, 'actual_linear_x'))
        wait_for(lambda: len(_rows_with(out, 'actual_linear_x')) >= after + 30,
                 'actual rows after the reference stopped', proc)
        proc.send_signal(signal.SIGINT)
        rc, _, err = finish(proc)
    assert rc == 0, err
    reference_rows = _rows_with(out, 'linear_x')
    ticks = [round((float(r['stamp']) - STAMP_ORIGIN) * RATE) for r in reference_rows]
    # Every reference message from the first recorded to the last published.
    assert ticks == list(range(ticks[0], last_tick + 1))
    actual_rows = _rows_with(out, 'actual_linear_x')
    assert f'{len(ticks)} rows and {len(actual_rows)} actual rows to {out} (interrupted)' \
        in err


def test_actual_topic_without_a_publisher_times_out(tmp_path):
    out = tmp_path / 'trial.csv'
    proc = start_recorder('--count', '5', '--timeout', '1', '--actual', 'nobody',
                          '--output', str(out), '--ros-args', '-r', '__ns:=/lonely')
    rc, _, err = finish(proc)
    assert rc == 1
    assert 'no publisher of /lonely/nobody for 1 s (or give --actual-type)' in err
    assert 'Traceback' not in err
    with open(out) as f:
        assert f.readline().startswith('# minjerk_record: align=receive_time')
    assert data_rows(out) == [] or all(not line or line.startswith('receive_time')
                                       for line in data_rows(out))
