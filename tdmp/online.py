"""Online execution of a DMP: one control period at a time, from the current state.

:class:`Executor` advances the transformation system (eq. 1) by one sample interval per
:meth:`Executor.step`, with the discretisation of :meth:`tdmp.DMP.rollout`: the
spring-damper integrated exactly over each of ``substeps`` equal sub-intervals (the same
transition matrices, :func:`tdmp.dmp.discretise`), the forcing term held at each
sub-interval's midpoint, computed by the same expression at the same phase values. Stepping
through the sample times with nothing changed therefore gives the rollout's positions,
velocities and accelerations up to rounding (the rollout map sums the same recursion by a
scan, in another order).

At any step the caller may give a new goal, new weights (a new query's), or a perturbed
state (a push): the movement continues from there. :class:`OrientationExecutor` does the same
for the quaternion DMP of a pose's orientation (:class:`tdmp.QuaternionDMP`).

Goal changes go through the goal filter of Ijspeert et al. (2013, sec. 2.1.3)::

    tau * dg_f/dt = alpha_g (g - g_f),

and the spring pulls towards the filtered goal g_f, not g: K (g_f - y) in eq. 1 (with
``goal_scaling`` the forcing term's scale is g_f - y0 likewise). The filter is integrated
exactly (g_f relaxes by exp(-alpha_g h / tau) over a time h) and, like the forcing term, held
at its value at each sub-interval's midpoint in the spring's input. While the goal does not
change, g_f = g and the filter changes nothing.

The bound on the acceleration's jump. Let a goal change by Delta_g at a sample time and
compare with the same movement without the change. Over the next control period Delta_t the
difference of the spring's input is a non-decreasing staircase from 0 to at most
U = K |Delta_g| (1 - exp(-alpha_g Delta_t / tau)) (per dimension); the critically damped (or
overdamped) system's acceleration answers a unit step of its input with
(1 - omega t) exp(-omega t) / tau^2, which lies in [-exp(-2), 1] / tau^2, so the difference of
the accelerations at the next sample is at most

    B = K |Delta_g| (1 - exp(-alpha_g Delta_t / tau)) / tau^2
      <= K alpha_g |Delta_g| Delta_t / tau^3.

Without the filter (``goal_filter=None``) the acceleration jumps by K |Delta_g| / tau^2 at
once; the filter makes the jump first order in the control period. (With ``goal_scaling``
the forcing term's scale moves with g_f too, and B gains the term
|Delta_g| (1 - exp(-alpha_g Delta_t / tau)) |f_unscaled| / tau^2.) :meth:`Executor.jump_bound`
returns B.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .dmp import DMP, discretise
from .util.validation import TdmpError, as_float_array, as_times, check_positive

__all__ = ["Executor", "OrientationExecutor", "State"]


def _goal_filter(value, dmp, where: str) -> float | None:
    """alpha_g from the ``goal_filter`` setting: "default" (D / 2), None, or a number > 0."""
    if isinstance(value, str):
        if value != "default":
            raise TdmpError(f"{where} goal_filter: expected a number > 0, None or "
                            f"'default', got {value!r}")
        return dmp.resolved_damping / 2.0
    return None if value is None else check_positive(value, f"{where} goal_filter")


class State(NamedTuple):
    """The executor's state after a step.

    Attributes
    ----------
    time : float
    position, velocity, acceleration : ndarray, shape (d,)
    """

    time: float
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray


class _Clock:
    """Where a stepped movement is: the steps taken and the time (both executors)."""

    @property
    def index(self) -> int:
        """Steps taken: the current time is ``times[index]`` (past the end, extrapolated)."""
        return self._index

    @property
    def time(self) -> float:
        return self._time

    @property
    def done(self) -> bool:
        """Whether the movement's last sample time has been reached."""
        return self._index >= self.times.size - 1


