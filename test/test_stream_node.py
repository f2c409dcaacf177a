"""
The stream node as an ordinary ROS component: visible, standalone, healthy on /diagnostics.

``minjerk_stream`` is run as installed (what ``ros2 run minjerk_ros
minjerk_stream`` starts) and fed a ``MultiDOFJointTrajectory`` by this test,
as another planner would; ``minjerk_node`` is checked to start its own,
visible, with the ROS arguments it was given.
"""

import subprocess

from conftest import call_future, PACKAGE, wait_until
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, TwistStamped
from minjerk_ros.planning.timegrid import on_nanosecond_grid
from minjerk_ros.ros.messages import plan_message, trajectory_from_message
from minjerk_ros.trajectory import plan
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from reliability_support import linear, position, stamp_ns
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

pytestmark = pytest.mark.timeout(120)

LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Stream:
    """The installed minjerk_stream in a subprocess, and a client node here."""

    def __init__(self, installed, context, spin_thread, tmp_path, *ros_args):
        executable = installed.prefix / 'lib' / PACKAGE / 'minjerk_stream'
        self.log = tmp_path / 'minjerk_stream.stderr'
        with open(self.log, 'w') as stderr:
            self.process = subprocess.Popen(
                [str(executable), '--ros-args', '-p', 'stream_priority:=0', *ros_args],
                env=installed.env,
                stdout=subprocess.DEVNULL, stderr=stderr)
        self.node = rclpy.create_node('stream_test_client', context=context)
        self.velocities, self.poses, self.active, self.diagnostics = [], [], [], []
        self.node.create_subscription(TwistStamped, 'reference_velocity',
                                      self.velocities.append, 1000)
        self.node.create_subscription(PoseStamped, 'reference_pose', self.poses.append, 1000)
        self.node.create_subscription(MultiDOFJointTrajectory, 'minjerk_stream/active_plan',
                                      self.active.append, LATCHED)
        self.node.create_subscription(DiagnosticArray, '/diagnostics',
                                      self.diagnostics.append, 10)
        self.plans = self.node.create_publisher(
            MultiDOFJointTrajectory, '/other_planner/trajectory',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        self.stop = self.node.create_client(Trigger, 'minjerk_stream/stop')
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.spinner = spin_thread(self.executor)
        assert wait_until(lambda: self.active, 30.0), self.log.read_text()

    def close(self):
        self.spinner.stop()
        self.executor.shutdown(timeout_sec=2.0)
        self.node.destroy_node()
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10.0)


@pytest.fixture
def stream(installed, ros_context, spin_thread, tmp_path):
    made = []

    def start(*ros_args):
        made.append(Stream(installed, ros_context, spin_thread, tmp_path, *ros_args))
        return made[-1]

    yield start
    for item in made:
        item.close()


