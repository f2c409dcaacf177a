"""
The minjerk_admittance_sim node in-process, against its ROS-free model.

Parameters, topics, the stream against the model stepped offline, reference
type detection, bad configurations.
"""

import time

from conftest import wait_until
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, WrenchStamped
from minjerk_ros.ros.messages import stamp_nanoseconds
from minjerk_ros.tools.admittance import AdmittanceError
from minjerk_ros.tools.admittance_sim import AdmittanceSim, build_robot, PARAMETERS
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

pytestmark = pytest.mark.timeout(120)


def _stamp_ns(msg):
    return stamp_nanoseconds(msg.header.stamp)


def _plain(value):
    return list(value) if hasattr(value, '__len__') and not isinstance(value, str) else value


class SimRig:
    """An AdmittanceSim, a reference publisher and recording subscribers in one executor."""

    def __init__(self, context, spin_thread, stamped, overrides):
        self.sim = AdmittanceSim(
            context=context,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.client = rclpy.create_node('sim_test_client', context=context)
        self.stamped = stamped
        self.reference_pub = self.client.create_publisher(
            TwistStamped if stamped else Twist, 'reference_velocity', 100)
        self.received = {name: [] for name in ('velocity', 'pose', 'force', 'damping')}
        for name, msg_type, topic in (('velocity', TwistStamped, 'actual_velocity'),
                                      ('pose', PoseStamped, 'actual_pose'),
                                      ('force', WrenchStamped, 'applied_force'),
                                      ('damping', Float64MultiArray, 'damping')):
            self.client.create_subscription(msg_type, topic, self.received[name].append, 1000)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.sim)
        self.executor.add_node(self.client)
        self.thread = spin_thread(self.executor)

    def publish_reference(self, velocity, stamp_ns=0):
        twist = Twist()
        twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in velocity)
        if self.stamped:
            msg = TwistStamped()
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 10 ** 9)
            msg.twist = twist
            self.reference_pub.publish(msg)
        else:
            self.reference_pub.publish(twist)

    def close(self):
        self.thread.stop()
        self.executor.shutdown(timeout_sec=2.0)
        self.sim.destroy_node()
        self.client.destroy_node()


@pytest.fixture
def rig(ros_context, spin_thread):
    made = []

    def make(stamped=True, **overrides):
        made.append(SimRig(ros_context, spin_thread, stamped, overrides))
        return made[-1]

    yield make
    for item in made:
        item.close()


def test_parameters_have_read_only_descriptors_with_ranges(rig):
    sim = rig().sim
    for name, spec in PARAMETERS.items():
        descriptor = sim.describe_parameter(name)
        assert descriptor.read_only and descriptor.description.startswith(spec.description)
        if spec.kind == 'number':
            (fp,) = descriptor.floating_point_range
            assert (fp.from_value, fp.to_value) == spec.limits
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        assert _plain(sim.get_parameter(name).value) == default


@pytest.mark.parametrize('stamped', [True, False])
def test_stream_follows_the_model_and_starts_with_the_reference(rig, stamped):
    r = rig(stamped=stamped, rate_hz=200.0, reaction_delay=0.05, goal=[0.3, 0.0],
            via_points=[], noise_std=0.5, seed=7)
    sim = r.sim
    assert wait_until(lambda: r.reference_pub.get_subscription_count() >= 1, timeout=20.0)
    assert wait_until(lambda: sim._reference_sub is not None, timeout=20.0), \
        'reference type not detected'
    # At rest the operator holds the start: only the force noise moves the robot.
    assert wait_until(lambda: len(r.received['pose']) >= 20, timeout=20.0)
    assert all(abs(m.pose.position.x) < 5e-3 and abs(m.pose.position.y) < 5e-3
               for m in r.received['pose'][:20])
    deadline = time.monotonic() + 20.0
    # A stamp 3 ms after the simulation's 10th step (stamped), else the arrival counts.
    stamp_ns = sim._origin_ns + 10 * sim.period_ns + 3_000_000
    sent = []
    while sim.started_at is None and time.monotonic() < deadline:
        sent.append(sim.robot.time)
        r.publish_reference([0.01, 0.0, 0.0], stamp_ns)
        time.sleep(0.01)
    assert sim.started_at is not None, 'the sim never saw the reference move'
    if stamped:
        assert sim.started_at == pytest.approx(10 / 200.0 + 0.003, abs=1e-9)
    else:
        assert sent[0] <= sim.started_at <= sim.robot.time
        assert sim.started_at * 200.0 == pytest.approx(round(sim.started_at * 200.0))
    # Waited for on the receiving side (what is checked below), not on the sim's own
    # time: delivery may lag the sim's steps on a loaded machine.
    until_ns = sim._origin_ns + round((sim.started_at + 1.5) * 1e9)
    assert wait_until(lambda: all(
        r.received[name] and _stamp_ns(r.received[name][-1]) > until_ns
        for name in ('velocity', 'pose', 'force')), timeout=30.0)
    r.thread.stop()
    # Offline: the same model, the intention started at the same time from the
    # same step on (the step at which the sim saw the reference move).
    values = {name: sim.get_parameter(name).value for name in PARAMETERS}
    offline, _ = build_robot(values)
    by_step = {}
    for k in range(sim.robot.steps):
        if k == sim.started_step:
            offline.start_intention(sim.started_at)
        offline.step()
        by_step[offline.steps] = (offline.velocity.copy(), offline.position.copy(),
                                  offline.force.copy())
    origin = sim._origin_ns
    checked = 0
    for velocity, pose, force in zip(r.received['velocity'], r.received['pose'],
                                     r.received['force']):
        step, rest = divmod(_stamp_ns(velocity) - origin, sim.period_ns)
        assert rest == 0 and _stamp_ns(pose) == _stamp_ns(velocity) == _stamp_ns(force)
        assert velocity.header.frame_id == 'world'
        if step == 0:
            continue
        v, x, f = by_step[step]
        got_v = [velocity.twist.linear.x, velocity.twist.linear.y]
        got_x = [pose.pose.position.x, pose.pose.position.y]
        got_f = [force.wrench.force.x, force.wrench.force.y]
        assert got_v == pytest.approx(v, abs=1e-12)
        assert got_x == pytest.approx(x, abs=1e-12)
        assert got_f == pytest.approx(f, abs=1e-12)
        assert velocity.twist.linear.z == 0.0
        checked += 1
    assert checked > 200
    # The robot did the movement: near the goal 1.5 s after the start.
    assert [pose.pose.position.x, pose.pose.position.y] == pytest.approx([0.3, 0.0], abs=0.03)
    assert all(list(m.data) == [25.0, 25.0] for m in r.received['damping'])


