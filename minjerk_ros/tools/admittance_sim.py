"""
``minjerk_admittance_sim``: a virtual admittance robot guided by a simulated operator.

The ROS adapter around :mod:`minjerk_ros.tools.admittance` (the dynamics, the
operator and the damping adaptation live there, without ROS). The robot
``M dv/dt + D v = F`` (1 to 3 axes) is stepped exactly at ``rate_hz`` on the
node clock. The operator intends the minimum-jerk movement given by this
node's own ``goal``, ``via_points`` and ``duration`` from ``initial_position``
(``trajectory.plan``, the same parameters as the minjerk node's), and starts
it with the first ``reference_velocity`` message that moves: the reference is
the controller's model of the person's intention, and its start is the cue
both react to. A ``TwistStamped`` starts the intention at its stamp (when
that lies within this simulation's time, so transport delays do not shift the
trial), a ``Twist`` on arrival. The operator never reads the reference; the node uses it only
for the velocity error ``e = v_ref - v`` that drives the optional damping
adaptation. One movement per run: later starts of the reference only feed
the error.

Topics (relative names): subscribes ``reference_velocity`` (Twist or
TwistStamped: ``reference_type``, or detected from its publishers);
publishes ``actual_velocity`` (``geometry_msgs/msg/TwistStamped``),
``actual_pose`` (``PoseStamped``), ``applied_force`` (``WrenchStamped``, the
operator's force over the last step) and ``damping``
(``std_msgs/msg/Float64MultiArray``, N s/m per axis), once per step, stamped
with the simulation time of the state (every step, also when a late timer
makes several steps due at once).
"""

import sys

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped, WrenchStamped
from minjerk_ros.motion import params, vectors
from minjerk_ros.motion.params import Spec
from minjerk_ros.ros.declare import declare_parameters
from minjerk_ros.ros.messages import NS, seconds, set_stamp, set_xyz, stamp_nanoseconds, xyz
from minjerk_ros.ros.program import run_node
from minjerk_ros.tools.admittance import AdaptationLaw, AdmittanceError, OperatorModel, \
    VirtualRobot
from minjerk_ros.trajectory import plan, PlanningError
import numpy as np
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.qos import QoSProfile
from std_msgs.msg import Float64MultiArray

NODE_NAME = 'admittance_sim'
MOVING = 1e-9  # m/s: a reference faster than this has started moving
MAX_CATCH_UP = 1.0  # s of steps done at once when the timer is late; beyond, time is skipped
REFERENCE_TYPES = {'twist': Twist, 'stamped': TwistStamped}
TYPE_NAMES = {'geometry_msgs/msg/Twist': Twist, 'geometry_msgs/msg/TwistStamped': TwistStamped}


def _read_only(kind, default, unit, limits, description):
    return Spec(kind, default, True, unit, limits, description)


# The parameters, all read-only, declared as the planner declares its own (declare.py).
PARAMETERS = {
    'goal': _read_only(
        'point', (0.0, 0.3), 'm', None,
        "The operator's intended goal, 1 to 3 axes."),
    'via_points': _read_only(
        'points', (0.1, 0.2), 'm', None,
        'Intended via points, flat, len(goal) values each; [] = straight.'),
    'duration': _read_only(
        'number', 1.0, 's', (0.01, 3600.0),
        'Intended movement time.'),
    'initial_position': _read_only(
        'point', (0.0, 0.0), 'm', None,
        "The robot's start position (and the intention's start), len(goal) values."),
    'mass': _read_only(
        'number', 3.0, 'kg', (0.001, 1e4),
        'Virtual mass M of the admittance.'),
    'damping': _read_only(
        'number', 25.0, 'N s/m', (0.0, 1e5),
        'Virtual damping D at start (the fixed value without adaptation).'),
    'operator_stiffness': _read_only(
        'number', 300.0, 'N/m', (0.0, 1e5),
        'Operator arm stiffness K.'),
    'operator_damping': _read_only(
        'number', 15.0, 'N s/m', (0.0, 1e5),
        'Operator arm damping B.'),
    'reaction_delay': _read_only(
        'number', 0.08, 's', (0.0, 2.0),
        'Delay with which the operator sees the robot (rounded to whole steps).'),
    'noise_std': _read_only(
        'number', 0.0, 'N', (0.0, 1e4),
        'Standard deviation of the force noise per step and axis.'),
    'seed': _read_only(
        'integer', 0, '', (0, 2 ** 31 - 1),
        'Seed of the force noise.'),
    'adaptation': _read_only(
        'bool', False, '', None,
        'Adapt the damping online from e = v_ref - v (D <- clip(D - gain e v dt, '
        'damping_min, damping_max), rate limited).'),
    'adaptation_gain': _read_only(
        'number', 400.0, 'kg/m^2', (0.0, 1e7),
        'Gain of the adaptation.'),
    'damping_min': _read_only(
        'number', 5.0, 'N s/m', (0.0, 1e5),
        'Lower bound of the adapted damping.'),
    'damping_max': _read_only(
        'number', 60.0, 'N s/m', (0.0, 1e5),
        'Upper bound of the adapted damping.'),
    'damping_rate_max': _read_only(
        'number', 100.0, 'N s/m per s', (0.0, 1e7),
        'Largest change of the damping.'),
    'rate_hz': _read_only(
        'number', 200.0, 'Hz', (1.0, 5000.0),
        'Simulation and publishing rate.'),
    'frame_id': _read_only(
        'frame', 'world', '', None,
        'Frame of the published stamped messages.'),
    'reference_type': _read_only(
        'choice', 'auto', '', ('auto', *REFERENCE_TYPES),
        'Type of reference_velocity: twist, stamped, or auto (the type its publishers '
        'use).'),
}


