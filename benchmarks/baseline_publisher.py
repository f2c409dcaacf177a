"""
The naive baseline for bench_stream.py: a bare rclpy timer publishing a constant Twist.

No planning, no evaluation, no services: what any rclpy node publishing at a
fixed rate costs. ``--stamped`` publishes TwistStamped stamped with the time
of each timer call (test_burst compares its stamp gaps with the node's).
Run as ``python benchmarks/baseline_publisher.py --rate 1000``; it publishes
on ``reference_velocity`` until SIGINT or SIGTERM.
"""

import argparse
import signal

from geometry_msgs.msg import Twist, TwistStamped
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions


def main(argv=None):
    """Publish a constant Twist at ``--rate`` Hz until signalled."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--rate', type=float, default=100.0, help='publishing rate, Hz')
    parser.add_argument('--stamped', action='store_true',
                        help="publish TwistStamped stamped with the timer's time")
    args, ros_args = parser.parse_known_args(argv)
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    requested = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, frame: requested.append(signum))
    node = rclpy.create_node('baseline_publisher')
    if args.stamped:
        publisher = node.create_publisher(TwistStamped, 'reference_velocity', 10)
        msg = TwistStamped()
        msg.twist.linear.x = 0.1
        clock = node.get_clock()

        def publish():
            msg.header.stamp = clock.now().to_msg()
            publisher.publish(msg)
    else:
        publisher = node.create_publisher(Twist, 'reference_velocity', 10)
        msg = Twist()
        msg.linear.x = 0.1

        def publish():
            publisher.publish(msg)
    node.create_timer(1.0 / args.rate, publish)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not requested and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
