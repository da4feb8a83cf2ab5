"""Commands a joint velocity interface accepts: the policy's velocity, rate-limited.

A robot's velocity interface runs at a fixed rate (1 kHz on the Franka arms) and aborts
the motion when the commanded velocity, its change between ticks (acceleration) or the
change of that (jerk) passes a limit. :class:`RateLimiter` turns any stream of desired
velocities into one that stays within all three, per joint, and :class:`PolicyStep`
puts it behind a policy: each tick it calls the policy at the measured ``q`` and
returns the limited command. The exported C has the same step (``<name>_step``), with
its state in a struct the caller owns; the two agree to the last bits
(tests/test_limiter.py).

The rule, per joint, with ``dt`` the tick, ``v`` and ``a`` the last command's velocity
and acceleration, ``delta = jerk dt`` the most the acceleration may change in a tick:

1. the target is the desired velocity clipped to the velocity limit;
2. the acceleration wanted is the largest from which lowering it by ``delta`` every
   tick, to zero, ends exactly at the target (:func:`ramp`; capped at the acceleration
   limit): the command brakes in time and arrives without overshoot;
3. it is clipped to within ``delta`` of the last acceleration (jerk) and to the
   acceleration limit;
4. and to what can still stop at either velocity limit by the same ramp, so that a
   target that drops while the joint accelerates towards its limit never pushes it past;
5. ``v + a dt`` is the command.

Starting from the measured velocity (acceleration 0), the first command continues the
motion the robot has, instead of the step to the policy's value that an interface
refuses. A desired velocity that stays put is reached in finite time, exactly. A limit
of ``inf`` takes no part. A velocity measured above its limit at the start is brought
down within the other two limits (no command can be within all three then).
"""

from __future__ import annotations

import numpy as np

from ..errors import NonFiniteError, TreespecError


def ramp(dist: np.ndarray, delta: np.ndarray, dt: float) -> np.ndarray:
    """The largest acceleration ``a >= 0`` from which the accelerations a, a - delta,
    a - 2 delta, ... (while positive) add at most ``dist`` of velocity over their ticks,
    this one included: with ``n`` such terms, ``dt (n a - delta n (n - 1) / 2) = dist``,
    ``n`` the least whole number with ``delta n (n + 1) / 2 >= dist / dt``. 0 where
    ``dist <= 0``; ``dist / dt`` (one tick) where the jerk is unbounded."""
    dist = np.asarray(dist, float)
    D = np.where(dist > 0, dist, 0.0) / dt
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        n = np.maximum(np.ceil((np.sqrt(1.0 + 8.0 * D / delta) - 1.0) / 2.0), 1.0)
        a = (D + delta * (n * (n - 1.0) / 2.0)) / n
    a = np.where(np.isinf(delta), D, a)
    a = np.where(np.isinf(D), np.inf, a)
    return np.where(D > 0, a, 0.0)


def _limits(value, n: int, what: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, float), (n,)).copy()
    if not (arr > 0).all():
        raise TreespecError(f"{what} limits must be positive (inf: unbounded); got "
                            f"{arr.tolist()}")
    return arr


class RateLimiter:
    """Velocity commands within velocity, acceleration and jerk limits between ticks at
    ``rate`` Hz (the module's rule). ``reset(velocity)`` starts from a measured velocity;
    each call takes the desired velocity and returns the command."""

    def __init__(self, velocity, acceleration, jerk, rate: float, dof: int | None = None):
        if not (isinstance(rate, (int, float, np.floating, np.integer)) and
                np.isfinite(rate) and rate > 0):
            raise TreespecError(f"the rate must be a positive number of ticks per second; "
                                f"got {rate!r}")
        n = dof if dof is not None else max(np.size(velocity), np.size(acceleration),
                                            np.size(jerk))
        self.vmax = _limits(velocity, n, "velocity")
        self.amax = _limits(acceleration, n, "acceleration")
        self.jmax = _limits(jerk, n, "jerk")
        self.dt = 1.0 / float(rate)
        self.delta = self.jmax * self.dt
        self.v = np.zeros(n)
        self.a = np.zeros(n)

    def reset(self, velocity=None) -> None:
        """Start from ``velocity`` (the measured one; default at rest), acceleration 0."""
        v = np.zeros(len(self.v)) if velocity is None else np.asarray(velocity, float)
        if v.shape != self.v.shape or not np.isfinite(v).all():
            raise TreespecError(f"the measured velocity must be {len(self.v)} finite numbers; "
                                f"got {np.asarray(velocity).tolist()}")
        self.v = v.copy()
        self.a = np.zeros(len(self.v))

    def __call__(self, desired) -> np.ndarray:
        v, a, dt, delta = self.v, self.a, self.dt, self.delta
        target = np.minimum(np.maximum(np.asarray(desired, float), -self.vmax), self.vmax)
        e = target - v
        want = np.sign(e) * np.minimum(self.amax, ramp(np.abs(e), delta, dt))
        new = np.minimum(np.maximum(want, a - delta), a + delta)
        new = np.minimum(np.maximum(new, -self.amax), self.amax)
        new = np.minimum(new, ramp(self.vmax - v, delta, dt))
        new = np.maximum(new, -ramp(self.vmax + v, delta, dt))
        new = np.minimum(np.maximum(new, a - delta), a + delta)
        self.v = v + new * dt
        self.a = new
        return self.v.copy()


class PolicyStep:
    """One control tick: the policy at the measured ``q``, through a :class:`RateLimiter`
    with the spec's command limits (``robot.limits``) at ``rate`` Hz.

    ``reset(qd)`` before the first tick, with the measured velocity. Each call returns
    the command; ``status`` is the policy's (0 ok, 1 input, 2 result not finite): where
    it is not 0, the desired velocity is 0, so the command brings the joints to rest
    within the limits. As the C step does. ``limited`` False: every limit infinite, the
    command is the policy's own (already within the velocity limits, see
    backend.graph.bound_velocity)."""

    def __init__(self, policy, rate: float = 1000.0, limited: bool = True):
        self.policy = policy
        limits = policy.command_limits if limited else \
            dict.fromkeys(("velocity", "acceleration", "jerk"), np.inf)
        self.limiter = RateLimiter(limits["velocity"], limits["acceleration"],
                                   limits["jerk"], rate, policy.dof)
        self.status = 0

    def reset(self, qd=None) -> None:
        self.limiter.reset(qd)

    def __call__(self, q, prepared=None, /, **params) -> np.ndarray:
        try:
            desired = self.policy(q, prepared, **params) if prepared is not None else \
                self.policy(q, **params)
            self.status = 0
        except NonFiniteError as exc:
            desired, self.status = np.zeros(self.policy.dof), exc.status
        return self.limiter(desired)
