"""
MinJerkClient: drive a running minjerk node from another rclpy node, typed.

Everything goes through the node's ROS interface: the movement is set with
one ``set_parameters_atomically`` call, started with ``~/start`` and read
back from ``~/plan`` (``trajectory_msgs/MultiDOFJointTrajectory``), rebuilt
exactly into a ``Trajectory`` by ``messages.trajectory_from_message``; the
client never plans anything itself.

Waiting (futures and spinning): if the node given to the client has been
added to an executor (``node.executor`` is set), the client assumes that
executor is spun by another thread and only waits, on a condition variable,
for the futures and messages it completes; it never spins that node itself.
Otherwise the client spins the node in a private ``SingleThreadedExecutor``
for as long as each call waits, never longer than its ``timeout``. Its
subscriptions and service clients are in a reentrant callback group, so a
``MultiThreadedExecutor`` can serve them while one of its callbacks waits in
``move``; from a callback of a single-threaded executor, ``move`` cannot get
an answer and raises after ``timeout``.
"""

from collections import namedtuple
import re
import threading
import time

from minjerk_ros.messages import stamp_nanoseconds, trajectory_from_message
import numpy as np
from rcl_interfaces.msg import ParameterType
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

__all__ = ['MinJerkClient', 'MinJerkError', 'MoveResult', 'StopResult']

# Matches the node's ~/plan (transient local, reliable); deeper than its depth 1 so
# that a plan followed at once by another (a start, then someone's stop) is not
# overwritten before this node's executor takes it.
PLAN_QOS = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      reliability=ReliabilityPolicy.RELIABLE)
# The node's ~/start and ~/stop responses name the ~/plan message they published
# by its header stamp, written exactly: 'plan stamp 1765749762.123456789 s'.
_STAMP = re.compile(r'plan stamp (\d+)\.(\d{9}) s')
_STEP = 0.02  # s, longest sleep between checks while waiting on another thread
# s: a parameter request unanswered this long is sent again (setting the same
# values twice is harmless). Right after discovery a DDS service can drop the
# reply of a first request, sent before its response path to us is matched.
RESEND = 2.0

MoveResult = namedtuple('MoveResult', 'duration tau passage_times start_time trajectory '
                                      'message plan')
MoveResult.__doc__ = """\
What ``MinJerkClient.move`` started, as the node published it on ``~/plan``.

``duration`` (s, the one the node chose when asked for ``duration=0.0``),
``passage_times`` (s, from the movement's start) and ``tau`` (passage times
over the duration) as numpy arrays; ``start_time`` the movement's start on
the node clock (``rclpy.time.Time``, exact to the nanosecond); ``trajectory``
the ``Trajectory`` rebuilt from the message; ``message`` the node's response
to ``~/start``; ``plan`` the ``MultiDOFJointTrajectory`` itself.
"""
StopResult = namedtuple('StopResult', 'message position trajectory start_time plan')
StopResult.__doc__ = """\
What ``MinJerkClient.stop`` did: ``message`` the node's response; ``position``
where the reference comes to rest (m, ``len(goal)`` values, None if the node
published no plan since this client started); ``trajectory`` the stop
movement (None when the reference halted at once or already was at rest);
``start_time`` and ``plan`` as in ``MoveResult`` (None without a new plan).
"""


class MinJerkError(RuntimeError):
    """A request the minjerk node refused, or that got no answer in time (``reason``)."""

    def __init__(self, reason):
        super().__init__(reason)
        self.reason = reason


