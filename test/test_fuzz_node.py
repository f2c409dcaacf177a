"""
Property-based fuzzing: trajectory.plan with arbitrary input, and a live node's parameters.

* ``plan`` gets thousands of random requests, well-formed and not (NaN,
  +-inf, huge and tiny numbers, wrong shapes and types): it returns a
  finite trajectory that starts at the start and ends at the goal at rest,
  or raises PlanningError; nothing else escapes.
* A live node gets random parameter updates of every type, single and
  atomic: in process through the node's parameter API (``FUZZ_IN_PROCESS``
  updates, the same callbacks the services run) and over DDS through the
  parameter services (``FUZZ_OVER_DDS`` updates), with ~/start and ~/stop
  mixed in. Every update is answered (accepted, or refused with a reason),
  the stored parameters always form a valid, planned snapshot, and the node
  keeps publishing and answering.
"""

import math

from conftest import call_future, wait_until
from hypothesis import given, HealthCheck, settings, strategies as st
from minjerk_ros.motion import params
from minjerk_ros.planning.limits import Limits, violation
from minjerk_ros.trajectory import plan, PlanningError
import numpy as np
import pytest
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter
from reliability_support import linear

pytestmark = pytest.mark.timeout(240)

PLAN_EXAMPLES = 2000
FUZZ_IN_PROCESS = 1500
FUZZ_OVER_DDS = 300

special = st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, math.nan, math.inf,
                           -math.inf, 1e-12, 5e-324])
number = st.one_of(st.floats(-1.0, 1.0), st.floats(allow_nan=True, allow_infinity=True),
                   special, st.integers(-3, 3))
coordinates = st.lists(number, min_size=0, max_size=4)
junk = st.one_of(st.none(), st.text(max_size=3), st.booleans(), number,
                 st.lists(st.text(max_size=2), max_size=3), st.just([[0.1], [0.2, 0.3]]))


def _point_like(dim):
    return st.one_of(st.lists(st.floats(-1.0, 1.0), min_size=dim, max_size=dim),
                     coordinates, junk)


@st.composite
def plan_requests(draw):
    dim = draw(st.integers(1, 3))
    start = draw(_point_like(dim))
    goal = draw(_point_like(dim))
    vias = draw(st.one_of(
        st.lists(st.lists(st.floats(-1.0, 1.0), min_size=dim, max_size=dim), max_size=3),
        st.lists(coordinates, max_size=2), junk))
    duration = draw(st.one_of(st.floats(0.01, 10.0), number, junk))
    kwargs = {}
    if draw(st.booleans()):
        kwargs['start_velocity'] = draw(_point_like(dim))
        kwargs['start_acceleration'] = draw(_point_like(dim))
    if draw(st.integers(0, 9)) == 0:
        kwargs['via_times'] = draw(st.one_of(st.lists(number, max_size=3), junk))
    return start, goal, duration, vias, kwargs


@settings(max_examples=PLAN_EXAMPLES, deadline=None)
@given(plan_requests())
def test_plan_returns_a_trajectory_or_raises_planning_error(request):
    start, goal, duration, vias, kwargs = request
    try:
        trajectory = plan(start, goal, duration, vias, **kwargs)
    except PlanningError as error:
        assert str(error)
        return
    dim = trajectory.dim
    times = np.linspace(0.0, trajectory.duration, 11)
    for order in range(4):
        assert np.all(np.isfinite(trajectory.derivative(times, order)))
    assert np.allclose(trajectory.position(0.0), np.asarray(start, dtype=float),
                       rtol=1e-9, atol=1e-9)
    end = trajectory.duration
    assert np.array_equal(trajectory.position(end), np.asarray(goal, dtype=float))
    assert np.array_equal(trajectory.velocity(end), np.zeros(dim))
    assert np.isfinite(trajectory.cost()) and trajectory.cost() >= 0.0


# Values of every parameter type, biased towards the interesting ones.
finite = st.floats(-0.5, 0.5).map(lambda v: round(v, 2))
value = st.one_of(
    st.lists(finite, min_size=0, max_size=7),
    st.lists(finite, min_size=2, max_size=2),
    st.lists(st.one_of(finite, special), min_size=1, max_size=3),
    st.one_of(st.floats(0.0, 5.0), special, st.floats(allow_nan=True), st.integers(-2, 5000)),
    st.booleans(), st.text(max_size=4), st.sampled_from(['world', 'map', 'a b', '']),
    st.lists(st.integers(-2, 2), max_size=4), st.lists(st.booleans(), max_size=3),
    st.lists(st.text(max_size=2), max_size=3),
)
# Our names, and two the node does not have (refused, named, nothing stored).
UNKNOWN = ('durration', 'via_point')
names = st.sampled_from(list(params.SPECS) + list(UNKNOWN))
update = st.one_of(
    st.tuples(st.just('single'), st.lists(st.tuples(names, value), min_size=1, max_size=2)),
    st.tuples(st.just('atomic'), st.lists(st.tuples(names, value), min_size=1, max_size=3,
                                          unique_by=lambda item: item[0])),
    # (The number only keeps Hypothesis from treating every start as the same example.)
    st.tuples(st.sampled_from(['start', 'stop']), st.integers(0, 10 ** 6)))