def test_minjerk_stream_alone_runs_a_trajectory_from_another_planner_exactly(stream):
    s = stream('-r', 'plan:=/other_planner/trajectory', '-p', 'stamped:=true',
               '-p', 'rate_hz:=200.0', '-p', 'initial_position:=[0.0, 0.0]',
               '-p', 'max_velocity:=0.0', '-p', 'max_acceleration:=0.0')
    assert wait_until(lambda: s.plans.get_subscription_count() > 0, 20.0)
    trajectory = on_nanosecond_grid(plan([0.0, 0.0], [0.2, 0.1], 0.5, [[0.15, -0.05]]))
    msg = plan_message(trajectory, 'world', 0)  # stamp zero: from the next sample on
    s.plans.publish(msg)
    assert wait_until(lambda: len(s.active) >= 2 and len(s.active[-1].points) == 3, 20.0)
    start_ns = stamp_ns(s.active[-1])
    assert s.active[-1].points == msg.points
    # Exactly the quintic Hermite curve through the points' p, v, a, from the start.
    curve = trajectory_from_message(msg)
    end_ns = start_ns + 500_000_000
    assert wait_until(lambda: s.velocities and stamp_ns(s.velocities[-1]) > end_ns, 20.0)
    samples = [m for m in s.velocities if start_ns <= stamp_ns(m) <= end_ns]
    # On the plan's grid from its start (a starved loop skips instants, never shifts).
    assert samples and all((stamp_ns(m) - start_ns) % 5_000_000 == 0 for m in samples)
    for m in samples:
        t = (stamp_ns(m) - start_ns) * 1e-9
        np.testing.assert_array_equal(linear(m)[:2], curve.velocity(t))
    pose = [p for p in s.poses if stamp_ns(p) == end_ns]
    assert pose and np.array_equal(position(pose[0])[:2], [0.2, 0.1])
    # A plan that does not continue the reference (it starts moving) is refused; the
    # reference stays.
    jump = plan_message(on_nanosecond_grid(plan([0.2, 0.1], [0.0, 0.0], 1.0,
                                                start_velocity=[0.1, 0.0])), 'world', 0)
    count = len(s.active)
    s.plans.publish(jump)
    assert wait_until(lambda: len(s.active) > count, 20.0)
    assert s.active[-1].points == s.active[count - 1].points
    assert 'plan refused' in s.log.read_text()
    # Its own ~/stop at rest.
    assert s.stop.wait_for_service(timeout_sec=20.0)
    reply = call_future(s.stop.call_async(Trigger.Request()))
    assert reply.message == 'already at rest at [0.2, 0.1] m', reply.message
    # A plan stamped before that stop (sent before it, arriving after it) never runs.
    late = plan_message(on_nanosecond_grid(plan([0.2, 0.1], [0.0, 0.0], 0.5)), 'world',
                        start_ns)
    count = len(s.active)
    s.plans.publish(late)
    assert wait_until(lambda: len(s.active) > count, 20.0)
    assert s.active[-1].points == s.active[count - 1].points
    assert wait_until(lambda: 'before the last stop' in s.log.read_text(), 20.0)


def test_a_stop_that_cannot_be_planned_rests_at_once_and_the_stream_goes_on(stream):
    # No stop within max_acceleration=1e-300 lasts an hour or less: the stop rests at
    # once, says why, and the stream keeps publishing.
    s = stream('-r', 'plan:=/other_planner/trajectory', '-p', 'stamped:=true',
               '-p', 'initial_position:=[0.0]', '-p', 'publish_when_idle:=true',
               '-p', 'max_velocity:=0.0', '-p', 'max_acceleration:=1e-300')
    assert wait_until(lambda: s.plans.get_subscription_count() > 0, 20.0)
    s.plans.publish(plan_message(on_nanosecond_grid(plan([0.0], [1.0], 30.0)), 'world', 0))
    assert wait_until(lambda: len(s.active) >= 2 and s.active[-1].points, 20.0)
    assert wait_until(lambda: s.velocities and linear(s.velocities[-1])[0] > 0.0, 20.0)
    assert s.stop.wait_for_service(timeout_sec=20.0)
    reply = call_future(s.stop.call_async(Trigger.Request()))
    assert reply.success and reply.message.startswith('stopped at'), reply.message
    log = s.log.read_text()
    assert 'no stop trajectory (no stop from' in log and 'raise max_acceleration' in log, log
    count = len(s.velocities)
    assert wait_until(lambda: len(s.velocities) > count + 10, 20.0), s.log.read_text()
    assert s.process.poll() is None
    assert linear(s.velocities[-1])[0] == 0.0


def test_minjerk_stream_reports_its_health_on_diagnostics(stream):
    s = stream('-p', 'stream_priority:=0')
    assert wait_until(lambda: any(
        status.hardware_id == '/minjerk_stream' for array in s.diagnostics
        for status in array.status), 20.0)
    status = [status for array in s.diagnostics for status in array.status
              if status.hardware_id == '/minjerk_stream'][-1]
    values = {item.key: item.value for item in status.values}
    assert set(values) >= {'rate_hz', 'achieved_rate_hz', 'samples', 'samples_late',
                           'samples_skipped', 'largest_gap_s', 'scheduling', 'plan'}
    assert values['rate_hz'] == '100.0' and values['plan'] == 'at rest'
    assert status.level in (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR)
    assert status.message


