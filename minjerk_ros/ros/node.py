"""
The planner node: minimum-jerk movements on request, run by its stream node.

Parameters describe the next movement; every accepted change is solved at
once (trajectory.plan), an invalid or unsolvable one is refused with a reason
and the previous plan stays. ``~/start`` publishes the plan on ``~/plan``
(``trajectory_msgs/MultiDOFJointTrajectory``, stamped with its start) and
``~/stop`` asks the stream node to stop. The stream node
(``stream_node.StreamNode``, ``<name>_stream``: started here as a process of
its own unless ``stream_node`` names a running one) runs each plan and
publishes the reference at ``rate_hz``; its ``~/active_plan`` says which
plan is in force, which this node mirrors (``reference.Mirror``) to re-plan
from the state really in force and to confirm a start.

Threading and processes
-----------------------
* ``main()`` spins this node in program.MultiThreadedExecutor. Callback groups:
  the default one (mutually exclusive) runs the parameter services (they
  plan), ``~/start`` and the ``~/path`` timer, one at a time; ``~/stop`` has
  a group of its own, so a stop never waits behind planning; the stream's
  ``~/active_plan`` has one too (mirrored one message at a time, in order);
  the link group (reentrant) receives the stream's service replies. Neither
  blocks. A start or a stop waits (bounded) for the stream's confirmation,
  which those groups deliver: a node spun by a SingleThreadedExecutor
  cannot confirm anything (each wait times out with a refusal).
* A start publishes its plan with the start instant it has chosen: at rest
  just after planning, while moving ahead of ``MARGIN`` times the predicted
  planning time (``lead.PlanningTime``) plus the delivery lead
  (``lead.DeliveryLead``, from the measured deliveries: the end of planning
  to the source timestamp of the stream's reply) and planned from the
  mirrored state there. The stream takes
  it only where it continues the reference; refused (the instant has passed),
  it is planned again from a later instant, ``MAX_ATTEMPTS`` in all.
* ``_command_lock`` orders what reaches the stream: a stop cancels a start
  still planning (its reply says so). It does not wait for a plan already
  sent: the stream refuses a plan written before a stop it has carried out,
  and once the stop's echo is in, a plan sent before it and unconfirmed is
  cancelled, so a plan never starts after a stop.
* A daemon thread waits for the stream process; if it ends unasked, requests
  are refused from then on and ``main()`` exits with status 1.
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

from geometry_msgs.msg import PoseStamped
from minjerk_ros.motion import params, request_plans, vectors
from minjerk_ros.motion.lead import DeliveryLead, PlanningTime
from minjerk_ros.motion.reference import fmt as _fmt, Mirror, Movement, NS, plan_summary, \
    Reference, Rest
from minjerk_ros.ros import dds_transport
from minjerk_ros.ros.declare import canonical, declare_parameters
from minjerk_ros.ros.messages import find_stamp, nanoseconds, plan_message, set_stamp, \
    set_xyz, stamp_nanoseconds, stamp_text, trajectory_from_message, written_ns, xyz
from minjerk_ros.ros.program import MultiThreadedExecutor, one_line, run_node, spin_until
from minjerk_ros.ros.stream_node import PARAMETERS as STREAM_PARAMETERS, PLAN_QOS
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException, ParameterNotDeclaredException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

NODE_NAME = 'minjerk'
PATH_SAMPLES_MAX = 101  # poses in ~/path, evenly spaced in time
PATH_PERIOD = 0.05  # s, how soon ~/path follows an accepted plan, at the latest
MAX_ATTEMPTS = 5  # plans sent for one start before it is refused
MARGIN = 1.25  # time allowed for a re-plan's planning = MARGIN * the predicted (PlanningTime)
CONFIRM_TIMEOUT = 2.0  # s, longest wait for the stream to confirm a plan or answer a stop
CONFIRM_NS = int(CONFIRM_TIMEOUT * NS)
STREAM_START_TIMEOUT = 30.0  # s for a started stream to come up
EXIT_TIMEOUT = 1.5  # s for the stream process to exit when asked, then it is killed
# Parameters the stream node needs, forwarded to it when they change here.
FORWARDED = ('frame_id', 'publish_when_idle', 'stop_duration', 'max_velocity',
             'max_acceleration')
SWITCH_INTERVAL = 0.001  # s: a stop's thread gets the interpreter soon while one plans


def _plain(value):
    """Return a parameter value as plain Python: arrays as lists."""
    return value if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') \
        else list(value)


def _yaml(value):
    """Return a parameter value as the YAML text of a ``-p`` rule (JSON is YAML)."""
    return json.dumps(list(value) if isinstance(value, tuple) else value)


class ForkedStream:
    """
    A stream process forked before rclpy starts, given its command line later.

    ``main()`` forks it first, so that the stream node does not import Python,
    numpy and rclpy again once the planner has checked its parameters (half
    of the time to the first sample); ``start(argv, env)`` lets it run
    ``stream_node.main(argv)``, and a planner that never starts it closes it
    (``discard``). The same calls as ``subprocess.Popen`` otherwise.
    """

    def __init__(self):
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the stream process
            os.close(write)
            status = 1
            try:
                with os.fdopen(read, 'rb') as pipe:
                    data = pipe.read()
                if not data:
                    status = 0  # not needed
                else:
                    argv, env = json.loads(data)
                    os.environ.clear()
                    os.environ.update(env)
                    from minjerk_ros.ros import stream_node
                    status = stream_node.main(argv)
            finally:
                sys.stdout.flush()
                sys.stderr.flush()
                os._exit(status)
        os.close(read)
        self.pid = pid
        self.returncode = None
        self._write = write
        self._lock = threading.Lock()

    def start(self, argv, env):
        """Run the stream node with ``argv`` (its command line) in environment ``env``."""
        with os.fdopen(self._write, 'wb') as pipe:
            pipe.write(json.dumps([argv, env]).encode())
        self._write = None

    def discard(self):
        """End a stream process that was never started."""
        if self._write is not None:
            os.close(self._write)
            self._write = None
            self.wait(EXIT_TIMEOUT)

    def poll(self):
        """Return the exit status, or None while it runs."""
        with self._lock:
            if self.returncode is None:
                try:
                    pid, status = os.waitpid(self.pid, os.WNOHANG)
                except ChildProcessError:
                    return self.returncode
                if pid:
                    self.returncode = os.waitstatus_to_exitcode(status)
            return self.returncode

    def wait(self, timeout=None):
        """Wait for the exit status (``subprocess.TimeoutExpired`` after ``timeout`` s)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired('minjerk_stream', timeout)
            time.sleep(0.005)
        return self.returncode

    def send_signal(self, signum):
        """Send ``signum`` unless it has ended."""
        if self.poll() is None:
            os.kill(self.pid, signum)

    def kill(self):
        """Kill it unless it has ended."""
        self.send_signal(signal.SIGKILL)