class Executor(_Clock):
    """Steps one DMP movement online (module docstring): the rollout one control period at
    a time, with goal, weights or state changed between any two steps.

    Parameters
    ----------
    dmp : tdmp.DMP
    weights : array_like, shape (d, n_basis)
        The forcing term's weights (for a model's movement: after :meth:`tdmp.DMP.arrive`,
        as :meth:`tdmp.Generaliser.executor` gives them).
    start, goal : array_like, shape (d,)
    times : array_like, shape (T,)
        The control periods: step k goes from ``times[k]`` to ``times[k + 1]``. After the
        last sample the executor goes on with the last period (the phase keeps decaying and
        the spring settles at the goal). ``tau`` is the DMP's, or the span of ``times``, as
        in :meth:`tdmp.DMP.rollout`.
    goal_filter : float or None
        alpha_g of the goal filter; default ``resolved_damping / 2`` of the DMP (= sqrt(K)
        when critically damped: the filtered goal moves on the spring-damper's own time
        scale). ``None``: no filter, a new goal acts at once (its acceleration jumps by
        K |Delta_g| / tau^2).

    Examples
    --------
    >>> import numpy as np, tdmp
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> dmp = tdmp.DMP(n_basis=10)
    >>> w = np.random.default_rng(0).normal(size=(2, 10))
    >>> run = tdmp.Executor(dmp, w, [0.0, 0.0], [1.0, 1.0], t)
    >>> path = np.stack([run.step().position for _ in range(100)])
    >>> bool(np.abs(path - dmp.rollout(w, [0, 0], [1, 1], t)[1:]).max() < 1e-12)
    True
    >>> state = run.step(goal=[1.0, 2.0])          # past the end, towards a new goal
    """

    def __init__(self, dmp: DMP, weights, start, goal, times, *, goal_filter="default"):
        if not isinstance(dmp, DMP):
            raise TdmpError(f"Executor: expected a tdmp.DMP, got {type(dmp).__name__} (an "
                            f"orientation steps in a tdmp.OrientationExecutor)")
        self.dmp = dmp
        self.times = as_times(times).copy()
        self.tau = dmp.tau_for(self.times)
        weights = as_float_array(weights, "Executor weights", ndim=2)
        if weights.shape[1] != dmp.n_basis:
            raise TdmpError(f"Executor weights: expected shape (d, {dmp.n_basis}), got "
                            f"{weights.shape}")
        self.dim = weights.shape[0]
        self.start = self._vector(start, "start")
        self._weights = weights.copy()
        self._goal = self._vector(goal, "goal")
        self._filtered = self._goal.copy()
        self.goal_filter = _goal_filter(goal_filter, dmp, "Executor")
        self._prepare_periods()
        self._index = 0
        self._time = float(self.times[0])
        self._y = self.start.copy()
        self._z = np.zeros(self.dim)

    # ------------------------------------------------------------------ set-up
    def _vector(self, value, name: str) -> np.ndarray:
        value = as_float_array(value, f"Executor {name}", ndim=1)
        if value.size != self.dim:
            raise TdmpError(f"Executor {name}: expected {self.dim} values (the weights' "
                            f"rows), got {value.size}")
        return value.copy()

    def _prepare_periods(self) -> None:
        """Per sample interval, its sub-interval's transition and the forcing basis at the
        midpoints, computed exactly as :meth:`tdmp.DMP._build_map` computes them."""
        dmp, sub = self.dmp, self.dmp.substeps
        rel = self.times - self.times[0]
        steps = np.diff(rel) / sub
        midpoints = rel[:-1, None] + (np.arange(sub) + 0.5) * steps[:, None]
        self._midpoint_basis = dmp.forcing_basis(
            np.exp(-dmp.alpha * midpoints.ravel() / self.tau)).reshape(steps.size, sub, -1)
        self._sample_basis = dmp.forcing_basis(np.exp(-dmp.alpha * rel / self.tau))
        self._uniform = bool(np.allclose(steps, steps[0], rtol=1e-12, atol=0.0))
        self._steps = np.full(steps.size, steps[0]) if self._uniform else steps
        self._transitions = {}

    def _transition(self, step: float):
        pair = self._transitions.get(step)
        if pair is None:
            pair = discretise(self.dmp.stiffness, self.dmp.resolved_damping, self.tau,
                               float(step))
            self._transitions[step] = pair
        return pair

    def _period(self, k: int):
        """(sub-interval length, forcing basis at its midpoints (sub, n), at its end (n),
        control period) of step ``k``; past the last sample, the last period repeated."""
        last = self.times.size - 2
        if k <= last:
            return (self._steps[k], self._midpoint_basis[k], self._sample_basis[k + 1],
                    float(self.times[k + 1] - self.times[k]))
        dmp, sub = self.dmp, self.dmp.substeps
        period = float(self.times[-1] - self.times[-2])
        begin = float(self.times[-1] - self.times[0]) + (k - last - 1) * period
        step = period / sub
        midpoints = begin + (np.arange(sub) + 0.5) * step
        basis = dmp.forcing_basis(np.exp(-dmp.alpha * midpoints / self.tau))
        end = dmp.forcing_basis(np.exp(-dmp.alpha * np.array([begin + period]) / self.tau))[0]
        return step, basis, end, period

    # ------------------------------------------------------------------ state
    @property
    def position(self) -> np.ndarray:
        return self._y.copy()

    @property
    def velocity(self) -> np.ndarray:
        return self._z / self.tau

    @property
    def acceleration(self) -> np.ndarray:
        """(K (g_f - y) - D z + f(x)) / tau^2 at the current time (eq. 1)."""
        if self._index < self.times.size:
            basis = self._sample_basis[self._index]
        else:
            basis = self._period(self._index - 1)[2]
        return self._acceleration(self._y, self._z, self._filtered, basis)

    @property
    def goal(self) -> np.ndarray:
        return self._goal.copy()

    @property
    def filtered_goal(self) -> np.ndarray:
        """g_f, which the spring pulls towards (equal to :attr:`goal` once it settled)."""
        return self._filtered.copy()

    @property
    def weights(self) -> np.ndarray:
        return self._weights.copy()

    @property
    def state(self) -> State:
        return State(self._time, self.position, self.velocity, self.acceleration)

    def _scale(self, filtered: np.ndarray):
        return filtered - self.start if self.dmp.goal_scaling else 1.0

    def _acceleration(self, y, z, filtered, basis) -> np.ndarray:
        dmp = self.dmp
        forcing = self._scale(filtered) * (self._weights @ basis)
        return (dmp.stiffness * filtered + forcing - dmp.stiffness * y
                - dmp.resolved_damping * z) / (self.tau * self.tau)

    # ------------------------------------------------------------------ changes
    def set_goal(self, goal) -> None:
        """A new goal from now on; the spring follows it through the goal filter."""
        self._goal = self._vector(goal, "goal")
        if self.goal_filter is None:
            self._filtered = self._goal.copy()

    def set_weights(self, weights) -> None:
        """New forcing-term weights from now on (a new query's)."""
        weights = as_float_array(weights, "Executor weights", ndim=2)
        if weights.shape != self._weights.shape:
            raise TdmpError(f"Executor weights: expected shape {self._weights.shape}, got "
                            f"{weights.shape}")
        self._weights = weights.copy()

    def push(self, position=None, velocity=None) -> None:
        """Replace the current position and/or velocity (a perturbation): the movement
        continues from the perturbed state."""
        if position is not None:
            self._y = self._vector(position, "position")
        if velocity is not None:
            self._z = self._vector(velocity, "velocity") * self.tau

    def jump_bound(self, goal_change, period: float | None = None) -> np.ndarray:
        """B of the module docstring: the most a goal change of ``goal_change`` (per
        dimension) may change the acceleration at the next sample, without
        ``goal_scaling``. ``period`` defaults to the next control period."""
        change = np.abs(self._vector(goal_change, "goal_change"))
        if period is None:
            period = self._period(self._index)[3]
        rate = 1.0 if self.goal_filter is None else -np.expm1(
            -self.goal_filter * period / self.tau)
        return self.dmp.stiffness * change * rate / self.tau**2

    # ------------------------------------------------------------------ stepping
    def step(self, *, goal=None, weights=None, position=None, velocity=None) -> State:
        """Advance one control period; returns the state at its end.

        ``goal``, ``weights``, ``position`` and ``velocity``, where given, take effect at the
        current time, before the step (as :meth:`set_goal`, :meth:`set_weights` and
        :meth:`push`).
        """
        if goal is not None:
            self.set_goal(goal)
        if weights is not None:
            self.set_weights(weights)
        if position is not None or velocity is not None:
            self.push(position, velocity)
        step, midpoint_basis, end_basis, period = self._period(self._index)
        transition, gain = self._transition(step)
        dmp = self.dmp
        state = np.stack([self._y, self._z])                        # (2, d)
        filtered = self._filtered
        settled = np.array_equal(filtered, self._goal)
        for basis in midpoint_basis:
            if settled:
                middle = filtered
            else:
                middle = self._relaxed(filtered, 0.5 * step)
                filtered = self._relaxed(filtered, step)
            forcing = self._scale(middle) * (self._weights @ basis)
            state = transition @ state + np.outer(gain, dmp.stiffness * middle + forcing)
        self._y, self._z = state[0].copy(), state[1].copy()
        self._filtered = filtered
        self._index += 1
        self._time = (float(self.times[self._index]) if self._index < self.times.size
                      else self._time + period)
        return State(self._time, self.position, self.velocity,
                     self._acceleration(self._y, self._z, self._filtered, end_basis))

    def _relaxed(self, filtered: np.ndarray, duration: float) -> np.ndarray:
        """g_f after ``duration`` of the filter (exact): g + (g_f - g) exp(-alpha_g h / tau)."""
        decay = np.exp(-self.goal_filter * duration / self.tau)
        return self._goal + (filtered - self._goal) * decay

    def run(self, steps: int | None = None):
        """Take ``steps`` steps (default: to the last sample time) and return the states
        visited, the current one first: (times (s+1,), positions, velocities,
        accelerations (s+1, d))."""
        if steps is None:
            steps = max(self.times.size - 1 - self._index, 0)
        steps = check_positive(steps, "Executor.run steps", integer=True, allow_zero=True)
        visited = [self.state] + [self.step() for _ in range(steps)]
        return (np.array([s.time for s in visited]),
                *(np.stack([s[i] for s in visited]) for i in (1, 2, 3)))


