"""
``minjerk_record``: log the reference stream of a minjerk node (and the robot) to CSV.

Subscribes to ``reference_velocity`` (``geometry_msgs/msg/Twist``, or
``TwistStamped`` with ``--stamped``) and ``reference_pose``
(``geometry_msgs/msg/PoseStamped``), both relative names so namespaces and
remapping work (``--ros-args -r reference_velocity:=/robot/ref_vel``). Writes
one row per velocity message, with the latest pose received before it::

    receive_time,stamp,linear_x,linear_y,linear_z,pose_stamp,position_x,position_y,position_z

``receive_time`` is the recorder's clock (s), ``stamp`` the message stamp
(s, empty for plain Twist), ``pose_stamp``/``position_*`` empty until a pose
has arrived.

With ``--actual TOPIC`` the robot's measured velocity (``Twist`` or
``TwistStamped``: ``--actual-type``, or detected from the topic's publishers)
is recorded too. The file then starts with one comment line stating the
streams and the time base both are aligned on (``align=stamp`` when both are
stamped, else ``align=receive_time``), and has four more columns,
``actual_stamp,actual_linear_x,actual_linear_y,actual_linear_z``. Every
message of either stream is one row, in the order received: a reference row
leaves the ``actual_*`` columns empty, an actual row leaves ``stamp``,
``linear_*`` and ``pose_*`` empty; ``receive_time`` is on every row. So a
stream that stops early loses nothing of the other.

Stops after ``--count`` reference messages or ``--duration`` seconds,
whichever comes first, on SIGINT/SIGTERM (status 0, rows kept), or when no
message has arrived on any recorded topic for ``--timeout`` seconds (status 1).
"""

import argparse
import math
import sys
import time

from geometry_msgs.msg import PoseStamped, Twist, TwistStamped
from minjerk_ros.ros.messages import seconds, stamp_nanoseconds, xyz
from minjerk_ros.ros.program import run_node
from minjerk_ros.tools.plotting import ACTUAL_COLUMNS, RECORD_COLUMNS
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.utilities import remove_ros_args

PROG = 'minjerk_record'
TYPE_NAMES = {'geometry_msgs/msg/Twist': Twist, 'geometry_msgs/msg/TwistStamped': TwistStamped}
ACTUAL_TYPES = {'auto': None, 'twist': Twist, 'stamped': TwistStamped}
_NAN4 = (math.nan,) * 4


def _type_name(msg_type):
    return 'unknown' if msg_type is None else 'geometry_msgs/msg/' + msg_type.__name__


class Recorder(Node):
    """
    Node that turns the reference stream (and optionally the robot's) into CSV rows.

    Each row goes to ``on_row`` if given, else is kept in ``rows``; ``count``
    counts the reference rows either way. With ``actual`` (a topic name) the
    rows have the ``actual_*`` columns too; :meth:`subscribe_actual` starts
    that subscription once its type is known (:meth:`detect_actual_type`).
    """

    def __init__(self, *, stamped=False, depth=100, on_row=None, node_name='minjerk_record',
                 actual=None, **kwargs):
        super().__init__(node_name, **kwargs)
        self.stamped = bool(stamped)
        self.actual = actual
        self.actual_type = None
        self.rows = []
        self.count = 0
        self.actual_count = 0
        self.last_pose = None
        self.last_receive = None
        self._on_row = on_row
        self._qos = QoSProfile(depth=int(depth))
        self._tail = () if actual is None else _NAN4
        msg_type = TwistStamped if self.stamped else Twist
        self._velocity_sub = self.create_subscription(
            msg_type, 'reference_velocity', self._on_velocity, self._qos)
        self._pose_sub = self.create_subscription(
            PoseStamped, 'reference_pose', self._on_pose, self._qos)
        self._actual_sub = None

    @property
    def alignment(self):
        """Return the time base of the rows: 'stamp' when both streams are stamped."""
        if self.stamped and self.actual_type is TwistStamped:
            return 'stamp'
        return 'receive_time'

    def header_comment(self):
        """Return the first line of a file with actual columns (streams and alignment)."""
        return (f'# {PROG}: align={self.alignment} '
                f'reference={self.resolve_topic_name("reference_velocity")}:'
                f'{_type_name(TwistStamped if self.stamped else Twist)} '
                f'actual={self.resolve_topic_name(self.actual)}:'
                f'{_type_name(self.actual_type)}')

    def detect_actual_type(self):
        """Return the message type the publishers of ``actual`` use, or None if none yet."""
        topic = self.resolve_topic_name(self.actual)
        types = {info.topic_type for info in self.get_publishers_info_by_topic(topic)}
        known = [TYPE_NAMES[t] for t in sorted(types) if t in TYPE_NAMES]
        if types and not known:
            raise ValueError(f'--actual {topic} is published as {", ".join(sorted(types))}, '
                             'not geometry_msgs/msg/Twist or TwistStamped')
        if len(known) > 1:
            raise ValueError(f'--actual {topic} is published with both Twist and '
                             'TwistStamped; choose one with --actual-type')
        return known[0] if known else None

    def subscribe_actual(self, msg_type):
        """Start recording ``actual`` as ``msg_type`` (Twist or TwistStamped)."""
        self.actual_type = msg_type
        self._actual_sub = self.create_subscription(
            msg_type, self.actual, self._on_actual, self._qos)

    def _now(self):
        return seconds(self.get_clock().now().nanoseconds)

    def _emit(self, row):
        if self._on_row is None:
            self.rows.append(row)
        else:
            self._on_row(row)

    def _on_pose(self, msg):
        self.last_pose = (seconds(stamp_nanoseconds(msg.header.stamp)),
                          *xyz(msg.pose.position))

    def _on_velocity(self, msg):
        receive = self._now()
        self.last_receive = time.monotonic()
        if self.stamped:
            stamp = seconds(stamp_nanoseconds(msg.header.stamp))
            linear = msg.twist.linear
        else:
            stamp = math.nan
            linear = msg.linear
        pose = self.last_pose if self.last_pose is not None else _NAN4
        row = (receive, stamp, *xyz(linear)) + tuple(pose) + self._tail
        self.count += 1
        self._emit(row)

    def _on_actual(self, msg):
        receive = self._now()
        self.last_receive = time.monotonic()
        if self.actual_type is TwistStamped:
            stamp = seconds(stamp_nanoseconds(msg.header.stamp))
            linear = msg.twist.linear
        else:
            stamp = math.nan
            linear = msg.linear
        self.actual_count += 1
        self._emit((receive,) + (math.nan,) * 8 + (stamp, *xyz(linear)))


