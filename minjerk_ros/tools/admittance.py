"""
A virtual admittance robot guided by a simulated operator; numpy only, no ROS.

The robot (one to three independent axes)::

    M dv/dt + D v = F,        dx/dt = v

is stepped **exactly** under a zero-order hold of the force: over one step
``dt`` the force ``F`` and the damping ``D`` are constant, and with
``a = D / M`` and ``v_inf = F / D``::

    v(t + dt) = v_inf + (v - v_inf) exp(-a dt)
    x(t + dt) = x + v_inf dt + (v - v_inf) (1 - exp(-a dt)) / a

(``D = 0``: ``v + F dt / M`` and ``x + v dt + F dt^2 / (2 M)``). This is the
ODE's solution, not an Euler step: a constant force gives the exponential
approach to ``F / D`` for any ``dt``.

The operator intends a minimum-jerk movement (a ``Trajectory`` from
:func:`minjerk_ros.trajectory.plan`, started at ``start_intention``) and
pushes the handle like a spring and damper toward it::

    f_k = K (x_d(t_k) - x_k) + B (v_d(t_k) - v_k)

The force applied over step ``k`` is ``f_{k-n}`` (a reaction delay of ``n``
whole steps, ``f = 0`` before the first) plus, optionally, independent
Gaussian noise ``N(0, sigma^2)`` per step and axis from a seeded generator.

Damping adaptation (optional, per axis) from the velocity error
``e = v_ref - v`` between the minimum-jerk reference and the robot::

    D <- clip(D + clip(-gamma e v dt, -r dt, r dt), D_min, D_max)

It is the gradient rule for ``J = e^2 / 2`` under the quasi-static
sensitivity of the admittance (``v ~ F / D``, so ``dv/dD = -v / D`` and
``dJ/dD = e v / D``), with the positive factor ``1 / D`` folded into the gain
``gamma``. Sign convention: when the robot moves the way of the reference but
slower (``e v > 0``) the damping decreases, the robot gets lighter; when it is
faster than the reference or moves against it (``e v < 0``) the damping
increases. The change is rate limited to ``r`` (N s/m per s) and the damping
stays in ``[D_min, D_max]``. (The chapter's references [4, 5] adjust damping
or inertia with a neural network trained online from the same error; this
rule is the transparent baseline.)
"""

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

__all__ = ['AdaptationLaw', 'AdmittanceError', 'OperatorModel', 'VirtualRobot', 'zoh_step']


class AdmittanceError(ValueError):
    """An invalid simulation parameter; the message names it, its value and the rule."""


def _positive(name, value, *, allow_zero=False):
    value = float(value)
    if not math.isfinite(value) or value < 0.0 or (value == 0.0 and not allow_zero):
        rule = '>= 0' if allow_zero else '> 0'
        raise AdmittanceError(f'{name}={value!r}: must be finite and {rule}')
    return value


