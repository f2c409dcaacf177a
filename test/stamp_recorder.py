"""
Record the header stamps (and linear velocities) of TwistStamped topics, as a controller would.

Run as its own process by test_burst.py::

    python stamp_recorder.py OUT PRIORITY TOPIC [TOPIC ...]

Once set up it asks for SCHED_FIFO at PRIORITY for all its threads
(minjerk_ros.ros.realtime.use_fifo; 0 = the normal scheduler), as a real-time
controller runs, so that its reliable
subscriptions never hold the publishers back: a reliable subscriber that is
starved of CPU makes every DDS writer matched to it wait, and so does another
publisher to the same subscriber preempted in the middle of a write: record
each stream in a recorder of its own (BENCHMARKS.md, "The 500 Hz burst").
Every message is appended to OUT at once as one line,
``<topic index> <stamp ns> <x> <y> <z> <source ns> <sequence>``: the
header stamp, the linear velocity, and from DDS the writer's time of the
write (CLOCK_REALTIME) and its publication sequence number (-1 where the
middleware gives none), which tell a sample the publisher never sent from
one lost on the way; the first line is ``scheduling <reason or ''>``.
SIGINT or SIGTERM ends it.
"""

import signal
import sys


def main(argv):
    """Record until SIGINT/SIGTERM; return the exit status."""
    out, priority, topics = argv[0], int(argv[1]), argv[2:]
    from geometry_msgs.msg import TwistStamped
    from minjerk_ros.ros.realtime import use_fifo
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.qos import QoSProfile

    rclpy.init(args=[])
    node = rclpy.create_node('stamp_recorder')
    # Set up at the normal scheduler; now every thread (DDS's too) and those to come.
    scheduling = use_fifo(priority)
    stream = open(out, 'w', buffering=1)
    stream.write(f'scheduling {scheduling!r}\n')

    def recorder(index):
        def record(msg, info):
            stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
            v = msg.twist.linear
            source = info.get('source_timestamp') or -1
            sequence = info.get('publication_sequence_number')
            sequence = -1 if sequence is None else sequence
            stream.write(f'{index} {stamp} {v.x!r} {v.y!r} {v.z!r} {source} {sequence}\n')
        return record

    for index, topic in enumerate(topics):
        node.create_subscription(TwistStamped, topic, recorder(index), QoSProfile(depth=1000))
    done = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: done.append(True))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not done:
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        stream.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    raise SystemExit(main(sys.argv[1:]))