def check_values(values):
    """Return the parameter values checked and canonical (floats, tuples); raise if invalid."""
    checked = dict(values)
    for name in PARAMETERS:
        checked[name], reason = params.check_initial(name, values[name], PARAMETERS)
        if reason:
            raise AdmittanceError(reason)
    return checked


def build_robot(values):
    """
    Return ``(VirtualRobot, Trajectory)`` for a dict of this node's parameter values.

    Raises ``ValueError`` (``PlanningError``, ``AdmittanceError``) naming the
    parameter, its value and the rule when they do not make a simulation.
    """
    values = check_values(values)
    goal = values['goal']
    dim = len(goal)
    flat = values['via_points']
    if len(flat) % dim:
        raise AdmittanceError(f'via_points={list(flat)!r}: has {len(flat)} values, not a '
                              f'multiple of len(goal)={dim}')
    start = values['initial_position']
    if len(start) != dim:
        raise AdmittanceError(f'initial_position={list(start)!r}: needs len(goal)={dim} '
                              f'values')
    intention = plan(start, goal, values['duration'], np.reshape(flat, (-1, dim)))
    adaptation = None
    if values['adaptation']:
        adaptation = AdaptationLaw(gain=values['adaptation_gain'],
                                   damping_min=values['damping_min'],
                                   damping_max=values['damping_max'],
                                   rate_max=values['damping_rate_max'])
        if not values['damping_min'] <= values['damping'] <= values['damping_max']:
            raise AdmittanceError(
                f"damping={values['damping']!r}: with adaptation it must lie in "
                f"[damping_min, damping_max] = [{values['damping_min']!r}, "
                f"{values['damping_max']!r}]")
    operator = OperatorModel(stiffness=values['operator_stiffness'],
                             damping=values['operator_damping'],
                             delay=values['reaction_delay'], noise_std=values['noise_std'],
                             seed=values['seed'])
    robot = VirtualRobot(position=start, mass=values['mass'], damping=values['damping'],
                         operator=operator, dt=1.0 / values['rate_hz'], intention=intention,
                         adaptation=adaptation)
    return robot, intention


def _stamp(msg, ns, frame_id):
    set_stamp(msg.header.stamp, int(ns))
    msg.header.frame_id = frame_id
    return msg