def format_row(row):
    """Return a CSV line (no newline) for a recorder row; nan becomes an empty field."""
    return ','.join('' if math.isnan(v) else repr(float(v)) for v in row)


def build_parser():
    """Return the argument parser of ``minjerk_record`` (ROS arguments are removed first)."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Record reference_velocity (and reference_pose, and with --actual the '
                    "robot's measured velocity) to a CSV file until a count or a duration "
                    'is reached. ROS arguments go after --ros-args.')
    parser.add_argument('--output', '-o', default='-', metavar='FILE.csv',
                        help='CSV file to write (default: standard output)')
    parser.add_argument('--count', type=int, metavar='N',
                        help='stop after N reference_velocity messages')
    parser.add_argument('--duration', type=float, metavar='S',
                        help='stop S seconds after the recorder started')
    parser.add_argument('--stamped', action='store_true',
                        help='reference_velocity is geometry_msgs/msg/TwistStamped')
    parser.add_argument('--actual', metavar='TOPIC',
                        help="also record the robot's measured velocity from TOPIC "
                        "(relative names resolve in the recorder's namespace)")
    parser.add_argument('--actual-type', choices=list(ACTUAL_TYPES), default='auto',
                        help='message type of --actual: twist, stamped (TwistStamped), or '
                        'auto: the type its publishers use (default)')
    parser.add_argument('--timeout', type=float, default=10.0, metavar='S',
                        help='give up (status 1) when no message arrived on any recorded '
                        'topic for S seconds; 0 waits for ever (default 10)')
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
    if args.actual is not None and not args.actual.strip():
        parser.error('--actual needs a topic name')
    if args.actual is None and args.actual_type != 'auto':
        parser.error('--actual-type goes with --actual TOPIC')


def main(argv=None):
    """Run ``minjerk_record``; return 0 when done or interrupted, 1 on timeout or error."""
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
    actual_rows = 0
    header = []

    def write_header(node):
        if args.actual is not None:
            out.write(node.header_comment() + '\n')
            out.write(','.join(RECORD_COLUMNS + ACTUAL_COLUMNS) + '\n')
        else:
            out.write(','.join(RECORD_COLUMNS) + '\n')
        out.flush()
        header.append(True)

    def write(row):
        nonlocal written, actual_rows
        reference = not math.isnan(row[2])
        if reference:
            if args.count is not None and written >= args.count:
                return
            written += 1
        else:
            actual_rows += 1
        # One flushed line per message: a trial can be watched with tail -f.
        out.write(format_row(row) + '\n')
        out.flush()

    reason = 'interrupted'

    def record(node, executor, stop):
        # The signals only set stop, checked between spins: no exception can cut a
        # row in half, and the rows written are the rows counted.
        nonlocal reason
        started = time.monotonic()
        if args.actual is None:
            write_header(node)
        elif ACTUAL_TYPES[args.actual_type] is not None:
            node.subscribe_actual(ACTUAL_TYPES[args.actual_type])
            write_header(node)
        while not stop.is_set():
            if not header:
                # Nothing is received before the actual stream's type is known:
                # the reference is subscribed to, but rows wait for the header.
                msg_type = node.detect_actual_type()
                if msg_type is not None:
                    node.subscribe_actual(msg_type)
                    write_header(node)
                elif args.timeout and time.monotonic() - started >= args.timeout:
                    reason = (f'no publisher of {node.resolve_topic_name(args.actual)} '
                              f'for {args.timeout:g} s (or give --actual-type)')
                    return 1
                else:
                    time.sleep(0.02)
                    continue
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if args.count is not None and written >= args.count:
                reason = f'{args.count} messages'
                return 0
            if args.duration is not None and now - started >= args.duration:
                reason = f'{args.duration:g} s'
                return 0
            last = node.last_receive if node.last_receive is not None else started
            if args.timeout and now - last >= args.timeout:
                topics = 'reference_velocity' + ('' if args.actual is None
                                                 else f' or {args.actual}')
                reason = f'no {topics} message for {args.timeout:g} s'
                return 1
        return 0

    def refused(error):
        nonlocal reason
        reason = str(error)

    def last_words(node):
        if not header:
            write_header(node)

    try:
        status = run_node(PROG, lambda: Recorder(stamped=args.stamped, actual=args.actual,
                                                 on_row=write),
                          args=['prog', *argv], body=record, on_error=refused,
                          last_words=last_words)
    finally:
        if out is not sys.stdout:
            out.close()
        else:
            out.flush()
    where = 'standard output' if args.output == '-' else args.output
    extra = '' if args.actual is None else f' and {actual_rows} actual rows'
    print(f'{PROG}: {written} rows{extra} to {where} ({reason})', file=sys.stderr)
    return status


if __name__ == '__main__':
    sys.exit(main())