def test_minjerk_node_starts_a_visible_stream_node_with_its_arguments(
        installed, ros_context, tmp_path):
    executable = installed.prefix / 'lib' / PACKAGE / 'minjerk_node'
    log = tmp_path / 'minjerk_node.stderr'
    with open(log, 'w') as stderr:
        process = subprocess.Popen(
            [str(executable), '--ros-args', '-r', '__ns:=/arm',
             '-r', 'reference_velocity:=velocity_reference',
             '--log-level', 'arm.minjerk_stream:=debug', '--enclave', '/arm/minjerk'],
            env=installed.env, stdout=subprocess.DEVNULL, stderr=stderr)
    node = rclpy.create_node('visibility_test', context=ros_context)
    try:
        def names():
            return set(node.get_node_names_and_namespaces())

        assert wait_until(lambda: {('minjerk_stream', '/arm'), ('minjerk', '/arm')} <= names(),
                          20.0), names()

        def endpoints():
            return (dict(node.get_publisher_names_and_types_by_node('minjerk_stream', '/arm')),
                    dict(node.get_subscriber_names_and_types_by_node('minjerk_stream', '/arm')),
                    dict(node.get_service_names_and_types_by_node('minjerk_stream', '/arm')))

        assert wait_until(lambda: '/arm/minjerk/plan' in endpoints()[1] and
                          '/arm/minjerk_stream/stop' in endpoints()[2], 20.0), endpoints()
        publishers, subscriptions, services = endpoints()
        assert publishers['/arm/velocity_reference'] == ['geometry_msgs/msg/Twist']
        assert publishers['/arm/reference_pose'] == ['geometry_msgs/msg/PoseStamped']
        assert '/diagnostics' in publishers and '/arm/minjerk_stream/active_plan' in publishers
        assert subscriptions['/arm/minjerk/plan'] == \
            ['trajectory_msgs/msg/MultiDOFJointTrajectory']
        assert '/arm/minjerk_stream/get_parameters' in services
        # --log-level reached it: its own debug line is printed, the planner's are not.
        assert wait_until(lambda: any('[DEBUG]' in line and '[arm.minjerk_stream]' in line
                                      for line in log.read_text().splitlines()), 20.0), \
            log.read_text()
        assert not any('[DEBUG]' in line and '[arm.minjerk]' in line
                       for line in log.read_text().splitlines())
        # --enclave reached it (the SROS2 enclave both nodes announce in the graph; with
        # security off nothing is enforced, so no keystore is needed to see it).
        enclaves = {(name, namespace): enclave for name, namespace, enclave in
                    node.get_node_names_and_namespaces_with_enclaves()}
        assert enclaves[('minjerk', '/arm')] == '/arm/minjerk', enclaves
        assert enclaves[('minjerk_stream', '/arm')] == '/arm/minjerk', enclaves
    finally:
        node.destroy_node()
        process.terminate()
        process.wait(timeout=20.0)


def test_a_plan_written_before_a_stop_never_runs_after_it(ros_context):
    # The stream node in this process, its callbacks called directly: a plan written
    # (the middleware's source timestamp) before the last stop was carried out is
    # refused even when stamped 0 (on receipt), as if it had been on its way meanwhile;
    # the same plan written after the stop runs.
    import time
    from minjerk_ros.motion.reference import Movement, Rest
    from minjerk_ros.ros.stream_node import StreamNode
    node = StreamNode('stream_under_test', context=ros_context)
    try:
        msg = plan_message(on_nanosecond_grid(plan([0.0, 0.0], [0.2, 0.1], 1.0)), 'world', 0)
        written_before = time.time_ns()
        outcome, how = node.stop()  # at rest: nothing to stop, but a stop all the same
        assert how.startswith('already at rest'), how
        node._on_plan(msg, {'source_timestamp': written_before})
        assert isinstance(node.reference.state, Rest)
        node._on_plan(msg, {'source_timestamp': time.time_ns()})
        assert isinstance(node.reference.state, Movement)
        assert node.reference.state.trajectory.goal.tolist() == [0.2, 0.1]
    finally:
        node.destroy_node()
