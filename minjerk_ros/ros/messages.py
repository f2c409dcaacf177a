"""
The plan as a message: ``Trajectory`` <-> ``trajectory_msgs/MultiDOFJointTrajectory``.

Floor 2: message types and numpy only, no rclpy node. ``plan_message`` turns
a planned movement into the message the node publishes on ``~/plan`` and
``~/plan_preview``; ``trajectory_from_message`` rebuilds the ``Trajectory``
from it.

The message is the exact plan. Every segment of a minimum-jerk movement is
the quintic fixed by position, velocity and acceleration at its two ends, so
one point per breakpoint (the start, each via point at its passage time, the
goal at ``duration``) carrying all three determines the whole curve: quintic
Hermite interpolation between consecutive points, which is what ros2_control's
joint_trajectory_controller does when a point carries all three.

Exact up to the clock's resolution: ``time_from_start`` is a whole number of
nanoseconds. A passage time off that grid by up to 0.5 ns changes the rebuilt
curve by about ``0.5e-9 * |v|`` (some 1e-9 relative, not 1e-12), so the node
only runs plans whose breakpoints lie on the nanosecond grid
(``timegrid.on_nanosecond_grid``, re-exported here: the optimal passage times rounded to the
nanosecond and the curve solved again for those times). The cost is
stationary at the optimum, so the rounding changes it by a relative ~1e-18.
For such a plan the rebuild agrees with the original to round-off
(test/test_messages.py: 1e-12 relative, seen ~1e-15).

Axes: messages are 3-D; a movement of fewer axes is padded with zeros. The
rebuild takes the dimension as ``dim`` (``len(goal)``); without it the
dimension is the highest axis that is non-zero anywhere in the message,
which is ambiguous when a 2-D movement keeps ``y`` at zero (then pass ``dim``).
"""

import re

from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import Transform, Twist
from minjerk_ros.motion.reference import NS
from minjerk_ros.planning.curve import Trajectory
from minjerk_ros.planning.fixed_times import exact_cost, segment_coefficients
from minjerk_ros.planning.timegrid import nanoseconds, on_nanosecond_grid, seconds
import numpy as np
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

__all__ = ['find_stamp', 'JOINT_NAME', 'hold_message', 'nanoseconds', 'NS', 'on_nanosecond_grid',
           'plan_message', 'seconds', 'set_stamp', 'set_xyz', 'stamp_nanoseconds', 'stamp_text',
           'trajectory_from_message', 'xyz']

# The one multi-DOF "joint" of the plan: the reference point.
JOINT_NAME = 'minjerk'


# --- the package's one conversion between stamps and nanoseconds ---------------------


def stamp_nanoseconds(stamp):
    """Return a builtin_interfaces Time or Duration as an int of nanoseconds."""
    return stamp.sec * NS + stamp.nanosec


def written_ns(info):
    """
    Return when a received message was written, ns on the writer's system clock (0: unknown).

    ``info`` is the message info rclpy hands a two-argument subscription
    callback (a dict); its ``source_timestamp`` is the middleware's.
    """
    return info.get('source_timestamp', 0) if isinstance(info, dict) else 0


def set_stamp(stamp, time_ns):
    """
    Write an int of nanoseconds (>= 0) into a builtin_interfaces Time or Duration; return it.

    In place, without a new message: the stream node stamps every sample with
    it in its sample loop.
    """
    stamp.sec, stamp.nanosec = divmod(time_ns, NS)
    return stamp


def stamp_text(time_ns):
    """Return nanoseconds as service replies and logs show a stamp: ``'12.000500000 s'``."""
    return f'{time_ns // NS}.{time_ns % NS:09d} s'


def find_stamp(text, label):
    """
    Return ``(nanoseconds, matched text)`` of the first ``'<label> <stamp_text>'`` in text.

    None where there is none (a reply that names no plan).
    """
    match = re.search(re.escape(label) + r' (\d+)\.(\d{9}) s', text)
    if match is None:
        return None
    return int(match.group(1)) * NS + int(match.group(2)), match.group(0)


# --- the package's one conversion between vectors and x, y, z fields ---------------


def xyz(vector):
    """Return the x, y, z of a Vector3 or Point as a tuple of floats."""
    return (vector.x, vector.y, vector.z)


def set_xyz(vector, values):
    """
    Write three floats into the x, y, z of a Vector3 or Point, in place; return it.

    No new message and no conversion: the stream node's sample loop writes
    every sample with it.
    """
    vector.x, vector.y, vector.z = values
    return vector


def _duration_msg(time_ns):
    return set_stamp(Duration(), time_ns)


def _time_msg(stamp):
    if isinstance(stamp, Time):
        return stamp
    if isinstance(stamp, (bool, float)) or not isinstance(stamp, (int, np.integer)) \
            or stamp < 0:
        raise TypeError(f'start_stamp must be a builtin_interfaces/Time or an int of '
                        f'nanoseconds >= 0, got {stamp!r}')
    return set_stamp(Time(), int(stamp))


def _pad3(values):
    padded = np.zeros((values.shape[0], 3))
    padded[:, :values.shape[1]] = values
    return padded.tolist()