class _UnknownParameters(ParameterNotDeclaredException):
    """rclpy's refusal of undeclared parameters, with a message naming them."""

    def __init__(self, message):
        # No upstream issue found; rclpy 7.1.6 lists the names from a spent generator.
        Exception.__init__(self, message)


class _Sent:
    """A plan sent to the stream and its confirmation (``result``: True, False, None)."""

    def __init__(self, msg, baseline, slack_ns, planned_ns):
        self.msg = msg
        self.baseline = baseline  # the ~/active_plan in force when it was sent
        self.slack_ns = slack_ns  # from rest the stream starts it on its next sample instant
        self.result = None
        self.start_ns = None  # the start instant the stream confirmed
        self.planned_ns = planned_ns  # the end of its planning, on the node clock
        self.delivery_ns = None  # from then to the stream taking or refusing it

    def confirmed_by(self, msg):
        """Return True if ``msg`` (an ~/active_plan) is this plan, running."""
        delay = stamp_nanoseconds(msg.header.stamp) - stamp_nanoseconds(self.msg.header.stamp)
        return 0 <= delay <= self.slack_ns and msg.points == self.msg.points


class MinJerkNode(Node):
    """Plan minimum-jerk movements on request; a stream node runs them."""

    def __init__(self, node_name=NODE_NAME, forked_stream=None, **kwargs):
        # The command lines this node's parameters come from: its own cli_args and,
        # as rclpy.init takes them by default, the process's arguments. rclpy keeps no
        # copy of the arguments a context was initialised with (no upstream issue
        # found; rclpy 7.1.6), so they are sys.argv, as rclpy.init(args=None) reads
        # them. The stream process is given the same ROS arguments.
        self._global_argv = list(sys.argv) if kwargs.get('use_global_arguments', True) else []
        self._cli_argv = list(kwargs.get('cli_args') or ())
        # Two command lines: '--' closes a --ros-args section of cli_args before
        # sys.argv's own words (a pytest's '-p no:cacheprovider' is no ROS rule).
        self._ros_argv = self._cli_argv + ['--'] + self._global_argv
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
        self._process = None
        self._stream_started = time.monotonic()  # when this node started its stream
        self._forked = forked_stream  # a ForkedStream to start, or None: a new process
        self._profile = None  # the DDS profile file written for the stream process
        self._closing = False
        self._stream_lost = False  # the exit status once the stream ended unasked
        try:
            self._setup()
        except Exception:
            self.destroy_node()
            raise

    # --- setup ----------------------------------------------------------------

    def _setup(self):
        values = declare_parameters(self, tuple(params.SPECS), check=self._check_overrides)
        # At start-up the values change from the defaults: a goal of another dimension
        # needs its via points from the same files and rules.
        given = set(self._parameter_overrides) & set(params.SPECS)
        reason = (params.check_snapshot(values) or
                  params.check_dimension_change(params.defaults(), values, given))
        if reason:
            raise ValueError(reason)
        self._values = values
        self._period_ns = int(round(NS / values['rate_hz']))
        self._lead = DeliveryLead()  # how far ahead of planning's end a re-plan starts
        self._planning = PlanningTime(MARGIN)  # recent re-plans' planning times
        self._reference = Mirror(values['initial_position'], self._now_ns)
        self._dim = len(values['initial_position'])
        self._echo = None  # the last ~/active_plan message
        self._echoes = 0  # ~/active_plan messages received
        self._command_lock = threading.Lock()
        self._generation = 0  # + 1 on every stop: a start planned before it is cancelled
        self._sent = None  # the last plan sent, until the stream has confirmed it

        own = not values['stream_node']
        name = f'{self.get_name()}_stream' if own else values['stream_node']
        self._stream_name = name if name.startswith('/') else \
            f'{self.get_namespace().rstrip("/")}/{name}'
        if own:
            self._start_stream_process(values)
        self._pending = self._plan_next(values)

        self.add_pre_set_parameters_callback(self._on_pre_set_parameters)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._commit_parameters)

        self._link_group = ReentrantCallbackGroup()
        self._stop_group = MutuallyExclusiveCallbackGroup()
        self._path_pub = self.create_publisher(
            Path, '~/path', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        # ~/plan: every plan sent to the stream, stamped with its start on the node
        # clock; ~/plan_preview: the accepted plan ~/start would run from rest, stamp 0.
        self._plan_pub = self.create_publisher(MultiDOFJointTrajectory, '~/plan', PLAN_QOS)
        self._plan_last = None  # (trajectory or msg, start_ns) of the last ~/plan message
        self._preview_pub = self.create_publisher(
            MultiDOFJointTrajectory, '~/plan_preview',
            QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        # A group of its own, mutually exclusive: echoes are mirrored one at a time, in
        # the order sent (rclpy's executor waits on a subscription again as soon as a
        # message is taken, so in a reentrant group two echoes could run at once).
        self._echo_sub = self.create_subscription(
            MultiDOFJointTrajectory, f'{self._stream_name}/active_plan', self._on_echo,
            PLAN_QOS, callback_group=MutuallyExclusiveCallbackGroup())
        self._stream_stop = self.create_client(
            Trigger, f'{self._stream_name}/stop', callback_group=self._link_group)
        self._stream_parameters = AsyncParameterClient(
            self, self._stream_name, callback_group=self._link_group)
        self._trigger_services = [
            self.create_service(Trigger, '~/start', self._on_start),
            self.create_service(Trigger, '~/stop', self._on_stop,
                                callback_group=self._stop_group)]
        # ~/path takes about a millisecond to serialise: sent from its own timer on
        # the steady clock (so also while a simulated clock is paused).
        self._path_timer = self.create_timer(
            PATH_PERIOD, self._flush_path, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_path(self._pending, self._now_ns())
        self._flush_path()
        self._preview_pub.publish(plan_message(self._pending, values['frame_id'], 0))
        # A context shut down without destroy_node() ends the stream process too.
        self.context.on_shutdown(self.stop_stream)

        if own:
            stream = (f'stream node {self._stream_name} (process {self._process.pid}, '
                      f'stream_transport {values["stream_transport"]}: '
                      f'{self._transport})')
        else:
            stream = f'stream node {self._stream_name} (running on its own)'
        self.get_logger().info(
            f'plans on {self._plan_pub.topic_name} (path on {self._path_pub.topic_name}), '
            f'run by {stream}; services '
            f'{", ".join(srv.service_name for srv in self._trigger_services)}; reference '
            f'at rest at {_fmt(values["initial_position"])} m; next movement to '
            f'{_fmt(values["goal"])} m: {plan_summary(self._pending)}')

    def _start_stream_process(self, values):
        """Start ``minjerk_stream`` as ``<name>_stream`` with this node's ROS arguments."""
        namespace, _, name = self._stream_name.rpartition('/')
        # Ours first (rcl takes the first matching remap), the user's next (their
        # remaps, params files, --log-level, --enclave), our values last (a later -p
        # wins): the stream runs with what this node validated.
        ros_args = ['--ros-args', '-r', f'__node:={name}', '-r', f'__ns:={namespace or "/"}',
                    '-r', f'plan:={self.resolve_topic_name("~/plan")}']
        ros_args += params.ros_argument_sections(self._ros_argv)
        ros_args.append('--ros-args')
        for parameter in STREAM_PARAMETERS:
            ros_args += ['-p', f'{parameter}:={_yaml(values[parameter])}']
        ros_args += ['-p', f'use_sim_time:={_yaml(self.get_parameter("use_sim_time").value)}']
        env = dict(os.environ)
        package_root = os.path.dirname(os.path.dirname(os.path.dirname(
            os.path.abspath(__file__))))
        env['PYTHONPATH'] = os.pathsep.join(
            p for p in (package_root, env.get('PYTHONPATH', '')) if p)
        self._transport = 'the middleware as configured'
        if values['stream_transport'] == 'udp':
            self._transport, self._profile = dds_transport.use_udp(env)
        self._stream_started = time.monotonic()
        if self._forked is not None:
            self._process = self._forked
            self._process.start(['minjerk_stream', '--exit-with-parent', *ros_args], env)
        else:
            self._process = subprocess.Popen(
                [sys.executable, '-m', 'minjerk_ros.ros.stream_node', '--exit-with-parent',
                 *ros_args], env=env, stdin=subprocess.DEVNULL)
        threading.Thread(target=self._watch_stream, name='stream watch', daemon=True).start()

    def _watch_stream(self):
        status = self._process.wait()
        if self._profile is not None:
            try:
                os.unlink(self._profile)
            except OSError:
                pass
        if not self._closing:
            # No stream means no reference: say so loudly; main() ends the node.
            self.get_logger().fatal(
                f'the stream process {self._stream_name} (pid {self._process.pid}) ended '
                f'unexpectedly, exit status {status!r}: reference_velocity is no longer '
                f'published; the node shuts down')
            self._stream_lost = status
            with self._command_lock:
                if self._sent is not None:
                    self._sent.result = False
            self._reference.adopt(self._reference.state)  # wakes every waiting request

    def stream_connected(self):
        """
        Return True once the stream node is seen both ways.

        Its ~/active_plan received, this node's ~/plan matched to its
        subscription, its ~/stop available.
        """
        if self._echo is None or not self._stream_stop.service_is_ready() or \
                self._plan_pub.get_subscription_count() == 0:
            return False
        namespace, _, name = self._stream_name.rpartition('/')
        return any(info.node_name == name and info.node_namespace == (namespace or '/')
                   for info in self.get_subscriptions_info_by_topic(self._plan_pub.topic_name))

    def wait_for_stream(self, timeout=STREAM_START_TIMEOUT):
        """Wait until the stream node is connected (``stream_connected``); return True then."""
        deadline = time.monotonic() + timeout
        # The echo wakes the wait; discovery of this node's ~/plan reader is polled.
        while not self.stream_connected():
            if not self.stream_alive or time.monotonic() > deadline:
                return False
            self._reference.wait_for(lambda: not self.stream_alive, 0.01)
        return True

    def _now_ns(self):
        return self.get_clock().now().nanoseconds

    # --- the stream's plan in force -----------------------------------------------

    def _on_echo(self, msg, info):
        """Mirror the stream's ~/active_plan; confirm or refuse the plan sent last."""
        received_ns = self._now_ns()
        previous = self._echo
        try:
            state = self._state_of(msg, previous)
        except ValueError as error:
            self.get_logger().error(f'{self._stream_name}/active_plan unreadable: {error}')
            return
        with self._command_lock:
            sent = self._sent
            if sent is not None:
                result = None
                if sent.confirmed_by(msg):
                    sent.start_ns = stamp_nanoseconds(msg.header.stamp)
                    result = True
                elif sent.baseline is not None and msg.header.stamp == sent.baseline.header.stamp \
                        and msg.points == sent.baseline.points:
                    result = False  # the stream said again what runs: refused
                elif state is not None:
                    # Something else came in force first (a stop asked meanwhile): the
                    # stream's refusal of this plan says that again.
                    sent.baseline = msg
                if result is not None:
                    sent.delivery_ns = self._delivery(sent, info, received_ns)
                    sent.result = result
                    self._sent = None
            self._echo = msg
            self._echoes += 1
        stamp = stamp_nanoseconds(msg.header.stamp)
        if state is None:  # the same plan again: the state in force is unchanged
            self._reference.adopt(self._reference._state, stamp)
        else:
            self._reference.adopt(state, stamp)

    def _delivery(self, sent, info, received_ns):
        """
        Return how long after its planning ended the stream took (or refused) ``sent``.

        The stream wrote its reply right then: the reply's source timestamp
        (the middleware's, the stream's system clock) less the end of planning
        on this node's clock, which is the system clock too unless the node
        runs on a simulated one; then (or with no source timestamp) the round
        trip to the reply, on the node clock.
        """
        source_ns = written_ns(info)
        if source_ns > 0 and not self.get_clock().ros_time_is_active:
            return source_ns - sent.planned_ns
        return received_ns - sent.planned_ns

    def _state_of(self, msg, previous):
        """Return the Movement or Rest of an ~/active_plan message (None: unchanged)."""
        if previous is not None and msg.header.stamp == previous.header.stamp and \
                msg.points == previous.points:
            return None
        start_ns = stamp_nanoseconds(msg.header.stamp)
        current = self._reference.state
        if len(msg.points) == 1:
            after = current if isinstance(current, Movement) else None
            return Rest(xyz(msg.points[0].transforms[0].translation), self._dim, after,
                        start_ns or None, None)
        trajectory = trajectory_from_message(msg)
        if trajectory.dim < self._dim:
            trajectory = trajectory_from_message(msg, self._dim)
        self._dim = trajectory.dim
        return Movement(trajectory, start_ns, 'moving', None)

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
        # What rcl changed or dropped before the node saw it (the node's own -p rules
        # win over the process's: they come last).
        handed = {name: _plain(p.value) for name, p in self._parameter_overrides.items()}
        reasons = params.scan_arguments(self._global_argv + ['--'] + self._cli_argv,
                                        self.get_fully_qualified_name(), handed)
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
            if parameter.name == 'use_sim_time' and self.stream_alive and \
                    self._process is not None:
                self._stream_parameters.set_parameters([parameter])
        staged = self._staged.pop(threading.get_ident(), None)
        if staged is None or staged[0] != tuple(p.name for p in parameters):
            return  # not ours (declarations, foreign parameters)
        _, values, trajectory, replan = staged
        reframed = values['frame_id'] != self._values['frame_id']
        if reframed:
            with self._path_lock:
                self._path_cache = (None, None, None)
        self._forward(values)
        self._values = values
        self._pending = trajectory
        self._preview_pub.publish(plan_message(trajectory, values['frame_id'], 0))
        if reframed and not replan and self._path_last is not None:
            self._publish_path(*self._path_last)  # again, in the new frame
        if reframed and self._plan_last is not None:
            # Latched: late joiners get the new frame (the stream ignores the plan in force).
            msg, _ = self._plan_last
            msg.header.frame_id = values['frame_id']
            self._plan_pub.publish(msg)
        if replan:
            self._publish_path(trajectory, self._now_ns())
            self.get_logger().info(
                f'accepted movement to {_fmt(values["goal"])} m: {plan_summary(trajectory)}')

    def _refuse(self, reason):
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
                base, origin = vectors.pad3(state.trajectory.goal), 'goal of the running movement'
            else:
                base, origin = state.position, 'current reference position'
            try:
                start = vectors.project(base, dim, origin)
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
        """Refuse a request once the stream process has gone; True if refused."""
        if self.stream_alive:
            return False
        response.success = False
        response.message = (f'not {what}: the stream process has ended (exit status '
                            f'{self._stream_lost!r}); restart the node')
        self.get_logger().error(response.message)
        return True

    def _refused(self, response, message, level='warning'):
        response.success = False
        response.message = message
        # One call site per severity: rclpy's logger refuses a call site that logs at
        # another severity than it did the first time.
        if level == 'error':
            self.get_logger().error(message)
        elif level == 'info':
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)
        return response

    def _on_start(self, request, response):
        if self._refuse_without_stream(response, 'started'):
            return response
        if self._no_clock_yet():
            return self._refused(response, (
                'not started: use_sim_time is true and no /clock message has been received '
                'yet (the node clock reads 0); start the clock source first'))
        # A stream this node started may still be coming up (a loaded machine): up to
        # STREAM_START_TIMEOUT from its start; a stream named by stream_node is running.
        wait = CONFIRM_TIMEOUT
        if self._process is not None:
            wait = max(wait, self._stream_started + STREAM_START_TIMEOUT - time.monotonic())
        if not self.stream_connected() and not self.wait_for_stream(wait):
            return self._refused(response, (
                f'not started: the stream node {self._stream_name} is not connected yet '
                f'(is it running, its plan topic remapped to {self._plan_pub.topic_name}?)'))
        values = self._values
        generation = self._generation
        try:
            outcome = self._send_start(values, generation)
        except ValueError as error:  # PlanningError is a ValueError
            return self._refused(response, f'not started: {error}')
        if outcome is None:
            return self._refused(response, 'not started: cancelled by ~/stop', 'info')
        trajectory, start_ns, replanned = outcome
        self._publish_path(trajectory, start_ns)
        how = ', re-planned from the moving reference' if replanned else ''
        response.success = True
        chosen = request_plans.chosen_duration_note(values)
        response.message = (f'started to {_fmt(trajectory.goal)} m: '
                            f'{plan_summary(trajectory)}{chosen}{how}; '
                            f'~/plan stamp {stamp_text(start_ns)}')
        self.get_logger().info(response.message)
        return response

    def _send_start(self, values, generation):
        """
        Plan, send and confirm a start; return (trajectory, start_ns, replanned).

        None if a stop came meanwhile. Raises ValueError with the reason when it
        cannot be planned or the stream refused it ``MAX_ATTEMPTS`` times.
        """
        dim = len(values['goal'])
        what = 'moving reference'
        reasons = []
        for attempt in range(MAX_ATTEMPTS):
            state = self._reference.state
            began = self._now_ns()
            lead = self._lead.lead_ns
            allowance = self._planning.allowance_ns(attempt)
            moving = isinstance(state, Movement) and not Reference.ends_by(
                state, began + lead + allowance)
            if moving:
                # On the movement's sample grid, so that a sample is the start state.
                start_ns = began + lead + allowance
                start_ns += -(start_ns - state.start_ns) % self._period_ns
                p, v, a = Reference.state_at(state, start_ns)
                trajectory = self._plan_within_limits(
                    values, vectors.project(p, dim, what),
                    vectors.project(v, dim, 'velocity of the ' + what),
                    vectors.project(a, dim, 'acceleration of the ' + what))
                finished = self._now_ns()
                self._planning.record(finished - began)
                if finished + lead > start_ns:
                    reasons.append(f'planning took {(finished - began) * 1e-6:.1f} ms, '
                                   f'longer than predicted')
                    continue  # again from a later instant
            else:
                rest = Reference.rest_of(state, began)
                if values['start']:
                    origin = np.asarray(values['start'], dtype=float)
                else:
                    origin = vectors.project(rest.position, dim, 'current reference position')
                ready = self._pending
                trajectory = ready if np.array_equal(ready.start, origin) else \
                    self._plan_within_limits(values, origin)
                # The stream starts it at its first sample instant after planning ended
                # (the first one not yet taken from this instant on), or, while the
                # movement in force (a stop) still ends, once it has ended.
                finished = self._now_ns()
                start_ns = finished + 1
                if isinstance(state, Movement):
                    start_ns = max(start_ns, state.start_ns + int(round(
                        state.trajectory.duration * NS)))
            msg = plan_message(trajectory, values['frame_id'], start_ns)
            with self._command_lock:
                if self._generation != generation or not self.stream_alive:
                    return None
                sent = self._sent = _Sent(msg, self._echo, 0 if moving else CONFIRM_NS,
                                          finished)
                self._plan_pub.publish(msg)
                self._plan_last = (msg, start_ns)
            self._reference.wait_for(lambda: sent.result is not None, CONFIRM_TIMEOUT)
            if sent.result:
                self._lead.taken(sent.delivery_ns)
                if sent.start_ns != start_ns:  # moved onto the stream's sample grid
                    set_stamp(msg.header.stamp, sent.start_ns)
                    with self._command_lock:
                        if self._plan_last is not None and self._plan_last[0] is msg:
                            self._plan_pub.publish(msg)  # the start instant that runs
                            self._plan_last = (msg, sent.start_ns)
                return trajectory, sent.start_ns, moving
            if sent.result is None:
                with self._command_lock:
                    if self._sent is sent:
                        self._sent = None
                raise ValueError(f'the stream node {self._stream_name} did not confirm the '
                                 f'plan within {CONFIRM_TIMEOUT!r} s')
            if self._generation != generation:
                return None
            reasons.append('the stream had passed its start instant')
            self._lead.refused(sent.delivery_ns)
        raise ValueError(f'{MAX_ATTEMPTS} plans in a row came too late for the stream '
                         f'({reasons[-1]}); the reference goes on unchanged')

    def _on_stop(self, request, response):
        if self._refuse_without_stream(response, 'stopped'):
            return response
        with self._command_lock:
            self._generation += 1  # a start still planning never sends its plan
            sent = self._sent
        # A plan sent before this stop and not confirmed yet is not waited for: the
        # stream refuses a plan written before the stop it has carried out, and one it
        # took before it is stopped by it.
        if not self._stream_stop.service_is_ready() and \
                not self._stream_stop.wait_for_service(CONFIRM_TIMEOUT):
            return self._refused(response, (
                f'not stopped: the stream node {self._stream_name} offers no ~/stop (is it '
                f'running?)'), 'error')
        done = threading.Event()
        future = self._stream_stop.call_async(Trigger.Request())
        future.add_done_callback(lambda _: done.set())
        if not (future.done() or done.wait(CONFIRM_TIMEOUT)) or future.result() is None:
            future.cancel()
            return self._refused(response, (
                f'not stopped: the stream node {self._stream_name} did not answer its ~/stop '
                f'within {CONFIRM_TIMEOUT!r} s'), 'error')
        reply = future.result()
        response.success = reply.success
        response.message = reply.message.replace('~/active_plan stamp', '~/plan stamp')
        found = find_stamp(reply.message, '~/active_plan stamp')
        if found:
            stamp, _ = found
            # The mirror, not the echo (_on_echo adopts the state after storing the echo),
            # and the instant adopted, not the state's (a short stop may be over by now).
            self._reference.wait_for(lambda: self._reference.adopted_ns == stamp,
                                     CONFIRM_TIMEOUT)
            self._cancel_sent(sent)
            state = self._reference.state
            if isinstance(state, Movement) and state.start_ns == stamp:
                state = state._replace(kind='stopping')
                self._reference.adopt(state, stamp)
            with self._command_lock:
                echo = self._echo
                if self._sent is None and echo is not None and \
                        stamp_nanoseconds(echo.header.stamp) == stamp:
                    # ~/plan shows the stop too (the stream ignores the plan in force).
                    self._plan_pub.publish(echo)
                    self._plan_last = (echo, stamp)
            if isinstance(state, Movement) and state.start_ns == stamp:
                self._publish_path(state.trajectory, stamp)
        else:
            self._cancel_sent(sent)
        self.get_logger().info(response.message)
        return response

    def _cancel_sent(self, sent):
        """
        Refuse ``sent`` (sent before a stop the stream has answered) if still unconfirmed.

        The stream echoes on one reliable writer, in order: had it taken the plan
        before the stop, its echo would have come before the stop's. Taken after
        the stop it never is (written before it): its start is cancelled.
        """
        if sent is None:
            return
        with self._command_lock:
            if sent.result is not None:
                return
            sent.result = False
            if self._sent is sent:
                self._sent = None
        self._reference.wake()

    # --- the stream -------------------------------------------------------------

    def _forward(self, values):
        """Give the stream node the changed values it uses; wait (bounded) for its answer."""
        changed = [Parameter(name, value=values[name]) for name in FORWARDED
                   if values[name] != self._values[name]]
        if not changed or not self.stream_alive:
            return
        done = threading.Event()
        future = self._stream_parameters.set_parameters(changed)
        future.add_done_callback(lambda _: done.set())
        if not (future.done() or done.wait(CONFIRM_TIMEOUT)):
            self.get_logger().error(
                f'{self._stream_name} did not confirm '
                f'{", ".join(p.name for p in changed)} within {CONFIRM_TIMEOUT!r} s')
            return
        for parameter, result in zip(changed, future.result().results):
            if not result.successful:
                self.get_logger().error(f'{self._stream_name} refused {parameter.name}: '
                                        f'{result.reason}')

    @property
    def stream_alive(self):
        """Return False once the stream process has ended without being asked to."""
        return self._stream_lost is False

    @property
    def stream_name(self):
        """Return the fully qualified name of the stream node that runs the plans."""
        return self._stream_name

    def stop_stream(self, timeout=EXIT_TIMEOUT):
        """End the stream process this node started (idempotent); it publishes a final zero."""
        self._closing = True
        process = self._process
        if process is None or process.poll() is not None:
            return
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout)

    def destroy_node(self):
        """End the stream process, then destroy the node."""
        self.stop_stream()
        return super().destroy_node()

    def _plan_within_limits(self, values, start, velocity=None, acceleration=None):
        """Plan ``values`` from a state within the limits (request_plans; tests wrap it)."""
        return request_plans.movement_within_limits(values, start, velocity, acceleration)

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
            set_stamp(path.header.stamp, start_ns)
            for pose, offset in zip(path.poses, offsets):
                set_stamp(pose.header.stamp, start_ns + offset)
            self._path_pub.publish(path)

    def _build_path(self, trajectory):
        # One Path and its PoseStamped objects are reused for every plan: building
        # 101 messages anew per accepted request costs milliseconds of the GIL, enough
        # to starve the node's other callbacks under a burst of requests.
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
        for pose, position in zip(pool, positions.tolist()):
            pose.header.frame_id = frame_id
            set_xyz(pose.pose.position, position)
        path.poses = pool[:count]
        return path, [nanoseconds(t) for t in times]

    def describe_parameter(self, name):
        """
        Return the descriptor of ``name``; for ours, typed as the stored value.

        With dynamic typing rclpy writes the type of every value it is asked to
        set into the stored descriptor, before the request is accepted or
        refused (test_param_files.py shows it).
        """
        descriptor = super().describe_parameter(name)
        # No upstream issue found; rclpy 7.1.6 types the descriptor with refused values.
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
        """Return the process id of the stream process this node started (None if none)."""
        return None if self._process is None else self._process.pid


def main(args=None):
    """Run the node until SIGINT, SIGTERM or SIGHUP; return the exit status."""
    sys.setswitchinterval(SWITCH_INTERVAL)

    def spin(node, executor, stop):
        spin_until(executor, stop, lambda: node.stream_alive)
        return 0 if node.stream_alive else 1

    def refused(error):
        if isinstance(error, (ValueError, ParameterException)):
            rclpy.logging.get_logger(NODE_NAME).fatal(f'invalid configuration: {one_line(error)}')
        else:  # rcl refused the command line: unknown ROS arguments, a params file
            argv = sys.argv if args is None else args
            print(f'minjerk_node: {one_line(params.explain_startup_error(error, argv))}',
                  file=sys.stderr)

    def last_words(node):
        with node._command_lock:
            node._generation += 1  # a plan being computed never starts
        node.stop_stream()  # its final zero first

    # Before rclpy starts: the stream process then needs no imports of its own.
    forked = ForkedStream()
    # Threads: one start or parameter set, one stop, the stream's echoes, and the
    # link group's replies that both wait for.
    try:
        status = run_node(NODE_NAME, lambda: MinJerkNode(forked_stream=forked), args=args,
                          executor=lambda: MultiThreadedExecutor(num_threads=6), body=spin,
                          errors=(Exception,), on_error=refused, last_words=last_words,
                          shutdown_timeout=0.5)
    finally:
        forked.discard()  # a node that did not start never started it
    busy = [t for t in threading.enumerate() if t is not threading.main_thread() and
            not t.daemon and t.is_alive()]
    if busy:
        # An executor thread still planning (concurrent.futures joins its threads at
        # exit): its plan is cancelled, so leave without it.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(status)
    return status


if __name__ == '__main__':
    raise SystemExit(main())
