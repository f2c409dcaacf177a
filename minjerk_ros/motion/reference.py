"""
The reference's movement state machine, ROS-free: rest, moving, stopping, and the grid.

No ROS imports: the node (``node.py``) is the adapter that feeds this module
its clock and publishes what it returns; the tests drive it with a fake clock.

The reference is always in one immutable state, swapped whole:

* ``Rest(position, dim, after, start_ns, before)``: holding ``position`` (a
  3-tuple, unused axes zero); ``dim`` is how many axes the last movement had
  (messages show only those); ``after`` is the movement that came to rest
  here (None at start-up).
* ``Movement(trajectory, start_ns, kind, before)``: ``kind`` is ``'moving'``
  or ``'stopping'``; sampled at ``(t_ns - start_ns) * 1e-9`` seconds of the
  trajectory. Ended once a sample at or after its end has been taken.

Both take effect at ``start_ns``; a sample before that instant is the
``before`` state's (the one replaced, kept until its successor is in effect),
so a state may be swapped in ahead of its start instant.

Samples are taken on a fixed time grid of the node clock: instants
``last + k * period_ns``, where ``last`` is the instant of the previous
sample. ``sample(now_ns)`` takes the latest grid instant not after ``now_ns``
(skipping missed ones, which keeps the grid); a clock that went backwards
(``use_sim_time`` restarted) ends any movement at rest where the last sample
was and restarts the grid at ``now_ns``: nothing replays.

Movement timing: a movement starts at the grid instant of the first sample
due after its planning has finished, so its first sample is its start
state. From rest the plan does not depend on that instant: plan, then take
the next instant. A re-plan while moving starts from the moving reference's
state at its start instant, which must be chosen before planning: the
instant is predicted (now + the last planning time, times ``MARGIN``), the
plan is made from the state there, and if the sample at that instant has
been taken by the time planning ends, the plan is made again from a later
instant (``MAX_ATTEMPTS`` in all). The handover is one reference swap under
a lock held for a few bytecodes by either side, so a sample never waits for
planning.

The stream node (``stream_node``) owns one Reference and samples it; a
plan received as a message runs through ``run_plan``, which takes it only
where it continues the reference (same position and velocity at its start
instant, an instant not yet sampled), so a plan made from a state that is
no longer in force can never make the stream jump. ``stop`` is computed
from the state in force the moment it is asked for.
"""

from collections import namedtuple
import threading

from minjerk_ros.motion import vectors
from minjerk_ros.trajectory import plan as _plan
import numpy as np

NS = 1_000_000_000
MAX_ATTEMPTS = 5  # plans made for one re-plan before it is refused
MARGIN = 1.5  # predicted planning time = MARGIN * the last one measured

Rest = namedtuple('Rest', 'position dim after start_ns before')
Movement = namedtuple('Movement', 'trajectory start_ns kind before')
# One published sample: grid instant, 3-vectors, the state it came from, and
# whether it ended a movement (``ended`` is that Movement, else None);
# ``skipped_ns`` is the time skipped since the previous sample beyond one period.
# ``back_ns``: how far the clock went back since the previous sample (0 if it did not):
# the reference then rests where it was, nothing replays.
Sample = namedtuple('Sample', 't_ns velocity position state ended skipped_ns back_ns',
                    defaults=(0,))
# What ~/start or ~/stop did: the new state (or the unchanged one), whether the
# movement was re-planned from a moving reference, and how many plans it took.
Outcome = namedtuple('Outcome', 'state replanned attempts')

_ZERO3 = (0.0, 0.0, 0.0)


_PAD = {1: (0.0, 0.0), 2: (0.0,), 3: ()}  # unused axes of a 1-3 axis tuple, as zeros


def _tuple3(vector):
    return tuple(float(v) for v in vectors.pad3(vector))


def fmt(vector):
    """Return ``[x, y]`` with every number at full precision (repr)."""
    return '[' + ', '.join(repr(float(v)) for v in vector) + ']'