def _check_consistent(node):
    """Assert the stored parameters are a valid snapshot and the pending plan is theirs."""
    values = {}
    for name in params.SPECS:
        parameter = node.get_parameter(name)
        checked, reason = params.check_value(name, parameter.value)
        assert not reason, reason
        values[name] = checked
        assert node.describe_parameter(name).type == parameter.type_.value, name
    assert not params.check_snapshot(values)
    pending = node.pending_trajectory
    assert np.array_equal(pending.goal, values['goal'])
    if values['duration'] == 0.0:  # the shortest duration within the limits (H5)
        limits = Limits(values['max_velocity'], values['max_acceleration'])
        assert limits.active and violation(pending, limits) == ''
        assert pending.duration >= params.MIN_DURATION
    else:  # (the node puts durations and passage times on whole nanoseconds)
        assert abs(pending.duration - values['duration']) <= 0.5e-9
    assert np.array_equal(pending.via_points.ravel(), values['via_points'])
    if values['start']:
        assert np.array_equal(pending.start, values['start'])


def _parameter(name, raw):
    try:
        return Parameter(name, value=raw)
    except TypeError:  # e.g. a list of mixed types: not a parameter value at all
        return None


def test_live_node_survives_random_parameter_updates(harness):
    h = harness(stamped=True, rate_hz=200.0)
    counts = {'accepted': 0, 'refused': 0, 'in_process': 0, 'dds': 0, 'triggers': 0}

    def apply(kind, items, over_dds):
        if kind in ('start', 'stop'):
            response = h.trigger(kind)
            assert response.message
            counts['triggers'] += 1
            return
        parameters = [p for p in (_parameter(n, v) for n, v in items) if p is not None]
        if not parameters:
            return
        if over_dds:
            counts['dds'] += 1
            if kind == 'atomic':
                results = [call_future(h.parameters.set_parameters_atomically(parameters))
                           .result]
            else:
                results = call_future(h.parameters.set_parameters(parameters)).results
        else:
            counts['in_process'] += 1
            try:
                if kind == 'atomic':
                    results = [h.node.set_parameters_atomically(parameters)]
                else:
                    results = h.node.set_parameters(parameters)
            except ParameterNotDeclaredException as error:  # rclpy's way, in process
                assert any(p.name in UNKNOWN and repr(p.name) in str(error)
                           for p in parameters), str(error)
                counts['refused'] += 1
                _check_consistent(h.node)
                return
        for result in results:
            if result.successful:
                counts['accepted'] += 1
            else:
                counts['refused'] += 1
                assert result.reason
                # (never rclpy's 'Invalid access to undeclared parameter(s): []')
                assert not result.reason.startswith('Invalid access'), result.reason
        _check_consistent(h.node)

    for over_dds, examples in ((False, FUZZ_IN_PROCESS), (True, FUZZ_OVER_DDS)):
        @settings(max_examples=examples, deadline=None, database=None,
                  suppress_health_check=list(HealthCheck))
        @given(update)
        def fuzz(request):
            apply(*request, over_dds)

        fuzz()
    print(f'\n[minjerk] node fuzz: {counts}')
    assert counts['accepted'] > 50 and counts['refused'] > 50
    assert counts['dds'] >= FUZZ_OVER_DDS // 2

    # Alive and responsive: stream still flowing, a known movement runs to its end.
    before = len(h.velocities)
    assert wait_until(lambda: len(h.velocities) > before + 20 or
                      not h.node.get_parameter('publish_when_idle').value, timeout=15.0)
    no_limits = dict.fromkeys(params.LIMITS, 0.0)  # the fuzz may have left tight ones
    # (and fixed via_times: [] clears them with the via points)
    result = h.set_params_atomically(
        goal=[0.2, 0.1], via_points=[], via_times=[], duration=0.5, start=[0.0, 0.0],
        publish_when_idle=True, **no_limits)
    if not result.successful:  # e.g. a 3-D reference left by the fuzz: give 3 values
        result = h.set_params_atomically(
            goal=[0.2, 0.1, 0.0], via_points=[], via_times=[], duration=0.5,
            start=[0.0, 0.0, 0.0], publish_when_idle=True, **no_limits)
    assert result.successful, result.reason
    h.trigger('stop')
    assert wait_until(lambda: h.node.running_motion is None, timeout=15.0)
    response = h.trigger('start')
    assert response.success, response.message
    assert wait_until(lambda: h.node.running_motion is None, timeout=15.0)
    # The node took its last sample; its arrival here is waited for (bounded), not slept.
    assert wait_until(lambda: np.all(linear(h.velocities[-1][1]) == 0.0) and
                      h.poses[-1].pose.position.x == pytest.approx(0.2), timeout=10.0)
    assert np.all(linear(h.velocities[-1][1]) == 0.0)
    assert h.poses[-1].pose.position.x == pytest.approx(0.2)
    assert h.poses[-1].pose.position.y == pytest.approx(0.1)
