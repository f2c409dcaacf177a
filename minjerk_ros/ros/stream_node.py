"""
The stream node: runs the plans it receives and publishes the reference at a fixed rate.

``minjerk_stream`` (``ros2 run minjerk_ros minjerk_stream``; started by
``minjerk_node`` as ``<planner>_stream``, visible like any node) owns the
reference that runs. Its interface:

* ``plan`` (subscription, ``trajectory_msgs/MultiDOFJointTrajectory``): a plan
  to run, exactly (quintic Hermite through each point's position, velocity
  and acceleration, ``messages.trajectory_from_message``), from
  ``header.stamp`` (zero: the next sample). It is taken only where it
  continues the reference (same position and velocity at its start instant,
  an instant not yet sampled: ``Reference.run_plan``); otherwise it is
  refused with a warning and the reference goes on unchanged. A plan written
  (its middleware source timestamp) or stamped before the last stop was
  carried out is refused: a stop cancels every plan sent before it, wherever
  it is on its way. A message with no points is a stop; one equal to the plan
  in force is ignored.
* ``~/stop`` (``std_srvs/Trigger``): the stop from the state in force, computed
  here the moment it is asked for; the reply says how long it takes and where
  it comes to rest.
* ``~/active_plan`` (``MultiDOFJointTrajectory``, transient local): the plan
  in force, stamped with its start; a reference at rest is one point
  (``messages.hold_message``). Published on every change.
* ``reference_velocity`` (``Twist`` or ``TwistStamped``), ``reference_pose``
  (``PoseStamped``) at ``rate_hz`` on a fixed grid of the node clock;
  ``/diagnostics`` once a second.

Threading
---------
* The sample loop (``run``, the main thread) samples the ``Reference`` and
  publishes. With ``stream_priority`` > 0 it runs at SCHED_FIFO at that
  priority, every other thread of the process one below (``realtime``), set
  once the node is up. It never plans, logs or waits for a request: what it
  has to say goes through a queue to the executor thread.
* The executor thread (a SingleThreadedExecutor, started before the priorities
  are set) runs every callback: ``plan``, ``~/stop``, the parameter services,
  ``/clock`` and the diagnostics and log timer. A plan or a stop is one swap
  of the Reference's state under its lock (held for a few bytecodes), so a
  sample never waits for it.
"""

from collections import deque
import gc
import os
import sys
import threading
import time
import traceback

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from minjerk_ros.motion import params, request_plans
from minjerk_ros.motion.reference import fmt, Movement, NS, Reference, Rest
from minjerk_ros.planning.stopping import plan_stop
from minjerk_ros.ros.declare import canonical, declare_parameters
from minjerk_ros.ros.messages import hold_message, JOINT_NAME, plan_message, set_stamp, \
    set_xyz, stamp_nanoseconds, stamp_text, trajectory_from_message, written_ns
from minjerk_ros.ros.program import one_line, run_node, spin_until
from minjerk_ros.ros.realtime import helper_priority, use_cpus, use_fifo, use_normal
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType, JumpThreshold
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from trajectory_msgs.msg import MultiDOFJointTrajectory

NODE_NAME = 'minjerk_stream'
# The parameters of params.SPECS this node uses (the planner forwards its own).
PARAMETERS = ('initial_position', 'rate_hz', 'frame_id', 'publish_when_idle', 'stamped',
              'stop_duration', 'max_velocity', 'max_acceleration', 'stream_priority',
              'stream_cpu_affinity')
SIM_CLOCK_POLL = 0.1  # s, longest sleep of the loop on a simulated clock (woken by jumps)
SWITCH_INTERVAL = 0.0002  # s: the loop gets the interpreter soon after it wakes
DIAGNOSTICS_PERIOD = 1.0  # s
EVENTS_PERIOD = 0.02  # s, how soon the loop's events are logged
EXIT_GRACE = 3.0  # s from the final zero to the process's end at the latest
ACK_TIMEOUT = 0.1  # s, longest wait at exit for subscribers to acknowledge the final zero
# /diagnostics levels: WARN above these, ERROR if the largest gap exceeds GAP_ERROR periods.
LATE_WARN = 0.01  # fraction of samples published late (more than a period after due)
GAP_ERROR = 10.0
# Latched for late joiners; deep enough that a burst of changes arrives whole (a
# reliable writer of depth 1 replaces a sample its reader has not acknowledged yet).
PLAN_QOS = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Reliable and deep enough that a plan followed at once by a stop is not lost.
COMMAND_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)


