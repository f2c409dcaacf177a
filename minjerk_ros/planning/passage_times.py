"""
Free passage times: the least-cost times for the via points.

The stationarity condition is the chapter's Hamiltonian condition
``pi_i . x'(t_i) = 0`` (eq. 5.13). For one via point it is a polynomial in
tau_1 (``tau1``), whose admissible roots are all compared by cost. For
several via points the cost is minimised over the segment lengths in
logarithmic coordinates (every gap's log but the largest's, which is what
the others leave), where a gap of 1e-6 is as reachable as one of 0.3 and a
short gap is a coordinate of its own: starts (a grid over the simplex, also
weighted by the chord lengths, for up to three via points, screened by the
cheaper velocity-acceleration solve where no segment is short; evenly
spaced and chord-length timings for more; the ballistic first gap of a
moving start, a minimum-jerk profile along the polygon, and for smooth
polylines the timing inherited from every other via point's optimum) are
refined by Newton's method on the analytic gradient and exact Hessian, and
the least-cost result must be certified stationary (the Hamiltonian
condition to HAMILTONIAN_TOLERANCE, or a Newton step at the rounding floor).
Before all that, each via point is timed where the movement without via
points passes closest to it: that movement's cost is a lower bound on every
curve through the via points, so where this timing reaches it (to
_BOUND_TOLERANCE) it is the global optimum, returned at once; otherwise it
is one more start.
Normalised time and lengths throughout (docs/math.md).
"""
from functools import lru_cache
from itertools import combinations
from math import inf, isfinite

from minjerk_ros.planning.errors import PlanningError
from minjerk_ros.planning.fixed_times import coefficients_from_derivatives, cost_hessian, \
    costs_from_derivatives, curve_derivatives, dense_inverse, DENSE_VIA_LIMIT, \
    gradient_from_derivatives, knot_derivatives, RELATION_RATES, screen_costs, \
    state_sensitivities
from minjerk_ros.planning.tau1 import tau1_polynomial, tau1_polynomial_from_goal, tau1_roots
import numpy as np

# The shortest gap the search considers (the solver's limit, MIN_SEGMENT in
# trajectory.py; repeated here to keep the import order one-way).
MIN_GAP = 1e-6
# Certificate of a stationary point: for every via point i,
# |dJ/dtau_i| * min(gap before, gap after) <= HAMILTONIAN_TOLERANCE * J,
# i.e. moving the passage time by a fraction of its smaller neighbouring gap
# changes the cost by at most that fraction times this tolerance.
HAMILTONIAN_TOLERANCE = 1e-8
# The most via points plan() accepts with free passage times, and the
# search's work budget (Newton iterations; each is one batched evaluation).
MAX_VIA_POINTS = 100
NEWTON_ITERATIONS = 60
# When no start is certified within NEWTON_ITERATIONS, the cheapest goes on
# for up to this many more.
_EXTRA_ITERATIONS = 240

# Grid resolution per number of via points (interior points of a uniform
# grid on the simplex of gaps), and the chord-length weights' exponents.
_GRID_DIVISIONS = {2: 12, 3: 8}
_CHORD_POWERS = (0.0, 1.0 / 3.0, 0.5, 1.0)
_BASINS = {2: 3, 3: 3}
_RESEEDED = 4
_MANY_BASINS = 3
# From this many via points on, starts costlier than a certified one are
# not refined further (_newton's ``abandon``).
_ABANDON_FROM = 2
_MAX_STEP = 2.0    # Newton steps change no gap by more than a factor e^2
# Candidates whose segments are all at least this long are screened by the
# velocity-acceleration solve (relative cost error below 1e-11 there against
# the dense solve of the knot derivatives, measured on the search's own
# candidates of ordinary, crowded and moving-start cases).
SCREEN_SEGMENT = 1e-2
_SPACED_MARGIN = 1e-6


def evaluate(steps, deltas, v0, a0):
    """Costs ``(batch,)`` and d cost / d tau ``(batch, n)`` for rows of segment lengths."""
    states = knot_derivatives(steps, deltas, v0, a0, dense=True)
    return costs_from_derivatives(steps, states), gradient_from_derivatives(steps, states)


def stationarity(steps, cost, gradient):
    """Return max_i |dJ/dtau_i| * min(neighbouring gaps) / J for each row."""
    shorter = np.minimum(steps[:, :-1], steps[:, 1:])
    return (np.abs(gradient) * shorter).max(axis=1) / cost


def optimal_passage_times(points, deltas, v0, a0):
    """Return the least-cost passage times (normalised, increasing) for ``points``."""
    n = len(points) - 2
    if n == 1:
        taus = _one_via(points, deltas, v0, a0)
        tau = float(taus[0])   # (Python floats: the common case, kept cheap)
        if min(tau, 1.0 - tau) < MIN_GAP * (1.0 - 1e-9):
            _refuse_boundary(np.array([tau, 1.0 - tau]))
        return taus
    taus = _search(points, deltas, v0, a0)
    gaps = np.diff(np.concatenate([[0.0], taus, [1.0]]))
    if gaps.min() < MIN_GAP * (1.0 - 1e-9):
        _refuse_boundary(gaps)
    return taus


def _one_via(points, deltas, v0, a0):
    # A via point nearer the goal than the start: the polynomial in 1 - tau,
    # whose roots near 0 are resolved (tau1_polynomial_from_goal).
    from_goal = deltas[1] @ deltas[1] < (points[1] - points[0]) @ (points[1] - points[0])
    coefficients = (tau1_polynomial_from_goal if from_goal else tau1_polynomial)(
        points[0], points[2], points[1], v0, a0)
    values = coefficients.tolist()   # (Python floats: cheaper for these 11 values)
    if not (all(map(isfinite, values)) and any(values)):
        # (every product under- or overflowed: magnitudes 1e150 apart)
        raise PlanningError('the movement cannot be represented in floating point: its '
                            'via point, goal and start state differ by too many orders of '
                            'magnitude')
    roots = tau1_roots(coefficients)
    if from_goal:
        roots = 1.0 - roots[::-1]
    if roots.size == 1:
        return _polished(roots, deltas, v0, a0)
    if not roots.size:  # not seen; the polynomial changes sign on (0, 1)
        raise PlanningError('no admissible passage time found for the via point')
    inside = np.clip(roots, MIN_GAP, 1.0 - MIN_GAP)
    steps = np.stack([inside, 1.0 - inside], axis=1)
    cost, _ = evaluate(steps, deltas, v0, a0)
    return _polished(roots[[np.argmin(cost)]], deltas, v0, a0)


def _polished(tau, deltas, v0, a0):
    """
    Refine a root of the tau_1 polynomial by Newton steps on the cost itself.

    Beside a moving start (or the goal) the cost is so stiff in tau that the
    polynomial's root, good to a relative 1e-12 there, costs 1e-7 more than
    the optimum: at most three Newton steps on d cost / d tau and its second
    derivative from the knot-by-knot solve, kept while the cost decreases.
    """
    value = float(tau[0])
    if min(value, 1.0 - value) >= _POLISH_BELOW:
        return tau
    try:
        return np.array([_polish(value, deltas, v0, a0)])
    except np.linalg.LinAlgError:   # (magnitudes beyond the doubles: the root as it is)
        return tau


