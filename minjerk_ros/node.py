"""
The minjerk node: minimum-jerk reference velocity on request, at a fixed rate.

Parameters describe the next movement; every accepted change is solved at
once (trajectory.plan), an invalid or unsolvable one is refused with a reason
and the previous plan stays. ``~/start`` runs the plan, ``~/stop`` brings the
reference to rest, and a publishing process sends the reference velocity
(Twist or TwistStamped) and pose at ``rate_hz``, on a fixed grid of the node
clock. The movement logic (rest / moving / stopping, start instants, the
grid) is ``reference.Reference``; this module is the ROS adapter.

Threading and processes
-----------------------
* The request thread is whatever spins this node (``main()``: a
  SingleThreadedExecutor in the main thread; tests: their own executor). It
  runs every callback: the parameter services (pre-set: canonical types;
  on-set: ``_validate_parameters`` checks and plans, stores nothing;
  post-set: ``_commit_parameters`` stores what was accepted), ``~/start``,
  ``~/stop``, ``/clock`` (rclpy's TimeSource) and the ``~/path`` timer.
* The stream is a process of its own (``stream.py``, started by
  ``__init__``, ended by ``stop_stream()`` / ``publish_zero()`` /
  ``destroy_node()``): a hidden node ``_<name>_stream`` that publishes
  ``reference_velocity`` and ``reference_pose`` on the names resolved here,
  on the grid of the same clock, with SCHED_FIFO when the system allows it
  (its sample loop at ``stream_priority``, its other threads one below).
  It never plans and never waits for a request:
  it has an interpreter of its own, so no request holding this process's
  GIL can delay a sample (BENCHMARKS.md, "Stream timing", has the
  measurements that rejected a thread in this process). ``Reference``
  (the same state machine on both sides) hands every new immutable state to
  it before the state's first instant; the child refuses a state whose
  first instant it has already sampled, and ``Reference`` plans again.
* Two helper threads of ``stream.StreamProcess`` read the child's replies
  and report ended movements (``Reference.settle``). If the child ends
  unasked, the reader calls ``_on_stream_gone``: requests are refused from
  then on and ``main()`` exits with status 1.
"""

import re
import signal
import sys
import threading

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from minjerk_ros import motion, params, request_plans
from minjerk_ros.declare import CANONICAL_TYPE, canonical, descriptor
from minjerk_ros.messages import hold_message, plan_message
from minjerk_ros.reference import fmt as _fmt, Movement, NS, plan_summary, Reference
from minjerk_ros.replies import ResendOnTimeout
from minjerk_ros.stream import StreamGone, StreamProcess
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, \
    SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException, ParameterNotDeclaredException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

NODE_NAME = 'minjerk'
PATH_SAMPLES_MAX = 101  # poses in ~/path, evenly spaced in time
PATH_PERIOD = 0.05  # s, how soon ~/path follows an accepted plan, at the latest
# s, longest wait at shutdown for subscribers to acknowledge the final zero. Fast DDS
# readers acknowledge on the writer's next heartbeat (every 3 s by default), so a
# longer wait only delays the exit: without one the zero still reached every
# subscriber in the tests (it is written by publish()); this covers a retransmission.
ACK_TIMEOUT = 0.1
def _stamp(nanoseconds):
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


class _UnknownParameters(ParameterNotDeclaredException):
    """rclpy's refusal of undeclared parameters, with a message naming them."""

    def __init__(self, message):
        # (rclpy's own message lists the names from a spent generator: often '[]'.)
        Exception.__init__(self, message)


