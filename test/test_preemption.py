"""
Preemption: ~/start at random moments of a movement, and of a re-planned one.

The node runs on a test-driven /clock (reliability_support.SimClock), so a
start lands exactly on a chosen sample and the test is immune to the
machine's load. Hypothesis draws chains of movements (goal, optional via
point, duration) and the ticks at which each next start preempts the
running one. Properties, for every chain:

* the stream is sample for sample the chain of plans the node must run:
  each movement starts at the sample after the call (the clock is paused
  meanwhile), and a re-plan from the previous plan's state (position,
  velocity, acceleration) at that instant (computed here with
  ``trajectory.plan``, compared bit for bit);
* velocity is continuous: per axis, no sample-to-sample change exceeds the
  largest acceleration of the plans involved times the sample period;
* acceleration is continuous: per axis, no change of the finite-difference
  acceleration exceeds the largest jerk of the plans times the period;
* the last movement ends at its goal at rest (zero velocity, pose = goal).
"""

from hypothesis import example, given, Phase, settings, strategies as st
from minjerk_ros.planning.timegrid import on_nanosecond_grid
from minjerk_ros.trajectory import COINCIDENCE_TOLERANCE, plan as _plan
import numpy as np
import pytest
from reliability_support import linear, NS, pad3, position, sim_harness, stamp_ns

pytestmark = pytest.mark.timeout(240)

RATE = 100.0


def plan(*args, **kwargs):
    """Return the plan as the node runs it: passage times on whole nanoseconds."""
    return on_nanosecond_grid(_plan(*args, **kwargs))


DT = 1.0 / RATE
EXAMPLES = 20
SLACK = 1.02  # the plans' bounds are taken from dense samples, not exact maxima

coordinate = st.floats(-0.4, 0.4, allow_nan=False).map(lambda v: round(v, 3))
point = st.tuples(coordinate, coordinate).map(list)
movement = st.fixed_dictionaries({
    'goal': point,
    'via_points': st.one_of(st.just([]), point),
    'duration': st.sampled_from([0.3, 0.5, 0.8, 1.0, 1.5]),
})


def _bounds(trajectories):
    """Return per-axis maxima of |acceleration| and |jerk| over the plans (2-D)."""
    acc, jerk = np.zeros(2), np.zeros(2)
    for trajectory in trajectories:
        times = np.linspace(0.0, trajectory.duration, 4001)
        acc = np.maximum(acc, np.abs(trajectory.acceleration(times)).max(axis=0))
        jerk = np.maximum(jerk, np.abs(trajectory.jerk(times)).max(axis=0))
    return acc, jerk


