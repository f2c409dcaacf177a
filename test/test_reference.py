"""
The movement state machine without ROS: a fake clock, a stream simulated sample by sample.

A slow planner advances the fake clock while it plans and lets the "stream"
take every sample that comes due meanwhile, as the publishing thread does
while a request plans; the properties are checked on what it took.
"""

from minjerk_ros.motion import vectors
from minjerk_ros.motion.reference import (
    fmt, Movement, plan_summary, PlanningOverrun, Reference, Rest)
from minjerk_ros.trajectory import plan
import numpy as np
import pytest

PERIOD = 2_000_000  # ns: 500 Hz
NS = 1_000_000_000


class World:
    """A fake node clock, the Reference on it, and every sample the stream took."""

    def __init__(self, position=(0.0, 0.0), t0=10 * NS):
        self.now = t0
        self.samples = []
        self.ref = Reference(list(position), PERIOD, lambda: self.now)

    def run(self, ns):
        """Let ``ns`` of clock time pass, the stream taking each sample as it comes due."""
        end = self.now + ns
        while True:
            due = self.ref.next_due_ns()
            if due is None:
                due = self.now
            if due > end:
                break
            self.now = due
            sample = self.ref.sample(self.now)
            assert sample is not None and sample.t_ns == due
            self.samples.append(sample)
        self.now = end

    def slow(self, delay_ns, calls=None):
        """Return a planner for ``goal`` that takes ``delay_ns`` of clock time per call."""
        def planner(start, velocity, acceleration, goal=(0.3, 0.1), duration=1.0, via=()):
            if calls is not None:
                calls.append(self.now)
            self.run(delay_ns)
            return plan(start, list(goal), duration, list(via),
                        start_velocity=velocity, start_acceleration=acceleration)
        return planner


def _velocities(samples):
    return np.array([s.velocity for s in samples]), np.array([s.t_ns for s in samples])


def test_grid_keeps_its_phase_skips_missed_instants_and_restarts_after_a_jump_back():
    ref = Reference([0.0], PERIOD, lambda: 0)
    assert ref.due_after(123) == 123  # no grid yet: it starts where the first sample is
    first = ref.sample(5_000_001)
    assert first.t_ns == 5_000_001 and first.skipped_ns == 0
    assert ref.sample(5_000_001 + PERIOD - 1) is None  # not due
    assert ref.due_after(5_000_002) == 5_000_001 + PERIOD
    late = ref.sample(5_000_001 + 3 * PERIOD + 7)  # two instants missed: the grid stays
    assert late.t_ns == 5_000_001 + 3 * PERIOD and late.skipped_ns == 2 * PERIOD
    back = ref.sample(1_000)  # the clock went back (sim time restarted): a new grid
    assert back.t_ns == 1_000 and ref.next_due_ns() == 1_000 + PERIOD
    with pytest.raises(ValueError, match='period_ns'):
        Reference([0.0], 0, lambda: 0)


@pytest.mark.parametrize('late_ns', [0, 1, PERIOD - 1, 3 * PERIOD + 7])
def test_a_plan_taken_before_the_first_sample_sets_the_grid(late_ns):
    # The stream may receive a plan before its loop takes a first sample: the plan's
    # start is then a sample instant, its first sample (late: the latest due) on its grid.
    now = [7_000_003]
    ref = Reference([0.0, 0.0], PERIOD, lambda: now[0])
    trajectory = plan([0.0, 0.0], [0.3, 0.1], 1.0)
    state, reason = ref.run_plan(trajectory, None)
    assert reason == '' and state.start_ns == 7_000_003
    first = ref.sample(7_000_003 + late_ns)
    periods = late_ns // PERIOD
    assert first.t_ns == 7_000_003 + periods * PERIOD
    assert first.skipped_ns == periods * PERIOD
    assert first.velocity[:2] == tuple(trajectory.velocity(periods * PERIOD * 1e-9))
    assert ref.next_due_ns() == first.t_ns + PERIOD