class MinJerkClient:
    """
    Client of a minjerk node for another rclpy node.

    Parameters
    ----------
    node : rclpy.node.Node
        The caller's node; the client adds two service clients, a parameter
        client and a ``~/plan`` subscription to it.
    name : str
        The minjerk node's name, resolved like any relative name
        (``'minjerk'``, ``'/arm/minjerk'``).

    """

    def __init__(self, node, name='minjerk'):
        self._node = node
        self._name = name
        group = ReentrantCallbackGroup()
        self._parameters = AsyncParameterClient(node, name, callback_group=group)
        self._start = node.create_client(Trigger, f'{name}/start', callback_group=group)
        self._stop = node.create_client(Trigger, f'{name}/stop', callback_group=group)
        self._condition = threading.Condition()
        self._plans = {}  # header stamp (ns) -> latest message with that stamp
        self._latest = None
        self._subscription = node.create_subscription(
            MultiDOFJointTrajectory, f'{name}/plan', self._on_plan, PLAN_QOS,
            callback_group=group)
        self._executor = None  # private, only when nobody else spins the node
        self._has_via_times = None
        self._dim = None  # of the last movement this client set

    # --- public -----------------------------------------------------------

    def move(self, goal, via_points=(), duration=None, via_times=None, start=None,
             timeout=5.0):
        """
        Set a movement, start it, and return what runs as a ``MoveResult``.

        Parameters
        ----------
        goal : sequence of float
            Goal position, 1 to 3 coordinates, m.
        via_points : sequence of sequence of float
            Points to pass through, each with ``len(goal)`` coordinates; empty
            for a straight movement.
        duration : float, optional
            Movement time in s; ``0.0`` = the shortest within the node's
            ``max_velocity`` / ``max_acceleration``; None = the node's current
            ``duration``.
        via_times : sequence of float, optional
            Fixed passage times. Only if the node has a ``via_times``
            parameter; today's node chooses them itself, and a value here
            raises MinJerkError.
        start : sequence of float, optional
            Start position, m; None = from where the reference is (sets the
            node's ``start`` to ``[]``). Ignored by the node while moving: a
            running movement is re-planned from its current state.
        timeout : float
            Seconds for the whole call.

        Raises
        ------
        MinJerkError
            With the node's reason when it refuses the parameters or the
            start, or when no answer came within ``timeout``.

        """
        deadline = time.monotonic() + timeout
        goal = _floats('goal', goal)
        dim = len(goal)
        self._dim = dim
        parameters = [
            Parameter('goal', Parameter.Type.DOUBLE_ARRAY, goal),
            Parameter('via_points', Parameter.Type.DOUBLE_ARRAY, _flat_points(via_points, dim)),
            Parameter('start', Parameter.Type.DOUBLE_ARRAY,
                      [] if start is None else _floats('start', start))]
        if duration is not None:
            parameters.append(Parameter('duration', Parameter.Type.DOUBLE, float(duration)))
        self._wait_for_services(deadline)
        if via_times is not None:
            if not self._node_has_via_times(deadline):
                raise MinJerkError(
                    f'via_times={list(via_times)!r}: node {self._name!r} has no via_times '
                    f'parameter; it always chooses the least-cost passage times '
                    f'(leave via_times=None)')
            parameters.append(Parameter('via_times', Parameter.Type.DOUBLE_ARRAY,
                                        _floats('via_times', via_times)))
        result = self._resending(lambda: self._parameters.set_parameters_atomically(parameters),
                                 deadline, f'{self._name} set_parameters_atomically').result
        if not result.successful:
            raise MinJerkError(f'refused: {result.reason}')
        response = self._result(self._start.call_async(Trigger.Request()), deadline,
                                self._start.srv_name)
        if not response.success:
            raise MinJerkError(response.message)
        msg = self._plan_for(response.message, deadline)
        if msg is None:
            raise MinJerkError(f'{self._start.srv_name} answered without naming its plan: '
                               f'{response.message!r}')
        trajectory = trajectory_from_message(msg, dim=dim)
        passage_times = np.array(trajectory.via_times)
        return MoveResult(trajectory.duration, passage_times / trajectory.duration,
                          passage_times, self._time(msg), trajectory, response.message, msg)

    def stop(self, timeout=5.0):
        """Call ``~/stop``; return a ``StopResult`` (raises MinJerkError on no answer)."""
        deadline = time.monotonic() + timeout
        self._wait_for_services(deadline)
        response = self._result(self._stop.call_async(Trigger.Request()), deadline,
                                self._stop.srv_name)
        if not response.success:
            raise MinJerkError(response.message)
        msg = self._plan_for(response.message, deadline)
        latest = msg if msg is not None else self._latest
        position = None if latest is None else _rest_position(latest, self._dim)
        trajectory = None
        if msg is not None and len(msg.points) >= 2:
            trajectory = trajectory_from_message(msg, dim=len(position))
        return StopResult(response.message, position, trajectory,
                          None if msg is None else self._time(msg), msg)

    def wait_until_done(self, timeout):
        """
        Wait until the latest published plan has ended on this node's clock.

        Returns True when it has (or no plan was ever received), False after
        ``timeout`` seconds. A plan published meanwhile (a re-plan or a stop
        by anyone) is waited for instead. The node's clock and this node's
        must agree (same machine, or both on ``use_sim_time``).
        """
        deadline = time.monotonic() + timeout

        def ended():
            latest = self._latest
            if latest is None:
                return True
            end = stamp_nanoseconds(latest.header.stamp) + stamp_nanoseconds(
                latest.points[-1].time_from_start)
            return self._node.get_clock().now().nanoseconds >= end

        return self._wait(ended, deadline)

    @property
    def latest_plan(self):
        """Return the latest ``~/plan`` message received, or None."""
        return self._latest

    def destroy(self):
        """Remove the client's entities from the node."""
        self._node.destroy_subscription(self._subscription)
        self._node.destroy_client(self._start)
        self._node.destroy_client(self._stop)
        if self._executor is not None:
            self._executor.shutdown(timeout_sec=1.0)
            self._executor = None

    # --- waiting ------------------------------------------------------------

    def _on_plan(self, msg):
        with self._condition:
            self._plans[stamp_nanoseconds(msg.header.stamp)] = msg
            if len(self._plans) > 64:
                self._plans.pop(next(iter(self._plans)))
            self._latest = msg
            self._condition.notify_all()

    def _spun_elsewhere(self):
        executor = self._node.executor
        return executor is not None and executor is not self._executor

    def _wait(self, predicate, deadline):
        """Wait until ``predicate()`` or the deadline; return whether it holds."""
        if self._spun_elsewhere():
            with self._condition:
                while not predicate():
                    left = deadline - time.monotonic()
                    if left <= 0.0:
                        return False
                    self._condition.wait(min(left, _STEP))
            return True
        if self._executor is None:
            self._executor = SingleThreadedExecutor(context=self._node.context)
        executor = self._executor
        executor.add_node(self._node)
        try:
            while not predicate():
                left = deadline - time.monotonic()
                if left <= 0.0:
                    return False
                executor.spin_once(timeout_sec=min(left, 0.05))
            return True
        finally:
            executor.remove_node(self._node)

    def _result(self, future, deadline, what):
        if not self._wait(future.done, deadline):
            future.cancel()
            raise MinJerkError(f'no answer from {what} within the timeout; is the node '
                               f'running, and is the executor that spins this client free '
                               f'(not blocked in the callback that called)?')
        error = future.exception()
        if error is not None:
            raise MinJerkError(f'{what} failed: {error}')
        return future.result()

    def _resending(self, send, deadline, what):
        """Return the result of an idempotent request, sent again every RESEND s."""
        while True:
            future = send()
            resend = min(deadline, time.monotonic() + RESEND)
            if self._wait(future.done, resend) or resend >= deadline:
                return self._result(future, deadline, what)
            future.cancel()

    def _wait_for_services(self, deadline):
        for client in (self._start, self._stop):
            if not client.wait_for_service(timeout_sec=max(0.0, deadline - time.monotonic())):
                raise MinJerkError(f'service {client.srv_name} is not available; is the '
                                   f'minjerk node {self._name!r} running?')
        if not self._parameters.wait_for_services(
                timeout_sec=max(0.0, deadline - time.monotonic())):
            raise MinJerkError(f'the parameter services of {self._name!r} are not available')

    def _node_has_via_times(self, deadline):
        if self._has_via_times is None:
            values = self._resending(lambda: self._parameters.get_parameters(['via_times']),
                                     deadline, f'{self._name} get_parameters').values
            self._has_via_times = bool(values) and \
                values[0].type != ParameterType.PARAMETER_NOT_SET
        return self._has_via_times

    def _plan_for(self, response_message, deadline):
        """Return the ~/plan message a response names (None if it names none)."""
        match = _STAMP.search(response_message)
        if match is None:
            return None
        stamp_ns = int(match.group(1)) * 1_000_000_000 + int(match.group(2))
        if not self._wait(lambda: stamp_ns in self._plans, deadline):
            raise MinJerkError(f'the node reported {match.group(0)!r} but that ~/plan '
                               f'message did not arrive within the timeout')
        return self._plans[stamp_ns]

    def _time(self, msg):
        return Time(nanoseconds=stamp_nanoseconds(msg.header.stamp),
                    clock_type=self._node.get_clock().clock_type)


def _floats(name, values):
    try:
        array = np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a sequence of numbers, got {values!r}') from None
    if array.ndim != 1:
        raise ValueError(f'{name} must be a flat sequence of numbers, got {values!r}')
    return array.tolist()


def _flat_points(points, dim):
    try:
        array = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f'via_points must be a sequence of points, got {points!r}') from None
    if array.size == 0:
        return []
    if array.ndim != 2 or array.shape[1] != dim:
        raise ValueError(f'via_points must be a sequence of points with {dim} coordinates '
                         f'each (like goal), got shape {array.shape}')
    return array.ravel().tolist()


def _rest_position(msg, dim):
    """Return where a plan message ends, ``dim`` axes (inferred as in messages if None)."""
    positions = [(p.transforms[0].translation.x, p.transforms[0].translation.y,
                  p.transforms[0].translation.z) for p in msg.points]
    if dim is None:
        used = [i for i in range(3) if any(p[i] for p in positions)]
        dim = max(used) + 1 if used else 1
    return list(positions[-1][:dim])