def test_adaptive_damping_is_published_and_bounded(rig):
    r = rig(adaptation=True, damping=25.0, damping_min=20.0, damping_max=30.0,
            damping_rate_max=50.0, reference_type='twist', stamped=False)
    sim = r.sim
    assert wait_until(lambda: r.reference_pub.get_subscription_count() >= 1, timeout=20.0)
    deadline = time.monotonic() + 20.0
    while (sim.started_at is None or sim.robot.time < sim.started_at + 1.2) \
            and time.monotonic() < deadline:
        t = 0.0 if sim.started_at is None else sim.robot.time - sim.started_at
        r.publish_reference([0.0, 0.5 * np.sin(np.pi * min(t, 1.0)) + 1e-3, 0.0])
        time.sleep(0.01)
    assert sim.started_at is not None
    r.thread.stop()
    damping = np.array([m.data for m in r.received['damping']])
    assert damping.shape[1] == 2
    assert np.all((damping >= 20.0) & (damping <= 30.0))
    assert not np.allclose(damping, 25.0)
    dt = 1.0 / 200.0
    steps = np.diff([_stamp_ns(m) for m in r.received['velocity']]) / (dt * 1e9)
    jumps = np.abs(np.diff(damping, axis=0)).max(axis=1)
    assert np.all(jumps <= 50.0 * dt * np.maximum(steps[:len(jumps)], 1) + 1e-9)


@pytest.mark.parametrize('overrides,match', [
    ({'goal': [0.1, 0.2, 0.3, 0.4]}, 'goal=.*must have 1 to 3 coordinates'),
    ({'via_points': [0.1]}, 'via_points=\\[0.1\\]: has 1 values, not a multiple of len'),
    ({'initial_position': [0.0]}, 'initial_position=\\[0.0\\]: needs len\\(goal\\)=2'),
    ({'reference_type': 'wrench'},
     "reference_type='wrench': must be one of 'auto', 'twist', 'stamped'"),
    ({'adaptation': True, 'damping': 70.0},
     'damping=70.0: with adaptation it must lie in \\[damping_min, damping_max\\]'),
    ({'adaptation': True, 'damping_min': 70.0, 'damping': 65.0},
     'damping_min=70.0: must be <= damping_max=60.0'),
    ({'goal': 'far'}, "goal: expected a list of numbers \\(double\\[\\]\\), got 'far'"),
    ({'mass': 0.0}, 'mass=0.0 kg: must be a finite number from 0.001 to 10000.0'),
    ({'duration': 0.0}, 'duration=0.0 s: must be a finite number from 0.01 to 3600.0'),
])
def test_bad_configuration_is_refused_with_the_rule(overrides, match):
    values = {name: spec[1] for name, spec in PARAMETERS.items()}
    values.update(overrides)
    with pytest.raises(ValueError, match=match):
        build_robot(values)


def test_integers_and_empty_lists_are_accepted(rig):
    sim = rig(mass=2, via_points=[], goal=[0.0, 0.3], initial_position=[0, 0]).sim
    assert sim.robot.mass.tolist() == [2.0, 2.0]
    assert sim.intention.via_points.shape[0] == 0
    assert isinstance(AdmittanceError('x'), ValueError)