def test_a_start_at_rest_begins_at_the_first_sample_due_after_planning():
    world = World()
    world.run(0)  # the stream's first sample, at rest
    calls = []
    outcome = world.ref.start(2, world.slow(int(3.5 * PERIOD), calls))
    assert not outcome.replanned and outcome.attempts == 1
    movement = outcome.state
    assert isinstance(movement, Movement) and movement.kind == 'moving'
    # Planning began at 10 s, took 3.5 periods; the samples meanwhile were at rest.
    assert calls == [10 * NS]
    assert movement.start_ns == 10 * NS + 4 * PERIOD
    assert all(s.velocity == (0.0, 0.0, 0.0) for s in world.samples)
    world.run(PERIOD)
    first = world.samples[-1]
    assert first.t_ns == movement.start_ns and first.state is movement
    assert first.velocity == (0.0, 0.0, 0.0) and first.position == (0.0, 0.0, 0.0)
    world.run(PERIOD)
    assert np.any(np.array(world.samples[-1].velocity) != 0.0)


@pytest.mark.parametrize('delay_periods', [0.3, 2.5, 40.0])
def test_a_slow_replan_starts_from_the_moving_state_at_its_start_instant(delay_periods):
    world = World()
    world.run(0)
    world.ref.start(2, world.slow(0))
    world.run(200 * PERIOD)  # moving at full speed
    old = world.ref.state
    before = len(world.samples)
    outcome = world.ref.start(2, lambda s, v, a: world.slow(int(delay_periods * PERIOD))(
        s, v, a, goal=(0.0, 0.4), duration=1.5, via=[(0.2, 0.2)]))
    new = outcome.state
    assert outcome.replanned and new.before is not None
    # The new plan starts from the old one's state at the new start instant, exactly.
    p, v, a = old.trajectory.state((new.start_ns - old.start_ns) * 1e-9)
    assert new.trajectory.start.tolist() == p.tolist()
    assert new.trajectory.start_velocity.tolist() == v.tolist()
    assert new.trajectory.start_acceleration.tolist() == a.tolist()
    # The first try (no estimate yet) overran whenever planning took a period or more.
    assert outcome.attempts == (1 if delay_periods < 1 else 2)
    assert world.ref.last_sample_ns < new.start_ns
    world.run(int(1.6 * NS))
    during = world.samples[before:]
    # Every sample before the start instant is the old movement's, from it the new one's.
    for sample in during:
        if sample.t_ns < new.start_ns:
            want = old.trajectory.velocity((sample.t_ns - old.start_ns) * 1e-9)
        else:
            want = new.trajectory.velocity((sample.t_ns - new.start_ns) * 1e-9)
        assert sample.velocity == tuple(vectors.pad3(want))
    # No velocity step: each change within what the plans' accelerations allow.
    velocities, stamps = _velocities(world.samples[before - 5:])
    times = np.linspace(0.0, 1.5, 6001)
    bound = max(np.linalg.norm(t.acceleration(times), axis=1).max()
                for t in (old.trajectory, new.trajectory))
    steps = np.linalg.norm(np.diff(velocities, axis=0), axis=1)
    assert np.all(steps <= 1.01 * bound * np.diff(stamps) * 1e-9)
    assert isinstance(world.ref.state, Rest)
    assert world.ref.state.position == (0.0, 0.4, 0.0)


def test_a_replan_that_always_overruns_is_refused_and_changes_nothing():
    world = World()
    world.run(0)
    world.ref.start(2, world.slow(0))
    world.run(100 * PERIOD)
    running = world.ref.state
    delays = iter([PERIOD * 2 ** k for k in range(1, 20)])  # always twice the last one

    def slower(start, velocity, acceleration):
        return world.slow(next(delays))(start, velocity, acceleration)

    with pytest.raises(PlanningOverrun, match='longer than predicted'):
        world.ref.start(2, slower)
    assert world.ref.state is running


def test_a_refused_plan_leaves_the_running_movement_alone():
    world = World()
    world.run(0)
    world.ref.start(2, world.slow(0))
    world.run(10 * PERIOD)
    running = world.ref.state

    def bad(start, velocity, acceleration):
        return plan(start, [0.3, 0.1], -1.0)

    with pytest.raises(ValueError, match='duration'):
        world.ref.start(2, bad)
    with pytest.raises(ValueError, match='a 2-axis plan would drop z=0.2'):
        Reference([0.0, 0.0, 0.2], PERIOD, lambda: 0).start(2, bad)
    assert world.ref.state is running


