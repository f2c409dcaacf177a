"""Speed and acceleration limits: checks and shortest durations."""

import math

from minjerk_ros.planning.limits import excess, Limits, shortest_duration, violation
from minjerk_ros.trajectory import plan, PlanningError
import numpy as np
import pytest

BOTH = Limits(max_velocity=0.5, max_acceleration=2.0)


def within(traj, limits):
    """Exact peaks at or below every limit set (strict, no tolerance)."""
    return ((not limits.max_velocity or traj.peak_speed() <= limits.max_velocity)
            and (not limits.max_acceleration
                 or traj.peak_acceleration() <= limits.max_acceleration))


def first_feasible_on_a_dense_scan(planner, limits, shortest):
    """
    Return the first duration within the limits on a scan up to just above ``shortest``.

    500 geometric steps from 0.01 s (each well under the search's 2 %), then
    0.01 % steps over the last 2 %.
    """
    coarse = np.geomspace(0.01, shortest * 0.98, 500) if shortest * 0.98 > 0.01 else []
    fine = np.geomspace(max(shortest * 0.98, 0.01), shortest * 1.0001, 203)
    for duration in np.concatenate([coarse, fine]):
        if within(planner(float(duration)), limits):
            return float(duration)
    return None


# --- Limits ----------------------------------------------------------------------

def test_limits_defaults_and_fields():
    assert Limits() == (0.0, 0.0) and not Limits().active
    limits = Limits(max_velocity=1, max_acceleration=np.float32(2.5))
    assert limits.active and type(limits.max_velocity) is float
    assert limits.max_acceleration == 2.5
    assert Limits(0.0, 3.0).active
    with pytest.raises(AttributeError):
        limits.max_velocity = 2.0


@pytest.mark.parametrize('kwargs, match', [
    ({'max_velocity': -1.0}, 'max_velocity must be finite and >= 0 m/s'),
    ({'max_acceleration': math.nan}, 'max_acceleration must be finite'),
    ({'max_velocity': math.inf}, 'max_velocity must be finite'),
    ({'max_velocity': True}, 'max_velocity must be a number'),
    ({'max_acceleration': '2'}, 'max_acceleration must be a number'),
])
def test_bad_limits_are_refused_with_the_field_named(kwargs, match):
    with pytest.raises(PlanningError, match=match):
        Limits(**kwargs)


# --- scaling from rest ---------------------------------------------------------------

@pytest.mark.parametrize('vias', [[], [[0.1, 0.2]], [[0.1, 0.2], [0.3, 0.1], [0.2, -0.1]]])
def test_a_start_at_rest_scales_in_time(vias):
    one = plan([0.0, 0.0], [0.0, 0.3], 1.0, vias)
    for duration in (0.01, 0.37, 2.7, 900.0):
        other = plan([0.0, 0.0], [0.0, 0.3], duration, vias)
        np.testing.assert_allclose(other.via_times / duration, one.via_times, rtol=1e-14)
        assert other.peak_speed() * duration == pytest.approx(one.peak_speed(), rel=1e-12)
        assert other.peak_acceleration() * duration ** 2 == pytest.approx(
            one.peak_acceleration(), rel=1e-12)


def test_a_moving_start_does_not_scale():
    kwargs = {'start_velocity': [0.2, 0.0], 'start_acceleration': [0.0, 1.0]}
    one = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]], **kwargs)
    two = plan([0.0, 0.0], [0.0, 0.3], 2.0, [[0.1, 0.2]], **kwargs)
    assert abs(two.via_times[0] / 2.0 - one.via_times[0]) > 0.05
    assert abs(two.peak_speed() * 2.0 / one.peak_speed() - 1.0) > 0.01


# --- violation and shortest_duration ---------------------------------------------------

def test_the_issue_example_is_refused_with_peak_and_shortest_duration():
    # 0.3 m in 0.01 s peaks at 15/8 * 0.3 / 0.01 = 56.25 m/s; within 1 m/s it
    # needs 15/8 * 0.3 / 1 = 0.5625 s.
    traj = plan([0.0, 0.0], [0.3, 0.0], 0.01)
    reason = violation(traj, Limits(max_velocity=1.0))
    assert 'max_velocity=1.0 m/s' in reason and 'duration=0.01 s' in reason
    assert f'peak speed {traj.peak_speed()!r} m/s at t={traj.peak(1)[1]!r} s' in reason
    shortest = shortest_duration([0.0, 0.0], [0.3, 0.0], limits=Limits(max_velocity=1.0))
    assert shortest == pytest.approx(15.0 / 8.0 * 0.3, rel=1e-12)
    assert f'the shortest duration within the limits is {shortest!r} s' in reason
    assert violation(plan([0.0, 0.0], [0.3, 0.0], shortest), Limits(max_velocity=1.0)) == ''


def test_within_limits_is_no_violation():
    traj = plan([0.0, 0.0], [0.0, 0.3], 1.0, [[0.1, 0.2]])
    assert violation(traj, Limits()) == ''
    assert violation(traj, Limits(traj.peak_speed(), traj.peak_acceleration())) == ''
    assert excess(traj, Limits(traj.peak_speed() * 2)) == pytest.approx(0.5)
    reason = violation(traj, Limits(0.0, traj.peak_acceleration() * 0.9))
    assert 'peak acceleration' in reason and 'max_acceleration=' in reason
    assert 'peak speed' not in reason