def _polish(value, deltas, v0, a0):
    steps = np.array([[value, 1.0 - value]])
    states = curve_derivatives(steps, deltas, v0, a0)
    cost = costs_from_derivatives(steps, states)[0]
    for _ in range(3):
        gradient = gradient_from_derivatives(steps, states)
        sensitivities = state_sensitivities(steps, deltas, states)
        curvature = cost_hessian(steps, states, sensitivities)[0, 0, 0]
        if not curvature > 0.0:
            break
        trial = value - float(gradient[0, 0]) / curvature
        if not MIN_GAP <= trial <= 1.0 - MIN_GAP or trial == value:
            break
        trial_steps = np.array([[trial, 1.0 - trial]])
        trial_states = curve_derivatives(trial_steps, deltas, v0, a0)
        trial_cost = costs_from_derivatives(trial_steps, trial_states)[0]
        if not trial_cost < cost:
            break
        value, steps, states, cost = trial, trial_steps, trial_states, trial_cost
    return value


_POLISH_BELOW = 1e-3


def _search(points, deltas, v0, a0, rough=False):
    """
    Return the least-cost passage times (see the module docstring).

    ``rough``: only a start for a larger problem (_subset_timing): fewer
    starts and iterations, the best point reached, neither certified nor
    refused.
    """
    n = len(points) - 2
    # Each via point where the movement without them passes closest: where
    # that costs no more than the movement itself (to round-off), it is the
    # global optimum, certified by that lower bound.
    free, bound = _free_curve(points, v0, a0)
    free = _free_timing(points, free)
    if free is not None:
        free, apart = free
        if apart <= _ON_FREE:
            free_cost = float(costs_from_derivatives(free, curve_derivatives(
                free, deltas, v0, a0))[0])
            if free_cost <= bound * (1.0 + _BOUND_TOLERANCE):
                return np.cumsum(free[0])[:-1]
    candidates = _candidates(deltas, v0)
    # Starts refined whatever their screened cost: the ballistic row (a via
    # point where the start's motion carries the movement) and the timing
    # inherited from every other via point's optimum. Both sit in narrow
    # valleys whose floor no screen reaches.
    kept = [len(_CHORD_POWERS)] if deltas[0] @ v0 > 0.0 else []   # (_candidates' order)
    profile = _profile_timing(deltas, v0, a0)
    if profile is not None:
        kept.append(len(candidates))
        candidates = np.vstack([candidates, profile])
    if free is not None:
        kept.append(len(candidates))
        candidates = np.vstack([candidates, free])
    if n >= _SUBSET_FROM and _USE_SUBSET and _smooth(deltas):
        inherited = _subset_timing(points, deltas, v0, a0)
        if inherited is not None:
            kept.append(len(candidates))
            candidates = np.vstack([candidates, inherited])
    cost, velocity = _screen(candidates, deltas, v0, a0)
    # Even and chord-length timing as screened (inf: not trusted to 1e-11,
    # a segment shorter than 1e-3; then they are solved again at the end).
    spaced_rows = [_CHORD_POWERS.index(0.0), _CHORD_POWERS.index(1.0)]
    spaced = np.inf if candidates[spaced_rows].min() < 1e-3 else float(cost[spaced_rows].min())
    # Crowded via points have narrow valleys that no grid resolves: a via
    # point delta from its neighbour is passed about delta / speed later.
    # Re-time the best candidates' short segments by the speed their own
    # solution has there, and add those.
    logs = np.log(candidates)
    chosen = _distinct_best(logs, cost, _RESEEDED)
    speed = np.zeros((len(chosen), n + 2))
    speed[:, 0] = _lengths(v0)
    speed[:, 1:-1] = _lengths(velocity[chosen])
    reseeded = _retimed(candidates[chosen], deltas, speed)
    screened = len(candidates)
    evaluated = None
    if n <= DENSE_VIA_LIMIT:
        # The reseeded timings, the best screened ones and the kept ones in
        # one batch: the Newton search usually starts from these, evaluated
        # already.
        batch = np.concatenate([np.log(reseeded), logs[chosen], logs[kept]])
        evaluated = _evaluate(batch, deltas, v0, a0)
        more = evaluated[2][:len(reseeded)]
        in_batch = {screened + k: k for k in range(len(reseeded))}
        in_batch.update((row, len(reseeded) + k) for k, row in enumerate(chosen + kept))
    else:
        more, _ = evaluate(reseeded, deltas, v0, a0)
    candidates = np.concatenate([candidates, reseeded])
    logs = np.concatenate([logs, np.log(reseeded)])
    cost = np.concatenate([cost, np.where(np.isfinite(more), more, np.inf)])
    picked = _distinct_best(logs, cost, _BASINS.get(n, 1 if rough else _MANY_BASINS))
    if not picked:
        raise PlanningError('no finite-cost passage times exist for this movement '
                            '(the request is beyond floating-point range)')
    # (The inherited timing only where it is a good start: for via points
    # scattered at random the curve through half of them passes nowhere
    # near the others; the ballistic row only where it times a via point
    # beside the start.)
    useful = [row for row in kept if (candidates[row, 0] < _BESIDE_START if row == len(
        _CHORD_POWERS) else cost[row] <= _INHERITED_MARGIN * cost[picked[0]])]
    kept_picked = [row for row in useful if np.isfinite(cost[row]) and np.abs(
        logs[picked] - logs[row]).max(axis=1).min() > 1e-3]
    picked += kept_picked
    initial = (logs[picked],)
    if evaluated is not None and all(row in in_batch for row in picked):
        rows = [in_batch[row] for row in picked]
        initial = (batch[rows],) + tuple(None if a is None else a[rows] for a in evaluated)
    gaps, cost, gradient, certified = _newton(
        *initial, deltas=deltas, v0=v0, a0=a0, abandon=n >= _ABANDON_FROM,
        protected=range(len(picked) - len(kept_picked), len(picked)),
        iterations=_ROUGH_ITERATIONS if rough else NEWTON_ITERATIONS,
        extra=0 if rough else _EXTRA_ITERATIONS)
    if rough:
        return np.cumsum(gaps[int(np.argmin(cost))])[:-1]
    # The least-cost certified start, unless an uncertified one is cheaper
    # by more than round-off (then the search has not finished).
    best = int(np.argmin(np.where(certified, cost, np.inf)))
    if not certified[best] or cost[best] > cost.min() * (1.0 + 1e-9):
        best = int(np.argmin(cost))
    gaps, cost, gradient = gaps[best], cost[best], gradient[best]
    # Never costlier than evenly spaced or chord-length timing, by the
    # solver plan() itself uses for the curve. (Not solved again when the
    # certified optimum is cheaper than their screened costs by far more
    # than the solvers differ: with no segment shorter than 1e-3 they agree
    # to 1e-11.)
    if certified[best] and isfinite(spaced) and cost < spaced * (1.0 - _SPACED_MARGIN):
        return np.cumsum(gaps)[:-1]
    chords = _lengths(deltas)
    rows = np.vstack([gaps, _normalised(np.vstack([np.ones_like(chords), chords]))])
    final = costs_from_derivatives(rows, knot_derivatives(
        rows, deltas, v0, a0, dense=rows.min() >= 1e-3))
    if final[1:].min() < final[0]:
        return np.cumsum(rows[1 + int(np.argmin(final[1:]))])[:-1]
    if not certified[best] and cost <= bound * (1.0 + _NEAR_BOUND):
        # Not certified stationary (the residual's round-off floor in the
        # stiffest valleys) but within _NEAR_BOUND of the lower bound, so
        # of the global optimum.
        return np.cumsum(gaps)[:-1]
    if not certified[best]:
        if gaps.min() <= 1.5 * MIN_GAP:
            _refuse_boundary(gaps)
        residual = stationarity(gaps[None], np.array([cost]), gradient[None])[0]
        raise PlanningError(
            f'the passage-time search did not reach a stationary point within its budget '
            f'({NEWTON_ITERATIONS + _EXTRA_ITERATIONS} Newton iterations; Hamiltonian '
            f'residual {residual:.2g} > {HAMILTONIAN_TOLERANCE}); give via_times')
    return np.cumsum(gaps)[:-1]


