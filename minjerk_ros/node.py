"""
The minjerk node: minimum-jerk reference velocity on request, at a fixed rate.

Parameters describe the next movement; every accepted change is solved at
once (trajectory.plan), an invalid or unsolvable one is refused with a reason
and the previous plan stays. ``~/start`` runs the plan, ``~/stop`` brings the
reference to rest, and a timer publishes the reference velocity (Twist or
TwistStamped) and pose at ``rate_hz``, sampled at the node clock's time.
"""

import gc
import signal
import threading

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from minjerk_ros import motion, params
from minjerk_ros.trajectory import plan
from nav_msgs.msg import Path
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

NODE_NAME = 'minjerk'
PATH_SAMPLES_MAX = 101  # poses in ~/path, evenly spaced in time
PATH_PERIOD = 0.05  # s, how soon ~/path follows an accepted plan, at the latest
_ZERO3 = np.zeros(3)
_ARRAY_TYPES = (
    Parameter.Type.BYTE_ARRAY, Parameter.Type.BOOL_ARRAY, Parameter.Type.INTEGER_ARRAY,
    Parameter.Type.DOUBLE_ARRAY, Parameter.Type.STRING_ARRAY)
_CANONICAL_TYPE = {
    'point': Parameter.Type.DOUBLE_ARRAY,
    'optional_point': Parameter.Type.DOUBLE_ARRAY,
    'points': Parameter.Type.DOUBLE_ARRAY,
    'seconds': Parameter.Type.DOUBLE,
    'bool': Parameter.Type.BOOL,
    'frame': Parameter.Type.STRING,
}


def _stamp(nanoseconds):
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def _fmt(vector):
    numbers = [float(v) for v in vector]
    return '[' + ', '.join(f'{v:.1f}' if v.is_integer() else f'{v:.6g}' for v in numbers) + ']'


def _descriptor(name, spec):
    descriptor = ParameterDescriptor(
        name=name,
        description=spec.description + (f' Unit: {spec.unit}.' if spec.unit else ''),
        read_only=spec.read_only,
        # Types are checked by the node itself, so that a refusal always names the
        # parameter, integers are accepted for doubles and [] for empty arrays.
        dynamic_typing=True)
    if spec.limits is not None:
        low, high = spec.limits
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return descriptor


def _canonical(parameter):
    """Convert ints to doubles and any empty array to double[] for our parameters."""
    spec = params.SPECS.get(parameter.name)
    if spec is None:
        return parameter
    wanted = _CANONICAL_TYPE[spec.kind]
    if wanted == Parameter.Type.DOUBLE_ARRAY and (
            parameter.type_ == Parameter.Type.INTEGER_ARRAY or
            (parameter.type_ in _ARRAY_TYPES and len(parameter.value) == 0)):
        return Parameter(parameter.name, wanted, [float(v) for v in parameter.value])
    if wanted == Parameter.Type.DOUBLE and parameter.type_ == Parameter.Type.INTEGER:
        return Parameter(parameter.name, wanted, float(parameter.value))
    return parameter