@pytest.mark.parametrize('limits', [Limits(0.5, 0.0), Limits(0.0, 2.0), Limits(0.5, 2.0),
                                    Limits(5.0, 0.2)])
@pytest.mark.parametrize('vias', [[], [[0.1, 0.2]], [[0.1, 0.2], [0.3, 0.1], [0.2, -0.1]]])
def test_shortest_duration_from_rest_is_exact(limits, vias):
    start, goal = [0.0, 0.0], [0.0, 0.3]
    shortest = shortest_duration(start, goal, vias, limits=limits)
    assert within(plan(start, goal, shortest, vias), limits)
    assert not within(plan(start, goal, shortest * (1 - 1e-9), vias), limits)
    # Closed form from the peaks at T = 1, computed here.
    one = plan(start, goal, 1.0, vias)
    needed = max(one.peak_speed() / limits.max_velocity if limits.max_velocity else 0.0,
                 math.sqrt(one.peak_acceleration() / limits.max_acceleration)
                 if limits.max_acceleration else 0.0)
    assert shortest == pytest.approx(needed, rel=1e-12)
    # The violation message at a too short duration names this duration.
    assert repr(shortest) in violation(plan(start, goal, shortest / 2, vias), limits)


def test_shortest_duration_with_fixed_passage_fractions():
    taus = [0.3, 0.8]
    vias = [[0.1, 0.2], [0.3, 0.1]]

    def planner(duration):
        return plan([0.0, 0.0], [0.0, 0.3], duration, vias,
                    via_times=[tau * duration for tau in taus])
    shortest = shortest_duration([0.0, 0.0], [0.0, 0.3], vias, limits=BOTH, via_taus=taus)
    assert within(planner(shortest), BOTH)
    assert not within(planner(shortest * (1 - 1e-9)), BOTH)
    reason = violation(planner(0.5), BOTH, fixed_via_times=True)
    assert repr(shortest) in reason
    assert shortest != shortest_duration([0.0, 0.0], [0.0, 0.3], vias, limits=BOTH)


MOVING = [
    ([0.0, 0.0], [0.3, 0.1], [], [0.2, -0.1], [0.5, 0.5]),
    ([0.0, 0.0], [0.3, 0.1], [[0.1, 0.2]], [0.2, -0.1], [0.5, 0.5]),
    ([0.1], [0.1], [], [0.3], [-1.0]),                       # back to where it is
    ([0.0, 0.0, 0.0], [0.2, 0.0, 0.1], [[0.1, 0.1, 0.1]], [-0.3, 0.2, 0.0], [0.0, 0.0, 1.5]),
    ([0.0, 0.0], [0.0, 0.3], [[0.1, 0.2]], [0.45, 0.0], [0.0, 0.0]),   # near max_velocity
]


@pytest.mark.parametrize('start, goal, vias, v0, a0', MOVING)
def test_shortest_duration_from_a_moving_start_against_a_dense_scan(start, goal, vias, v0, a0):
    def planner(duration):
        return plan(start, goal, duration, vias, start_velocity=v0, start_acceleration=a0)
    shortest = shortest_duration(start, goal, vias, limits=BOTH, start_velocity=v0,
                                 start_acceleration=a0)
    assert within(planner(shortest), BOTH)
    assert not within(planner(shortest * (1 - 1e-6)), BOTH)
    # No duration of a dense scan from 0.01 s up to it is within.
    scan = first_feasible_on_a_dense_scan(planner, BOTH, shortest)
    assert scan is not None and scan >= shortest * (1 - 1e-6)
    assert violation(planner(shortest), BOTH) == ''
    assert repr(shortest) in violation(planner(shortest * 0.5), BOTH)


def test_a_start_beyond_a_limit_has_no_duration():
    with pytest.raises(PlanningError, match='start speed .* already exceeds max_velocity=0.5'):
        shortest_duration([0.0, 0.0], [0.3, 0.0], limits=BOTH, start_velocity=[0.6, 0.0])
    with pytest.raises(PlanningError, match='start acceleration .* already exceeds'):
        shortest_duration([0.0, 0.0], [0.3, 0.0], limits=BOTH, start_acceleration=[0, 2.5])
    traj = plan([0.0, 0.0], [0.3, 0.0], 1.0, start_velocity=[0.6, 0.0])
    reason = violation(traj, BOTH)
    assert 'exceeds max_velocity=0.5 m/s' in reason
    assert 'no duration satisfies the limits: the start speed 0.6 m/s already exceeds' in reason


def test_shortest_duration_errors():
    with pytest.raises(PlanningError, match='needs a limit'):
        shortest_duration([0.0], [0.3], limits=Limits())
    with pytest.raises(PlanningError, match='max_duration=1.0 s'):
        shortest_duration([0.0], [30.0], limits=Limits(1.0), max_duration=1.0)
    with pytest.raises(PlanningError, match='goal has 2 coordinates'):
        shortest_duration([0.0], [3.0, 1.0], limits=Limits(1.0))
    with pytest.raises(PlanningError, match='limits must be'):
        shortest_duration([0.0], [3.0], limits=1.0)
    assert shortest_duration([0.2], [0.2], limits=Limits(1.0)) == 0.01   # no movement
