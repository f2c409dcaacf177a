"""
Reproduce Fast DDS's 333 ms shared-memory port check inside publish(), and its absence over UDP.

A publisher at 500 Hz times each ``publish()`` while other processes keep
creating participants that subscribe to its topic 1.2-3 s after they start
(long enough for their own watchdog to verify their ports' listeners) and
end 0.6 s later. Each new subscriber makes a DDS thread of the publisher
open its shared-memory port, and now and then that thread sleeps 333 ms in
the port's health check holding the writer's lock (dds_transport.py). Run
once with the middleware's transports and once with what the node's
publishing process uses (``dds_transport.use_udp``, ``stream_transport: udp``), both on
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a domain of their own::

    python benchmarks/shm_stall.py [--seconds 120] [--churners 3] [--domain 77]

Prints one row per transport: subscriptions made, ``publish()`` calls over
20 ms and the longest.
"""

import argparse
import os
import random
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

SLOW = 0.020  # s: a publish() slower than this is counted


def publisher(seconds, udp):
    """Publish at 500 Hz for ``seconds``; print 'slow <s>' per slow publish(), then totals."""
    profile = None
    if udp:  # what the node's publishing process does before its participant
        from minjerk_ros.ros.dds_transport import use_udp
        how, profile = use_udp(os.environ)
        print(f'transport {how}', flush=True)
    import rclpy
    from geometry_msgs.msg import TwistStamped
    rclpy.init(args=[])
    node = rclpy.create_node('shm_stall_publisher')
    if profile is not None:
        os.unlink(profile)
    pub = node.create_publisher(TwistStamped, 'shm_stall', 10)
    msg, period, count = TwistStamped(), 0.002, 0
    due = time.monotonic()
    end = due + seconds
    while due < end:
        due += period
        time.sleep(max(0.0, due - time.monotonic()))
        start = time.monotonic()
        pub.publish(msg)
        took = time.monotonic() - start
        count += 1
        if took > SLOW:
            print(f'slow {took!r}', flush=True)
    print(f'samples {count}', flush=True)
    node.destroy_node()
    rclpy.shutdown()


def churner(seconds):
    """Make subscribing participants for ``seconds``; print 'subscribed' for each."""
    import rclpy
    from geometry_msgs.msg import TwistStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    def spin_for(executor, duration):
        until = time.monotonic() + duration
        while time.monotonic() < until:
            executor.spin_once(timeout_sec=0.05)

    end = time.monotonic() + seconds
    while time.monotonic() < end:
        context = Context()
        rclpy.init(args=[], context=context)
        node = rclpy.create_node('shm_stall_churner', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        spin_for(executor, random.uniform(1.2, 3.0))
        node.create_subscription(TwistStamped, 'shm_stall', lambda msg: None, 10)
        print('subscribed', flush=True)
        spin_for(executor, 0.6)
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()


def run(udp, args, env):
    """Run one publisher and the churners; return the table row."""
    me = os.path.abspath(__file__)
    pub = subprocess.Popen([sys.executable, me, '--role', 'publisher', '--seconds',
                            str(args.seconds + 5)] + (['--udp'] if udp else []),
                           env=env, stdout=subprocess.PIPE, text=True)
    time.sleep(3.0)
    churners = [subprocess.Popen([sys.executable, me, '--role', 'churner', '--seconds',
                                  str(args.seconds)], env=env, stdout=subprocess.PIPE, text=True)
                for _ in range(args.churners)]
    subscribed = sum(out.count('subscribed') for out in
                     (c.communicate(timeout=args.seconds + 60)[0] for c in churners))
    lines = pub.communicate(timeout=60)[0].splitlines()
    slow = [float(line.split()[1]) for line in lines if line.startswith('slow ')]
    samples = [int(line.split()[1]) for line in lines if line.startswith('samples ')]
    how = [line.split(' ', 1)[1] for line in lines if line.startswith('transport ')]
    label = f'{how[0]} (the publishing process)' if how else \
        'rmw_fastrtps LOCALHOST (shared memory + UDP)'
    longest = f'{1000 * max(slow):.1f}' if slow else '-'
    return (f'| {label} | {samples[0] if samples else "?"} | {subscribed} | {len(slow)} | '
            f'{longest} |')


def main():
    """Parse the arguments; run a role, or both transports and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[1])
    parser.add_argument('--seconds', type=float, default=120.0)
    parser.add_argument('--churners', type=int, default=3)
    parser.add_argument('--domain', type=int, default=77)
    parser.add_argument('--role', choices=['publisher', 'churner'])
    parser.add_argument('--udp', action='store_true',
                        help='publisher: dds_transport.use_udp first')
    args = parser.parse_args()
    if args.role == 'publisher':
        return publisher(args.seconds, args.udp)
    if args.role == 'churner':
        return churner(args.seconds)
    env = dict(os.environ, ROS_DOMAIN_ID=str(args.domain),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    print(f'{args.seconds:g} s each, {args.churners} churners, LOCALHOST, domain '
          f'{args.domain}\n')
    print('| publisher transport | samples | subscriptions made | publish() > 20 ms '
          '| longest (ms) |')
    print('|---|---|---|---|---|')
    print(run(False, args, env), flush=True)
    print(run(True, args, env), flush=True)


if __name__ == '__main__':
    main()
