"""
The handover to a stream in another process, without ROS: two References on one fake clock.

The node's Reference is attached to a fake stream that stands for
``stream.StreamProcess``: it holds the child's own Reference, which takes
every sample on the fake clock, and each handover (``install``) takes
``handover`` nanoseconds of clock time, during which the child goes on
sampling, as the real child does while a state is pickled and sent.
"""

from minjerk_ros import motion
from minjerk_ros.reference import Movement, Reference, Rest
from minjerk_ros.trajectory import plan
import numpy as np
import pytest

PERIOD = 1_000_000  # ns: 1 kHz
NS = 1_000_000_000


class FakeStream:
    """The child's Reference, sampling on the shared fake clock; installs take time."""

    def __init__(self, world, handover):
        self.world = world
        self.child = Reference([0.0, 0.0], PERIOD, lambda: world.now)
        self.handover = handover
        self.refuse = False  # True: the child refuses every state (its instant was taken)
        self.installs = []  # (instant, accepted)
        self.samples = []

    def last_sample_ns(self):
        return self.child.last_sample_ns

    def install(self, state, instant):
        self.world.run(self.handover)  # the child samples while the state travels
        accepted = not self.refuse and self.child.install(state, instant)
        self.installs.append((instant, accepted))
        return accepted


class World:
    """A fake clock; the node's Reference attached to a FakeStream that samples."""

    def __init__(self, handover):
        self.now = 10 * NS
        self.node = Reference([0.0, 0.0], PERIOD, lambda: self.now)
        self.stream = FakeStream(self, handover)
        self.node.attach(self.stream)

    def run(self, ns):
        end = self.now + ns
        child = self.stream.child
        while True:
            due = child.next_due_ns()
            due = self.now if due is None else due
            if due > end:
                break
            self.now = due
            sample = child.sample(self.now)
            self.stream.samples.append(sample)
            if sample.ended is not None:
                self.node.settle(sample.ended.start_ns)
        self.now = end

    def planner(self, delay, goal, duration=1.0):
        def make(start, velocity, acceleration):
            self.run(delay)
            return plan(start, list(goal), duration, [],
                        start_velocity=velocity, start_acceleration=acceleration)
        return make


@pytest.mark.parametrize('handover_periods', [0.2, 3.0])
def test_a_start_at_rest_reaches_the_stream_before_its_first_instant(handover_periods):
    world = World(int(handover_periods * PERIOD))
    world.run(0)
    world.stream.install(world.stream.child.state, None)  # a first round trip, measured
    outcome = world.node.start(2, world.planner(int(2.5 * PERIOD), (0.3, 0.1)))
    movement = outcome.state
    # Accepted by the child before its first instant: the child's first sample of it is
    # its start state, at its start instant, and the node knows the same state.
    assert world.stream.installs[-1] == (movement.start_ns, True)
    assert world.stream.child.state is movement and world.node.state is movement
    assert world.stream.child.last_sample_ns < movement.start_ns
    world.run(int(1.1 * NS))
    first = [s for s in world.stream.samples if s.t_ns >= movement.start_ns][0]
    assert first.t_ns == movement.start_ns and first.velocity == (0.0, 0.0, 0.0)
    # The end reported back: the node's copy is at rest at the goal too.
    assert isinstance(world.node.state, Rest) and world.node.state.position == (0.3, 0.1, 0.0)
    assert world.node.running() is None


def test_a_replan_whose_handover_overran_is_made_again_from_a_later_instant():
    world = World(int(5.0 * PERIOD))  # the first handover: slower than foreseen
    world.run(0)
    world.node.start(2, world.planner(0, (0.3, 0.1), duration=2.0))
    world.run(300 * PERIOD)
    old = world.node.state
    before = len(world.stream.samples)
    installs = len(world.stream.installs)
    outcome = world.node.start(2, world.planner(int(0.5 * PERIOD), (0.0, 0.4), duration=1.5))
    new = outcome.state
    refused = [instant for instant, accepted in world.stream.installs[installs:]
               if not accepted]
    accepted = [instant for instant, accepted in world.stream.installs[installs:] if accepted]
    assert accepted == [new.start_ns] and outcome.attempts == len(refused) + 1
    assert all(instant < new.start_ns for instant in refused)
    # The plan that runs starts from the old movement's state at its own instant, exactly.
    p, v, a = old.trajectory.state((new.start_ns - old.start_ns) * 1e-9)
    assert new.trajectory.start.tolist() == p.tolist()
    assert new.trajectory.start_velocity.tolist() == v.tolist()
    assert new.trajectory.start_acceleration.tolist() == a.tolist()
    world.run(int(1.6 * NS))
    for sample in world.stream.samples[before:]:
        if sample.t_ns < new.start_ns:
            want = old.trajectory.velocity((sample.t_ns - old.start_ns) * 1e-9)
        else:
            want = new.trajectory.velocity(min(1.5, (sample.t_ns - new.start_ns) * 1e-9))
        assert sample.velocity == tuple(motion.pad3(want))
    assert isinstance(world.node.state, Rest) and world.node.state.position == (0.0, 0.4, 0.0)


def test_a_refused_handover_changes_nothing_in_either_copy():
    world = World(int(0.5 * PERIOD))
    world.run(0)
    world.node.start(2, world.planner(0, (0.3, 0.1)))
    world.run(100 * PERIOD)
    running = world.node.state
    assert isinstance(running, Movement) and world.stream.child.state is running
    world.stream.refuse = True  # every handover comes too late from now on

    with pytest.raises(ValueError, match='handing it to the publishing process took'):
        world.node.start(2, world.planner(0, (0.0, 0.4)))
    assert world.node.state is running and world.stream.child.state is running
    assert not any(accepted for _, accepted in world.stream.installs[-5:])
    velocities = np.array([s.velocity for s in world.stream.samples])
    times = np.array([s.t_ns for s in world.stream.samples[-200:]])
    assert np.all(np.diff(times) == PERIOD)  # the stream went on, on its grid
    assert np.any(velocities[-1] != 0.0)
