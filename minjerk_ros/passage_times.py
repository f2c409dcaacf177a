"""
Free passage times: the least-cost times for the via points.

The stationarity condition is the chapter's Hamiltonian condition
``pi_i . x'(t_i) = 0`` (eq. 5.13). For one via point it is a polynomial in
tau_1 (``tau1``), whose admissible roots are all compared by cost; for
several via points a grid over the passage times is refined by Newton's
method from several basins. Normalised time and lengths throughout.
"""

from functools import lru_cache
from itertools import combinations

from minjerk_ros.errors import PlanningError
from minjerk_ros.fixed_times import cost_gradient, knot_states
from minjerk_ros.tau1 import tau1_polynomial, tau1_roots
import numpy as np

# Grid resolution of the passage-time search, per number of via points: the
# grid points are the interior points of a uniform grid on (0, 1). (One via
# point uses the tau_1 polynomial; its grid is only a fallback should the
# root finder ever come back empty.)
_GRID_DIVISIONS = {1: 48, 2: 24, 3: 12}
_RANDOM_CANDIDATES = 1500
_BASINS = 4
_NEWTON_ITERATIONS = 40


def evaluate_times(taus, points, v0, a0):
    """Costs and d cost / d tau for a batch of passage-time vectors."""
    batch = taus.shape[0]
    steps = _gaps(taus)
    velocity, acceleration, cost = knot_states(steps, points, v0, a0)
    return cost, cost_gradient(steps, points, velocity, acceleration).reshape(batch, -1)


def _gaps(taus):
    """Segment lengths for rows of passage times in (0, 1)."""
    steps = np.empty((taus.shape[0], taus.shape[1] + 1))
    steps[:, 0] = taus[:, 0]
    steps[:, 1:-1] = taus[:, 1:] - taus[:, :-1]
    steps[:, -1] = 1.0 - taus[:, -1]
    return steps


def optimal_passage_times(points, v0, a0):
    """Return the least-cost passage times (normalised, increasing) for ``points``."""
    n = len(points) - 2
    if n == 1:
        roots = tau1_roots(tau1_polynomial(points[0], points[2], points[1], v0, a0))
        if roots.size == 1:
            return roots
        if roots.size:
            cost, _ = evaluate_times(roots[:, None], points, v0, a0)
            return roots[[np.argmin(cost)]]
    candidates = _candidate_times(points)
    cost, _ = evaluate_times(candidates, points, v0, a0)
    starts = _distinct_best(candidates, cost)
    if not len(starts):
        raise PlanningError('no finite-cost passage times exist for this movement '
                            '(the request is beyond floating-point range)')
    refined, cost = _newton(starts, points, v0, a0)
    return refined[np.argmin(cost)]


def _candidate_times(points):
    n = len(points) - 2
    divisions = _GRID_DIVISIONS.get(n)
    if divisions is not None:
        return _simplex_grid(n, divisions)
    # Too many dimensions for a grid: a fixed pseudo-random sample of the
    # simplex (so plans are deterministic), plus uniform and chord-length
    # timings.
    rng = np.random.default_rng(20261213)
    gaps = rng.dirichlet(np.ones(n + 1), size=_RANDOM_CANDIDATES)
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    seeds = [np.ones(n + 1), chords, np.sqrt(chords)]
    gaps = np.vstack([gaps] + [s / s.sum() for s in seeds])
    return np.cumsum(gaps, axis=1)[:, :-1]


@lru_cache(maxsize=8)
def _simplex_grid(n, divisions):
    grid = np.array(list(combinations(range(1, divisions), n)), dtype=float) / divisions
    grid.flags.writeable = False
    return grid


def _distinct_best(candidates, cost):
    """Pick up to _BASINS low-cost candidates that lie apart from each other."""
    spacing = 1.5 / _GRID_DIVISIONS.get(candidates.shape[1], 8)
    remaining = cost.copy()
    chosen = []
    while len(chosen) < _BASINS:
        best = int(np.argmin(remaining))
        if not np.isfinite(remaining[best]):
            break
        chosen.append(best)
        near = np.abs(candidates - candidates[best]).max(axis=1) <= spacing
        remaining[near] = np.inf
    return candidates[chosen]