class MinJerkNode(Node):
    """Plan minimum-jerk movements on request and publish their reference velocity."""

    def __init__(self, node_name=NODE_NAME, **kwargs):
        # The command lines this node's parameters come from, read again at start-up
        # for what ROS 2 changes silently (_check_overrides): its own cli_args and,
        # as rclpy.init takes them by default, the process's arguments.
        self._ros_argv = list(kwargs.get('cli_args') or ()) + (
            list(sys.argv) if kwargs.get('use_global_arguments', True) else [])
        try:
            super().__init__(node_name, **kwargs)
        except RuntimeError as error:  # rcl refused a params file or -p rule of cli_args
            raise ValueError(params.explain_startup_error(error, self._ros_argv)) from None
        self._path_lock = threading.Lock()
        self._path_cache = (None, None, None)
        self._path_request = None
        self._path_last = None  # the last (trajectory, start_ns) queued for ~/path
        self._path_msg = Path()
        self._path_poses = []
        self._staged = {}  # thread id -> what _validate_parameters accepted, to commit
        self._stream = None
        self._stream_lost = False  # the exit status once the stream ended unasked
        try:
            self._setup()
        except Exception:
            self.destroy_node()
            raise

    # --- setup ----------------------------------------------------------------

    def _setup(self):
        # Read-only parameters are declared writable, stored with their canonical
        # type below (-p rate_hz:=100 is stored as 100.0), then made read-only.
        for name, spec in params.SPECS.items():
            default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
            self.declare_parameter(name, default, descriptor(name, spec, read_only=False))
        self._check_overrides()
        values = {}
        for name in params.SPECS:
            value, reason = params.check_initial(name, self.get_parameter(name).value)
            if reason:
                raise ValueError(reason)
            values[name] = value
        # At start-up the values change from the defaults: a goal of another dimension
        # needs its via points from the same files and rules.
        given = set(self._parameter_overrides) & set(params.SPECS)
        reason = (params.check_snapshot(values) or
                  params.check_dimension_change(params.defaults(), values, given))
        if reason:
            raise ValueError(reason)
        self._values = values
        self._period_ns = int(round(NS / values['rate_hz']))
        self._reference = Reference(values['initial_position'], self._period_ns,
                                    self._now_ns, plan=request_plans.plan_on_grid)
        self._pending = self._plan_next(values)
        # Store our parameters with their canonical types ([] as double[], 100 as 100.0).
        self.set_parameters([
            Parameter(name, CANONICAL_TYPE[spec.kind],
                      list(values[name]) if isinstance(values[name], tuple) else values[name])
            for name, spec in params.SPECS.items()])
        for name, spec in params.SPECS.items():
            if spec.read_only:
                self.set_descriptor(name, descriptor(name, spec))
        self.add_pre_set_parameters_callback(self._on_pre_set_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._commit_parameters)

        self._stamped = values['stamped']
        # Published by the stream process, on the names resolved here (remaps apply).
        self._velocity_topic = self.resolve_topic_name('reference_velocity')
        self._pose_topic = self.resolve_topic_name('reference_pose')
        self._path_pub = self.create_publisher(
            Path, '~/path', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        # ~/plan: the movement that runs, stamped with its start on the node clock;
        # ~/plan_preview: the accepted plan ~/start would run from rest, stamp zero.
        plan_qos = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._plan_pub = self.create_publisher(MultiDOFJointTrajectory, '~/plan', plan_qos)
        self._plan_last = None  # (build, what, start_ns) of the last ~/plan message
        self._preview_pub = self.create_publisher(
            MultiDOFJointTrajectory, '~/plan_preview', plan_qos)
        self._trigger_services = [
            self.create_service(Trigger, '~/start', self._on_start),
            self.create_service(Trigger, '~/stop', self._on_stop)]
        # ~/path takes about a millisecond to serialise: sent from its own timer on
        # the steady clock (so also while a simulated clock is paused), at most
        # every PATH_PERIOD, never by the stream.
        self._path_timer = self.create_timer(
            PATH_PERIOD, self._flush_path, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_path(self._pending, self._now_ns())
        self._flush_path()
        self._preview_pub.publish(plan_message(self._pending, values['frame_id'], 0))

        # Replies that time out in rmw (a client matched late) are sent again (replies.py).
        self._replies = ResendOnTimeout(self)

        # The stream: a process of its own, fed the Reference's states (stream.py).
        self._stream = StreamProcess({
            'name': self.get_name(), 'namespace': self.get_namespace(),
            'velocity_topic': self._velocity_topic, 'pose_topic': self._pose_topic,
            'stamped': self._stamped, 'period_ns': self._period_ns,
            'position': list(values['initial_position']),
            'use_sim_time': self.get_parameter('use_sim_time').value,
            'priority': values['stream_priority'],
            'cpus': values['stream_cpu_affinity'],
            'values': {'publish_when_idle': values['publish_when_idle'],
                       'frame_id': values['frame_id']},
        }, self._reference.settle, self._on_stream_gone, self._on_stream_log)
        self._reference.attach(self._stream)
        # A context shut down without destroy_node() ends the publishing process too.
        self.context.on_shutdown(self.stop_stream)
        if self._stream.scheduling:
            how = self._stream.scheduling
            if values['stream_priority'] > 0:
                self.get_logger().warning(f'the publishing process runs with {how}')
        else:
            how = f'SCHED_FIFO priority {values["stream_priority"]}'
        where = ''
        if self._stream.placement:
            self.get_logger().warning(
                f'the publishing process runs on {self._stream.placement}')
        elif values['stream_cpu_affinity']:
            where = f' on CPUs {list(values["stream_cpu_affinity"])}'
        kind = 'TwistStamped' if self._stamped else 'Twist'
        self.get_logger().info(
            f'publishing {self._velocity_topic} ({kind}) and '
            f'{self._pose_topic} at {values["rate_hz"]!r} Hz from process '
            f'{self._stream.pid} ({how.split(":")[0]}{where}, over '
            f'{self._stream.transport}), '
            f'services {", ".join(srv.service_name for srv in self._trigger_services)}, '
            f'plan on {self._path_pub.topic_name}; reference at rest at '
            f'{_fmt(values["initial_position"])} m; next movement to '
            f'{_fmt(values["goal"])} m: {plan_summary(self._pending)}')

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    # --- parameters -----------------------------------------------------------

    def _check_overrides(self):
        """Refuse start-up values this node would not use as they were written."""
        # Unknown names: a typo (durration) would silently leave the default.
        # (rclpy keeps params-file and -p values in _parameter_overrides; the names
        # it has not declared by now are nobody's.)
        declared = self.list_parameters([], 0).names
        unknown = set(self._parameter_overrides) - set(declared)
        if unknown:
            raise ValueError(params.unknown_reason(
                unknown, declared, f' for {self.get_fully_qualified_name()}, from a params '
                f'file or -p (remove it or correct its name)'))
        # Nested lists and control characters, which ROS 2 changes before we see them.
        reasons = params.scan_arguments(self._ros_argv, self.get_fully_qualified_name())
        if reasons:
            raise ValueError('; '.join(reasons))

    def _on_pre_set_parameters(self, parameters):
        unknown = [p.name for p in parameters if not self.has_parameter(p.name)]
        if unknown:
            raise _UnknownParameters(
                params.unknown_reason(unknown, self.list_parameters([], 0).names))
        return [canonical(parameter) for parameter in parameters]

    def _validate_parameters(self, parameters):
        """On-set callback: check the would-be snapshot and plan it; store nothing."""
        self._staged.pop(threading.get_ident(), None)
        owned = [p for p in parameters if p.name in params.SPECS]
        if not owned:
            return SetParametersResult(successful=True)
        values = dict(self._values)
        for parameter in owned:
            value, reason = params.check_value(parameter.name, parameter.value)
            if reason:
                return self._refuse(reason)
            values[parameter.name] = value
        reason = (params.check_snapshot(values) or params.check_dimension_change(
            self._values, values, {p.name for p in owned}))
        if reason:
            return self._refuse(reason)
        trajectory = self._pending
        replan = any(values[name] != self._values[name] for name in params.MOVEMENT)
        if replan:
            try:
                trajectory = self._plan_next(values, [p.name for p in owned])
            except ValueError as error:
                return self._refuse(str(error))
        self._staged[threading.get_ident()] = (
            tuple(p.name for p in parameters), values, trajectory, replan)
        return SetParametersResult(successful=True)

    def _commit_parameters(self, parameters):
        """Post-set callback: rclpy has stored the values; take what was validated."""
        for parameter in parameters:
            if parameter.name == 'use_sim_time' and self._stream is not None:
                self._stream.set_sim_time(parameter.value)
        staged = self._staged.pop(threading.get_ident(), None)
        if staged is None or staged[0] != tuple(p.name for p in parameters):
            return  # not ours (declarations, foreign parameters)
        _, values, trajectory, replan = staged
        reframed = values['frame_id'] != self._values['frame_id']
        if reframed:
            with self._path_lock:
                self._path_cache = (None, None, None)
        self._values = values
        self._stream.set_values(values)
        self._pending = trajectory
        self._preview_pub.publish(plan_message(trajectory, values['frame_id'], 0))
        if reframed and not replan and self._path_last is not None:
            self._publish_path(*self._path_last)  # again, in the new frame
        if reframed and self._plan_last is not None:
            self._publish_plan(*self._plan_last)  # latched: late joiners get the new frame
        if replan:
            self._publish_path(trajectory, self._now_ns())
            self.get_logger().info(
                f'accepted movement to {_fmt(values["goal"])} m: {plan_summary(trajectory)}')

    def _refuse(self, reason):
        # (rclpy has already written the refused values' types into the descriptors;
        # describe_parameter reports the stored type again.)
        self.get_logger().warning(f'refused: {reason}')
        return SetParametersResult(successful=False, reason=reason)

    def _plan_next(self, values, changed=('goal',)):
        """Plan the movement ``values`` describe, from where the next one would start."""
        dim = len(values['goal'])
        if values['start']:
            start, origin = values['start'], 'start'
        else:
            state = self._reference.state
            if isinstance(state, Movement):
                base, origin = motion.pad3(state.trajectory.goal), 'goal of the running movement'
            else:
                base, origin = state.position, 'current reference position'
            try:
                start = motion.project(base, dim, origin)
            except ValueError as error:
                raise ValueError(f'goal={_fmt(values["goal"])}: {error}; give start with '
                                 f'{dim} values to change dimension') from None
        try:
            return self._plan_within_limits(values, start)
        except ValueError as error:  # PlanningError is a ValueError
            shown = ', '.join(f'{name}={values[name]!r}' if isinstance(values[name], float) else
                              f'{name}={_fmt(values[name])}'
                              for name in changed if name in params.MOVEMENT)
            raise ValueError(f'{shown or "movement"}: cannot plan from {_fmt(start)} m '
                             f'({origin}): {error}') from None

    # --- services -------------------------------------------------------------

    def _no_clock_yet(self):
        """Return True while use_sim_time is on and no /clock has been received."""
        clock = self.get_clock()
        return clock.ros_time_is_active and clock.now().nanoseconds == 0

    def _refuse_without_stream(self, response, what):
        """Refuse a request once the publishing process has gone; True if refused."""
        if self.stream_alive:
            return False
        response.success = False
        response.message = (f'not {what}: the publishing process has ended (exit status '
                            f'{self._stream_lost!r}); restart the node')
        self.get_logger().error(response.message)
        return True

    def _on_start(self, request, response):
        if self._refuse_without_stream(response, 'started'):
            return response
        if self._no_clock_yet():
            response.success = False
            response.message = ('not started: use_sim_time is true and no /clock message '
                                'has been received yet (the node clock reads 0); start the '
                                'clock source first')
            self.get_logger().warning(response.message)
            return response
        values = self._values
        goal = values['goal']

        def planner(start, velocity, acceleration):
            return self._plan_within_limits(values, start, velocity, acceleration)

        try:
            outcome = self._reference.start(
                len(goal), planner, start=values['start'] or None, ready=self._pending)
        except (ValueError, StreamGone) as error:  # PlanningError is a ValueError
            response.success = False
            response.message = f'not started: {error}'
            self.get_logger().warning(response.message)
            return response
        movement = outcome.state
        trajectory = movement.trajectory
        self._publish_path(trajectory, movement.start_ns)
        stamp = self._publish_plan(plan_message, trajectory, movement.start_ns)
        how = ', re-planned from the moving reference' if outcome.replanned else ''
        response.success = True
        chosen = request_plans.chosen_duration_note(values)
        response.message = (f'started to {_fmt(trajectory.goal)} m: '
                            f'{plan_summary(trajectory)}{chosen}{how}; {stamp}')
        self.get_logger().info(response.message)
        return response

    def _on_stop(self, request, response):
        if self._refuse_without_stream(response, 'stopped'):
            return response
        values = self._values
        limits = request_plans.limits_of(values)
        reasons = []  # why the stop cannot respect the limits ('' when it does)

        def stopper(p, v, a):
            trajectory, reason = request_plans.stop_within_limits(
                p, v, a, limits, values['stop_duration'])
            reasons.append(reason)
            return trajectory

        try:
            outcome = self._reference.stop(values['stop_duration'],
                                           stopper if limits.active else None)
        except (ValueError, StreamGone) as error:  # PlanningOverrun: kept overrunning
            response.success = False
            response.message = f'not stopped: {error}'
            self.get_logger().error(response.message)
            return response
        state = outcome.state
        if isinstance(state, Movement):
            self._publish_path(state.trajectory, state.start_ns)
            stamp = self._publish_plan(plan_message, state.trajectory, state.start_ns)
            how = ''
            if reasons:
                how = (f' (it cannot keep within the limits: {reasons[-1]})' if reasons[-1] else
                       f' (the shortest stop within {request_plans.describe_limits(limits)})')
            response.message = (f'stopping in {state.trajectory.duration!r} s{how}, at rest at '
                                f'{_fmt(state.trajectory.goal)} m; {stamp}')
        elif outcome.replanned:
            stamp = self._publish_plan(hold_message, state.position[:state.dim], state.start_ns)
            response.message = f'stopped at {_fmt(state.position[:state.dim])} m; {stamp}'
        else:
            response.message = f'already at rest at {_fmt(state.position[:state.dim])} m'
        response.success = True
        self.get_logger().info(response.message)
        return response

    # --- the stream process -----------------------------------------------------

    def _on_stream_log(self, severity, text):
        # (stream.StreamProcess's thread for movement ends.) What the stream has to say.
        # One call site per severity: rclpy's logger raises ValueError when one call
        # site logs at another severity than the first time (an 'info' movement end,
        # then a 'warning' late resume, ended this thread: a loaded pair at a43dcae).
        logger = self.get_logger()
        if severity == 'warning':
            logger.warning(text)
        elif severity == 'error':
            logger.error(text)
        else:
            logger.info(text)

    def _on_stream_gone(self, status):
        # (stream.StreamProcess's reader thread.) No stream means no reference: say so
        # loudly; main() ends the node, a controller sees the topic stop. The log
        # first: main() may exit as soon as the flag is set, and this thread (a
        # daemon) with it - a loaded suite lost the message that way.
        self.get_logger().fatal(
            f'the publishing process (pid {self._stream.pid}) ended unexpectedly, exit status '
            f'{status!r}: reference_velocity is no longer published; the node shuts down')
        self._stream_lost = status

    @property
    def stream_alive(self):
        """Return False once the publishing process has ended without being asked to."""
        return self._stream_lost is False

    def stop_stream(self, final_zero=False, acked_timeout=0.0):
        """End the stream process (idempotent), after one zero velocity if ``final_zero``."""
        stream = self._stream
        if stream is not None:
            stream.close(final_zero, acked_timeout)

    def publish_zero(self, acked_timeout=0.0):
        """
        End the stream with one zero velocity (shutdown).

        With ``acked_timeout`` > 0 (seconds), wait up to that long until every
        subscriber has acknowledged it: at shutdown the process would otherwise
        exit before the zero leaves.
        """
        self.stop_stream(final_zero=True, acked_timeout=acked_timeout)

    def destroy_node(self):
        """End the stream process, then destroy the node."""
        self.stop_stream()
        return super().destroy_node()

    def _plan_within_limits(self, values, start, velocity=None, acceleration=None):
        """Plan ``values`` from a state within the limits (request_plans; tests wrap it)."""
        return request_plans.movement_within_limits(values, start, velocity, acceleration)

    def _publish_plan(self, build, what, start_ns):
        """Publish ``build(what, frame_id, start_ns)`` on ~/plan; return its stamp as text."""
        self._plan_last = (build, what, start_ns)  # published again on a frame_id change
        self._plan_pub.publish(build(what, self._values['frame_id'], start_ns))
        # Exact, so a client can tell this plan from earlier ones (client.py).
        return f'~/plan stamp {start_ns // NS}.{start_ns % NS:09d} s'

    def _publish_path(self, trajectory, start_ns):
        """Queue the sampled plan for ~/path, sent within PATH_PERIOD (_flush_path)."""
        self._path_request = self._path_last = (trajectory, start_ns)

    def _flush_path(self):
        """Publish the queued ~/path, each pose stamped when the reference passes it."""
        request, self._path_request = self._path_request, None
        if request is None:
            return
        trajectory, start_ns = request
        with self._path_lock:
            cached, offsets, path = self._path_cache
            if cached is not trajectory:
                path, offsets = self._build_path(trajectory)
                self._path_cache = (trajectory, offsets, path)
            path.header.stamp = _stamp(start_ns)
            for pose, offset in zip(path.poses, offsets):
                pose.header.stamp = _stamp(start_ns + offset)
            self._path_pub.publish(path)

    def _build_path(self, trajectory):
        # One Path and its PoseStamped objects are reused for every plan: building
        # 101 messages anew per accepted request cost milliseconds of the GIL, which
        # starved the publishing timer under a burst of requests.
        duration = trajectory.duration
        count = int(min(PATH_SAMPLES_MAX, max(2, np.ceil(duration * 100.0) + 1)))
        times = np.linspace(0.0, duration, count)
        positions = np.zeros((count, 3))
        positions[:, :trajectory.dim] = trajectory.position(times)
        frame_id = self._values['frame_id']
        pool = self._path_poses
        while len(pool) < count:
            pose = PoseStamped()
            pose.pose.orientation.w = 1.0
            pool.append(pose)
        path = self._path_msg
        path.header.frame_id = frame_id
        for pose, (x, y, z) in zip(pool, positions.tolist()):
            pose.header.frame_id = frame_id
            point = pose.pose.position
            point.x, point.y, point.z = x, y, z
        path.poses = pool[:count]
        return path, [int(round(t * 1e9)) for t in times]

    def describe_parameter(self, name):
        """Return the descriptor of ``name``; for ours, typed as the stored value."""
        descriptor = super().describe_parameter(name)
        # With dynamic typing rclpy writes the type of every value it is asked to set
        # into the descriptor, and when it refuses a request itself (read-only, out of
        # range) the other parameters of an atomic request keep the refused types.
        if name in params.SPECS and self.has_parameter(name):
            descriptor.type = self.get_parameter(name).type_.value
        return descriptor

    # --- introspection for tests and tools ----------------------------------

    @property
    def pending_trajectory(self):
        """Return the plan ~/start would run from rest (solved when parameters were accepted)."""
        return self._pending

    @property
    def running_motion(self):
        """Return the running movement (``.trajectory``, ``.start_ns``), or None at rest."""
        return self._reference.running()

    @property
    def stream_pid(self):
        """Return the process id of the publishing process."""
        return self._stream.pid

    @property
    def stream_scheduling(self):
        """Return '' if the publishing process has SCHED_FIFO at stream_priority, else why not."""
        return self._stream.scheduling

    @property
    def stream_placement(self):
        """Return '' if the publishing process runs on stream_cpu_affinity's CPUs, else why not."""
        return self._stream.placement

    @property
    def stream_transport(self):
        """Return the publishing process's DDS transport in words (dds_transport)."""
        return self._stream.transport

    @property
    def last_sample_ns(self):
        """Return the grid instant of the stream's last sample (ns), None before the first."""
        return self._reference.last_sample_ns


def _one_line(error):
    """Return an exception's message on one line, without rcl's source locations."""
    text = re.sub(r',? at \S+\.(?:c|cpp|hpp):\d+', '', str(error))
    return ' '.join(text.split()) or type(error).__name__


def main(args=None):
    """Run the node until SIGINT or SIGTERM; return the exit status."""
    # rclpy's own handlers shut the context down from the signal, so the final zero
    # velocity could not be published (and SIGTERM can surface as an RCLError).
    # Ours only ask the spin loop to end.
    requested = []

    def request_exit(signum, frame):
        requested.append(signum)

    previous = {sig: signal.signal(sig, request_exit) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    status = 0
    try:
        # rcl logs its own '[ERROR] ... [rcl]: Failed to parse ...' before raising;
        # the one line below says it better.
        rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.FATAL)
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        finally:
            rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.UNSET)
        node = MinJerkNode()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not requested and rclpy.ok() and node.stream_alive:
            executor.spin_once(timeout_sec=0.1)
        if not node.stream_alive:
            status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as error:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'invalid configuration: {_one_line(error)}')
        status = 1
    except Exception as error:  # rcl: unknown ros-args, a malformed params file, ...
        argv = sys.argv if args is None else args
        print(f'minjerk_node: {_one_line(params.explain_startup_error(error, argv))}',
              file=sys.stderr)
        status = 1
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.publish_zero(acked_timeout=ACK_TIMEOUT)
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status


if __name__ == '__main__':
    raise SystemExit(main())