def test_a_start_at_rest_uses_the_ready_plan_or_the_start_parameter():
    world = World(position=(0.1, 0.0))
    world.run(0)
    ready = plan([0.1, 0.0], [0.3, 0.1], 1.0)
    calls = []
    outcome = world.ref.start(2, world.slow(PERIOD, calls), ready=ready)
    assert outcome.state.trajectory is ready and calls == []
    world.run(2 * NS)
    # An explicit start (a different dimension is fine then) is planned.
    outcome = world.ref.start(3, lambda s, v, a: plan(s, [0.0, 0.0, 0.1], 1.0),
                              start=[0.0, 0.0, 0.0])
    assert outcome.state.trajectory.start.tolist() == [0.0, 0.0, 0.0]


def test_a_clock_jump_past_the_end_ends_the_movement_at_its_goal():
    world = World()
    world.run(0)
    movement = world.ref.start(2, world.slow(0)).state
    world.run(PERIOD)
    sample = world.ref.sample(world.now + 1000 * PERIOD)
    assert sample.ended is movement and sample.skipped_ns == 999 * PERIOD
    assert sample.velocity == (0.0, 0.0, 0.0) and sample.position == (0.3, 0.1, 0.0)
    assert isinstance(world.ref.state, Rest) and world.ref.state.after is movement


def test_replaced_states_are_not_kept_forever():
    world = World()
    world.run(0)
    for k in range(200):
        world.ref.start(2, lambda s, v, a, k=k: plan(s, [0.3, 0.1 * (k % 3)], 1.0,
                                                     start_velocity=v, start_acceleration=a))
        world.run(3 * PERIOD)
    depth, state = 0, world.ref.state
    while state.before is not None:
        depth, state = depth + 1, state.before
    assert depth <= 1


def test_messages_show_numbers_at_full_precision():
    curved = plan([0.0, 0.0], [0.3, 0.0], 1.0, [[0.2, 0.2]])
    tau1 = float(curved.via_times[0])
    assert plan_summary(curved) == (
        f'duration=1.0 s, tau1={tau1!r}, tau=[{tau1!r}], passage times=[{tau1!r}] s')
    assert float(repr(tau1)) == tau1
    assert plan_summary(plan([0.0], [1.0], 2.0)) == 'duration=2.0 s, straight (no via points)'
    assert fmt([1e308, 0.1, 3]) == '[1e+308, 0.1, 3.0]'


# --- run_plan: plans received as messages (the stream node) --------------------------


