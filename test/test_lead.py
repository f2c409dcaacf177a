"""The re-plan's delivery lead (motion.lead), without ROS: deliveries in, lead out."""

from minjerk_ros.motion.lead import DeliveryLead
import pytest

MS = 1_000_000


def _lead(**kwargs):
    options = {'floor_ns': 1 * MS, 'ceiling_ns': 500 * MS, 'window': 8, 'rank': 2,
               'margin_ns': 1 * MS}
    options.update(kwargs)
    return DeliveryLead(**options)


def test_the_floor_until_enough_deliveries_are_known():
    lead = _lead()
    assert lead.lead_ns == 1 * MS
    lead.taken(3 * MS)  # one delivery: rank 2 needs two
    assert lead.lead_ns == 1 * MS
    lead.taken(None)  # unknown deliveries are not counted
    assert lead.lead_ns == 1 * MS and lead.deliveries == (3 * MS,)


def test_the_lead_covers_all_but_the_longest_recent_delivery_plus_the_margin():
    lead = _lead()
    for delivery in (0.4, 0.6, 0.5, 9.0, 0.7, 0.5):
        lead.taken(int(delivery * MS))
    # The second longest (0.7 ms) plus 1 ms: one slow delivery does not set the lead.
    assert lead.lead_ns == int(1.7 * MS)
    lead.taken(8 * MS)  # a second slow one does
    assert lead.lead_ns == 9 * MS


def test_old_deliveries_leave_the_window():
    lead = _lead(window=4)
    for _ in range(4):
        lead.taken(20 * MS)
    assert lead.lead_ns == 21 * MS
    for _ in range(2):
        lead.taken(MS // 2)
    assert lead.lead_ns == 21 * MS  # two slow ones left in the window
    lead.taken(MS // 2)  # one: it is the longest, left out
    assert lead.lead_ns == int(1.5 * MS)


def test_the_lead_stays_within_floor_and_ceiling():
    lead = _lead(floor_ns=2 * MS, ceiling_ns=10 * MS)
    lead.taken(0)
    lead.taken(0)
    assert lead.lead_ns == 2 * MS
    lead.taken(50 * MS)
    lead.taken(50 * MS)
    assert lead.lead_ns == 10 * MS
    lead.taken(-5 * MS)  # clocks that disagree: counted as no delay
    assert min(lead.deliveries) == 0


def test_a_refusal_raises_the_lead_at_once_and_the_raise_decays():
    lead = _lead()
    for _ in range(8):
        lead.taken(MS)
    assert lead.lead_ns == 2 * MS
    # One late delivery (the stream's reply shows it responsive again): half as much
    # again, not the whole late delivery; it is remembered like any other.
    lead.refused(40 * MS)
    assert lead.lead_ns == 3 * MS and lead.refusals == 1
    assert 40 * MS in lead.deliveries
    lead.taken(MS)
    assert lead.lead_ns == int(2.25 * MS)  # a quarter of the raise gone
    for _ in range(20):
        lead.taken(MS)
    assert lead.lead_ns == 2 * MS  # back to what the deliveries need


def test_refusals_in_a_row_cover_the_refused_delivery():
    lead = _lead()
    for _ in range(8):
        lead.taken(MS)
    lead.refused(40 * MS)
    assert lead.lead_ns == 3 * MS
    lead.refused(40 * MS)  # slow for longer: the lead covers it
    assert lead.lead_ns == 41 * MS
    lead.refused(None)  # not measured: half as much again
    assert lead.lead_ns == int(41 * MS * 1.5)


def test_refusals_without_a_measured_delivery_grow_the_lead_geometrically():
    lead = _lead()
    for _ in range(8):
        lead.taken(MS)
    seen = []
    for _ in range(4):
        lead.refused()
        seen.append(lead.lead_ns)
    assert seen == [3 * MS, int(4.5 * MS), int(6.75 * MS), int(10.125 * MS)]


def test_refusals_in_a_row_grow_the_lead_up_to_the_ceiling():
    lead = _lead(ceiling_ns=100 * MS)
    seen = []
    for delivery in (3, 6, 12, 200):  # a stream stalling ever longer
        lead.refused(delivery * MS)
        seen.append(lead.lead_ns)
    assert seen == sorted(seen) and seen[-1] == 100 * MS
    assert seen[1:3] == [7 * MS, 13 * MS]  # the delivery plus the margin


def test_a_refusal_never_lowers_the_lead():
    lead = _lead()
    lead.taken(30 * MS)
    lead.taken(30 * MS)
    before = lead.lead_ns
    lead.refused(0)  # a measurement that says it was early: the lead still grows
    assert lead.lead_ns > before


@pytest.mark.parametrize('kwargs', [{'floor_ns': 0}, {'floor_ns': 5 * MS, 'ceiling_ns': MS},
                                    {'rank': 0}, {'rank': 9, 'window': 8}])
def test_inconsistent_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        _lead(**kwargs)


def test_planning_time_is_the_median_of_recent_ones_so_one_spike_is_ignored():
    from minjerk_ros.motion.lead import PlanningTime
    planning = PlanningTime(margin=1.25, window=3)
    assert planning.allowance_ns() == 0  # nothing measured yet
    for ms in (1, 1, 1):
        planning.record(ms * MS)
    assert planning.allowance_ns() == int(1.25 * MS)
    planning.record(8 * MS)  # one slow planning (its thread preempted)
    assert planning.allowance_ns(0) == int(1.25 * MS)
    assert planning.allowance_ns(1) == int(1.25 * MS)  # the retry assumes a spike
    assert planning.allowance_ns(2) == 10 * MS  # two overruns in a row: the longest


def test_planning_time_follows_a_problem_that_takes_longer():
    from minjerk_ros.motion.lead import PlanningTime
    planning = PlanningTime(margin=1.25, window=3)
    for ms in (1, 1, 1):
        planning.record(ms * MS)
    planning.record(80 * MS)  # 100 via points now: the first attempt overran
    planning.record(80 * MS)  # so did the retry
    assert planning.allowance_ns(0) == 100 * MS  # the next re-plan allows for it


@pytest.mark.parametrize('kwargs', [{'margin': 0.9}, {'window': 0}])
def test_inconsistent_planning_settings_are_refused(kwargs):
    from minjerk_ros.motion.lead import PlanningTime
    with pytest.raises(ValueError):
        PlanningTime(**kwargs)