class OrientationExecutor(_Clock):
    """Steps one orientation movement of a :class:`tdmp.QuaternionDMP` online.

    The rollout's integration step by step: per sample interval, ``substeps``
    Runge-Kutta-Munthe-Kaas steps (:meth:`tdmp.QuaternionDMP.integration_step`) with the
    forcing term at each step's start, middle and end from the same forcing profile, so that
    stepping through the sample times with nothing changed gives the rollout's quaternions,
    angular velocities and accelerations to rounding. A new goal goes through the goal filter
    on the rotation group: the rotation r = 2 log(g_f * conj(g)) from the goal to the filtered
    goal relaxes as in :class:`Executor`, g_f = exp(r exp(-alpha_g h / tau) / 2) * g, and g_f
    is held at its value at each step's midpoint inside the step.

    Parameters
    ----------
    dmp : tdmp.QuaternionDMP
    weights : array_like, shape (3, n_basis)
    start, goal : array_like, shape (4,)
        Unit quaternions (w, x, y, z) (normalised here).
    times : array_like, shape (T,)
    goal_filter : float, None or "default"
        As :class:`Executor`.
    """

    def __init__(self, dmp, weights, start, goal, times, *, goal_filter="default"):
        from .pose.quaternion_dmp import QuaternionDMP

        if not isinstance(dmp, QuaternionDMP):
            raise TdmpError(f"OrientationExecutor: expected a tdmp.QuaternionDMP, got "
                            f"{type(dmp).__name__}")
        self.dmp = dmp
        weights, start, goal, _ = dmp.movement_arrays(weights, start, goal)
        if weights.shape[0] != 1:
            raise TdmpError(f"OrientationExecutor: one movement at a time, got "
                            f"{weights.shape[0]}")
        self.times = as_times(times).copy()
        self._steps, self._basis, self.tau = dmp.forcing_profile(self.times)
        self._weights, self.start, self._goal = weights, start, goal        # (1, 3, n), (1, 4)
        self._filtered = goal.copy()
        self.goal_filter = _goal_filter(goal_filter, dmp, "OrientationExecutor")
        self._index = 0
        self._time = float(self.times[0])
        self._q, self._eta = start.copy(), np.zeros((1, 3))

    # ------------------------------------------------------------------ state
    @property
    def orientation(self) -> np.ndarray:
        """The current unit quaternion (w, x, y, z): shape (4,)."""
        return self._q[0].copy()

    @property
    def angular_velocity(self) -> np.ndarray:
        return self._eta[0] / self.tau

    @property
    def angular_acceleration(self) -> np.ndarray:
        return self._angular_acceleration(self._sample_basis(self._index))

    @property
    def goal(self) -> np.ndarray:
        return self._goal[0].copy()

    @property
    def filtered_goal(self) -> np.ndarray:
        return self._filtered[0].copy()

    @property
    def weights(self) -> np.ndarray:
        return self._weights[0].copy()

    @property
    def state(self) -> State:
        return State(self._time, self.orientation, self.angular_velocity,
                     self.angular_acceleration)

    def _scaled(self, filtered) -> np.ndarray:
        return self._weights * self.dmp._scale(self.start, filtered)[:, :, None]

    def _profile(self, k: int):
        """(step length, forcing basis at its start, middle and end (3, n)) of RKMK step
        ``k``; past the last sample, the last interval's steps continued."""
        if k < self._steps.size:
            return self._steps[k], self._basis[2 * k:2 * k + 3]
        step = float(self._steps[-1])
        begin = float(self.times[-1] - self.times[0]) + (k - self._steps.size) * step
        grid = begin + np.array([0.0, 0.5, 1.0]) * step
        basis = self.dmp.basis_dmp.forcing_basis(np.exp(-self.dmp.alpha * grid / self.tau))
        return step, basis

    def _sample_basis(self, index: int) -> np.ndarray:
        k = index * self.dmp.substeps
        if k < self._steps.size:
            return self._basis[2 * k]
        return self._profile(k)[1][0]

    def _angular_acceleration(self, basis) -> np.ndarray:
        forcing = np.einsum("bdn,kn->kbd", self._scaled(self._filtered), basis[None])[0]
        return self.dmp._acceleration(self._q, self._eta, self._filtered, forcing,
                                      self.tau)[0] / self.tau

    # ------------------------------------------------------------------ changes
    def set_goal(self, goal) -> None:
        """A new goal orientation from now on, through the goal filter."""
        from .geometry.quaternion import as_quaternions

        self._goal = as_quaternions(goal, "OrientationExecutor goal", ndim=1)[None]
        self._goal = self._goal / np.linalg.norm(self._goal)
        if self.goal_filter is None:
            self._filtered = self._goal.copy()

    def set_weights(self, weights) -> None:
        weights = as_float_array(weights, "OrientationExecutor weights", ndim=2)
        if weights.shape != self._weights.shape[1:]:
            raise TdmpError(f"OrientationExecutor weights: expected shape "
                            f"{self._weights.shape[1:]}, got {weights.shape}")
        self._weights = weights[None].copy()

    def push(self, orientation=None, angular_velocity=None) -> None:
        """Replace the current orientation and/or angular velocity (rad/s)."""
        from .geometry.quaternion import as_quaternions

        if orientation is not None:
            q = as_quaternions(orientation, "OrientationExecutor orientation", ndim=1)
            self._q = (q / np.linalg.norm(q))[None]
        if angular_velocity is not None:
            omega = as_float_array(angular_velocity, "OrientationExecutor angular_velocity",
                                   shape=(3,))
            self._eta = omega[None] * self.tau

    def _relaxed(self, filtered, duration: float) -> np.ndarray:
        from .geometry.quaternion import raw_from_rotation_vector, raw_product, raw_rotation_vector

        away = raw_rotation_vector(raw_product(filtered, self._goal * [1.0, -1.0, -1.0, -1.0]))
        decay = np.exp(-self.goal_filter * duration / self.tau)
        return raw_product(raw_from_rotation_vector(away * decay), self._goal)

    # ------------------------------------------------------------------ stepping
    def step(self, *, goal=None, weights=None, orientation=None,
             angular_velocity=None) -> State:
        """Advance one control period; returns (time, quaternion, angular velocity,
        angular acceleration) at its end. Changes take effect before the step."""
        if goal is not None:
            self.set_goal(goal)
        if weights is not None:
            self.set_weights(weights)
        if orientation is not None or angular_velocity is not None:
            self.push(orientation, angular_velocity)
        sub = self.dmp.substeps
        filtered = self._filtered
        settled = np.array_equal(filtered, self._goal)
        scaled = self._scaled(filtered)
        for k in range(self._index * sub, (self._index + 1) * sub):
            step, basis = self._profile(k)
            middle = filtered
            if not settled:
                middle = self._relaxed(filtered, 0.5 * step)
                filtered = self._relaxed(filtered, step)
                scaled = self._scaled(middle)
            forcings = np.einsum("bdn,kn->kbd", scaled, basis)
            self._q, self._eta = self.dmp.integration_step(self._q, self._eta, middle,
                                                           forcings, step, self.tau)
        self._filtered = filtered
        self._index += 1
        self._time = (float(self.times[self._index]) if self._index < self.times.size
                      else self._time + float(self.times[-1] - self.times[-2]))
        return self.state

    def run(self, steps: int | None = None):
        """As :meth:`Executor.run`: (times, quaternions, angular velocities, angular
        accelerations)."""
        if steps is None:
            steps = max(self.times.size - 1 - self._index, 0)
        steps = check_positive(steps, "OrientationExecutor.run steps", integer=True,
                               allow_zero=True)
        visited = [self.state] + [self.step() for _ in range(steps)]
        return (np.array([s.time for s in visited]),
                *(np.stack([s[i] for s in visited]) for i in (1, 2, 3)))
