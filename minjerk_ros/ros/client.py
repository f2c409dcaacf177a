"""
MinJerkClient: drive a running minjerk node from another rclpy node, typed.

Everything goes through the node's ROS interface: the movement is set with
one ``set_parameters_atomically`` call, started with ``~/start`` and read
back from ``~/plan`` (``trajectory_msgs/MultiDOFJointTrajectory``), rebuilt
exactly into a ``Trajectory`` by ``messages.trajectory_from_message``; the
client never plans anything itself.

Waiting (futures and spinning): if the node given to the client is in an
executor (``node.executor`` is set and still holds it), the client assumes
that executor is spun by another thread and only waits, on a condition
variable, for the futures and messages it completes; it never spins that
node itself. Otherwise (never added, or removed again, as ``rclpy.spin_once``
and ``rclpy.spin_until_future_complete`` leave it) the client spins the node
in a private ``SingleThreadedExecutor`` for as long as each call waits, never
longer than its ``timeout``; several clients on one node, in one thread or
several, take turns at that. Its subscriptions and service clients are in a
reentrant callback group, so a ``MultiThreadedExecutor`` can serve them while
one of its callbacks waits in ``move``; from a callback of a single-threaded
executor, or between the spins of an executor nobody spins meanwhile,
``move`` cannot get an answer and raises after ``timeout``, saying so.

The minjerk node's presence is read from the graph: its ``~/plan``
publisher and its services. A node that shuts down is noticed at once; one
that is killed outright, when DDS drops it (Fast DDS: its participant lease,
20 s by default); ``wait_until_done`` therefore also asks the node once the
plan has ended, and a node that does not answer is not done.
"""

from collections import namedtuple
import math
import numbers
import threading
import time

from minjerk_ros.ros.messages import find_stamp, seconds, stamp_nanoseconds, \
    trajectory_from_message
import numpy as np
from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters, SetParametersAtomically
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.event_handler import SubscriptionEventCallbacks, UnsupportedEventTypeError
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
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
# s: a parameter request unanswered this long is sent again (setting the same
# values twice is harmless). Right after discovery a DDS service can drop the
# reply of a first request, sent before its response path to us is matched.
RESEND = 2.0
# s, longest wait before the graph is read again: a vanished service raises no
# event (the ~/plan subscription's matched event wakes the waits sooner), and
# a node that another thread stops spinning is taken over by the next slice.
_SLICE = 0.5