class StreamNode(Node):
    """Run received plans and stream the reference velocity and pose."""

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        values = declare_parameters(self, PARAMETERS)
        self.add_pre_set_parameters_callback(
            lambda parameters: [canonical(p) for p in parameters])
        self.add_on_set_parameters_callback(self._validate_parameters)
        self._values = values
        self.get_logger().debug(f'parameters: {values}')
        self.period_ns = int(round(NS / values['rate_hz']))
        self._clock = self.get_clock()
        self.reference = Reference(values['initial_position'], self.period_ns,
                                   lambda: self._clock.now().nanoseconds,
                                   plan=request_plans.plan_on_grid)
        self._stamped = values['stamped']
        kind = TwistStamped if self._stamped else Twist
        self._velocity_type = kind
        self._velocity_msg = kind()
        self._pose_msg = PoseStamped()
        self._pose_msg.pose.orientation.w = 1.0
        self._velocity_pub = self.create_publisher(kind, 'reference_velocity', 10)
        self._pose_pub = self.create_publisher(PoseStamped, 'reference_pose', 10)
        self._active_pub = self.create_publisher(
            MultiDOFJointTrajectory, '~/active_plan', PLAN_QOS)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._active = None  # the message of the plan in force
        self._stopped_ns = 0  # node clock when the last stop was carried out
        self._stopped_wall_ns = 0  # the same instant on the system clock (source timestamps)
        self._wake = threading.Event()  # set on every change the loop should see at once
        self._echo(self.reference.state)
        self._plan_sub = self.create_subscription(
            MultiDOFJointTrajectory, 'plan', self._on_plan, COMMAND_QOS)
        self._stop_srv = self.create_service(Trigger, '~/stop', self._on_stop)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._events = deque()  # (severity, text) from the sample loop, logged by a timer
        self.create_timer(EVENTS_PERIOD, self._log_events, clock=steady)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics, clock=steady)
        self._jump = self._clock.create_jump_callback(
            JumpThreshold(min_forward=Duration(nanoseconds=1),
                          min_backward=Duration(nanoseconds=-1), on_clock_change=True),
            post_callback=self._on_jump)
        self.scheduling = 'not set yet'
        self.placement = ''
        self._stats = _Stats(self.period_ns)
        self._announced = self.reference.state

    # --- parameters -----------------------------------------------------------

    def _validate_parameters(self, parameters):
        values = dict(self._values)
        for parameter in parameters:
            if parameter.name not in PARAMETERS:
                continue
            value, reason = params.check_value(parameter.name, parameter.value)
            if reason:
                self.get_logger().warning(f'refused: {reason}')
                return SetParametersResult(successful=False, reason=reason)
            values[parameter.name] = value
        self._values = values
        return SetParametersResult(successful=True)

    # --- plans and stops --------------------------------------------------------

    def _echo(self, state):
        """Publish the plan in force on ~/active_plan."""
        frame_id = self._values['frame_id']
        if isinstance(state, Movement):
            msg = plan_message(state.trajectory, frame_id, state.start_ns)
        else:
            msg = hold_message(state.position[:state.dim], frame_id, state.start_ns or 0)
        self._active = msg
        self._active_pub.publish(msg)
        self._wake.set()

    def _on_plan(self, msg, info):
        log = self.get_logger()
        if not msg.points:
            outcome, how = self.stop()
            log.info(f'plan with no points: {how}')
            return
        if self._active is not None and msg.points == self._active.points and \
                msg.header.stamp == self._active.header.stamp:
            self._active_pub.publish(self._active)  # the plan in force, sent again: runs on
            return
        stamp_ns = stamp_nanoseconds(msg.header.stamp)
        written = written_ns(info)
        if (stamp_ns and stamp_ns < self._stopped_ns) or 0 < written < self._stopped_wall_ns:
            # Sent before a stop that has been carried out (it may arrive after it).
            log.warning(f'plan refused: stamped {stamp_ns / NS!r} s and written '
                        f'{written / NS!r} s (system clock), before the last stop '
                        f'(carried out at {self._stopped_ns / NS!r} s, '
                        f'{self._stopped_wall_ns / NS!r} s on the system clock)')
            self._active_pub.publish(self._active)
            return
        try:
            trajectory = self._trajectory(msg)
        except ValueError as error:
            log.warning(f'plan refused: {error}')
            self._active_pub.publish(self._active)  # processed: the plan in force stays
            return
        start_ns = stamp_nanoseconds(msg.header.stamp) or None
        state, reason = self.reference.run_plan(trajectory, start_ns)
        if state is None:
            log.warning(f'plan refused: {reason}')
            self._active_pub.publish(self._active)
            return
        self._echo_exact(msg, state)
        log.info(f'running a plan to {fmt(trajectory.goal)} m in {trajectory.duration!r} s '
                 f'from {stamp_text(state.start_ns)}')

    def _echo_exact(self, msg, state):
        """Echo the received message itself (restamped): both sides rebuild the same curve."""
        echo = MultiDOFJointTrajectory()
        echo.header.frame_id = msg.header.frame_id
        set_stamp(echo.header.stamp, state.start_ns)
        echo.joint_names = [JOINT_NAME]
        echo.points = msg.points
        self._active = echo
        self._active_pub.publish(echo)
        self._wake.set()

    def _trajectory(self, msg):
        """Rebuild a plan; 2-D where the reference is 2-D even if the plan keeps y at zero."""
        trajectory = trajectory_from_message(msg)
        state = self.reference.state
        dim = state.trajectory.dim if isinstance(state, Movement) else state.dim
        return trajectory if trajectory.dim >= dim else trajectory_from_message(msg, dim)

    def stop(self):
        """Stop from the state in force; return (Outcome, text saying what happens)."""
        values = self._values
        stops = []
        self._stopped_ns = self._clock.now().nanoseconds
        self._stopped_wall_ns = time.time_ns()  # the middleware's source timestamps' clock

        def stopper(p, v, a):
            stop = plan_stop(p, v, a, values['stop_duration'], values['max_velocity'],
                             values['max_acceleration'])
            stops.append(stop)
            return stop.trajectory  # None: rest at once

        try:
            outcome = self.reference.stop_now(stopper)
        except Exception as error:  # (PlanningError, or a defect) the stop still stops
            self.get_logger().error(
                f'no stop trajectory ({one_line(error)}): the reference rests at once')
            stops.clear()
            outcome = self.reference.stop_now(lambda p, v, a: None)
        state = outcome.state
        how = ''
        if stops:
            how = f' ({stops[-1].duration_note}' + (
                f'; {stops[-1].reason})' if stops[-1].reason else ')')
        if isinstance(state, Movement):
            self._echo(state)
            text = (f'stopping in {state.trajectory.duration!r} s{how}, at rest at '
                    f'{fmt(state.trajectory.goal)} m')
        elif outcome.replanned:
            self._echo(state)
            text = f'stopped at {fmt(state.position[:state.dim])} m{how}'
        else:
            return outcome, f'already at rest at {fmt(state.position[:state.dim])} m'
        stamp = self._active.header.stamp
        return outcome, f'{text}; ~/active_plan stamp {stamp_text(stamp_nanoseconds(stamp))}'

    def _on_stop(self, request, response):
        _, response.message = self.stop()
        response.success = True
        self.get_logger().info(response.message)
        return response

    def _on_jump(self, jump):
        # Every /clock message (sim time) and every jump: the loop looks again at once.
        # A clock that went back is handled by the next sample (Reference.sample).
        self._wake.set()

    # --- the sample loop ------------------------------------------------------

    def run(self, stop):
        """Sample and publish until ``stop`` is set (an Event); return 0."""
        gc.freeze()
        sys.setswitchinterval(SWITCH_INTERVAL)
        clock, reference, wake = self._clock, self.reference, self._wake
        while not stop.is_set():
            wake.clear()
            now_ns = clock.now().nanoseconds
            sim = clock.ros_time_is_active
            if sim and now_ns == 0:  # no /clock yet: no grid, nothing to publish
                wake.wait(SIM_CLOCK_POLL)
                continue
            sample = reference.sample(now_ns)
            if sample is not None:
                self._stats.add(sample.t_ns, now_ns, sample.skipped_ns)
                self._emit(sample, sim)
                continue
            if sim:
                wake.wait(SIM_CLOCK_POLL)  # set by the jump callback of every /clock
            else:
                wake.wait(max(0, reference.next_due_ns() - now_ns) / NS)
        return 0

    def _emit(self, sample, sim):
        state = sample.state
        if sample.back_ns:
            self._events.append(('echo', state))
            self._events.append((
                'warning', f'the clock jumped back by {sample.back_ns / NS!r} s (to '
                f'{sample.t_ns / NS!r} s): the reference rests at '
                f'{fmt(state.position[:state.dim])} m; nothing replays'))
        if isinstance(state, Rest) and sample.ended is None:
            first = state is not self._announced and state.after is not None
            self._announced = state
            if not (first or self._values['publish_when_idle']):
                return
        self._publish(sample.t_ns, sample.velocity, sample.position)
        if sample.ended is None:
            return
        self._announced = state
        trajectory = sample.ended.trajectory
        end_ns = sample.ended.start_ns + int(round(trajectory.duration * NS))
        previous_ns = sample.t_ns - sample.skipped_ns - self.period_ns
        if sample.skipped_ns > 0 and end_ns < sample.t_ns - self.period_ns:
            what = 'the clock jumped forward' if sim else 'the stream resumed late'
            self._events.append((
                'warning', f'{what} by {(sample.t_ns - previous_ns) / NS!r} s (from '
                f'{previous_ns / NS!r} s to {sample.t_ns / NS!r} s), past the end of the '
                f'movement at {end_ns / NS!r} s: it ends at the goal {fmt(trajectory.goal)} m'))
        else:
            self._events.append(('info', f'movement ended at rest at {fmt(trajectory.goal)} m'))

    def _publish(self, t_ns, velocity, position):
        msg = self._velocity_msg
        pose = self._pose_msg
        frame_id = self._values['frame_id']
        if self._stamped:
            set_stamp(msg.header.stamp, t_ns)
            msg.header.frame_id = frame_id
            linear = msg.twist.linear
        else:
            linear = msg.linear
        set_xyz(linear, velocity)
        set_xyz(pose.pose.position, position)
        set_stamp(pose.header.stamp, t_ns)
        pose.header.frame_id = frame_id
        self._velocity_pub.publish(msg)
        self._pose_pub.publish(pose)

    def publish_zero(self, ack_timeout=ACK_TIMEOUT):
        """Publish one zero velocity (at exit), waiting up to ``ack_timeout`` s for acks."""
        msg = self._velocity_type()
        if self._stamped:
            msg.header.stamp = self._clock.now().to_msg()
            msg.header.frame_id = self._values['frame_id']
        self._velocity_pub.publish(msg)
        if ack_timeout > 0.0:
            self._velocity_pub.wait_for_all_acked(Duration(seconds=ack_timeout))

    # --- what the loop has to say ---------------------------------------------

    def _log_events(self):
        logger = self.get_logger()
        while self._events:
            severity, text = self._events.popleft()
            if severity == 'echo':  # a state the loop swapped in (a clock jump back)
                self._echo(text)
                continue
            # One call site per severity: rclpy's logger refuses a call site that
            # logs at another severity than it did the first time.
            if severity == 'warning':
                logger.warning(text)
            else:
                logger.info(text)

    def _publish_diagnostics(self):
        status = DiagnosticStatus(name=f'{self.get_fully_qualified_name()}: reference stream',
                                  hardware_id=self.get_fully_qualified_name())
        figures = self._stats.take()
        level, summary = DiagnosticStatus.OK, 'streaming'
        if self.scheduling:
            level, summary = DiagnosticStatus.WARN, f'streaming with {self.scheduling}'
        if figures['late_fraction'] > LATE_WARN:
            level, summary = DiagnosticStatus.WARN, 'samples late'
        if figures['max_gap_periods'] > GAP_ERROR:
            level, summary = DiagnosticStatus.ERROR, 'the stream stalled'
        if self._values['stream_priority'] == 0 and level == DiagnosticStatus.WARN and \
                summary.startswith('streaming with'):
            level, summary = DiagnosticStatus.OK, 'streaming (normal scheduler)'
        state = self.reference.state
        plan = 'at rest' if isinstance(state, Rest) else (
            f'{state.kind} to {fmt(state.trajectory.goal)} m, '
            f'{state.trajectory.duration!r} s from {state.start_ns / NS!r} s')
        status.level, status.message = level, summary
        status.values = [KeyValue(key=k, value=v) for k, v in (
            ('rate_hz', f'{self._values["rate_hz"]!r}'),
            ('achieved_rate_hz', f'{figures["rate_hz"]:.3f}'),
            ('samples', str(figures['samples'])),
            ('samples_late', str(figures['late'])),
            ('samples_skipped', str(figures['skipped'])),
            ('largest_gap_s', f'{figures["max_gap_s"]:.6f}'),
            ('scheduling', self.scheduling or
             f'SCHED_FIFO priority {self._values["stream_priority"]}'),
            ('placement', self.placement or 'as configured'),
            ('plan', plan))]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self._clock.now().to_msg()
        self._diagnostics_pub.publish(array)