def test_starts_at_random_moments_keep_the_stream_smooth(harness):
    h, clock = sim_harness(harness, RATE)
    state = {'rest': [0.0, 0.0], 'examples': 0, 'preemptions': 0}

    # One node for all examples (each starts where the last ended), so no shrinking:
    # a shrunk example would run on a different node state than the failing one.
    @settings(max_examples=EXAMPLES, deadline=None, database=None,
              phases=[Phase.explicit, Phase.generate])
    # Preempt after at least 2 % of a movement: at its very first instant the
    # reference is still at the movement's start, and a drawn via point equal
    # to that start is (rightly) refused by ~/start - a different property,
    # test_refused_restart_leaves_the_running_movement_alone.
    @given(first=movement, chain=st.lists(
        st.tuples(movement, st.floats(0.02, 0.97)), min_size=1, max_size=4))
    # A loop back to its start passes its via point at half its duration (tau1 = 0.5,
    # on the grid): the preemption at 0.5 would start from the via point itself.
    @example(first={'goal': [0.0, 0.0], 'via_points': [0.2, 0.1], 'duration': 0.5},
             chain=[({'goal': [0.0, 0.0], 'via_points': [0.2, 0.1], 'duration': 0.5}, 0.5)])
    def run(first, chain):
        state['examples'] += 1
        samples = []  # (stamp_ns, velocity)
        expected = []  # (stamp_ns, velocity, position) from our own chain of plans
        trajectories = []

        values = {name: h.node.get_parameter(name).value
                  for name in ('goal', 'via_points', 'duration')}

        def set_movement(spec):
            result = h.set_params_atomically(**spec)
            if result.successful:  # a random via point may coincide: keep the last plan
                values.update(spec)

        set_movement(first)
        trajectory = plan(state['rest'], values['goal'], values['duration'], _via(values))
        response = h.trigger('start')
        assert response.success, response.message
        # A movement starts at the next sample: with the clock paused, one period on.
        start_ns = clock.now_ns + clock.period_ns
        assert h.node.running_motion.start_ns == start_ns
        previous = None  # (trajectory, start_ns) in force until a re-plan's start
        for spec, when in chain + [(None, None)]:
            trajectories.append(trajectory)
            steps = int(round(trajectory.duration * RATE))
            # Counted from the movement's start, which may be a period or more ahead
            # of the clock (the planner's lead: a re-plan after a refused one).
            ahead = (start_ns - clock.now_ns) // clock.period_ns - 1
            stop_at = ahead + (steps + 1 if spec is None else int(when * steps))
            if spec is not None:
                # A re-plan from a via point passed exactly at its instant is rightly
                # refused (it coincides with the new start): preempt one sample later.
                passing = trajectory.position((stop_at - ahead) * DT)
                if any(np.sum((passing - via) ** 2) <= COINCIDENCE_TOLERANCE ** 2
                       for via in trajectory.via_points):
                    stop_at += 1
            for _ in range(stop_at):
                msg = clock.tick()
                ours, since = (trajectory, start_ns) if clock.now_ns >= start_ns or \
                    previous is None else previous
                t = (clock.now_ns - since) * 1e-9
                samples.append((stamp_ns(msg), linear(msg)))
                expected.append((clock.now_ns, pad3(ours.velocity(t))[0],
                                 pad3(ours.position(t))[0]))
            if spec is None:
                break
            # Preempt after this sample: the node re-plans from the state at the next one.
            set_movement(spec)
            response = h.trigger('start')
            assert response.success, response.message
            assert 're-planned' in response.message, response.message
            state['preemptions'] += 1
            running = h.node.running_motion
            # At the next instant, or on the grid a few later (the planner's lead).
            assert running.start_ns >= clock.now_ns + clock.period_ns
            assert (running.start_ns - start_ns) % clock.period_ns == 0
            p, v, a = trajectory.state((running.start_ns - start_ns) * 1e-9)
            previous = (trajectory, start_ns)
            trajectory = plan(p, values['goal'], values['duration'], _via(values),
                              start_velocity=v, start_acceleration=a)
            start_ns = running.start_ns
        assert h.node.running_motion is None

        # The stream is the chain of plans, to round-off (it runs each plan rebuilt
        # from its ~/plan message: quintic Hermite through the knots' p, v, a).
        assert [s for s, _ in samples] == [s for s, _, _ in expected]
        for (stamp, got), (_, want, _) in zip(samples, expected):
            # (Round-off of each rebuilt plan's start state carries through the chain's
            # passage-time optima: 1e-9 relative after several re-plans.)
            np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-9,
                                       err_msg=f'{(stamp - samples[0][0]) / NS} s')
        velocities = np.array([v[:2] for _, v in samples])
        acc, jerk = _bounds(trajectories)
        steps = np.abs(np.diff(velocities, axis=0))
        assert np.all(steps <= SLACK * acc * DT + 1e-12), (steps.max(axis=0), acc * DT)
        if len(velocities) > 2:
            second = np.abs(np.diff(velocities, n=2, axis=0)) / DT
            assert np.all(second <= SLACK * jerk * DT + 1e-9), (second.max(axis=0), jerk * DT)
        # Ends at its goal at rest.
        assert np.all(velocities[-1] == 0.0)
        final = position(clock.pose_at(samples[-1][0]))
        assert np.array_equal(final[:2], trajectory.goal)
        assert np.array_equal(final[:2], values['goal'])
        state['rest'] = list(trajectory.goal)

    run()
    print(f'\n[minjerk] preemption: {state["examples"]} chains, '
          f'{state["preemptions"]} starts while moving')
    assert state['preemptions'] >= EXAMPLES


def _via(values):
    via = values['via_points']
    return [list(via[i:i + 2]) for i in range(0, len(via), 2)]


def test_refused_restart_leaves_the_running_movement_alone(harness):
    # Preempting at the very first instant of a movement, with a via point
    # equal to where the reference still is: ~/start is refused with a reason
    # naming the via point, and the running movement goes on unchanged.
    h, clock = sim_harness(harness, RATE)
    assert h.set_params_atomically(goal=[0.3, 0.1], via_points=[0.1, 0.2],
                                   duration=0.5).successful
    first = plan([0.0, 0.0], [0.3, 0.1], 0.5, [[0.1, 0.2]])
    assert h.trigger('start').success
    start_ns = clock.now_ns + clock.period_ns
    # Accepted: from the running movement's goal the new via point is fine.
    assert h.set_params_atomically(via_points=[0.0, 0.0]).successful
    response = h.trigger('start')
    assert not response.success
    assert 'via_points[0]' in response.message and 'coincides' in response.message
    assert h.node.running_motion.start_ns == start_ns
    for _ in range(int(round(0.5 * RATE)) + 1):
        msg = clock.tick()
        t = (clock.now_ns - start_ns) * 1e-9
        assert np.array_equal(linear(msg), pad3(first.velocity(t))[0])
    assert h.node.running_motion is None
