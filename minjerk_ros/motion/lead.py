"""
How far ahead a re-plan starts, ROS-free: the delivery lead and the planning time allowed.

A re-plan while moving starts at an instant chosen before planning, and the
stream takes it only if it arrives before the sample at that instant has been
taken (``Reference.run_plan``). The lead is the time reserved for that
delivery: from the end of planning to the stream taking the plan (the
planner's serialisation and publication, the transport, the stream's
executor). The planner measures that delivery for every plan the stream
takes or refuses (``node.py``: the end of planning on its clock to the
source timestamp of the stream's ``~/active_plan`` reply, the instant the
stream wrote it, on the stream's clock) and this module turns the
measurements into the next lead:

* ``lead_ns`` is the ``rank``-th longest of the last ``window`` deliveries
  plus ``margin_ns`` (at least ``floor_ns``, at most ``ceiling_ns``): a high
  percentile of recent deliveries, so one slow delivery does not lengthen
  every re-plan after it, while a machine that has become slower (``rank``
  slow deliveries in the window) does.
* A refused plan (it reached the stream after its start instant) raises the
  lead by ``REFUSED_FACTOR`` at once. The stream's reply to it shows the
  stream responsive again, so its one late delivery is not taken as the next
  one: it goes into the window like any other. From the second refusal in a
  row on, the lead also covers the refused plan's delivery plus the margin
  (a stream slow for longer). The raise decays by a quarter with each plan
  taken.

The round trip (the stream's reply back to the planner) is no part of the
delivery: the plan only needs to reach the stream in time. Measured on two
clocks, the delivery includes their offset, which is what the start instant
(stamped on the planner's clock, sampled on the stream's) needs too.
"""

from collections import deque

FLOOR_NS = 1_000_000  # shortest lead
CEILING_NS = 500_000_000  # longest lead (a stalled stream: each refusal raises it)
WINDOW = 32  # deliveries remembered
RANK = 3  # the lead covers all but the longest (RANK - 1) of them: p94 of 32
MARGIN_NS = 250_000  # added to that delivery
REFUSED_FACTOR = 1.5  # each refusal multiplies the lead by this


class DeliveryLead:
    """Recent deliveries of plans to the stream, and the lead they give (not thread-safe)."""

    def __init__(self, floor_ns=FLOOR_NS, ceiling_ns=CEILING_NS, window=WINDOW, rank=RANK,
                 margin_ns=MARGIN_NS):
        if not 0 < floor_ns <= ceiling_ns:
            raise ValueError(f'need 0 < floor_ns <= ceiling_ns, got {floor_ns!r}, '
                             f'{ceiling_ns!r}')
        if not 1 <= rank <= window:
            raise ValueError(f'need 1 <= rank <= window, got {rank!r}, {window!r}')
        self.floor_ns = int(floor_ns)
        self.ceiling_ns = int(ceiling_ns)
        self.rank = int(rank)
        self.margin_ns = int(margin_ns)
        self._deliveries = deque(maxlen=int(window))
        self._raised_ns = 0  # the raise after refusals, decaying
        self._in_a_row = 0  # refusals since the last plan taken
        self.refusals = 0  # plans refused so far (for tools and benchmarks)

    @property
    def deliveries(self):
        """Get the deliveries remembered (ns, oldest first)."""
        return tuple(self._deliveries)

    @property
    def lead_ns(self):
        """Get the lead for the next re-plan, ns."""
        lead = self.floor_ns
        if len(self._deliveries) >= self.rank:
            covered = sorted(self._deliveries)[-self.rank]
            lead = max(lead, covered + self.margin_ns)
        return min(self.ceiling_ns, max(lead, self._raised_ns))

    def taken(self, delivery_ns):
        """Record a plan the stream took, ``delivery_ns`` after planning ended (None: unknown)."""
        if delivery_ns is not None:
            self._deliveries.append(max(0, int(delivery_ns)))
        self._raised_ns = self._raised_ns * 3 // 4
        self._in_a_row = 0

    def refused(self, delivery_ns=None):
        """Record a plan that reached the stream too late, ``delivery_ns`` after planning ended."""
        self.refusals += 1
        self._in_a_row += 1
        lead = self.lead_ns
        raised = int(lead * REFUSED_FACTOR)
        if delivery_ns is not None:
            delivery_ns = max(0, int(delivery_ns))
            self._deliveries.append(delivery_ns)
            if self._in_a_row >= 2:
                raised = max(raised, delivery_ns + self.margin_ns)
        self._raised_ns = min(self.ceiling_ns, raised)


class PlanningTime:
    """
    The planning time a re-plan's start instant allows for, from recent ones (ns).

    The start instant of a re-plan is chosen before planning, ``margin`` times
    the predicted planning time ahead (besides the delivery lead); planning
    that takes longer is made again from a later instant. The prediction is
    the median of the last ``window`` planning times (every attempt's, made
    or overrun), so one slow planning (the planner's thread preempted) does
    not delay the next re-plan by as much, nor the retry after it: a second
    attempt assumes the overrun was a spike. From the third attempt of one
    re-plan on (two overruns in a row: the problem itself takes longer) it is
    the longest of them.
    """

    def __init__(self, margin=1.25, window=3):
        if margin < 1.0 or window < 1:
            raise ValueError(f'need margin >= 1 and window >= 1, got {margin!r}, {window!r}')
        self.margin = float(margin)
        self._times = deque(maxlen=int(window))

    def record(self, planning_ns):
        """Record how long one planning took, made or overrun."""
        self._times.append(max(0, int(planning_ns)))

    def allowance_ns(self, attempt=0):
        """Return the time to allow for planning at ``attempt`` (0: the first) of a re-plan."""
        if not self._times:
            return 0
        times = sorted(self._times)
        predicted = times[-1] if attempt >= 2 else times[(len(times) - 1) // 2]
        return int(self.margin * predicted)