class MinJerkNode(Node):
    """Plan minimum-jerk movements on request and publish their reference velocity."""

    def __init__(self, node_name=NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        self._lock = threading.Lock()
        self._path_lock = threading.Lock()
        self._path_cache = (None, None, None)
        self._path_request = None
        self._path_msg = Path()
        self._path_poses = []
        try:
            self._setup()
        except Exception:
            self.destroy_node()
            raise

    # --- setup ----------------------------------------------------------------

    def _setup(self):
        for name, spec in params.SPECS.items():
            default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
            self.declare_parameter(name, default, _descriptor(name, spec))
        values = {}
        for name in params.SPECS:
            value, reason = params.check_value(name, self.get_parameter(name).value)
            if reason:
                raise ValueError(reason)
            values[name] = value
        reason = params.check_snapshot(values)
        if reason:
            raise ValueError(reason)
        self._values = values
        self._rest = motion.pad3(values['initial_position'])
        self._motion = None
        self._pending = self._plan_next(values)
        # Store our parameters with their canonical types (e.g. [] as double[]).
        self.set_parameters([
            _canonical(self.get_parameter(name)) for name, spec in params.SPECS.items()
            if not spec.read_only])
        self.add_pre_set_parameters_callback(self._on_pre_set_parameters)
        self.add_on_set_parameters_callback(self._then_tick(self._on_set_parameters))

        self._stamped = values['stamped']
        self._velocity_msg = TwistStamped() if self._stamped else Twist()
        self._pose_msg = PoseStamped()
        self._pose_msg.pose.orientation.w = 1.0
        self._velocity_pub = self.create_publisher(
            TwistStamped if self._stamped else Twist, 'reference_velocity', 10)
        self._pose_pub = self.create_publisher(PoseStamped, 'reference_pose', 10)
        self._path_pub = self.create_publisher(
            Path, '~/path', QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL))
        self.create_service(Trigger, '~/start', self._then_tick(self._on_start))
        self.create_service(Trigger, '~/stop', self._then_tick(self._on_stop))
        # The timer wakes the stream at rate_hz; every request callback also ends
        # by publishing a sample if one has come due (_tick), so a burst of
        # requests queued behind each other cannot starve the stream.
        self._period_ns = int(round(1e9 / values['rate_hz']))
        self._next_due_ns = None
        self._tick_lock = threading.Lock()
        self._timer = self.create_timer(1.0 / values['rate_hz'], self._tick)
        # ~/path takes about a millisecond to serialise: sent from its own timer on
        # the steady clock (so also while a simulated clock is paused), at most
        # every PATH_PERIOD, never inside a request between two samples.
        self._path_timer = self.create_timer(
            PATH_PERIOD, self._flush_path, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_path(self._pending, self.get_clock().now().nanoseconds)
        self._flush_path()
        kind = 'TwistStamped' if self._stamped else 'Twist'
        self.get_logger().info(
            f'publishing reference_velocity ({kind}) at {values["rate_hz"]:g} Hz, '
            f'reference at rest at {_fmt(self._rest[:len(values["initial_position"])])} m; '
            f'next movement to {_fmt(values["goal"])} m: {motion.plan_summary(self._pending)}')

    def _then_tick(self, callback):
        """Wrap a request callback so that it ends by publishing a due sample."""
        def wrapped(*args):
            try:
                return callback(*args)
            finally:
                self._tick()
        return wrapped

    # --- parameters -----------------------------------------------------------

    def _on_pre_set_parameters(self, parameters):
        return [_canonical(parameter) for parameter in parameters]

    def _on_set_parameters(self, parameters):
        owned = [p for p in parameters if p.name in params.SPECS]
        if not owned:
            return SetParametersResult(successful=True)
        with self._lock:
            values = dict(self._values)
            for parameter in owned:
                value, reason = params.check_value(parameter.name, parameter.value)
                if reason:
                    return self._refuse(reason)
                values[parameter.name] = value
            reason = params.check_snapshot(values)
            if reason:
                return self._refuse(reason)
            trajectory = self._pending
            replan = any(values[name] != self._values[name] for name in params.MOVEMENT)
            if replan:
                try:
                    trajectory = self._plan_next(values, [p.name for p in owned])
                except ValueError as error:
                    return self._refuse(str(error))
            if values['frame_id'] != self._values['frame_id']:
                with self._path_lock:
                    self._path_cache = (None, None, None)
            self._values = values
            self._pending = trajectory
        if replan:
            self._publish_path(trajectory, self.get_clock().now().nanoseconds)
            self.get_logger().info(
                f'accepted movement to {_fmt(values["goal"])} m: '
                f'{motion.plan_summary(trajectory)}')
        return SetParametersResult(successful=True)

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
            running = self._motion
            if running is not None:
                base, origin = motion.pad3(running.trajectory.goal), 'goal of the running movement'
            else:
                base, origin = self._rest, 'current reference position'
            try:
                start = motion.project(base, dim, origin)
            except ValueError as error:
                raise ValueError(f'goal={_fmt(values["goal"])}: {error}; give start with '
                                 f'{dim} values to change dimension') from None
        try:
            return plan(start, values['goal'], values['duration'],
                        params.via_point_list(values))
        except ValueError as error:  # PlanningError is a ValueError
            shown = ', '.join(f'{name}={values[name]!r}' if name == 'duration' else
                              f'{name}={_fmt(values[name])}'
                              for name in changed if name in params.MOVEMENT)
            raise ValueError(f'{shown or "movement"}: cannot plan from {_fmt(start)} m '
                             f'({origin}): {error}') from None

    # --- services -------------------------------------------------------------

    def _state_at(self, running, now_ns):
        """Return (position, velocity, acceleration) 3-vectors of a movement at now."""
        t = (now_ns - running.start_ns) * 1e-9
        trajectory = running.trajectory
        return (motion.pad3(trajectory.position(t)), motion.pad3(trajectory.velocity(t)),
                motion.pad3(trajectory.acceleration(t)))

    def _settle(self, now_ns):
        """Drop a movement that has ended; return the running one or None (lock held)."""
        running = self._motion
        if running is not None and \
                (now_ns - running.start_ns) * 1e-9 >= running.trajectory.duration:
            self._rest = motion.pad3(running.trajectory.goal)
            self._motion = running = None
        return running

    def _on_start(self, request, response):
        now_ns = self.get_clock().now().nanoseconds
        with self._lock:
            values = self._values
            dim = len(values['goal'])
            running = self._settle(now_ns)
            try:
                if running is not None:
                    p, v, a = self._state_at(running, now_ns)
                    what = 'moving reference'
                    trajectory = plan(
                        motion.project(p, dim, what), values['goal'], values['duration'],
                        params.via_point_list(values),
                        start_velocity=motion.project(v, dim, 'velocity of the ' + what),
                        start_acceleration=motion.project(a, dim, 'acceleration of the ' + what))
                    how = ', re-planned from the moving reference'
                else:
                    trajectory, how = self._pending, ''
                    start = values['start'] or motion.project(
                        self._rest, dim, 'current reference position')
                    if not np.array_equal(trajectory.start, np.asarray(start)):
                        trajectory = plan(start, values['goal'], values['duration'],
                                          params.via_point_list(values))
            except ValueError as error:  # PlanningError is a ValueError
                response.success = False
                response.message = f'not started: {error}'
                self.get_logger().warning(response.message)
                return response
            self._motion = motion.Motion(trajectory, now_ns)
        self._publish_path(trajectory, now_ns)
        response.success = True
        response.message = (f'started to {_fmt(trajectory.goal)} m: '
                            f'{motion.plan_summary(trajectory)}{how}')
        self.get_logger().info(response.message)
        return response

    def _on_stop(self, request, response):
        now_ns = self.get_clock().now().nanoseconds
        stop_duration = self._values['stop_duration']
        trajectory = None
        with self._lock:
            running = self._settle(now_ns)
            if running is None:
                response.message = f'already at rest at {_fmt(self._rest)} m'
            else:
                p, v, a = self._state_at(running, now_ns)
                dim = running.trajectory.dim
                if stop_duration > 0.0:
                    goal = motion.stop_goal(p, v, a, stop_duration)
                    try:
                        trajectory = plan(p[:dim], goal[:dim], stop_duration,
                                          start_velocity=v[:dim], start_acceleration=a[:dim])
                    except ValueError as error:  # PlanningError is a ValueError
                        self.get_logger().warning(f'smooth stop impossible ({error})')
                if trajectory is not None:
                    self._motion = motion.Motion(trajectory, now_ns)
                    response.message = (f'stopping in {stop_duration:g} s, at rest at '
                                        f'{_fmt(trajectory.goal)} m')
                else:
                    self._motion = None
                    self._rest = p
                    response.message = f'stopped at {_fmt(p[:dim])} m'
        if trajectory is None:
            self.publish_zero()
        else:
            self._publish_path(trajectory, now_ns)
        response.success = True
        self.get_logger().info(response.message)
        return response

    # --- publishing -----------------------------------------------------------

    def _tick(self):
        """Publish a sample if one is due: from the timer, and after each request."""
        if not self._tick_lock.acquire(blocking=False):
            return  # another thread is publishing this sample
        try:
            now = self.get_clock().now()
            now_ns, due, period = now.nanoseconds, self._next_due_ns, self._period_ns
            if due is not None and due - 2 * period <= now_ns < due - period // 2:
                return  # not due yet (samples stay within half a period of the grid)
            late = due is None or now_ns - due > period or due - now_ns >= 2 * period
            # On time: keep the grid. Late by more than a period, or the clock
            # jumped back (use_sim_time): restart the grid at now.
            self._next_due_ns = now_ns + period if late else due + period
            self._sample(now)
        finally:
            self._tick_lock.release()

    def _sample(self, now):
        running = self._motion
        if running is None:
            if self._values['publish_when_idle']:
                self._publish(now, _ZERO3, self._rest)
            return
        t = (now.nanoseconds - running.start_ns) * 1e-9
        trajectory = running.trajectory
        if t < trajectory.duration:
            self._publish(now, trajectory.velocity(t), trajectory.position(t))
            return
        with self._lock:
            if self._motion is not running:
                return
            self._motion = None
            self._rest = motion.pad3(trajectory.goal)
        self._publish(now, _ZERO3, self._rest)
        self.get_logger().info(f'movement ended at rest at {_fmt(trajectory.goal)} m')

    def _publish(self, now, velocity, position):
        msg = self._velocity_msg
        pose = self._pose_msg
        frame_id = self._values['frame_id']
        stamp = now.to_msg()
        if self._stamped:
            msg.header.stamp = stamp
            msg.header.frame_id = frame_id
            linear = msg.twist.linear
        else:
            linear = msg.linear
        n = len(velocity)
        linear.x = float(velocity[0])
        linear.y = float(velocity[1]) if n > 1 else 0.0
        linear.z = float(velocity[2]) if n > 2 else 0.0
        n = len(position)
        point = pose.pose.position
        point.x = float(position[0])
        point.y = float(position[1]) if n > 1 else 0.0
        point.z = float(position[2]) if n > 2 else 0.0
        pose.header.stamp = stamp
        pose.header.frame_id = frame_id
        self._velocity_pub.publish(msg)
        self._pose_pub.publish(pose)

    def publish_zero(self, acked_timeout=0.0):
        """
        Publish one zero velocity (stop, movement end, shutdown); no-op after shutdown.

        With ``acked_timeout`` > 0 (seconds), wait up to that long until every
        subscriber has acknowledged it: at shutdown the process would otherwise
        exit before the zero leaves.
        """
        if not self.context.ok():
            return
        if self._stamped:
            msg = TwistStamped()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.header.frame_id = self._values['frame_id']
        else:
            msg = Twist()
        self._velocity_pub.publish(msg)
        if acked_timeout > 0.0:
            self._velocity_pub.wait_for_all_acked(Duration(seconds=acked_timeout))

    def _publish_path(self, trajectory, start_ns):
        """Queue the sampled plan for ~/path, sent within PATH_PERIOD (_flush_path)."""
        self._path_request = (trajectory, start_ns)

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
        """Return the running movement as ``Motion(trajectory, start_ns)``, or None at rest."""
        return self._motion


def main(args=None):
    """Run the node until SIGINT or SIGTERM; return the exit status."""
    # rclpy's own handlers shut the context down from the signal, so the final zero
    # velocity could not be published (and SIGTERM can surface as an RCLError).
    # Ours only ask the spin loop to end.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    requested = []

    def request_exit(signum, frame):
        requested.append(signum)

    previous = {sig: signal.signal(sig, request_exit) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    status = 0
    try:
        node = MinJerkNode()
        # Everything allocated so far lives as long as the node: keep it out of
        # the garbage collector's full passes, so that a collection during the
        # stream only walks what was allocated since.
        gc.freeze()
        # Single-threaded: rclpy's multi-threaded executor costs so much per
        # callback that the stream lost 3-19 % of its ticks at 1 kHz
        # (BENCHMARKS.md); requests cannot starve the stream anyway (_tick).
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while not requested and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException) as error:
        rclpy.logging.get_logger(NODE_NAME).fatal(f'invalid configuration: {error}')
        status = 1
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if node is not None:
            node.publish_zero(acked_timeout=1.0)
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return status


if __name__ == '__main__':
    raise SystemExit(main())
