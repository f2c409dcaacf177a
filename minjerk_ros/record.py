"""
``minjerk_record``: log the reference stream of a minjerk node to a CSV file.

Subscribes to ``reference_velocity`` (``geometry_msgs/msg/Twist``, or
``TwistStamped`` with ``--stamped``) and ``reference_pose``
(``geometry_msgs/msg/PoseStamped``), both relative names so namespaces and
remapping work (``--ros-args -r reference_velocity:=/robot/ref_vel``). Writes
one row per velocity message, with the latest pose received before it::

    receive_time,stamp,linear_x,linear_y,linear_z,pose_stamp,position_x,position_y,position_z

``receive_time`` is the recorder's clock (s), ``stamp`` the message stamp
(s, empty for plain Twist), ``pose_stamp``/``position_*`` empty until a pose
has arrived. Stops after ``--count`` velocity messages or ``--duration``
seconds, whichever comes first, on SIGINT/SIGTERM (status 0, rows kept), or
when no velocity message has arrived for ``--timeout`` seconds (status 1).
"""

import argparse
import math
import signal
import sys
import time

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from minjerk_ros.plotting import RECORD_COLUMNS
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

PROG = 'minjerk_record'


def _stamp_seconds(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


class Recorder(Node):
    """
    Node that turns the reference stream into CSV rows.

    Each row goes to ``on_row`` if given, else is kept in ``rows``;
    ``count`` counts them either way.
    """

    def __init__(self, *, stamped=False, depth=100, on_row=None, node_name='minjerk_record',
                 **kwargs):
        super().__init__(node_name, **kwargs)
        self.stamped = bool(stamped)
        self.rows = []
        self.count = 0
        self.last_pose = None
        self.last_receive = None
        self._on_row = on_row
        qos = QoSProfile(depth=int(depth))
        msg_type = TwistStamped if self.stamped else Twist
        self._velocity_sub = self.create_subscription(
            msg_type, 'reference_velocity', self._on_velocity, qos)
        self._pose_sub = self.create_subscription(
            PoseStamped, 'reference_pose', self._on_pose, qos)

    def _now(self):
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_pose(self, msg):
        p = msg.pose.position
        self.last_pose = (_stamp_seconds(msg.header.stamp), p.x, p.y, p.z)

    def _on_velocity(self, msg):
        receive = self._now()
        self.last_receive = time.monotonic()
        if self.stamped:
            stamp = _stamp_seconds(msg.header.stamp)
            linear = msg.twist.linear
        else:
            stamp = math.nan
            linear = msg.linear
        pose = self.last_pose if self.last_pose is not None else (math.nan,) * 4
        row = (receive, stamp, linear.x, linear.y, linear.z) + tuple(pose)
        self.count += 1
        if self._on_row is None:
            self.rows.append(row)
        else:
            self._on_row(row)


def format_row(row):
    """Return a CSV line (no newline) for a recorder row; nan becomes an empty field."""
    return ','.join('' if math.isnan(v) else repr(float(v)) for v in row)


def build_parser():
    """Return the argument parser of ``minjerk_record`` (ROS arguments are removed first)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Record reference_velocity (and reference_pose) to a CSV file until '
                    'a count or a duration is reached. ROS arguments go after --ros-args.')
    parser.add_argument('--output', '-o', default='-', metavar='FILE.csv',
                        help='CSV file to write (default: standard output)')
    parser.add_argument('--count', type=int, metavar='N',
                        help='stop after N velocity messages')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='stop S seconds after the recorder started')
    parser.add_argument('--stamped', action='store_true',
                        help='reference_velocity is geometry_msgs/msg/TwistStamped')
    parser.add_argument('--timeout', type=float, default=10.0, metavar='S',
                        help='give up (status 1) when no velocity message arrived for S '
                        'seconds; 0 waits for ever (default 10)')
    return parser


def _check_args(args, parser):
    if args.count is None and args.duration is None:
        parser.error('give --count N and/or --duration S')
    if args.count is not None and args.count < 1:
        parser.error(f'--count must be >= 1, got {args.count}')
    for name in ('duration', 'timeout'):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value >= 0.0):
            parser.error(f'--{name} must be a finite number >= 0, got {value}')
    if args.duration is not None and args.duration == 0.0:
        parser.error('--duration must be > 0')


def main(argv=None):
    """Run ``minjerk_record``; return 0 when done or interrupted, 1 on timeout or I/O error."""
    if argv is None:
        argv = sys.argv[1:]
    parser = build_parser()
    args = parser.parse_args(remove_ros_args(['prog', *argv])[1:])
    _check_args(args, parser)
    try:
        out = sys.stdout if args.output == '-' else open(args.output, 'w', newline='')
    except OSError as e:
        print(f'{PROG}: error: cannot write {args.output}: {e}', file=sys.stderr)
        return 1
    written = 0

    def write(row):
        nonlocal written
        if args.count is not None and written >= args.count:
            return
        # One flushed line per message: a trial can be watched with tail -f.
        out.write(format_row(row) + '\n')
        out.flush()
        written += 1

    # SIGINT/SIGTERM only set a flag, checked between spins: no exception can cut
    # a row in half, and the rows written are the rows counted.
    stop = []
    previous = {sig: signal.signal(sig, lambda signum, frame: stop.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    status = 0
    node = None
    reason = 'interrupted'
    try:
        out.write(','.join(RECORD_COLUMNS) + '\n')
        out.flush()
        rclpy.init(args=['prog', *argv], signal_handler_options=SignalHandlerOptions.NO)
        node = Recorder(stamped=args.stamped, on_row=write)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        started = time.monotonic()
        while not stop:
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if args.count is not None and written >= args.count:
                reason = f'{args.count} messages'
                break
            if args.duration is not None and now - started >= args.duration:
                reason = f'{args.duration:g} s'
                break
            last = node.last_receive if node.last_receive is not None else started
            if args.timeout and now - last >= args.timeout:
                reason = f'no reference_velocity message for {args.timeout:g} s'
                status = 1
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        if out is not sys.stdout:
            out.close()
        else:
            out.flush()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    where = 'standard output' if args.output == '-' else args.output
    print(f'{PROG}: {written} rows to {where} ({reason})', file=sys.stderr)
    return status


if __name__ == '__main__':
    sys.exit(main())