def _smooth(deltas):
    """
    Whether the via points sample a smooth path: most chords turn by less than 60 degrees.

    Only there is the optimum through half of them a good start for the
    rest (for points scattered at random it passes nowhere near them, and
    costs as much again as the search).
    """
    lengths = _lengths(deltas)
    turning = (deltas[1:] * deltas[:-1]).sum(axis=1)
    return np.count_nonzero(turning > 0.5 * lengths[1:] * lengths[:-1]) >= 0.5 * len(turning)


def _subset_timing(points, deltas, v0, a0):
    """
    Return gaps ``(1, n + 1)`` inherited from the optimum through every other via point.

    The optimum through via points 0, 2, 4, ... (found by the same search,
    recursively) is a curve close to the full optimum wherever the via
    points sample a smooth path; each left-out via point gets the time at
    which that curve passes closest to it, within the segment it falls in.
    None if the smaller problem has no answer.
    """
    n = len(points) - 2
    keep = np.arange(0, n, 2)
    knots = np.concatenate([[0], keep + 1, [n + 1]])
    sums = np.concatenate([np.zeros((1, deltas.shape[1])), np.cumsum(deltas, axis=0)])
    sub_deltas = sums[knots[1:]] - sums[knots[:-1]]
    try:
        taus = (_one_via(points[knots], sub_deltas, v0, a0) if len(knots) == 3 else
                _search(points[knots], sub_deltas, v0, a0, rough=True))
    except PlanningError:
        return None
    if not np.isfinite(taus).all() or (np.diff(np.concatenate([[0.0], taus, [1.0]])) <= 0.0).any():
        return None
    sub_gaps = np.diff(np.concatenate([[0.0], taus, [1.0]]))[None]
    states = knot_derivatives(sub_gaps, sub_deltas, v0, a0)[0]
    coefficients = coefficients_from_derivatives(points[knots], states, sub_gaps[0])
    # Via point i lies in the segment that starts at the last kept knot before it.
    inside = np.arange(1, n + 1)
    segment = np.searchsorted(knots, inside, side='right') - 1
    left_out = knots[segment] != inside
    segment, inside = segment[left_out], inside[left_out]
    c = coefficients[segment]                                    # (m, 6, dim)
    target = points[inside]
    grid = _SUBSET_GRID
    powers = grid[:, None] ** np.arange(6)                       # (g, 6)
    distance = (((powers @ c) - target[:, None]) ** 2).sum(axis=-1)   # (m, g)
    s = grid[np.argmin(distance, axis=1)]
    rates = np.arange(6.0)
    for _ in range(4):   # Newton on (x - p) . x' = 0, kept inside the segment
        p = s[:, None] ** np.arange(6)
        x = np.einsum('mk,mkd->md', p, c) - target
        d1 = np.einsum('mk,mkd->md', p[:, :5] * rates[1:], c[:, 1:])
        d2 = np.einsum('mk,mkd->md', p[:, :4] * (rates[1:5] * rates[2:]), c[:, 2:])
        slope = (x * d1).sum(axis=1)
        curve = (d1 * d1 + x * d2).sum(axis=1)
        step = np.where(curve > 0.0, slope / np.where(curve > 0.0, curve, 1.0), 0.0)
        s = np.clip(s - step, 1e-9, 1.0 - 1e-9)
    times = np.concatenate([[0.0], taus, [1.0]])
    full = np.empty(n)
    full[knots[1:-1] - 1] = taus
    full[inside - 1] = times[segment] + s * sub_gaps[0, segment]
    return _normalised(np.diff(np.concatenate([[0.0], full, [1.0]]))[None])


def _profile_timing(deltas, v0, a0):
    """
    Return gaps ``(1, n + 1)`` of a minimum-jerk speed profile along the polygon.

    The 1-D minimum-jerk movement over the polygon's length (starting with
    the start's velocity and acceleration along the first chord) times each
    via point by the arc length it has covered: exact for via points on the
    straight line from a start at rest, and a start in the right valley
    for via points sampling a smooth path. None where that profile turns
    back (a start moving away from the first via point).
    """
    chords = _lengths(deltas)
    total = float(chords.sum())
    if not (0.0 < total < inf and chords[0] > 0.0):
        return None   # (lengths beyond the range of their squares)
    direction = deltas[0] / chords[0]
    u = float(v0 @ direction) / total
    w = float(a0 @ direction) / total
    if not (isfinite(u) and isfinite(w)):
        return None
    # s(t) = u t + w t^2 / 2 + c3 t^3 + c4 t^4 + c5 t^5, s(1) = 1, s'(1) = s''(1) = 0.
    c3 = 10.0 - 6.0 * u - 1.5 * w
    c4 = -15.0 + 8.0 * u + 1.5 * w
    c5 = 6.0 - 3.0 * u - 0.5 * w
    grid = _PROFILE_GRID
    s = grid * (u + grid * (0.5 * w + grid * (c3 + grid * (c4 + grid * c5))))
    if (np.diff(s) <= 0.0).any():
        return None
    covered = np.cumsum(chords)[:-1] / total
    tau = np.interp(covered, s, grid)
    for _ in range(4):   # Newton on s(tau) = covered (np.interp is coarse near the ends)
        value = tau * (u + tau * (0.5 * w + tau * (c3 + tau * (c4 + tau * c5)))) - covered
        slope = u + tau * (w + tau * (3.0 * c3 + tau * (4.0 * c4 + tau * 5.0 * c5)))
        tau = np.minimum(np.maximum(tau - value / np.where(slope > 0.0, slope, np.inf), 0.0),
                         1.0)
    return _normalised(np.diff(np.concatenate([[0.0], tau, [1.0]]))[None])


_PROFILE_GRID = np.linspace(0.0, 1.0, 257)
_SUBSET_FROM = 4
_USE_SUBSET = True
_BESIDE_START = 0.05
_INHERITED_MARGIN = 4.0
_ROUGH_ITERATIONS = 60
# (Geometric near both ends: a left-out via point beside a kept one is
# passed a tiny fraction of the segment from it.)
_SUBSET_GRID = np.concatenate([10.0 ** np.linspace(-7.0, -1.75, 8), np.linspace(0.02, 0.98, 25),
                               1.0 - 10.0 ** np.linspace(-1.75, -7.0, 8)])