def plan_summary(trajectory):
    """Return a plan's duration, tau and passage times as text, numbers at full precision."""
    duration = trajectory.duration
    times = [float(t) for t in trajectory.via_times]
    text = f'duration={duration!r} s'
    if not times:
        return text + ', straight (no via points)'
    taus = [t / duration for t in times]
    return (f'{text}, tau1={taus[0]!r}, tau={fmt(taus)}, '
            f'passage times={fmt(times)} s')


class PlanningOverrun(ValueError):
    """Re-planning kept taking longer than predicted; the running state is unchanged."""


class Reference:
    """
    The movement state machine and the sample grid; thread-safe, ROS-free.

    ``clock_ns`` returns the node clock's time in nanoseconds (the grid's
    clock); ``plan`` is ``trajectory.plan`` (injectable, e.g. a slow one in
    tests). One thread calls ``sample`` (the stream); requests may come from
    any thread.
    """

    def __init__(self, position, period_ns, clock_ns, plan=_plan):
        if period_ns <= 0:
            raise ValueError(f'period_ns must be > 0, got {period_ns!r}')
        self.period_ns = int(period_ns)
        self._clock_ns = clock_ns
        self._plan = plan
        self._lock = threading.Lock()
        self._state = Rest(_tuple3(position), len(position), None, None, None)
        self._last_ns = None  # grid instant of the last sample taken
        self._estimate_ns = 0  # predicted planning time of a re-plan, clock ns

    # --- reading ------------------------------------------------------------

    @property
    def state(self):
        """Get the Rest or Movement the reference is in now."""
        return self._state

    @property
    def last_sample_ns(self):
        """Get the grid instant of the last sample taken, or None before the first."""
        return self._last_ns

    def due_after(self, now_ns):
        """Return the first grid instant at or after ``now_ns`` whose sample is not taken."""
        last = self._last_ns
        if last is None or now_ns < last:
            return now_ns
        periods = max(1, -(-(now_ns - last) // self.period_ns))
        return last + periods * self.period_ns

    @staticmethod
    def in_effect(state, t_ns):
        """Return the state that holds at ``t_ns``: ``state``, or one it replaced."""
        while state.before is not None and state.start_ns is not None and \
                t_ns < state.start_ns:
            state = state.before
        return state

    @classmethod
    def evaluate(cls, state, t_ns):
        """Return ``(velocity, position)`` 3-tuples of ``state`` at ``t_ns`` on its clock."""
        state = cls.in_effect(state, t_ns)
        if isinstance(state, Rest):
            return _ZERO3, state.position
        trajectory = state.trajectory
        t = (t_ns - state.start_ns) * 1e-9
        if t >= trajectory.duration:
            return _ZERO3, _tuple3(trajectory.goal)
        # The per-tick path: Trajectory.sample gives Python-float tuples,
        # bit-identical to position(t) and velocity(t), without numpy calls.
        position, velocity = trajectory.sample(t)
        pad = _PAD[len(position)]
        return velocity + pad, position + pad

    @classmethod
    def state_at(cls, state, t_ns):
        """Return position, velocity, acceleration (3-vectors) of ``state`` at ``t_ns``."""
        state = cls.in_effect(state, t_ns)
        if isinstance(state, Rest):
            return np.array(state.position), np.zeros(3), np.zeros(3)
        trajectory = state.trajectory
        p, v, a = trajectory.state((t_ns - state.start_ns) * 1e-9)
        return vectors.pad3(p), vectors.pad3(v), vectors.pad3(a)

    @classmethod
    def ends_by(cls, state, t_ns):
        """Return True if ``state`` is at rest at ``t_ns`` (a Rest, or a movement ended)."""
        state = cls.in_effect(state, t_ns)
        return isinstance(state, Rest) or \
            (t_ns - state.start_ns) * 1e-9 >= state.trajectory.duration

    @classmethod
    def rest_of(cls, state, t_ns=None):
        """Return where ``state`` (in effect at ``t_ns``) comes to rest, as a Rest."""
        if t_ns is not None:
            state = cls.in_effect(state, t_ns)
        if isinstance(state, Rest):
            return state
        trajectory = state.trajectory
        return Rest(_tuple3(trajectory.goal), trajectory.dim, state, None, None)

    @staticmethod
    def _pruned(state, last_ns):
        """Return ``state`` without what no sample at or after ``last_ns`` needs."""
        if isinstance(state, Rest) and state.after is not None:
            state = state._replace(after=None)
        if state.before is None:
            return state
        if last_ns is not None and state.start_ns <= last_ns:
            return state._replace(before=None)
        return state._replace(before=Reference._pruned(state.before, last_ns))

    # --- the stream ---------------------------------------------------------

    def sample(self, now_ns):
        """
        Take the sample due at ``now_ns``; return a Sample, or None if none is due.

        Called by the publishing loop only. A sample at or after a movement's
        end is the goal at rest, and ends it (the state becomes its Rest).
        """
        period = self.period_ns
        with self._lock:
            last = self._last_ns
            back = 0
            if last is not None and now_ns < last:
                # The clock went back (sim time reset, a bag looped): rest where the
                # reference was at its last sample, on the new time.
                back = last - now_ns
                current = self._state
                position = self.state_at(current, last)[0]
                held = self.in_effect(current, last)
                dim = held.trajectory.dim if isinstance(held, Movement) else held.dim
                self._state = Rest(_tuple3(position), dim, None, None, None)
                t_ns, skipped = now_ns, 0
            elif last is None:  # the first sample: its instant sets the grid
                t_ns, skipped = now_ns, 0
                current = self._state
                if isinstance(current, Movement):
                    # A plan taken before any sample: the grid is the plan's own (the
                    # latest of its instants at or before now), so that its start is a
                    # sample instant and its first sample is its start state.
                    t_ns = now_ns - (now_ns - current.start_ns) % period
                    skipped = max(0, t_ns - current.start_ns)
            else:
                periods = (now_ns - last) // period
                if periods == 0:
                    return None
                t_ns, skipped = last + periods * period, (periods - 1) * period
            self._last_ns = t_ns
            state = self._state
        velocity, position = self.evaluate(state, t_ns)
        ended = None
        if isinstance(state, Movement) and \
                (t_ns - state.start_ns) * 1e-9 >= state.trajectory.duration:
            with self._lock:
                if self._state is state:  # a request may have swapped in a new one
                    self._state = self.rest_of(state)
                    ended = state
                    return Sample(t_ns, velocity, position, self._state, ended, skipped)
        return Sample(t_ns, velocity, position, self.in_effect(state, t_ns), ended, skipped,
                      back)

    def next_due_ns(self):
        """Return the grid instant of the next sample (None before the first)."""
        last = self._last_ns
        return None if last is None else last + self.period_ns

    # --- plans received as messages ------------------------------------------

    def run_plan(self, trajectory, start_ns, tolerance=(1e-6, 1e-6)):
        """
        Run ``trajectory`` from ``start_ns`` (None: the next instant); return (state, reason).

        Taken only if its start instant is not sampled yet and its start
        position and velocity are those of the reference at that instant
        (within ``tolerance``: metres, metres per second; from rest only the
        velocity, zero, must match, and it starts at the first instant not
        yet sampled at or after ``start_ns``, so that its first sample is its
        start state):
        then ``state`` is
        the new Movement and ``reason`` ''. Otherwise nothing changes,
        ``state`` is None and ``reason`` says why.
        """
        with self._lock:
            last = self._last_ns
            if start_ns is None:
                start_ns = self.due_after(self._clock_ns())
            current = self._state
            # The first instant at or after start_ns not yet sampled (due_after takes
            # an instant before the last sample for a clock that went back).
            due = self.due_after(start_ns if last is None else max(start_ns, last + 1))
            if self.ends_by(current, due) and not np.any(trajectory.start_velocity):
                start_ns = due  # from rest: its first sample is its start
            if last is not None and start_ns <= last:
                return None, (f'it starts at {start_ns / NS!r} s, '
                              f'{(last - start_ns) * 1e-6:.3f} ms before the last sample '
                              f'already published ({last / NS!r} s)')
            p, v, _ = self.state_at(current, start_ns)
            start = vectors.pad3(trajectory.start)
            velocity = vectors.pad3(trajectory.start_velocity)
            # From rest a plan may start elsewhere (``start``): the pose jumps, the
            # velocity does not.
            jump = 0.0 if self.ends_by(current, start_ns) else float(np.max(np.abs(start - p)))
            step = float(np.max(np.abs(velocity - v)))
            if jump > tolerance[0] or step > tolerance[1]:
                return None, (f'it starts at {fmt(start[:trajectory.dim])} m moving at '
                              f'{fmt(velocity[:trajectory.dim])} m/s, but at its start '
                              f'instant {start_ns / NS!r} s the reference is at '
                              f'{fmt(p[:trajectory.dim])} m moving at '
                              f'{fmt(v[:trajectory.dim])} m/s (a plan must continue the '
                              f'reference: same position and velocity)')
            new = Movement(trajectory, start_ns, 'moving', self._pruned(current, last))
            self._state = new
            return new, ''

    def running(self):
        """Return the Movement in force, None at rest or once its end sample is taken."""
        state = self._state
        if not isinstance(state, Movement):
            return None
        last = self._last_ns
        if last is not None and (last - state.start_ns) * 1e-9 >= state.trajectory.duration:
            return None
        return state

    # --- requests -----------------------------------------------------------

    def start(self, dim, planner, start=None, ready=None):
        """
        Start a movement of ``dim`` axes; return an Outcome.

        ``planner(start, velocity, acceleration)`` returns the Trajectory from
        that state (``dim`` values each; velocity and acceleration None from
        rest). At rest the movement starts at ``start`` if given, else where
        the reference rests; ``ready`` is used instead of planning when it
        starts there. While moving, the new movement is planned from the
        reference's state at its start instant (``start`` is ignored). Raises
        ValueError (with the reason; nothing changed) if it cannot be planned.
        """
        what = 'moving reference'

        def make(state, t_ns):
            if self.ends_by(state, t_ns):
                origin = np.asarray(start, dtype=float) if start else vectors.project(
                    self.rest_of(state, t_ns).position, dim, 'current reference position')
                if ready is not None and np.array_equal(ready.start, origin):
                    return ready, False
                return planner(origin, None, None), False
            p, v, a = self.state_at(state, t_ns)
            return planner(vectors.project(p, dim, what),
                           vectors.project(v, dim, 'velocity of the ' + what),
                           vectors.project(a, dim, 'acceleration of the ' + what)), True

        return self._replace(make, 'moving', predict=True)

    def stop_now(self, stopper):
        """
        Stop from the state at the next instant not yet sampled; return an Outcome.

        The stream node's stop: ``stopper(p, v, a)`` (``dim`` values each) is
        closed form (microseconds), so it runs under the lock, and the stop
        always takes effect at the next sample; it returns the stop's
        Trajectory, or None for rest at once. At rest nothing changes
        (``Outcome.state`` is the Rest, ``replanned`` False).
        """
        with self._lock:
            current = self._state
            t_ns = self.due_after(self._clock_ns())
            if self.ends_by(current, t_ns):
                return Outcome(self.rest_of(current, t_ns), False, 1)
            p, v, a = self.state_at(current, t_ns)
            held = self.in_effect(current, t_ns)
            dim = held.trajectory.dim
            trajectory = stopper(p[:dim], v[:dim], a[:dim])
            before = self._pruned(current, self._last_ns)
            if trajectory is None:
                new = Rest(_tuple3(p), dim, held, t_ns, before)
            else:
                new = Movement(trajectory, t_ns, 'stopping', before)
            self._state = new
            return Outcome(new, True, 1)

    def _replace(self, make, kind, predict):
        """
        Swap in what ``make(state, t_ns)`` builds from ``state`` at instant ``t_ns``.

        ``make`` returns ``(built, from_moving)``: a Trajectory, a Rest, or None
        (nothing to do: at rest by then); ``from_moving`` when it was built from
        the moving state at ``t_ns``, which then must still be untaken when it
        is swapped in. ``predict``: choose ``t_ns`` after the predicted planning
        time (a plan), else the next instant (no planning).
        """
        for attempt in range(1, MAX_ATTEMPTS + 1):
            state = self._state
            began = self._clock_ns()
            moving = predict and not self.ends_by(state, began)
            predicted = self.due_after(began + (self._estimate_ns if moving else 0))
            built, from_moving = make(state, predicted)
            finished = self._clock_ns()
            if from_moving and predict:
                self._estimate_ns = int(MARGIN * max(0, finished - began))
            with self._lock:
                current = self._state
                if current is not state and not (
                        isinstance(current, Rest) and current.after is state):
                    continue  # changed meanwhile (another request): again from the new one
                if built is None:  # it ends before the instant: nothing to stop
                    return Outcome(self.rest_of(current, predicted), False, attempt)
                last = self._last_ns
                if from_moving:
                    if last is not None and last >= predicted:
                        continue  # planning overran the instant: again from a later one
                    t0 = predicted
                else:
                    t0 = self.due_after(max(finished, predicted))
                before = self._pruned(current, last)
                if isinstance(built, Rest):
                    new = built._replace(start_ns=t0, before=before)
                else:
                    new = Movement(built, t0, kind if from_moving else 'moving', before)
                self._state = new
                return Outcome(new, from_moving, attempt)
        raise PlanningOverrun(
            f'planning took {max(0, finished - began) * 1e-6!r} ms, longer than '
            f'predicted {MAX_ATTEMPTS} times in a row; the reference goes on unchanged')


class Mirror:
    """
    The planner's copy of the state in force at the stream (``~/active_plan``); ROS-free.

    The stream node owns the Reference that runs and publishes every change;
    the planner adopts each as it arrives (``adopt``) and reads ``state``:
    a Movement stays the state until its end has passed on ``clock_ns``, then
    its Rest (``Rest.after`` is the movement), the same object on every read.
    Thread-safe: ``adopt`` and ``wait_for`` take a Condition.
    """

    def __init__(self, position, clock_ns):
        self._clock_ns = clock_ns
        self._state = Rest(_tuple3(position), len(position), None, None, None)
        self._changes = 0  # how many states were adopted
        self.adopted_ns = None  # the start instant of the state adopted last, as sent
        self._condition = threading.Condition()

    @property
    def changes(self):
        """Get how many states have been adopted so far."""
        return self._changes

    @property
    def state(self):
        """Get the Movement in force, or the Rest it came to (or the Rest held)."""
        state = self._state
        if isinstance(state, Movement) and Reference.ends_by(state, self._clock_ns()):
            with self._condition:
                if self._state is state:
                    self._state = Reference.rest_of(state)
                return self._state
        return state

    def adopt(self, state, start_ns=None):
        """
        Make ``state`` (a Movement or a Rest, ``before`` None) the state in force.

        ``start_ns``: the start instant the stream gave it (``adopted_ns``), kept
        with it, so that a waiter sees both at once whatever the clock does next.
        """
        with self._condition:
            self._state = state
            self.adopted_ns = start_ns
            self._changes += 1
            self._condition.notify_all()

    def wake(self):
        """Wake every ``wait_for`` to evaluate its predicate again (nothing adopted)."""
        with self._condition:
            self._condition.notify_all()

    def wait_for(self, predicate, timeout):
        """Wait up to ``timeout`` s until ``predicate()``; return its last value."""
        with self._condition:
            return self._condition.wait_for(predicate, timeout)

    def running(self):
        """Return the Movement in force, None at rest or once its end has passed."""
        state = self.state
        return state if isinstance(state, Movement) else None