class _Stats:
    """Figures of the samples since the last report: written by the loop, read by the timer."""

    def __init__(self, period_ns):
        self._period_ns = period_ns
        self._reset(None)

    def _reset(self, began):
        self.samples = self.late = self.skipped = 0
        self.max_gap_ns = 0
        self.began = began
        self.last = None

    def add(self, t_ns, now_ns, skipped_ns):
        self.samples += 1
        self.skipped += skipped_ns // self._period_ns
        if now_ns - t_ns > self._period_ns:
            self.late += 1
        if self.last is not None:
            self.max_gap_ns = max(self.max_gap_ns, now_ns - self.last)
        if self.began is None:
            self.began = now_ns
        self.last = now_ns

    def take(self):
        samples, began, last = self.samples, self.began, self.last
        figures = {
            'samples': samples, 'late': self.late, 'skipped': self.skipped,
            'late_fraction': self.late / samples if samples else 0.0,
            'rate_hz': (samples - 1) * NS / (last - began) if samples > 1 and last > began
            else 0.0,
            'max_gap_s': self.max_gap_ns / NS,
            'max_gap_periods': self.max_gap_ns / self._period_ns}
        self._reset(last)
        return figures


def main(args=None):
    """Run the stream node until SIGINT, SIGTERM or SIGHUP; return the exit status."""
    parent = os.getppid() if '--exit-with-parent' in (args or sys.argv) else None

    def run(node, executor, stop):
        def spin():
            try:
                while not stop.is_set():
                    try:
                        # (A changed parent: the planner has gone.)
                        spin_until(executor, stop,
                                   lambda: parent is None or os.getppid() == parent,
                                   timeout_sec=0.05)
                        break
                    except ExternalShutdownException:
                        break
                    except Exception:  # a callback's defect: the samples go on
                        node.get_logger().error(
                            f'a callback failed; the stream goes on:\n{traceback.format_exc()}')
            finally:
                stop.set()
                node._wake.set()

        # The executor in a thread, the sample loop in the main thread. Started before
        # the priorities: it gets the helpers' one (use_fifo).
        spinner = threading.Thread(target=spin, name='executor', daemon=True)
        spinner.start()
        try:
            values = node._values
            node.placement = use_cpus(values['stream_cpu_affinity'])
            priority = values['stream_priority']
            node.scheduling = use_fifo(priority, helper_priority(priority))
            if node.scheduling and priority > 0:
                node.get_logger().warning(f'the sample loop runs with {node.scheduling}')
            if node.placement:
                node.get_logger().warning(f'the stream runs on {node.placement}')
            kind = 'TwistStamped' if values['stamped'] else 'Twist'
            node.get_logger().info(
                f'publishing {node._velocity_pub.topic_name} ({kind}) and '
                f'{node._pose_pub.topic_name} at {values["rate_hz"]!r} Hz, running plans from '
                f'{node._plan_sub.topic_name}; stop service {node._stop_srv.service_name}; '
                f'reference at rest at {fmt(values["initial_position"])} m')
            node._wake.set()
            return node.run(stop)
        finally:
            stop.set()
            use_normal()
            # The final zero is out; whatever the teardown does next (DDS may hang
            # in it), the process ends within EXIT_GRACE s: never left behind.
            threading.Thread(target=_exit_after, args=(EXIT_GRACE,), daemon=True).start()
            try:
                node.publish_zero()
            except Exception:  # the context is gone already
                pass
            spinner.join(2.0)

    return run_node(NODE_NAME, StreamNode, args=args, body=run)


def _exit_after(seconds):
    time.sleep(seconds)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


if __name__ == '__main__':
    raise SystemExit(main())