def _refuse_boundary(gaps):
    shortest = int(np.argmin(gaps))
    raise PlanningError(
        f'the least-cost passage times leave segment {shortest} only '
        f'{float(gaps[shortest]):.3g} of the duration, and would go below {MIN_GAP} of the '
        f'duration, the shortest segment plan() represents accurately: a via point lies too '
        f'close to its neighbour for this movement (move it apart, or give via_times)')


def _candidates(deltas, v0):
    """Rows of segment lengths (each summing to 1) to start the search from."""
    n = len(deltas) - 1
    chords = _lengths(deltas)
    weights = np.stack([chords ** p for p in _CHORD_POWERS])
    # A moving start: the first via point where the start velocity carries
    # the movement (if it points that way).
    ahead = deltas[0] @ v0
    if ahead > 0.0:
        ballistic = chords.copy()
        ballistic[0] = chords[0] ** 2 / ahead
        ballistic[1:] *= (1.0 - min(ballistic[0], 0.5)) / ballistic[1:].sum()
        weights = np.vstack([weights, ballistic])
    weights /= weights.sum(axis=1, keepdims=True)
    divisions = _GRID_DIVISIONS.get(n)
    if divisions is None:
        # Many via points: evenly spaced and chord-length timings (and
        # those in between).
        rows = weights
    else:
        grid = _simplex_grid(n, divisions)
        rows = (grid[None, :, :] * weights[:, None, :]).reshape(-1, n + 1)
        rows = np.vstack([weights, rows])
    return _normalised(rows)


def _lengths(vectors):
    """Euclidean lengths along the last axis (np.linalg.norm's arithmetic, fewer calls)."""
    return np.sqrt((vectors * vectors).sum(axis=-1))


def _normalised(rows):
    rows = np.maximum(rows / rows.sum(axis=1, keepdims=True), 2.0 * MIN_GAP)
    return rows / rows.sum(axis=1, keepdims=True)


def _retimed(gaps, deltas, speed):
    """
    Shorten each gap to its chord over the speed at its ends, where that is shorter.

    ``speed`` ``(rows, n + 2)`` at the knots of each row's own solution.
    """
    chords = _lengths(deltas)
    fastest = np.maximum(speed[:, :-1], speed[:, 1:])
    moving = fastest > 0.0
    travel = np.where(moving, chords / np.where(moving, fastest, 1.0), np.inf)
    short = np.minimum(gaps, travel)
    # Keep the total: the shortened gaps' time goes to the others in proportion.
    spare = 1.0 - short.sum(axis=1, keepdims=True)
    untouched = np.where(travel < gaps, 0.0, gaps)
    total = untouched.sum(axis=1, keepdims=True)
    short = short + np.where(total > 0.0, untouched / np.where(total > 0.0, total, 1.0), 0.0) \
        * spare
    return _normalised(short)


@lru_cache(maxsize=8)
def _simplex_grid(n, divisions):
    """Gaps of the interior points of a uniform grid on the simplex, ``(count, n + 1)``."""
    cuts = np.array(list(combinations(range(1, divisions), n)), dtype=float) / divisions
    gaps = np.diff(np.concatenate([np.zeros((len(cuts), 1)), cuts,
                                   np.ones((len(cuts), 1))], axis=1), axis=1)
    gaps.flags.writeable = False
    return gaps


def _screen(candidates, deltas, v0, a0):
    """
    Return costs (inf where not finite) and via-point velocities of candidate timings.

    By the cheaper velocity-acceleration solve (fixed_times.screen_costs)
    where every segment is at least SCREEN_SEGMENT long and there are few
    via points (the grid's hundreds of candidates), else by the dense or
    knot-by-knot solve of the knot derivatives.
    """
    long = candidates.min(axis=1) >= SCREEN_SEGMENT
    if len(deltas) - 1 not in _GRID_DIVISIONS:
        long[:] = False   # a few candidates: the screen's Python loops cost more
    if long.all():
        cost, velocity = screen_costs(candidates, deltas, v0, a0)
    else:
        cost = np.empty(len(candidates))
        velocity = np.empty((len(candidates), len(deltas) - 1, len(v0)))
        if long.any():
            cost[long], velocity[long] = screen_costs(candidates[long], deltas, v0, a0)
        short = ~long
        states = knot_derivatives(candidates[short], deltas, v0, a0, dense=True)
        cost[short] = costs_from_derivatives(candidates[short], states)
        velocity[short] = states[:, 1:-1, 0]
    return np.where(np.isfinite(cost), cost, np.inf), velocity


def _distinct_best(logs, cost, count):
    """Return indices of up to ``count`` low-cost rows of log gaps ``logs``, apart in log space."""
    columns = np.ascontiguousarray(logs.T) if logs.shape[1] <= 4 else None
    remaining = cost.copy()
    chosen = []
    while len(chosen) < count:
        best = int(np.argmin(remaining))
        if not isfinite(remaining[best]):
            break
        chosen.append(best)
        # Within 0.5 in every log gap: gone. (For few gaps column by column,
        # cheaper than a reduction over the short axis.)
        if columns is None:
            near = np.abs(logs - logs[best]).max(axis=1) <= 0.5
        else:
            far = np.abs(columns[0] - columns[0, best]) > 0.5
            for column in columns[1:]:
                far |= np.abs(column - column[best]) > 0.5
            near = ~far
        remaining[near] = np.inf
    return chosen