# Every client's callbacks (futures done, plans, matched events) notify this,
# and each waiter re-checks its own condition: clients on one node hand the
# node's spinning over to each other through it.
_CHANGED = threading.Condition()
# Held while a node's executor is read and the node added to a private one:
# adding a node to an executor takes it out of the one it was in.
_OWNERSHIP = threading.Lock()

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
        The caller's node; the client adds four service clients, a
        ``~/plan`` subscription and a guard condition to it.
    name : str
        The minjerk node's name, resolved like any relative name
        (``'minjerk'``, ``'/arm/minjerk'``).

    """

    def __init__(self, node, name='minjerk'):
        if not isinstance(node, Node):
            raise ValueError(f'node must be an rclpy.node.Node, got {node!r}')
        if not isinstance(name, str) or not name:
            raise ValueError(f"name must be the minjerk node's name (a non-empty str), "
                             f'got {name!r}')
        self._node = node
        self._name = name
        group = ReentrantCallbackGroup()
        self._set_atomically = node.create_client(
            SetParametersAtomically, f'{name}/set_parameters_atomically', callback_group=group)
        self._get = node.create_client(GetParameters, f'{name}/get_parameters',
                                       callback_group=group)
        self._start = node.create_client(Trigger, f'{name}/start', callback_group=group)
        self._stop = node.create_client(Trigger, f'{name}/stop', callback_group=group)
        self._plans = {}  # header stamp (ns) -> latest message with that stamp
        self._latest = None
        try:
            # The matched event wakes the waits when the node's ~/plan publisher goes.
            self._subscription = node.create_subscription(
                MultiDOFJointTrajectory, f'{name}/plan', self._on_plan, PLAN_QOS,
                callback_group=group, event_callbacks=SubscriptionEventCallbacks(matched=_notify))
        except UnsupportedEventTypeError:
            self._subscription = node.create_subscription(
                MultiDOFJointTrajectory, f'{name}/plan', self._on_plan, PLAN_QOS,
                callback_group=group)
        # Run by whatever executor spins the node: tells a timeout with an idle
        # executor from one with a silent minjerk node.
        self._spins = 0
        self._probe = node.create_guard_condition(self._on_probe, group)
        self._executor = None  # private, only while nobody else spins the node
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
            Fixed passage times, s from the movement's start, one per via
            point (the node's ``via_times``); None = chosen by the node.
        start : sequence of float, optional
            Start position, m; None = from where the reference is (sets the
            node's ``start`` to ``[]``). Ignored by the node while moving: a
            running movement is re-planned from its current state.
        timeout : float
            Seconds for the whole call.

        Raises
        ------
        ValueError
            Naming the argument, for one that is not of its kind (a number,
            a sequence of numbers, points of ``len(goal)`` coordinates); the
            node judges the values themselves.
        MinJerkError
            With the node's reason when it refuses the parameters or the
            start, when no answer came within ``timeout``, or when the node
            disappeared meanwhile.

        """
        timeout = _seconds('timeout', timeout)
        goal = _floats('goal', goal)
        dim = len(goal)
        parameters = [
            Parameter('goal', Parameter.Type.DOUBLE_ARRAY, goal),
            Parameter('via_points', Parameter.Type.DOUBLE_ARRAY, _flat_points(via_points, dim)),
            Parameter('start', Parameter.Type.DOUBLE_ARRAY,
                      [] if start is None else _floats('start', start))]
        if duration is not None:
            parameters.append(Parameter('duration', Parameter.Type.DOUBLE,
                                        _number('duration', duration)))
        if via_times is not None:
            via_times = _floats('via_times', via_times)
        deadline = time.monotonic() + timeout
        self._dim = dim
        self._wait_for_services(deadline)
        if self._node_has_via_times(deadline):
            # None: chosen by the node ([]), also after a move that fixed them.
            parameters.append(Parameter('via_times', Parameter.Type.DOUBLE_ARRAY,
                                        [] if via_times is None else via_times))
        elif via_times is not None:
            raise MinJerkError(
                f'via_times={via_times!r}: node {self._name!r} has no via_times '
                f'parameter; it always chooses the least-cost passage times '
                f'(leave via_times=None)')
        request = SetParametersAtomically.Request(
            parameters=[p.to_parameter_msg() for p in parameters])
        result = self._required(self._set_atomically, request, deadline, resend=True).result
        if not result.successful:
            raise MinJerkError(result.reason)
        response = self._required(self._start, Trigger.Request(), deadline)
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
        """
        Call ``~/stop``; return a ``StopResult``.

        Raises ValueError for a ``timeout`` that is not a number of seconds,
        and MinJerkError when the node refuses, does not answer within
        ``timeout`` or disappears meanwhile.
        """
        deadline = time.monotonic() + _seconds('timeout', timeout)
        self._wait_for_services(deadline)
        response = self._required(self._stop, Trigger.Request(), deadline)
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

        Returns True when it has and the node has answered since (or no plan
        was ever received), False when that did not happen within
        ``timeout`` seconds, a node killed without shutting down included.
        A plan published meanwhile (a re-plan or a stop by anyone) is waited
        for instead. The node's clock and this node's must agree (same
        machine, or both on ``use_sim_time``).

        Raises MinJerkError when the minjerk node has disappeared (its
        ``~/plan`` publisher is gone): its plan was not carried out to the
        end. Raises ValueError for a ``timeout`` that is not a number of
        seconds.
        """
        deadline = time.monotonic() + _seconds('timeout', timeout)
        while True:
            latest = self._latest
            if latest is None:
                return True
            end = stamp_nanoseconds(latest.header.stamp) + stamp_nanoseconds(
                latest.points[-1].time_from_start)

            def left_s():
                return seconds(end - self._node.get_clock().now().nanoseconds)

            if not self._wait(lambda: self._latest is not latest or left_s() <= 0.0,
                              deadline, self._plan_gone, left_s):
                return False
            if self._latest is not latest:
                continue
            # Ended on the clock; a killed node's graph entries outlive it by a
            # DDS lease, an answer shows that it ran until now.
            request = GetParameters.Request(names=['duration'])
            if self._request(self._get, request, deadline, self._plan_gone,
                             resend=True) is None:
                return False
            if self._latest is latest:
                return True

    @property
    def latest_plan(self):
        """Return the latest ``~/plan`` message received, or None."""
        return self._latest

    def destroy(self):
        """Remove the client's entities from the node (once; later calls do nothing)."""
        if self._subscription is None:
            return
        self._node.destroy_subscription(self._subscription)
        for client in (self._set_atomically, self._get, self._start, self._stop):
            self._node.destroy_client(client)
        self._node.destroy_guard_condition(self._probe)
        self._subscription = None
        if self._executor is not None:
            self._executor.shutdown(timeout_sec=1.0)
            self._executor = None

    # --- waiting ------------------------------------------------------------

    def _on_plan(self, msg):
        with _CHANGED:
            self._plans[stamp_nanoseconds(msg.header.stamp)] = msg
            if len(self._plans) > 64:
                self._plans.pop(next(iter(self._plans)))
            self._latest = msg
            _CHANGED.notify_all()

    def _on_probe(self):
        with _CHANGED:
            self._spins += 1
            _CHANGED.notify_all()

    def _claim(self):
        """Return the private executor, now holding the node; None if another holds it."""
        with _OWNERSHIP:
            executor = self._node.executor
            # rclpy leaves node.executor set when an executor removes the node
            # (rclpy.spin_once does): only one that still holds it spins it.
            if executor is not None and self._node in executor.get_nodes():
                return None
            if self._executor is None:
                self._executor = SingleThreadedExecutor(context=self._node.context)
            self._executor.add_node(self._node)
            return self._executor

    def _release(self, executor):
        with _OWNERSHIP:
            executor.remove_node(self._node)
        _notify()

    def _wait(self, predicate, deadline, gone=None, horizon=None):
        """
        Wait until ``predicate()`` or the deadline; return whether it holds.

        ``gone()`` returns why the minjerk node is no longer there (raised as
        MinJerkError), or None; ``horizon()`` how many seconds until
        ``predicate()`` can turn true without a callback (a clock), or None.
        """
        executor = None
        try:
            while True:
                if executor is None:
                    executor = self._claim()
                with _CHANGED:
                    if predicate():
                        return True
                    reason = None if gone is None else gone()
                    if reason is not None:
                        raise MinJerkError(reason)
                    left = deadline - time.monotonic()
                    if left <= 0.0:
                        return False
                    step = min(left, _SLICE)
                    if horizon is not None:
                        step = min(step, max(horizon(), 0.0005))
                    if executor is None:
                        _CHANGED.wait(step)
                        continue
                executor.spin_once(timeout_sec=step)
                if self._node not in executor.get_nodes():  # taken by another executor
                    self._release(executor)
                    executor = None
        finally:
            if executor is not None:
                self._release(executor)

    def _answer(self, client, request, deadline, gone=None):
        """Return the response to ``request``, or None (request cancelled) after the deadline."""
        if gone is None:
            def gone():
                if not client.service_is_ready():
                    return (f'the service {client.srv_name} disappeared before it answered: '
                            f'the minjerk node {self._name!r} has stopped')
                return None
        future = client.call_async(request)
        future.add_done_callback(_notify)
        try:
            answered = self._wait(future.done, deadline, gone)
        finally:
            if not future.done():
                future.cancel()
        if not answered:
            return None
        error = future.exception()
        if error is not None:
            raise MinJerkError(f'{client.srv_name} failed: {error}')
        return future.result()

    def _request(self, client, request, deadline, gone=None, resend=False):
        """
        Return the response to ``request``, or None if none came by the deadline.

        An idempotent request (``resend``) is sent again every RESEND s.
        """
        while True:
            until = min(deadline, time.monotonic() + RESEND) if resend else deadline
            response = self._answer(client, request, until, gone)
            if response is not None or until >= deadline:
                return response

    def _required(self, client, request, deadline, resend=False):
        """Return the response to ``request``; raise MinJerkError if none came in time."""
        spins = self._spins
        self._probe.trigger()
        response = self._request(client, request, deadline, resend=resend)
        if response is not None:
            return response
        if self._spins == spins:
            raise MinJerkError(
                f'no answer from {client.srv_name} within the timeout: node '
                f'{self._node.get_name()!r} is in an executor that nobody spun meanwhile; '
                f'spin it in another thread (or call from a callback of a '
                f'MultiThreadedExecutor), or leave it out of executors between spins')
        raise MinJerkError(f'no answer from {client.srv_name} within the timeout; is the '
                           f'minjerk node {self._name!r} busy or stuck?')

    def _plan_gone(self):
        if self._subscription.get_publisher_count() == 0:
            return (f'the minjerk node {self._name!r} has disappeared: '
                    f'{self._subscription.topic_name} has no publisher any more')
        return None

    def _wait_for_services(self, deadline):
        for client in (self._start, self._stop, self._set_atomically, self._get):
            if not client.wait_for_service(timeout_sec=max(0.0, deadline - time.monotonic())):
                raise MinJerkError(f'service {client.srv_name} is not available; is the '
                                   f'minjerk node {self._name!r} running?')

    def _node_has_via_times(self, deadline):
        if self._has_via_times is None:
            values = self._required(self._get, GetParameters.Request(names=['via_times']),
                                    deadline, resend=True).values
            self._has_via_times = bool(values) and \
                values[0].type != ParameterType.PARAMETER_NOT_SET
        return self._has_via_times

    def _plan_for(self, response_message, deadline):
        """
        Return the ~/plan message a response names (None if it names none).

        The node's ~/start and ~/stop replies name the ~/plan message they
        published by its header stamp, written exactly
        (``'plan stamp 1765749762.123456789 s'``, ``messages.stamp_text``).
        """
        found = find_stamp(response_message, 'plan stamp')
        if found is None:
            return None
        stamp_ns, named = found

        def gone():
            if not self._start.service_is_ready():
                return (f'the minjerk node {self._name!r} disappeared before its '
                        f'{named!r} arrived')
            return None

        if not self._wait(lambda: stamp_ns in self._plans, deadline, gone):
            raise MinJerkError(f'the node reported {named!r} but that ~/plan '
                               f'message did not arrive within the timeout')
        return self._plans[stamp_ns]

    def _time(self, msg):
        return Time.from_msg(msg.header.stamp, clock_type=self._node.get_clock().clock_type)


def _notify(*_):
    with _CHANGED:
        _CHANGED.notify_all()


def _number(name, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f'{name} must be a number, got {value!r}')
    return float(value)


def _seconds(name, value):
    seconds = _number(name, value)
    if not math.isfinite(seconds) or seconds < 0.0:
        raise ValueError(f'{name} must be a finite number of seconds >= 0, got {value!r}')
    return seconds


def _numbers(name, values, what):
    """Return ``values`` as a float array; ValueError naming ``name`` if they are not numbers."""
    try:
        array = np.asarray(values)
    except ValueError:  # ragged
        array = None
    if array is None or array.dtype.kind not in 'iuf':
        raise ValueError(f'{name} must be {what}, got {values!r}')
    return array.astype(float)


def _floats(name, values):
    array = _numbers(name, values, 'a sequence of numbers')
    if array.ndim != 1:
        raise ValueError(f'{name} must be a flat sequence of numbers, got {values!r}')
    return array.tolist()


def _flat_points(points, dim):
    array = _numbers('via_points', points, 'a sequence of points (sequences of numbers)')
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