def _newton(starts, points, v0, a0):
    """
    Refine passage-time vectors to local minima of the cost.

    Newton steps on the analytic gradient with a central-difference Hessian
    (made positive definite), with backtracking that keeps the times inside
    the open simplex and never accepts a cost increase. The starts run in
    one batch, one batched evaluation per iteration; a start is dropped when
    its step is negligible or it has joined another start's basin. Returns
    the refined vectors and their costs.
    """
    count, n = starts.shape
    eye = _PROBE * np.eye(n)
    anchor = starts.copy()
    anchor_cost = np.full(count, np.inf)
    anchor_step = np.zeros((count, n))
    factor = np.ones(count)
    trial = starts.copy()
    active = np.arange(count)
    for _ in range(_NEWTON_ITERATIONS):
        x = trial[active]
        probes = np.concatenate([x[:, None], x[:, None] + eye, x[:, None] - eye], axis=1)
        cost, grad = evaluate_times(probes.reshape(-1, n), points, v0, a0)
        cost = cost.reshape(len(active), -1)[:, 0]
        grad = grad.reshape(len(active), 2 * n + 1, n)
        hessian = (grad[:, 1:n + 1] - grad[:, n + 1:]) / (2.0 * _PROBE)
        step = _descent_step(0.5 * (hessian + np.swapaxes(hessian, 1, 2)), grad[:, 0])
        accepted = cost <= anchor_cost[active]
        moved = active[accepted]
        anchor[moved] = x[accepted]
        anchor_cost[moved] = cost[accepted]
        anchor_step[moved] = step[accepted]
        factor[moved] = 1.0
        factor[active[~accepted]] *= 0.25
        # Quadratic convergence: once the next step is this small, taking it
        # unchecked leaves the times accurate to round-off.
        done = accepted & (np.abs(step).max(axis=1) < _STEP_TOLERANCE)
        anchor[active[done]] -= step[done]
        done |= factor[active] < 1e-6
        done |= _joined_other_basin(anchor, anchor_cost, active)
        active = active[~done]
        if not active.size:
            break
        trial[active] = _feasible_trial(anchor[active], anchor_step[active], factor[active])
    return anchor, anchor_cost


def _joined_other_basin(anchor, cost, active):
    """Tell for each active start whether another start nearby has a lower cost."""
    gaps = np.abs(anchor[active, None, :] - anchor[None, :, :]).max(axis=-1)
    lower = cost[None, :] < cost[active, None]
    return ((gaps < 1e-3) & lower).any(axis=1)


_STEP_TOLERANCE = 1e-8
_PROBE = 1e-7


def _feasible_trial(anchor, step, factor):
    """Return anchor - factor * step, shortened until well inside the simplex."""
    factor = factor.copy()
    for _ in range(60):
        trial = anchor - factor[:, None] * step
        gaps = _gaps(trial)
        inside = gaps.min(axis=1) > 4.0 * _PROBE
        if inside.all():
            break
        factor[~inside] *= 0.5
    return np.where(inside[:, None], trial, anchor)


def _descent_step(hessian, grad):
    """Newton step with the Hessian's eigenvalues made positive."""
    eigenvalues, eigenvectors = np.linalg.eigh(hessian)
    magnitude = np.abs(eigenvalues)
    floor = 1e-8 * magnitude.max(axis=1, keepdims=True) + 1e-300
    eigenvalues = np.maximum(magnitude, floor)
    projected = np.einsum('bji,bj->bi', eigenvectors, grad) / eigenvalues
    step = np.einsum('bij,bj->bi', eigenvectors, projected)
    # At most 0.1 of the duration per step: a start mostly stays in its basin.
    largest = np.abs(step).max(axis=1, keepdims=True)
    return step * np.minimum(1.0, _MAX_STEP / np.maximum(largest, 1e-300))


_MAX_STEP = 0.1