def _newton(z, *evaluated, deltas, v0, a0, abandon=False, protected=(),
            iterations=NEWTON_ITERATIONS, extra=_EXTRA_ITERATIONS):
    """
    Refine rows of log gaps ``z`` (each row the logs of a timing's gaps) to local minima.

    Newton steps on the analytic gradient with the exact Hessian (made
    positive definite), in the coordinates of _newton_step (the largest gap
    is the slack), at most _MAX_STEP per coordinate, shortened until the
    cost decreases (or, within the cost's round-off, the Hamiltonian
    residual does); gaps stay at least MIN_GAP. After each trial step the
    stiff coordinates are put back on their valley floor (_corrected). Each
    iteration is one batched evaluation of the active starts' trial points
    (two where some are stiff); the Hessian (the costly part: (n + 1) * dim
    more right-hand sides) is computed only at accepted points that are
    neither certified nor stopped. A start is certified stationary when the
    Hamiltonian residual is below HAMILTONIAN_TOLERANCE, or when the Newton
    step to the stationary point changes no gap by more than a relative
    _STEP_TOLERANCE, or (a convex model) moves no passage time by more than
    _FLOOR_ULPS ulps or would gain less than _DECREMENT of the cost (in the
    stiffest valleys the residual's round-off floor is above the tolerance:
    there the point is as stationary as the passage times and the cost can
    be represented). A start also stops when it has joined a
    cheaper start or its cost can no longer decrease; with ``abandon`` (two
    or more via points), once a start is certified every start costlier than
    it at its current point stops too, but those in ``protected`` (indices
    of rows of ``z``). After ``iterations`` with nothing certified, the
    cheapest start goes on for up to ``extra`` more. ``evaluated``:
    _evaluate(z), if known. Returns gaps, costs, d cost / d tau and the
    certificate of every start.
    """
    # (The bookkeeping of the few starts is in Python lists: numpy calls on
    # arrays of three elements cost more than the arithmetic.)
    count = len(z)
    gaps, states, cost, gradient, inverse = evaluated or _evaluate(z, deltas, v0, a0)
    residual = stationarity(gaps, cost, gradient).tolist()
    costs = cost.tolist()
    z = np.log(gaps)
    step = np.zeros_like(z)
    slack = np.zeros(count, dtype=int)
    blocks = [None] * count
    step_size = [0.0] * count
    certified = [False] * count
    factor = [1.0] * count
    fresh = [True] * count   # at a new point: its step is not known yet
    active = list(range(count))
    for iteration in range(iterations + extra):
        if iteration == iterations:
            # Nothing certified yet: only the cheapest start goes on.
            if any(certified) or not active:
                break
            active = [min(active, key=costs.__getitem__)]
        done = {i for i in active if residual[i] <= HAMILTONIAN_TOLERANCE}
        for i in done:
            certified[i] = True
        done.update(i for i in active if factor[i] < 1e-6)
        if count > 1:
            done.update(_joined_cheaper(z, costs, active))
        if abandon and any(certified):
            least = min(c for c, ok in zip(costs, certified) if ok)
            done.update(i for i in active if costs[i] > least and i not in protected)
        # The Hessian (the costly part) only where a step will be taken.
        need = [i for i in active if i not in done and fresh[i]]
        if need:
            rows = _rows(need, count)
            slack[rows] = np.argmax(gaps[rows], axis=1)
            step[rows], at_floor, found = _newton_step(
                gaps[rows], states[rows], gradient[rows], deltas, slack[rows], cost[rows],
                None if inverse is None else inverse[rows])
            for i, block in zip(need, found):
                blocks[i] = block
            for i, size, floor in zip(need, np.abs(step[rows]).max(axis=1).tolist(),
                                      at_floor.tolist()):
                step_size[i] = 0.0 if floor else size
                fresh[i] = False
        for i in active:
            if i not in done and step_size[i] <= _STEP_TOLERANCE:
                certified[i] = True
                done.add(i)
        active = [i for i in active if i not in done]
        if not active:
            break
        rows = _rows(active, count)
        shrink = [factor[i] for i in active]
        trial = z[rows] - (step[rows] if shrink.count(1.0) == len(shrink) else
                           np.array(shrink)[:, None] * step[rows])
        t_gaps, t_states, t_cost, t_gradient, t_inverse = _evaluate(trial, deltas, v0, a0,
                                                                    slack[rows])
        trial = np.log(t_gaps)
        stiff = [k for k, i in enumerate(active) if blocks[i] is not None]
        if stiff:
            # The stiff coordinates back on their valley floor: where that
            # is cheaper, it is the trial point.
            again = _corrected(trial[stiff], t_gaps[stiff], t_gradient[stiff],
                               slack[rows][stiff], [blocks[active[k]] for k in stiff])
            c_gaps, c_states, c_cost, c_gradient, c_inverse = _evaluate(
                again, deltas, v0, a0, slack[rows][stiff])
            for j, k in enumerate(stiff):
                if c_cost[j] < t_cost[k] and c_gaps[j].min() >= MIN_GAP:
                    trial[k], t_gaps[k], t_states[k] = np.log(c_gaps[j]), c_gaps[j], c_states[j]
                    t_cost[k], t_gradient[k] = c_cost[j], c_gradient[j]
                    if t_inverse is not None:
                        t_inverse[k] = c_inverse[j]
        t_residual = stationarity(t_gaps, t_cost, t_gradient).tolist()
        t_costs = t_cost.tolist()
        inside = (t_gaps.min(axis=1) >= MIN_GAP).tolist()
        # Lower cost; or, within the cost's round-off, closer to stationary.
        better = [inside[k] and (t_costs[k] < costs[i] or (
            t_costs[k] <= costs[i] * (1.0 + 1e-12) and t_residual[k] < residual[i]))
            for k, i in enumerate(active)]
        moved = [i for i, ok in zip(active, better) if ok]
        if moved:
            if len(moved) == count:   # every start moved: take the trial arrays
                z, gaps, cost, states, gradient, inverse = \
                    trial, t_gaps, t_cost, t_states, t_gradient, t_inverse
            else:
                kept = [k for k, ok in enumerate(better) if ok]
                rows = _rows(moved, count)
                z[rows], gaps[rows], cost[rows] = trial[kept], t_gaps[kept], t_cost[kept]
                states[rows], gradient[rows] = t_states[kept], t_gradient[kept]
                if inverse is not None:
                    inverse[rows] = t_inverse[kept]
        for k, i in enumerate(active):
            if better[k]:
                costs[i], residual[i] = t_costs[k], t_residual[k]
                fresh[i] = True
                factor[i] = 1.0
            else:
                factor[i] *= 0.25
    certified = np.array(certified) | (np.array(residual) <= HAMILTONIAN_TOLERANCE)
    return gaps, cost, gradient, certified


def _rows(indices, count):
    """Index rows ``indices`` (a list): a slice when it is every row (no copy)."""
    return slice(None) if len(indices) == count else indices


def _evaluate(z, deltas, v0, a0, slack=None):
    """
    Gaps, knot states, cost and d cost / d tau at each row of log gaps ``z``.

    Every gap is ``exp(z)`` but the row's ``slack`` one (by default its
    largest), which is what the others leave of the duration; a row where
    that is below MIN_GAP costs inf. For few via points also the inverse of
    the dense system (reused for the Hessian's sensitivities), else None.
    """
    gaps = np.exp(z)
    rows = np.arange(len(z))
    if slack is None:
        slack = np.argmax(z, axis=1)
    gaps[rows, slack] = 0.0
    gaps[rows, slack] = 1.0 - gaps.sum(axis=1)
    valid = gaps[rows, slack] >= MIN_GAP
    if not valid.all():   # (solved as evenly spaced, then costed inf)
        gaps[~valid] = 1.0 / gaps.shape[1]
    if gaps.shape[1] - 1 <= DENSE_VIA_LIMIT:
        inverse = dense_inverse(gaps)
        states = _dense_states(gaps, deltas, v0, a0, inverse)
    else:
        states, inverse = knot_derivatives(gaps, deltas, v0, a0), None
    cost, gradient = _cost_and_gradient(gaps, states)
    if not valid.all():
        cost[~valid] = np.inf
    return gaps, states, cost, gradient, inverse


def _cost_and_gradient(gaps, states):
    """Return fixed_times.costs_from_derivatives and gradient_from_derivatives together."""
    h = gaps[:, :, None]
    jerk = states[:, :-1, 2]
    snap = states[:, :, 3]
    change = snap[:, 1:] - snap[:, :-1]
    slope = snap[:, :-1] * h
    curve = change * (0.5 * h)
    density = (jerk * (jerk + slope + (2.0 / 3.0) * curve) + slope * (slope / 3.0 + 0.5 * curve)
               + curve * curve / 5.0)
    fifth = change / h
    jump = fifth[:, 1:] - fifth[:, :-1]
    return (density.sum(axis=2) * gaps).sum(axis=1), \
        2.0 * (jump * states[:, 1:-1, 0]).sum(axis=-1)


