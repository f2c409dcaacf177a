"""
Helpers of the reliability tests: message fields, and a test-driven /clock.

``SimClock`` drives a node running with ``use_sim_time`` in lock step: it
publishes ``/clock`` one period further, and waits for the node's sample
stamped with that time. The node's timer then fires exactly once per tick
whatever the machine's load, so runs are reproducible sample by sample.
"""

import time

from conftest import wait_until
import numpy as np

NS = 1_000_000_000


def stamp_ns(msg):
    """Return the header stamp of a stamped message in nanoseconds."""
    return msg.header.stamp.sec * NS + msg.header.stamp.nanosec


def linear(msg):
    """Return linear x, y, z of a Twist or TwistStamped as a 3-vector."""
    twist = msg.twist if hasattr(msg, 'twist') else msg
    return np.array([twist.linear.x, twist.linear.y, twist.linear.z])


def position(pose):
    """Return the position of a PoseStamped as a 3-vector."""
    point = pose.pose.position
    return np.array([point.x, point.y, point.z])


def pad3(vectors):
    """Return rows of 1 to 3 coordinates as rows of 3, missing axes zero."""
    vectors = np.atleast_2d(np.asarray(vectors, dtype=float))
    out = np.zeros((len(vectors), 3))
    out[:, :vectors.shape[1]] = vectors
    return out


class SimClock:
    """Publish ``/clock`` for a harness node started with ``use_sim_time``; step it."""

    def __init__(self, harness, rate_hz):
        from rosgraph_msgs.msg import Clock
        self._clock_type = Clock
        self.h = harness
        self.period_ns = int(round(NS / rate_hz))
        self.publisher = harness.client.create_publisher(Clock, '/clock', 10)
        self.now_ns = None
        # Discovery of the /clock subscriptions (node and stream) before the first message.
        assert wait_until(lambda: self.publisher.get_subscription_count() > 1, timeout=15.0)

    def set_time(self, t_ns, timeout=15.0):
        """
        Publish ``t_ns`` until the node's clock reads it (best-effort subscription).

        Returns once the node's stream has taken the sample of that instant
        (published or, at rest with ``publish_when_idle`` false, skipped), so
        what a request does next never races the stream.
        """
        from builtin_interfaces.msg import Time
        msg = self._clock_type(clock=Time(sec=t_ns // NS, nanosec=t_ns % NS))
        node = self.h.node
        clock = node.get_clock()
        deadline = time.monotonic() + timeout

        def sampled():  # the stream node's sample of t_ns has arrived (or is not sent)
            if self.h.poses and stamp_ns(self.h.poses[-1]) == t_ns:
                return True
            return not node.get_parameter('publish_when_idle').value and \
                node.running_motion is None

        def reached():
            return clock.now().nanoseconds == t_ns and sampled()

        # Both the node and its stream node subscribe to /clock (best effort):
        # publish again until both have it.
        while not reached():
            assert time.monotonic() < deadline, \
                f'node clock or stream did not reach {t_ns} ns (clock ' \
                f'{clock.now().nanoseconds}, last pose ' \
                f'{stamp_ns(self.h.poses[-1]) if self.h.poses else None})'
            self.publisher.publish(msg)
            wait_until(reached, timeout=0.2, step=0.0005)
        self.now_ns = t_ns

    def sample(self, t_ns, since, timeout=15.0):
        """Wait for the velocity sample stamped ``t_ns`` received after index ``since``."""
        found = []

        def arrived():
            for _, msg in self.h.velocities[since:]:
                if stamp_ns(msg) == t_ns:
                    found.append(msg)
                    return True
            return False

        assert wait_until(arrived, timeout=timeout, step=0.0005), \
            f'no reference_velocity sample stamped {t_ns} ns'
        return found[0]

    def tick(self, periods=1, expect_sample=True):
        """Advance the clock by ``periods``; return the sample stamped then (or None)."""
        since = len(self.h.velocities)
        t_ns = self.now_ns + periods * self.period_ns
        self.set_time(t_ns)
        return self.sample(t_ns, since) if expect_sample else None

    def pose_at(self, t_ns, timeout=15.0):
        """Return the reference_pose stamped ``t_ns``."""
        found = []

        def arrived():
            for pose in reversed(self.h.poses):
                if stamp_ns(pose) == t_ns:
                    found.append(pose)
                    return True
            return False

        assert wait_until(arrived, timeout=timeout, step=0.0005), f'no pose stamped {t_ns} ns'
        return found[0]


def sim_harness(harness, rate_hz=100.0, start_s=10, **overrides):
    """
    Return ``(h, clock)``: a stamped harness node on sim time, its clock at ``start_s``.

    The stream has taken its sample of ``start_s`` when this returns: idle
    samples are on until it is seen (a sample at rest is not published
    otherwise), so the stream's grid is set and a first start lands on the
    next tick, whatever the order in which the nodes saw the first /clock.
    """
    idle = overrides.pop('publish_when_idle', False)
    h = harness(use_sim_time=True, stamped=True, rate_hz=rate_hz, publish_when_idle=True,
                **overrides)
    clock = SimClock(h, rate_hz)
    clock.set_time(start_s * NS)
    if not idle:
        (result,) = h.set_params(publish_when_idle=False)
        assert result.successful, result.reason
    return h, clock