def _array(name, value, dim, *, allow_zero=True):
    arr = np.broadcast_to(np.asarray(value, dtype=float), (dim,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr < 0.0) or (
            not allow_zero and np.any(arr == 0.0)):
        rule = '>= 0' if allow_zero else '> 0'
        raise AdmittanceError(f'{name}={arr.tolist()!r}: must be finite and {rule}')
    return arr


def zoh_step(velocity, position, force, mass, damping, dt):
    """
    Advance ``M dv/dt + D v = F`` exactly by ``dt`` with ``F`` and ``D`` held constant.

    All arguments broadcast per axis (m/s, m, N, kg, N s/m, s); ``mass > 0``,
    ``damping >= 0``, ``dt >= 0``. Returns ``(velocity, position)`` after the
    step as float arrays.
    """
    v = np.asarray(velocity, dtype=float)
    x = np.asarray(position, dtype=float)
    f = np.asarray(force, dtype=float)
    m = np.asarray(mass, dtype=float)
    d = np.asarray(damping, dtype=float)
    dt = float(dt)
    if np.any(m <= 0.0) or np.any(d < 0.0) or dt < 0.0:
        raise AdmittanceError(
            f'zoh_step: need mass > 0, damping >= 0, dt >= 0; got mass={m.tolist()!r}, '
            f'damping={d.tolist()!r}, dt={dt!r}')
    u = d * dt / m
    phi1, phi2 = _phi(u)
    impulse = f * dt / m
    return (v * np.exp(-u) + impulse * phi1,
            x + v * dt * phi1 + impulse * dt * phi2)


_SERIES_BELOW = 0.05


def _phi(u):
    """
    Return ``(1 - e^-u) / u`` and ``(u - 1 + e^-u) / u^2`` for ``u >= 0`` (1 and 1/2 at 0).

    Written this way the step needs no ``F / D``, which cancels catastrophically
    for a tiny damping; below ``u = 0.05`` the Taylor series (terms to ``u^8``,
    truncation below 1e-19) replaces the closed forms, which lose digits there.
    """
    u = np.asarray(u, dtype=float)
    small = u < _SERIES_BELOW
    safe = np.where(small, 1.0, u)
    em1 = -np.expm1(-safe)
    phi1 = em1 / safe
    phi2 = (safe - em1) / (safe * safe)
    s1 = np.zeros_like(u)
    s2 = np.zeros_like(u)
    term = np.ones_like(u)
    factorial = 1.0
    for n in range(9):
        factorial *= n + 1
        s1 = s1 + term / factorial
        s2 = s2 + term / (factorial * (n + 2))
        term = term * -u
    return np.where(small, s1, phi1), np.where(small, s2, phi2)


@dataclass(frozen=True)
class AdaptationLaw:
    """
    Bounded gradient rule for the damping: ``D <- clip(D - gamma e v dt, D_min, D_max)``.

    ``gain`` is gamma (kg/m^2, i.e. N s^2/m^3), ``damping_min``/``damping_max``
    the bounds (N s/m) and ``rate_max`` the largest change per second (N s/m
    per s). See the module docstring for the derivation and the sign.
    """

    gain: float
    damping_min: float
    damping_max: float
    rate_max: float

    def __post_init__(self):
        _positive('adaptation_gain', self.gain, allow_zero=True)
        _positive('damping_min', self.damping_min, allow_zero=True)
        _positive('damping_max', self.damping_max, allow_zero=True)
        _positive('damping_rate_max', self.rate_max, allow_zero=True)
        if self.damping_min > self.damping_max:
            raise AdmittanceError(
                f'damping_min={self.damping_min!r}: must be <= damping_max='
                f'{self.damping_max!r}')

    def update(self, damping, error, velocity, dt):
        """Return the damping (per axis) after a step ``dt`` with error ``e``, velocity ``v``."""
        step = -self.gain * np.asarray(error, dtype=float) * np.asarray(velocity, dtype=float)
        limit = self.rate_max * float(dt)
        change = np.clip(step * float(dt), -limit, limit)
        return np.clip(np.asarray(damping, dtype=float) + change,
                       self.damping_min, self.damping_max)


@dataclass(frozen=True)
class OperatorModel:
    """
    The simulated operator's arm: stiffness ``K`` (N/m) and damping ``B`` (N s/m).

    ``delay`` (s) is the reaction delay, rounded to whole steps by the
    simulation; ``noise_std`` (N) the standard deviation of the force noise
    per step and axis, drawn from ``numpy.random.default_rng(seed)``.
    """

    stiffness: float
    damping: float
    delay: float = 0.0
    noise_std: float = 0.0
    seed: int = 0

    def __post_init__(self):
        _positive('operator_stiffness', self.stiffness, allow_zero=True)
        _positive('operator_damping', self.damping, allow_zero=True)
        _positive('reaction_delay', self.delay, allow_zero=True)
        _positive('noise_std', self.noise_std, allow_zero=True)

    def force(self, intended_position, intended_velocity, position, velocity):
        """Return the operator's (undelayed, noise-free) force toward the intention, N."""
        return (self.stiffness * (np.asarray(intended_position) - position)
                + self.damping * (np.asarray(intended_velocity) - velocity))


class VirtualRobot:
    """
    The admittance robot and its operator, stepped at a fixed ``dt``.

    Before :meth:`start_intention` the operator holds the start position;
    after it, it follows ``intention`` (anything with ``position(t)`` and
    ``velocity(t)`` in the intention's own time, e.g. a ``Trajectory``), whose
    start should be ``position``. :meth:`step` takes the latest reference
    velocity (for the adaptation's error) and advances by one ``dt``.
    Attributes after a step: ``time``, ``position``, ``velocity``, ``force``
    (applied over the step), ``damping`` (used over the step), ``error``
    (``v_ref - v`` at the step's start).
    """

    def __init__(self, *, position, mass, damping, operator, dt, intention=None,
                 adaptation=None):
        self.position = np.asarray(position, dtype=float).reshape(-1).copy()
        dim = len(self.position)
        if not 1 <= dim <= 3 or not np.all(np.isfinite(self.position)):
            raise AdmittanceError(
                f'position={self.position.tolist()!r}: must have 1 to 3 finite coordinates')
        self.dim = dim
        self.mass = _array('mass', mass, dim, allow_zero=False)
        self.damping = _array('damping', damping, dim)
        self.dt = _positive('dt', dt)
        if not isinstance(operator, OperatorModel):
            raise AdmittanceError(f'operator={operator!r}: must be an OperatorModel')
        self.operator = operator
        self.adaptation = adaptation
        if adaptation is not None:
            self.damping = np.clip(self.damping, adaptation.damping_min, adaptation.damping_max)
        self.delay_steps = int(round(operator.delay / self.dt))
        self._seen = deque([(self.position.copy(), np.zeros(dim))] * self.delay_steps)
        self._rng = np.random.default_rng(operator.seed)
        self.intention = intention
        self.intention_start = None
        self._hold = self.position.copy()
        self.velocity = np.zeros(dim)
        self.force = np.zeros(dim)
        self.error = np.zeros(dim)
        self.steps = 0
        self.time = 0.0

    def start_intention(self, time=None):
        """Start following the intention at ``time`` (default: now, the current step's time)."""
        self.intention_start = self.time if time is None else float(time)

    def intended_state(self, time):
        """Return the operator's intended (position, velocity) at ``time``."""
        if self.intention is None or self.intention_start is None \
                or time < self.intention_start:
            return self._hold, np.zeros(self.dim)
        local = time - self.intention_start
        return (np.asarray(self.intention.position(local), dtype=float).reshape(self.dim),
                np.asarray(self.intention.velocity(local), dtype=float).reshape(self.dim))

    def step(self, reference_velocity=None):
        """Advance one ``dt``; ``reference_velocity`` (m/s, per axis) feeds the adaptation."""
        x_d, v_d = self.intended_state(self.time)
        # The operator sees the robot's state of delay_steps steps ago.
        self._seen.append((self.position.copy(), self.velocity.copy()))
        seen_position, seen_velocity = self._seen.popleft()
        applied = self.operator.force(x_d, v_d, seen_position, seen_velocity)
        if self.operator.noise_std > 0.0:
            applied = applied + self._rng.normal(0.0, self.operator.noise_std, self.dim)
        if reference_velocity is None:
            reference = np.zeros(self.dim)
        else:
            reference = np.asarray(reference_velocity, dtype=float).reshape(self.dim)
        self.error = reference - self.velocity
        if self.adaptation is not None:
            self.damping = self.adaptation.update(self.damping, self.error, self.velocity,
                                                  self.dt)
        self.force = np.asarray(applied, dtype=float)
        self.velocity, self.position = zoh_step(
            self.velocity, self.position, self.force, self.mass, self.damping, self.dt)
        self.steps += 1
        self.time = self.steps * self.dt
        return self