def _dense_states(gaps, deltas, v0, a0, inverse):
    """Return fixed_times.dense_derivatives' states from the inverse, with fewer operations."""
    batch, segments = gaps.shape
    dim = deltas.shape[1]
    rhs = np.zeros((batch, segments, 4, dim))
    rhs[:, :, 3] = deltas / gaps[:, :, None]
    moving = v0.any() or a0.any()
    if moving:   # the start's known velocity and acceleration (fixed_times._dense)
        first = gaps[:, :1]
        rhs[:, 0, 1] = a0
        rhs[:, 0, 2] = v0 + first * a0
        rhs[:, 0, 3] -= v0 + 0.5 * first * a0
    unknowns = inverse @ rhs.reshape(batch, 4 * segments, dim)
    states = np.empty((batch, segments + 1, 4, dim))
    flat = states.reshape(batch, -1, dim)
    flat[:, 0], flat[:, 1] = v0, a0
    flat[:, 2:-4] = unknowns[:, :-2]
    flat[:, -4:-2] = 0.0
    flat[:, -2:] = unknowns[:, -2:]
    return states


_STEP_TOLERANCE = 1e-10


def _newton_step(gaps, states, gradient, deltas, slack, cost, inverse=None):
    """
    Return the Newton step in log gaps at each row (the ``slack`` gap not a coordinate).

    The coordinates are z_k = log h_k of every gap but the slack one,
    h_b = 1 - (sum of the others): a short gap is then a coordinate of its
    own, and its stiff valley is not bent by a normalisation of all gaps.
    The Hessian is exact: d^2 cost / d tau^2 from the sensitivities of the
    knot states, carried to z by the chain rule: with G = dJ/dh and
    H = d^2 J / dh^2 (tau_i = sum over k <= i of h_k), dJ/dz_k =
    h_k (G_k - G_b) and d^2 J / dz_k dz_l = h_k h_l (H_kl - H_kb - H_bl +
    H_bb) + [k = l] h_k (G_k - G_b). Partial sums and elementwise products
    only: O(n^2), and no matrix product that would wake BLAS threads for
    many via points. The slack coordinate's step is zero.
    """
    if inverse is not None:   # few via points: fewer, larger operations
        hessian_tau = _dense_hessian(gaps, deltas, states, inverse)
    else:
        hessian_tau = cost_hessian(gaps, states, state_sensitivities(gaps, deltas, states))
    count, width = gaps.shape
    rows = np.arange(count)
    after = np.zeros((count, width))                          # G = C^T g
    after[:, :-1] = np.cumsum(gradient[:, ::-1], axis=1)[:, ::-1]
    summed = np.zeros((count, width, width))                  # H = C^T H_tau C
    summed[:, :-1, :-1] = np.cumsum(np.cumsum(hessian_tau[:, ::-1, ::-1], axis=1),
                                    axis=2)[:, ::-1, ::-1]
    by_slack = summed[rows, slack]                             # H_b., (count, width)
    log_gradient = gaps * (after - after[rows, slack][:, None])
    curvature = gaps[:, :, None] * gaps[:, None, :] * (
        summed - by_slack[:, None, :] - by_slack[:, :, None]
        + summed[rows, slack, slack][:, None, None])
    diagonal = np.arange(width)
    curvature[:, diagonal, diagonal] += log_gradient
    curvature[rows, slack, slack] = 1.0   # (its row and column are zero)
    step, definite = _descent_step(curvature, log_gradient)
    blocks = _stiff_blocks(curvature, slack, gaps)
    # Converged to round-off in the cost: the full Newton step of a convex
    # model (the Newton decrement) would gain less than the cost's own
    # rounding error.
    converged = definite & ((log_gradient * step).sum(axis=1) <= _DECREMENT * cost)
    if not (np.abs(step).max() < _FLOOR_STEP):
        return step, converged, blocks
    # Stationary as far as doubles can tell: plan() passes the via points at
    # passage times in double precision, and the Newton step to the
    # stationary point (of a convex model) moves none of them by more than
    # a few ulps.
    change = gaps * np.expm1(-step)
    change[rows, slack] = -(change.sum(axis=1) - change[rows, slack])
    moved = np.abs(np.cumsum(change[:, :-1], axis=1))
    times = np.cumsum(gaps[:, :-1], axis=1)
    at_floor = definite & (moved <= (_FLOOR_ULPS * np.finfo(float).eps) * times).all(axis=1)
    return step, at_floor | converged, blocks


def _stiff_blocks(curvature, slack, gaps):
    """
    Per row, the coordinates far stiffer than the rest and the inverse of their block (or None).

    A gap far shorter than its neighbours next to a moving start or a
    neighbouring via point has a valley so narrow that Newton steps along
    the others leave it: after each trial step these coordinates are put
    back on the valley floor (_corrected).
    """
    if gaps.min() >= _STIFF_GAP:
        return [None] * len(curvature)   # (nothing that short: nothing that stiff)
    rows = np.arange(len(curvature))
    diagonal = np.abs(np.diagonal(curvature, axis1=1, axis2=2))
    free = diagonal.copy()
    free[rows, slack] = np.inf
    stiff = diagonal > _STIFF * np.maximum(free.min(axis=1), 1e-300)[:, None]
    stiff[rows, slack] = False
    count = stiff.sum(axis=1)
    blocks = [None] * len(curvature)
    for row in np.flatnonzero((count > 0) & (count < curvature.shape[1] - 1)).tolist():
        chosen = np.flatnonzero(stiff[row])
        try:
            blocks[row] = (chosen, np.linalg.inv(curvature[row][np.ix_(chosen, chosen)]))
        except np.linalg.LinAlgError:
            pass
    return blocks


_STIFF = 1e6
# (The curvature in a log gap grows as the gap's length cubed shrinks: below
# a ratio of 1e6 while every gap is at least this long.)
_STIFF_GAP = 1e-2


def _corrected(z, gaps, gradient, slack, blocks):
    """Return ``z`` with each row's stiff coordinates moved by a Newton step of their block."""
    after = np.zeros_like(gaps)
    after[:, :-1] = np.cumsum(gradient[:, ::-1], axis=1)[:, ::-1]
    rows = np.arange(len(z))
    log_gradient = gaps * (after - after[rows, slack][:, None])
    moved = z.copy()
    for row, block in enumerate(blocks):
        if block is not None:
            stiff, inverse = block
            step = inverse @ log_gradient[row, stiff]
            moved[row, stiff] -= np.clip(step, -_MAX_STEP, _MAX_STEP)
    return moved


# Certificate at the rounding floor: the Newton step moves no passage time
# by more than this many ulps.
_FLOOR_ULPS = 8.0
# Certificate of convergence in the cost: the Newton decrement below this
# fraction of the cost (a few ulps of it).
_DECREMENT = 1e-15
# (Only tried where some row's step is already this small: a step of 8 ulps
# in every passage time is a relative change of no more than 8 ulps / MIN_GAP
# in the log gaps.)
_FLOOR_STEP = 1e-6