class AdmittanceSim(Node):
    """The virtual robot node; ``**kwargs`` go to ``Node`` (context, overrides)."""

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self.values = declare_parameters(self, tuple(PARAMETERS), specs=PARAMETERS)
        self.robot, self.intention = build_robot(self.values)
        self.dim = self.robot.dim
        self.frame_id = self.values['frame_id']
        self.period_ns = int(round(NS / self.values['rate_hz']))
        self.reference = np.zeros(self.dim)
        self.reference_count = 0
        self.started_at = None
        self.started_step = None
        self._origin_ns = None
        qos = QoSProfile(depth=100)
        self.velocity_pub = self.create_publisher(TwistStamped, 'actual_velocity', qos)
        self.pose_pub = self.create_publisher(PoseStamped, 'actual_pose', qos)
        self.force_pub = self.create_publisher(WrenchStamped, 'applied_force', qos)
        self.damping_pub = self.create_publisher(Float64MultiArray, 'damping', qos)
        self._reference_sub = None
        self._reference_topic = self.resolve_topic_name('reference_velocity')
        kind = self.values['reference_type']
        if kind == 'auto':
            self._detect_timer = self.create_timer(0.05, self._detect_reference_type)
        else:
            self._subscribe(REFERENCE_TYPES[kind])
        self.timer = self.create_timer(1.0 / self.values['rate_hz'], self._tick)
        law = self.robot.adaptation
        self.get_logger().info(
            f'virtual admittance robot, {self.dim} axes at {self.values["rate_hz"]:g} Hz: '
            f'M={self.values["mass"]:g} kg, D={self.values["damping"]:g} N s/m '
            + (f'adaptive in [{law.damping_min:g}, {law.damping_max:g}]' if law else 'fixed')
            + f'; operator K={self.values["operator_stiffness"]:g} N/m, '
            f'B={self.values["operator_damping"]:g} N s/m, delay '
            f'{self.robot.delay_steps * self.robot.dt:g} s, noise '
            f'{self.values["noise_std"]:g} N; intends {list(self.intention.goal)} m in '
            f'{self.intention.duration:g} s; reference from {self._reference_topic} '
            f'({kind}); publishing {self.resolve_topic_name("actual_velocity")}')

    def _detect_reference_type(self):
        types = {info.topic_type
                 for info in self.get_publishers_info_by_topic(self._reference_topic)}
        known = [TYPE_NAMES[t] for t in sorted(types) if t in TYPE_NAMES]
        if len(known) == 1:
            self._detect_timer.cancel()
            self._subscribe(known[0])
        elif types and len(known) != 1:
            self._detect_timer.cancel()
            self.get_logger().error(
                f'{self._reference_topic} is published as {", ".join(sorted(types))}; set '
                'reference_type to twist or stamped')

    def _subscribe(self, msg_type):
        self.get_logger().info(f'subscribing {self._reference_topic} as {msg_type.__name__}')
        self._reference_sub = self.create_subscription(
            msg_type, 'reference_velocity', self._on_reference, QoSProfile(depth=1000))

    def _on_reference(self, msg):
        stamped = isinstance(msg, TwistStamped)
        linear = msg.twist.linear if stamped else msg.linear
        self.reference = np.array(xyz(linear))[:self.dim]
        self.reference_count += 1
        if self.started_at is None and np.any(np.abs(self.reference) > MOVING):
            start, source = self.robot.time, 'on arrival'
            if stamped and self._origin_ns is not None:
                # The sample's own time: the start does not depend on how late the
                # message arrived (a plausible stamp: since this simulation began).
                stamp = seconds(stamp_nanoseconds(msg.header.stamp) - self._origin_ns)
                if 0.0 <= stamp <= self.robot.time + 0.1:
                    start, source = stamp, 'at its stamp'
            self.robot.start_intention(start)
            self.started_at = start
            self.started_step = self.robot.steps
            self.get_logger().info(
                f'reference started moving: the operator starts the intended movement '
                f'{source}, simulation time {start!r} s, from step {self.started_step} '
                f'(step 0 at clock time {self._origin_ns} ns)')

    def _tick(self):
        now = self.get_clock().now().nanoseconds
        if self._origin_ns is None:
            self._origin_ns = now
            self._publish()
            return
        due = (now - self._origin_ns) // self.period_ns - self.robot.steps
        limit = int(MAX_CATCH_UP * self.values['rate_hz'])
        if due > limit:
            self.get_logger().warning(
                f'{due} steps late at step {self.robot.steps}; skipping {due - limit} of '
                'them (simulation time falls behind the clock)')
            self._origin_ns += (due - limit) * self.period_ns
            due = limit
        # Every step is published, also when a late timer makes several due at once.
        for _ in range(max(0, int(due))):
            self.robot.step(self.reference)
            self._publish()

    def _publish(self):
        robot = self.robot
        ns = self._origin_ns + robot.steps * self.period_ns
        velocity = TwistStamped()
        set_xyz(velocity.twist.linear, vectors.pad3(robot.velocity))
        self.velocity_pub.publish(_stamp(velocity, ns, self.frame_id))
        pose = PoseStamped()
        set_xyz(pose.pose.position, vectors.pad3(robot.position))
        pose.pose.orientation.w = 1.0
        self.pose_pub.publish(_stamp(pose, ns, self.frame_id))
        wrench = WrenchStamped()
        set_xyz(wrench.wrench.force, vectors.pad3(robot.force))
        self.force_pub.publish(_stamp(wrench, ns, self.frame_id))
        self.damping_pub.publish(Float64MultiArray(data=[float(d) for d in robot.damping]))


def main(args=None):
    """Run the virtual robot until SIGINT, SIGTERM or SIGHUP; return the exit status."""
    return run_node(NODE_NAME, AdmittanceSim, args=args,
                    errors=(ValueError, PlanningError, ParameterException))


if __name__ == '__main__':
    sys.exit(main())