def test_a_plan_from_rest_starts_at_the_first_instant_not_yet_sampled():
    world = World()
    world.run(10 * PERIOD)
    last = world.samples[-1].t_ns
    trajectory = plan([0.0, 0.0], [0.3, 0.1], 1.0)
    # Stamped before the last sample (it arrived late) and stamped between two
    # instants: both start on the next instant, so their first sample is their start.
    for stamp in (last - 3 * PERIOD + 7, last + PERIOD // 2):
        ref = Reference([0.0, 0.0], PERIOD, lambda: world.now)
        for sample in world.samples:
            ref.sample(sample.t_ns)
        state, reason = ref.run_plan(trajectory, stamp)
        assert reason == '' and state.start_ns == last + PERIOD, (stamp, reason)
        first = ref.sample(last + PERIOD)
        assert first.state is state
        np.testing.assert_array_equal(first.velocity, (0.0, 0.0, 0.0))
        np.testing.assert_array_equal(first.position[:2], trajectory.start)


def test_a_plan_from_rest_may_start_elsewhere_at_rest_but_not_moving():
    world = World()
    world.run(3 * PERIOD)
    elsewhere = plan([0.2, 0.2], [0.3, 0.1], 1.0)
    state, reason = world.ref.run_plan(elsewhere, world.now)
    assert reason == '' and isinstance(state, Movement)  # the pose jumps, not the velocity
    world = World()
    world.run(3 * PERIOD)
    moving = plan([0.0, 0.0], [0.3, 0.1], 1.0, start_velocity=[0.1, 0.0])
    state, reason = world.ref.run_plan(moving, world.now + PERIOD)
    assert state is None and 'must continue the reference' in reason, reason


def test_a_plan_while_moving_must_continue_the_reference_at_an_instant_not_yet_sampled():
    world = World()
    first = plan([0.0, 0.0], [0.3, 0.1], 1.0, [[0.1, 0.2]])
    running, _ = world.ref.run_plan(first, world.now)
    world.run(100 * PERIOD)
    last = world.samples[-1].t_ns
    later = last + 5 * PERIOD
    p, v, a = Reference.state_at(running, later)
    replan = plan(p[:2], [0.0, 0.3], 1.0, start_velocity=v[:2], start_acceleration=a[:2])
    # Too late: its instant has been sampled.
    state, reason = world.ref.run_plan(replan, last)
    assert state is None and 'before the last sample' in reason, reason
    # From a state that is not the reference's there: refused, nothing changes.
    wrong = plan(p[:2] + 1e-3, [0.0, 0.3], 1.0, start_velocity=v[:2],
                 start_acceleration=a[:2])
    state, reason = world.ref.run_plan(wrong, later)
    assert state is None and 'must continue the reference' in reason
    assert world.ref.state is running
    # Continuing it at an unsampled instant: taken; the samples go on without a step.
    state, reason = world.ref.run_plan(replan, later)
    assert reason == '' and state.start_ns == later
    world.run(10 * PERIOD)
    velocities = np.array([s.velocity for s in world.samples[-16:]])
    assert np.abs(np.diff(velocities, axis=0)).max() < 1e-2


def test_a_clock_that_goes_back_ends_the_movement_at_rest_where_it_was():
    world = World()
    running, _ = world.ref.run_plan(plan([0.0, 0.0], [0.3, 0.1], 1.0), world.now)
    world.run(200 * PERIOD)
    last = world.samples[-1]
    assert np.any(np.array(last.velocity) != 0.0)
    back = world.ref.sample(last.t_ns - 5 * NS)
    assert back.back_ns == 5 * NS and isinstance(back.state, Rest)
    np.testing.assert_array_equal(back.velocity, (0.0, 0.0, 0.0))
    np.testing.assert_array_equal(back.position, last.position)
    # Nothing replays as the clock catches up past the old movement's end.
    after = [world.ref.sample(back.t_ns + k * PERIOD) for k in range(1, 1000)]
    assert all(s.velocity == (0.0, 0.0, 0.0) and s.position == last.position for s in after)


def test_stop_now_takes_effect_at_the_next_instant_from_the_state_there():
    world = World()
    running, _ = world.ref.run_plan(plan([0.0, 0.0], [0.3, 0.1], 1.0), world.now)
    world.run(100 * PERIOD + PERIOD // 3)
    due = world.ref.next_due_ns()
    seen = []

    def stopper(p, v, a):
        seen.append((p, v, a))
        return plan(p, p + v * 0.1, 0.2, start_velocity=v, start_acceleration=a)

    outcome = world.ref.stop_now(stopper)
    assert outcome.replanned and outcome.state.kind == 'stopping'
    assert outcome.state.start_ns == due
    for got, want in zip(seen[0], Reference.state_at(running, due)):
        np.testing.assert_array_equal(got, want[:2])
    # At rest: nothing changes, the stopper is not asked.
    world.run(NS)
    seen.clear()
    outcome = world.ref.stop_now(stopper)
    assert not outcome.replanned and isinstance(outcome.state, Rest) and seen == []
    # None from the stopper: rest at once where the reference is at the next instant.
    moving, _ = world.ref.run_plan(plan(list(outcome.state.position[:2]), [0.0, 0.0], 1.0),
                                   world.now + PERIOD)
    world.run(50 * PERIOD)
    due = world.ref.next_due_ns()
    held = world.ref.stop_now(lambda p, v, a: None).state
    assert isinstance(held, Rest) and held.start_ns == due
    np.testing.assert_array_equal(held.position, Reference.state_at(moving, due)[0])