@lru_cache(maxsize=32)
def _partial_sums(width):
    """C ``(width - 1, width)``: tau_i = sum over k <= i of h_k."""
    partial = np.tril(np.ones((width - 1, width)))
    partial.flags.writeable = False
    return partial


_EYES = [np.eye(width) for width in range(DENSE_VIA_LIMIT + 3)]
# fixed_times.RELATION_RATES as [power of h, row, left knot's 4 | right knot's 4 columns],
# times the power (d/dh of h^p = p h^(p - 1)).
_RATES = np.concatenate(np.split(RELATION_RATES.reshape(4, 8, 4), 2, axis=1), axis=2).reshape(
    4, 32) * np.arange(4.0)[:, None]


def _dense_hessian(gaps, deltas, states, inverse):
    """
    Return d^2 cost / d tau^2 ``(batch, n, n)`` from the dense system's inverse.

    fixed_times.state_sensitivities and cost_hessian with fewer operations
    (the search's few via points, where the number of numpy calls is the
    cost): d(M x)/dh_k is nonzero only in segment k's four rows, so the
    sensitivities are the inverse's four columns of segment k times them,
    for all k in one product, and only the snap of every knot and the
    velocity of every via point are taken from them.
    """
    batch, segments = gaps.shape
    size = 4 * segments
    h = gaps[:, :, None]
    # d/dh of segment k's coefficients on [left knot | right knot], (4, 8).
    derivative = (_RATES[1] + h * _RATES[2] + (h * h) * _RATES[3]).reshape(batch, segments, 4, 8)
    ends = np.concatenate([states[:, :-1], states[:, 1:]], axis=2)       # (b, k, 8, dim)
    own = -(derivative @ ends)
    own[:, :, 3] -= deltas[None] / (h * h)
    index = _unknown_indices(segments)
    columns = inverse.reshape(batch, size, segments, 4).transpose(0, 2, 1, 3)
    picked = columns[:, :, index] @ own                      # [b, k, knot or via, dim]
    d_snap, d_velocity = picked[:, :, :segments + 1], picked[:, :, segments + 1:]
    snap = states[:, :, 3]
    fifth = (snap[:, 1:] - snap[:, :-1]) / h                              # (b, m, dim)
    d_fifth = (d_snap[:, :, 1:] - d_snap[:, :, :-1]) / h[:, None] \
        - _EYES[segments][:, :, None] * (fifth / h)[:, None]              # (b, k, m, dim)
    jump = fifth[:, 1:] - fifth[:, :-1]                                  # (b, i, dim)
    d_jump = d_fifth[:, :, 1:] - d_fifth[:, :, :-1]                      # (b, k, i, dim)
    by_gap = 2.0 * (d_jump * states[:, None, 1:-1, 0] + jump[:, None] * d_velocity).sum(axis=3)
    hessian = by_gap[:, :-1] - by_gap[:, 1:]                             # (b, j, i)
    return 0.5 * (hessian + np.swapaxes(hessian, 1, 2))


@lru_cache(maxsize=32)
def _unknown_indices(segments):
    """Where the dense system's unknowns hold each knot's snap, then each via point's velocity."""
    snap = [4 * k + 1 for k in range(segments)] + [4 * segments - 1]
    velocity = [4 * k - 2 for k in range(1, segments)]
    return np.array(snap + velocity)


def _joined_cheaper(z, costs, active):
    """Return the active starts at the same point as a cheaper start (``costs`` a list)."""
    logs = z - z[:, :1]
    if logs.shape[1] <= DENSE_VIA_LIMIT + 1:   # few gaps: in Python floats
        rows = logs.tolist()
        return [i for i in active if any(
            costs[j] < costs[i] and max(abs(a - b) for a, b in zip(rows[i], rows[j])) < 1e-4
            for j in range(len(costs)))]
    apart = (np.abs(logs[:, None, :] - logs[None, :, :]).max(axis=-1) >= 1e-4).tolist()
    return [i for i in active
            if any(costs[j] < costs[i] and not apart[i][j] for j in range(len(costs)))]


def _descent_step(hessian, grad):
    """
    Newton step, the Hessian made positive definite if it is not; at most _MAX_STEP.

    Also whether it is the plain Newton step (the Hessian positive definite,
    the step not shortened).

    Jacobi-scaled; where its Cholesky factor does not exist, shifted by
    twice its least eigenvalue's magnitude (_shifted_steps): the exact
    Newton step near a minimum, a damped one where the cost is not convex.
    """
    diagonal = np.abs(np.diagonal(hessian, axis1=1, axis2=2))
    norm = 1.0 / np.sqrt(np.where(diagonal > 0.0, diagonal, 1.0))
    scaled = hessian * norm[:, :, None] * norm[:, None, :]
    try:
        np.linalg.cholesky(scaled)   # positive definite: plain Newton, all rows at once
        step = _solve(scaled, grad * norm) * norm
        definite = np.ones(len(grad), dtype=bool)
    except np.linalg.LinAlgError:
        step, definite = _shifted_steps(scaled, grad, norm)
    largest = np.abs(step).max(axis=1, keepdims=True)
    if not (largest > _MAX_STEP).any():
        return step, definite   # (the factor below is 1 in every row)
    return step * np.minimum(1.0, _MAX_STEP / np.maximum(largest, 1e-300)), \
        definite & (largest[:, 0] <= _MAX_STEP)


def _shifted_steps(scaled, grad, norm):
    """
    Return _descent_step's steps where the scaled Hessian is not positive definite.

    Shifted by twice the magnitude of its least eigenvalue (its condition
    is then at most 3 times that of its positive part): a shift much
    larger than that would shrink the step towards a tiny gradient step and
    the search would crawl down a non-convex region.
    """
    least = np.linalg.eigvalsh(scaled)[:, 0]
    shift = 2.0 * np.maximum(-least, 0.0) + 1e-10
    eye = np.eye(grad.shape[1])
    return _solve(scaled + shift[:, None, None] * eye, grad * norm) * norm, least > 0.0


def _solve(matrix, rhs):
    """
    Solve positive definite systems ``(batch, m, m) x = (batch, m)``.

    From m = _SPLIT_SIZE on (100 via points), by two halves and the Schur
    complement (block Cholesky): OpenBLAS factorises a system of 100 x 100 or
    more with its worker threads, which on a busy machine cost far more than
    the arithmetic (a 7x slower search in the default configuration); the
    halves stay below that size.
    """
    size = matrix.shape[1]
    if size < _SPLIT_SIZE:
        return np.linalg.solve(matrix, rhs[:, :, None])[:, :, 0]
    half = size // 2
    first, coupling, second = matrix[:, :half, :half], matrix[:, :half, half:], \
        matrix[:, half:, half:]
    known = np.linalg.solve(first, np.concatenate([coupling, rhs[:, :half, None]], axis=2))
    transposed = np.swapaxes(coupling, 1, 2)
    schur = second - transposed @ known[:, :, :-1]
    later = np.linalg.solve(schur, rhs[:, half:, None] - transposed @ known[:, :, -1:])
    earlier = known[:, :, -1:] - known[:, :, :-1] @ later
    return np.concatenate([earlier, later], axis=1)[:, :, 0]