def plan_message(trajectory, frame_id, start_stamp):
    """
    Return the plan as a ``trajectory_msgs/MultiDOFJointTrajectory``.

    Parameters
    ----------
    trajectory : Trajectory
        The movement; its breakpoints are written as whole nanoseconds
        (exact when it is ``on_nanosecond_grid``).
    frame_id : str
        ``header.frame_id``.
    start_stamp : builtin_interfaces.msg.Time or int
        ``header.stamp``: when the movement starts (nanoseconds if an int).

    Returns
    -------
    MultiDOFJointTrajectory
        ``joint_names == ['minjerk']``; one point per breakpoint (start, each
        via point at its passage time, goal at ``duration``) with
        ``transforms[0].translation`` the position (m, identity rotation),
        ``velocities[0].linear`` (m/s) and ``accelerations[0].linear``
        (m/s^2), angular parts zero, unused axes zero.

    """
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame_id
    msg.header.stamp = _time_msg(start_stamp)
    msg.joint_names = [JOINT_NAME]
    knots = trajectory.breakpoints
    positions = _pad3(trajectory.position(knots))
    velocities = _pad3(trajectory.velocity(knots))
    accelerations = _pad3(trajectory.acceleration(knots))
    points = []
    for knot, p, v, a in zip(knots.tolist(), positions, velocities, accelerations):
        transform = Transform()
        set_xyz(transform.translation, p)
        transform.rotation.w = 1.0
        velocity = Twist()
        set_xyz(velocity.linear, v)
        acceleration = Twist()
        set_xyz(acceleration.linear, a)
        points.append(MultiDOFJointTrajectoryPoint(
            transforms=[transform], velocities=[velocity], accelerations=[acceleration],
            time_from_start=_duration_msg(nanoseconds(knot))))
    msg.points = points
    return msg


def hold_message(position, frame_id, start_stamp):
    """
    Return the plan of a reference held at ``position`` from ``start_stamp`` on.

    One point at ``time_from_start`` 0 with zero velocity and acceleration
    (what trajectory consumers read as "hold here"): the node's ``~/plan``
    after an immediate stop. ``trajectory_from_message`` refuses it (a plan
    needs two points); ``position`` has 1 to 3 coordinates.
    """
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame_id
    msg.header.stamp = _time_msg(start_stamp)
    msg.joint_names = [JOINT_NAME]
    transform = Transform()
    set_xyz(transform.translation, _pad3(np.asarray(position, dtype=float)[None])[0])
    transform.rotation.w = 1.0
    msg.points = [MultiDOFJointTrajectoryPoint(
        transforms=[transform], velocities=[Twist()], accelerations=[Twist()],
        time_from_start=_duration_msg(0))]
    return msg


def trajectory_from_message(msg, dim=None):
    """
    Rebuild the ``Trajectory`` a ``plan_message`` describes.

    Each segment is the quintic Hermite interpolant of the end states of two
    consecutive points (``fixed_times.segment_coefficients``); the cost is the
    exact integral of the squared jerk of that curve.

    Parameters
    ----------
    msg : MultiDOFJointTrajectory
        One joint, at least two points, the first at ``time_from_start`` 0,
        times strictly increasing, the last point at rest.
    dim : int, optional
        Number of axes (1 to 3); the other axes must be zero throughout.
        Default: the highest axis that is non-zero anywhere, at least 1.

    Raises
    ------
    ValueError
        If the message is not of that form, naming what is wrong.

    """
    if len(msg.joint_names) != 1:
        raise ValueError(f'joint_names must name one joint (the reference point), got '
                         f'{list(msg.joint_names)!r}')
    if len(msg.points) < 2:
        raise ValueError(f'a plan needs at least 2 points (start and goal), got '
                         f'{len(msg.points)}')
    states = np.zeros((len(msg.points), 3, 3))
    times_ns = []
    for i, point in enumerate(msg.points):
        counts = (len(point.transforms), len(point.velocities), len(point.accelerations))
        if counts != (1, 1, 1):
            raise ValueError(f'points[{i}] must carry one transform, velocity and '
                             f'acceleration (position, velocity and acceleration of the '
                             f'joint), got {counts[0]}, {counts[1]} and {counts[2]}')
        states[i] = (xyz(point.transforms[0].translation),
                     xyz(point.velocities[0].linear),
                     xyz(point.accelerations[0].linear))
        times_ns.append(stamp_nanoseconds(point.time_from_start))
    if times_ns[0] != 0:
        raise ValueError(f'points[0].time_from_start must be 0, got {times_ns[0]} ns')
    for i in range(1, len(times_ns)):
        if times_ns[i] <= times_ns[i - 1]:
            raise ValueError(f'points[{i}].time_from_start ({times_ns[i]} ns) must be later '
                             f'than points[{i - 1}] ({times_ns[i - 1]} ns)')
    if not np.isfinite(states).all():
        raise ValueError('positions, velocities and accelerations must be finite')
    if states[-1, 1:].any():
        raise ValueError(f'the last point must be at rest (the goal), got velocity '
                         f'{states[-1, 1].tolist()} and acceleration {states[-1, 2].tolist()}')
    used = np.flatnonzero(states.any(axis=(0, 1)))
    if dim is None:
        dim = int(used[-1]) + 1 if len(used) else 1
    elif dim not in (1, 2, 3):
        raise ValueError(f'dim must be 1, 2 or 3, got {dim!r}')
    elif len(used) and used[-1] >= dim:
        raise ValueError(f'dim={dim}, but axis {"xyz"[used[-1]]} is not zero in the message')
    knots = np.array([seconds(t) for t in times_ns])
    steps = knots[1:] - knots[:-1]
    points, velocities, accelerations = (states[:, k, :dim] for k in range(3))
    coefficients = segment_coefficients(points, velocities, accelerations, steps)
    return Trajectory(knots, coefficients, exact_cost(coefficients, steps), points[0],
                      points[-1], points[1:-1], velocities[0], accelerations[0])
