"""
program.MultiThreadedExecutor: one submission per callback while the pool is busy.

rclpy's own executor (ros2/rclpy#1452) hands a callback that waits for a
thread of its pool to the pool again on every spin; the package's does not.
The second test checks that upstream still behaves so: once it fails,
rclpy has the fix (ros2/rclpy#1547) and the workaround can go.
"""

import threading

from conftest import wait_until
from minjerk_ros.ros.program import MultiThreadedExecutor
import pytest
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor as UpstreamExecutor
from std_msgs.msg import Int32

SPINS = 20


def _submissions_while_the_only_thread_is_busy(ros_context, make_executor):
    """Return how often the second message's callback reached the pool in SPINS spins."""
    import rclpy
    node = rclpy.create_node('executor_test', context=ros_context)
    release, first_running, received = threading.Event(), threading.Event(), []

    def callback(msg):
        received.append(msg.data)
        if msg.data == 1:
            first_running.set()
            release.wait(10.0)  # the pool's only thread is busy with it

    # Reentrant: the second message's callback may start while the first runs.
    node.create_subscription(Int32, 'executor_test', callback, 10,
                             callback_group=ReentrantCallbackGroup())
    publisher = node.create_publisher(Int32, 'executor_test', 10)
    executor = make_executor()
    executor.add_node(node)
    submitted = []
    submit = executor._executor.submit
    executor._executor.submit = lambda *args: submitted.append(args) or submit(*args)
    try:
        assert wait_until(lambda: publisher.get_subscription_count() > 0, 10.0)
        publisher.publish(Int32(data=1))
        while not first_running.is_set():
            executor.spin_once(timeout_sec=0.1)
        before = len(submitted)
        publisher.publish(Int32(data=2))
        for _ in range(SPINS):
            executor.spin_once(timeout_sec=0.01)
        count = len(submitted) - before
        release.set()
        assert wait_until(lambda: (executor.spin_once(timeout_sec=0.01) or
                                   received == [1, 2]), 10.0), received
        return count
    finally:
        release.set()
        executor.shutdown(timeout_sec=5.0)
        node.destroy_node()


@pytest.mark.filterwarnings('ignore:MultiThreadedExecutor is used with a single thread')
def test_a_callback_waiting_for_a_thread_is_submitted_once(ros_context):
    count = _submissions_while_the_only_thread_is_busy(
        ros_context, lambda: MultiThreadedExecutor(num_threads=1, context=ros_context))
    assert count == 1


@pytest.mark.filterwarnings('ignore:MultiThreadedExecutor is used with a single thread')
def test_upstream_still_submits_it_again_on_every_spin(ros_context):
    count = _submissions_while_the_only_thread_is_busy(
        ros_context, lambda: UpstreamExecutor(num_threads=1, context=ros_context))
    # Fails once rclpy has ros2/rclpy#1547: then remove program.MultiThreadedExecutor.
    assert count > SPINS // 2, count