_SPLIT_SIZE = 100


def _free_curve(points, v0, a0):
    """
    Return the coefficients ``(6, dim)`` and cost of the movement without via points.

    The quintic from the start state to the goal at rest in normalised time
    and lengths (docs/math.md, "Re-planning and stopping"); its cost, a sum
    of squares, is a lower bound on the cost of every curve through the via
    points.
    """
    d = points[-1]
    u, w = v0, a0
    coefficients = np.stack([np.zeros_like(d), u, 0.5 * w, 10.0 * d - 6.0 * u - 1.5 * w,
                             -15.0 * d + 8.0 * u + 1.5 * w, 6.0 * d - 3.0 * u - 0.5 * w])
    bound = float((w * w + 12.0 * (u + 0.5 * w) ** 2 + 20.0 * coefficients[5] ** 2).sum())
    return coefficients, bound


def _free_timing(points, coefficients):
    """
    Return gaps ``(1, n + 1)``: each via point where the movement without via points passes it.

    Of the times at which that quintic passes closest to each via point
    (the local minima of the distance, on a grid refined by Newton steps),
    the increasing assignment of least total squared distance (dynamic
    programming over the candidates): exact for via points on that quintic,
    also where it passes the same place twice (a 1-D movement that turns
    back, or a loop), and a start beside it for via points near it. Also
    the largest squared distance of a via point from its passage. None
    where some via point is farther than _NEAR_FREE from that quintic (it
    is then no start worth refining), or no increasing assignment exists.
    """
    targets = points[1:-1]
    curve = _FREE_POWERS @ coefficients
    distance = ((curve[None] - targets[:, None]) ** 2).sum(axis=-1)     # (n, g)
    if not distance.min(axis=1).max() <= _NEAR_FREE ** 2:
        return None
    grid = _free_grid(coefficients)
    if len(grid) != len(_FREE_GRID):
        curve = (grid[:, None] ** np.arange(6.0)) @ coefficients       # (g, dim)
        distance = ((curve[None] - targets[:, None]) ** 2).sum(axis=-1)
    # Local minima along the grid, refined to the nearest passage by
    # Gauss-Newton steps on x - p within the neighbouring grid cells
    # (quadratic where the quintic passes through p; Newton's method on
    # (x - p) . x' = 0 would stall beside a turning point, where its
    # curvature x'^2 + (x - p) . x'' is negative).
    lower = np.ones(distance.shape, dtype=bool)
    lower[:, 1:] = distance[:, 1:] <= distance[:, :-1]
    lower[:, :-1] &= distance[:, :-1] < distance[:, 1:]
    via, cell = np.nonzero(lower)
    s = grid[cell]
    low, high = grid[np.maximum(cell - 1, 0)], grid[np.minimum(cell + 1, len(grid) - 1)]
    first = coefficients[1:] * np.arange(1.0, 6.0)[:, None]
    target = targets[via]
    for _ in range(8):
        powers = s[:, None] ** np.arange(6.0)
        offset = powers @ coefficients - target
        slope = powers[:, :5] @ first
        gradient = (offset * slope).sum(axis=1)
        curvature = (slope * slope).sum(axis=1)
        step = gradient / np.where(curvature > 0.0, curvature, np.inf)
        s = np.minimum(np.maximum(s - step, low), high)
    powers = s[:, None] ** np.arange(6.0)
    refined = ((powers @ coefficients - target) ** 2).sum(axis=1)
    if not (np.isfinite(refined).all() and np.isfinite(s).all()):
        return None
    # Candidates per via point (padded with inf), then the least total
    # squared distance over increasing passages: by the refined times, not
    # the grid's cells (a cluster passed backwards falls in one cell).
    n = len(targets)
    counts = np.bincount(via, minlength=n)
    if not counts.all():
        return None
    rank = np.arange(len(via)) - (np.cumsum(counts) - counts)[via]
    width = int(counts.max())
    times = np.full((n, width), inf)
    cost = np.full((n, width), inf)
    times[via, rank], cost[via, rank] = s, refined
    total = cost[0]
    previous = np.zeros((n, width), dtype=int)
    for i in range(1, n):
        reachable = np.where(times[i - 1][None, :] <= times[i][:, None], total[None, :], inf)
        previous[i] = np.argmin(reachable, axis=1)
        total = cost[i] + reachable[np.arange(width), previous[i]]
    if not isfinite(float(total.min())):
        return None
    chosen = int(np.argmin(total))
    taus = np.empty(n)
    largest = 0.0
    for i in range(n - 1, -1, -1):
        taus[i] = times[i, chosen]
        largest = max(largest, float(cost[i, chosen]))
        chosen = previous[i, chosen]
    return _normalised(np.diff(np.concatenate([[0.0], taus, [1.0]]))[None]), largest


def _free_grid(coefficients):
    """
    Return the times at which _free_timing compares distances, increasing.

    A uniform grid, geometric towards both ends (a via point beside the
    start or the goal is passed a tiny fraction of the duration from it)
    and around every turning point of each axis: a value just short of a
    turning point is passed twice, a tiny time apart, and each passage is
    a local minimum of the distance only where the grid separates them.
    """
    turns = [_FREE_GRID]
    rates = coefficients[1:] * np.arange(1.0, 6.0)[:, None]
    for axis in range(coefficients.shape[1]):
        slope = rates[:, axis]
        if not slope[1:].any():
            continue
        roots = np.roots(slope[::-1])
        # (Near-double roots come out as a complex pair: their real part.)
        roots = roots.real[np.abs(roots.imag) <= 1e-3]
        roots = roots[(roots > 0.0) & (roots < 1.0)]
        if roots.size:
            turns.append((roots[:, None] + _TURN_OFFSETS).ravel())
    if len(turns) == 1:
        return _FREE_GRID
    grid = np.unique(np.concatenate(turns))
    return grid[(grid > 0.0) & (grid < 1.0)]


_FREE_GRID = np.concatenate([10.0 ** np.linspace(-7.0, -2.0, 11), np.linspace(0.0125, 0.9875, 79),
                             1.0 - 10.0 ** np.linspace(-2.0, -7.0, 11)])
_FREE_POWERS = _FREE_GRID[:, None] ** np.arange(6.0)
# Via points farther than this (in units of the movement's extent) from the
# movement without via points, on _FREE_GRID, get no start from it. (The
# grid's spacing times the quintic's speed, at most about 5 in these units,
# is below it.)
_NEAR_FREE = 0.05
# Only a timing whose via points are this close (squared) to the quintic
# is costed against the lower bound.
_ON_FREE = 1e-12
_TURN_OFFSETS = np.concatenate([-10.0 ** np.linspace(-2.0, -7.0, 11), [0.0],
                                10.0 ** np.linspace(-7.0, -2.0, 11)])
# A timing that costs at most this much more than the movement without via
# points is the global optimum to that precision (no curve through the via
# points costs less than that movement).
_BOUND_TOLERANCE = 1e-11
# An uncertified result this close to that bound is returned, not refused.
_NEAR_BOUND = 1e-9
