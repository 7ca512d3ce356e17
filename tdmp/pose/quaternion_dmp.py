"""The quaternion DMP of Ude et al. (2014), the orientation part of a Cartesian pose DMP.

Orientation (Ude, Nemec, Petric, Morimoto, "Orientation in Cartesian space dynamic movement
primitives", ICRA 2014, eq. 16 and the kinematic equation after it), with quaternions
(w, x, y, z), scalar first, and the settings named as in :class:`tdmp.DMP` (stiffness K =
alpha_z beta_z, damping D = alpha_z of the paper):

    tau * d(eta)/dt = K * 2 log(g * conj(q)) - D eta + f(x),
    tau * dq/dt     = 1/2 eta * q              (eta as the pure quaternion (0, eta)),
    tau * dx/dt     = -alpha x,

so eta = tau omega, omega the angular velocity in the fixed frame. 2 log(g * conj(q)) is the
rotation vector taking q to g the short way (:func:`tdmp.geometry.quaternion.rotation_vector`).
The forcing term is the position DMP's, on the same phase x and basis:

    f(x) = s * x * sum_i phi_i(x) w_i / sum_i phi_i(x),

with s = 1, or s = 2 log(g * conj(q0)) per axis when ``goal_scaling`` is on (the scaling
D_o of Ude et al.).

Integration on SO(3): each step multiplies by an exponential, q_{t+h} = exp(theta / 2) * q_t,
so the quaternion stays unit. Ude et al. take theta = h eta_t / tau (Euler); here theta is
the fourth-order Runge-Kutta-Munthe-Kaas increment (classical RK4 on the rotation vector
theta of the step, whose rate is dexp^-1_theta(omega)), with the forcing term evaluated
exactly at the stages. Its error falls as h^4: for a vigorous movement (random weights of
size 60, K = 100) 2e-6 rad at 100 steps per movement, 1e-7 rad with ``substeps=2``.

Imitation fits the forcing term to the demonstration's angular velocity and acceleration (the
f_target regression of Ude et al.), then takes ``path_iterations`` Gauss-Newton steps on the
orientation error along the path itself (sum_t |2 log(q_t * conj(q_demo_t))|^2), the quantity
the position DMP's imitation minimises for positions.
"""

from __future__ import annotations

import numpy as np

from ..dmp import DMP, leading_shape
from ..geometry.quaternion import (
    as_quaternions,
    check_last_axis,
    check_nonzero,
    raw_exp,
    raw_product,
    raw_rotation_vector,
    raw_sign_continuous,
)
from ..util.params import Parameterised
from ..util.validation import TdmpError, as_float_array, as_times, check_flag, check_positive

__all__ = ["ARRIVAL_TOLERANCE", "FAST_ARRIVAL_STEPS", "JACOBIAN_BATCH", "QuaternionDMP",
           "pose_dmp_settings"]


#: Rollouts evaluated at once by the finite-difference Jacobian of the path refinement.
JACOBIAN_BATCH = 4096
#: Corrections of :meth:`QuaternionDMP.arrive`'s fast stage before the exact steps take over.
FAST_ARRIVAL_STEPS = 10
#: What :meth:`QuaternionDMP.arrive` leaves of the end's orientation error (rad) and angular
#: velocity (rad/s).
ARRIVAL_TOLERANCE = 1e-12


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    x = ay * bz - az * by
    out = np.empty(x.shape + (3,))
    out[..., 0] = x
    out[..., 1] = az * bx - ax * bz
    out[..., 2] = ax * by - ay * bx
    return out


def _dexp_inverse(theta: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """d(theta)/dt of R = Exp(theta) R0 rotating at the fixed-frame rate omega:
    J_l(theta)^-1 omega = omega - theta x omega / 2 + c theta x (theta x omega),
    c = 1/a^2 - (1 + cos a) / (2 a sin a) with a = |theta| (series below a = 1e-3)."""
    a = np.linalg.norm(theta, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        exact = 1.0 / a**2 - (1.0 + np.cos(a)) / (2.0 * a * np.sin(a))
    c = np.where(a < 1e-3, 1.0 / 12.0 + a**2 / 720.0, exact)
    cross = _cross(theta, omega)
    return omega - 0.5 * cross + c[..., None] * _cross(theta, cross)


def pose_dmp_settings(owner: str, n_basis, stiffness, damping, alpha, tau, goal_scaling, substeps,
              regularisation, path_iterations) -> dict:
    """The checked settings shared by both pose DMPs (``owner`` names them in messages)."""
    return {
        "n_basis": check_positive(n_basis, f"{owner} n_basis", integer=True),
        "stiffness": check_positive(stiffness, f"{owner} stiffness"),
        "damping": (None if damping is None
                    else check_positive(damping, f"{owner} damping", allow_zero=True)),
        "alpha": check_positive(alpha, f"{owner} alpha"),
        "tau": None if tau is None else check_positive(tau, f"{owner} tau"),
        "goal_scaling": check_flag(goal_scaling, f"{owner} goal_scaling"),
        "substeps": check_positive(substeps, f"{owner} substeps", integer=True),
        "regularisation": check_positive(regularisation, f"{owner} regularisation",
                                         allow_zero=True),
        "path_iterations": check_positive(path_iterations, f"{owner} path_iterations",
                                          integer=True, allow_zero=True),
    }


# The imitation steps of QuaternionDMP.imitate, module functions of the DMP they fit.
def _fit_forcing(dmp, times: np.ndarray, demos: np.ndarray) -> np.ndarray:
    """Ude et al.'s f_target regression: (M, 3, n_basis)."""
    tau = dmp.tau_for(times)
    rate = np.gradient(demos, times, axis=-2, edge_order=2)
    curvature = np.gradient(rate, times, axis=-2, edge_order=2)
    inverse = demos * [1.0, -1.0, -1.0, -1.0]
    omega = 2.0 * raw_product(rate, inverse)[..., 1:]
    omega_rate = 2.0 * raw_product(curvature, inverse)[..., 1:]
    goal = demos[:, -1:, :]
    error = raw_rotation_vector(raw_product(goal, inverse))
    target = (tau * tau * omega_rate + dmp.resolved_damping * tau * omega
              - dmp.stiffness * error)                              # (M, T, 3)
    basis = dmp.forcing_basis(dmp.phase(times))                    # (T, n)
    normal = basis.T @ basis
    normal += dmp.regularisation * np.trace(normal) / dmp.n_basis * np.eye(dmp.n_basis)
    weights = np.einsum("nt,mtd->mdn", np.linalg.solve(normal, basis.T), target)
    if dmp.goal_scaling:
        scale = dmp._scale(demos[:, 0], demos[:, -1])
        tiny = np.abs(scale) < 1e-9
        if np.any(tiny):
            m, j = (int(i) for i in np.argwhere(tiny)[0])
            raise TdmpError(f"quaternions: demonstration {m} has no rotation from start "
                            f"to goal about axis {'xyz'[j]}, which goal_scaling=True "
                            f"cannot represent")
        weights /= scale[:, :, None]
    return weights


def _residuals(rolled: np.ndarray, demos: np.ndarray) -> np.ndarray:
    """2 log(q_t * conj(q_demo_t)): (..., T, 3)."""
    return raw_rotation_vector(raw_product(rolled, demos * [1.0, -1.0, -1.0, -1.0]))


def _refine_on_path(dmp, times, demos, weights):
    """Gauss-Newton (with the imitation's ridge) on the path error, a step kept only
    where it lowers a demonstration's error; Jacobians by forward differences, all
    perturbed rollouts of a block of demonstrations in one batch."""
    n_weights = 3 * dmp.n_basis
    block = max(1, JACOBIAN_BATCH // (n_weights + 1))
    weights = weights.copy()
    for first in range(0, demos.shape[0], block):
        part = slice(first, first + block)
        weights[part] = _refine_block(dmp, times, demos[part], weights[part])
    return weights


def _refine_block(dmp, times, demos, weights):
    m, n_weights = demos.shape[0], 3 * dmp.n_basis
    start, goal = demos[:, 0], demos[:, -1]
    eye = np.eye(n_weights)

    def residuals(candidate):
        rolled = dmp._integrate(candidate.reshape(-1, 3, dmp.n_basis),
                                 np.repeat(start, candidate.shape[1], axis=0),
                                 np.repeat(goal, candidate.shape[1], axis=0), times)[0]
        return _residuals(rolled.reshape(m, candidate.shape[1], times.size, 4),
                               demos[:, None]).reshape(m, candidate.shape[1], -1)

    flat = weights.reshape(m, n_weights)
    cost = np.sum(residuals(flat[:, None]) ** 2, axis=(1, 2))
    for _ in range(dmp.path_iterations):
        epsilon = 1e-6 * (1.0 + np.abs(flat).max(axis=1))              # (m,)
        candidates = flat[:, None, :] + np.concatenate(
            [np.zeros((1, n_weights)), eye])[None] * epsilon[:, None, None]
        values = residuals(candidates)                                # (m, 1 + W, 3T)
        jacobian = (values[:, 1:] - values[:, :1]) / epsilon[:, None, None]
        normal = jacobian @ np.swapaxes(jacobian, 1, 2)               # (m, W, W)
        ridge = np.maximum(dmp.regularisation, 1e-12) * np.trace(
            normal, axis1=1, axis2=2) / n_weights
        normal += ridge[:, None, None] * eye
        gradient = np.einsum("mwk,mk->mw", jacobian, values[:, 0])
        proposal = flat - np.linalg.solve(normal, gradient[..., None])[..., 0]
        new_cost = np.sum(residuals(proposal[:, None]) ** 2, axis=(1, 2))
        better = new_cost < cost
        flat = np.where(better[:, None], proposal, flat)
        cost = np.where(better, new_cost, cost)
    return flat.reshape(m, 3, dmp.n_basis)


class QuaternionDMP(Parameterised):
    """The orientation DMP of Ude et al. (2014, eq. 16) on unit quaternions (w, x, y, z).

    Settings as in :class:`tdmp.DMP` (the same names, meanings and defaults), all keyword
    arguments checked here; one more: ``path_iterations``.

    Parameters
    ----------
    n_basis : int
        Gaussian basis functions of the forcing term (per rotation axis).
    stiffness : float
        K (alpha_z beta_z of Ude et al.).
    damping : float, optional
        D (alpha_z of Ude et al.); default 2 sqrt(K), critically damped.
    alpha : float
        Decay rate of the phase, exp(-alpha) at t = tau.
    tau : float, optional
        Temporal scaling in seconds; default the duration of the sample times.
    goal_scaling : bool
        Scale the forcing term per axis by 2 log(g * conj(q0)).
    substeps : int
        Runge-Kutta-Munthe-Kaas steps per sample interval.
    regularisation : float
        Ridge term of the imitation's least squares, relative to the mean diagonal of the
        normal equations (as in :class:`tdmp.DMP`).
    path_iterations : int
        Gauss-Newton steps of imitation on the orientation error along the path, after the
        forcing-term fit; 0 keeps the forcing-term fit of Ude et al. alone. The path error
        is nearly quadratic in the weights: one step reaches its minimum to a few percent.

    Examples
    --------
    >>> import numpy as np
    >>> from tdmp.pose import QuaternionDMP, from_rotation_vector
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> s = 10 * t**3 - 15 * t**4 + 6 * t**5
    >>> demo = from_rotation_vector(np.outer(s, [0.0, 0.0, np.pi / 2]))   # (101, 4)
    >>> dmp = QuaternionDMP(n_basis=20)
    >>> w = dmp.imitate(t, demo)                                           # (3, 20)
    >>> q = dmp.rollout(w, demo[0], demo[-1], t)                           # (101, 4)
    """

    #: Old (US) spelling still accepted, with a FutureWarning.
    renamed = {"regularization": "regularisation"}

    def __init__(self, n_basis: int = 25, *, stiffness: float = 100.0,
                 damping: float | None = None, alpha: float = 4.0, tau: float | None = None,
                 goal_scaling: bool = False, substeps: int = 1,
                 regularisation: float = 1e-9, path_iterations: int = 1):
        settings = pose_dmp_settings("QuaternionDMP", n_basis, stiffness, damping, alpha, tau,
                             goal_scaling, substeps, regularisation, path_iterations)
        self.__dict__.update(settings)
        settings.pop("path_iterations")
        #: The phase and forcing basis, shared with the position DMP of the same settings.
        self.basis_dmp = DMP(**settings)

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"

    @property
    def resolved_damping(self) -> float:
        """D: ``damping``, or 2 sqrt(K) (critical damping) when it is None."""
        return self.basis_dmp.resolved_damping

    def tau_for(self, times: np.ndarray) -> float:
        """The temporal scaling tau of a movement sampled at ``times``: ``tau`` when set,
        otherwise the movement's duration."""
        return self.tau if self.tau is not None else float(times[-1] - times[0])

    # ------------------------------------------------------------------ inputs
    def movement_arrays(self, weights, start, goal):
        """Validated weights (..., 3, n_basis) and unit start and goal (..., 4), flattened
        to a batch B, and the broadcast leading shape."""
        weights = as_float_array(weights, "weights")
        if weights.ndim < 2 or weights.shape[-2:] != (3, self.n_basis):
            raise TdmpError(f"weights: expected shape (..., 3, {self.n_basis}) (one row per "
                            f"rotation axis), got {weights.shape}")
        start = as_quaternions(start, "start")
        goal = as_quaternions(goal, "goal")
        lead = leading_shape(weights, start, goal)

        def flat(array, tail):
            return np.broadcast_to(array, lead + tail).reshape((-1,) + tail)

        return (flat(weights, (3, self.n_basis)), flat(start, (4,)), flat(goal, (4,)),
                lead)

    def _demonstrations(self, times, quaternions):
        times = as_times(times)
        demos = as_float_array(quaternions, "quaternions", ndim=(2, 3))
        check_last_axis(demos, "quaternions", 4, "quaternions (w, x, y, z)")
        if demos.shape[-2] != times.size:
            raise TdmpError(f"quaternions: has {demos.shape[-2]} samples per demonstration "
                            f"(axis -2), but times has {times.size}")
        demos = demos / check_nonzero(demos, "quaternions")[..., None]
        return times, raw_sign_continuous(demos)

    # ------------------------------------------------------------------ the dynamics
    def _scale(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """s of the forcing term per batch and axis: 1, or 2 log(g * conj(q0))."""
        if not self.goal_scaling:
            return np.ones(start.shape[:-1] + (3,))
        return raw_rotation_vector(raw_product(goal, start * [1.0, -1.0, -1.0, -1.0]))

    def forcing_profile(self, times: np.ndarray):
        """Every step's length and the forcing basis at its start, middle and end, for
        ``substeps`` steps per sample interval: (steps (N,), basis (2N + 1, n_basis))."""
        tau = self.tau_for(times)
        rel = times - times[0]
        steps = np.repeat(np.diff(rel) / self.substeps, self.substeps)
        ends = np.concatenate([[0.0], np.cumsum(steps)])
        grid = np.empty(2 * steps.size + 1)
        grid[0::2] = ends
        grid[1::2] = ends[:-1] + 0.5 * steps
        return steps, self.basis_dmp.forcing_basis(np.exp(-self.alpha * grid / tau)), tau

    def _acceleration(self, q, eta, goal, forcing, tau):
        """tau d(eta)/dt / tau: (K 2 log(g * conj(q)) - D eta + f) / tau."""
        error = raw_rotation_vector(raw_product(goal, q * [1.0, -1.0, -1.0, -1.0]))
        return (self.stiffness * error - self.resolved_damping * eta + forcing) / tau

    def integration_step(self, q, eta, goal, forcings, step, tau):
        """One Runge-Kutta-Munthe-Kaas (RK4) step of (q, eta) of length ``step``; forcings
        at the step's start, middle and end."""
        theta_rates, eta_rates = [], []
        theta = np.zeros_like(eta)
        stage_q, stage_eta = q, eta
        for stage, (fraction, forcing) in enumerate(
                zip((0.0, 0.5, 0.5, 1.0), (forcings[0], forcings[1], forcings[1],
                                            forcings[2]))):
            if stage:
                theta = fraction * step * theta_rates[-1]
                stage_eta = eta + fraction * step * eta_rates[-1]
                stage_q = raw_product(raw_exp(0.5 * theta), q)
            theta_rates.append(_dexp_inverse(theta, stage_eta / tau))
            eta_rates.append(self._acceleration(stage_q, stage_eta, goal, forcing, tau))
        theta = step / 6.0 * (theta_rates[0] + 2 * theta_rates[1] + 2 * theta_rates[2]
                              + theta_rates[3])
        eta = eta + step / 6.0 * (eta_rates[0] + 2 * eta_rates[1] + 2 * eta_rates[2]
                                  + eta_rates[3])
        q = raw_product(raw_exp(0.5 * theta), q)
        return q / np.linalg.norm(q, axis=-1, keepdims=True), eta

    def _integrate(self, weights, start, goal, times):
        """Quaternions (B, T, 4), eta (B, T, 3) and the forcing term (B, T, 3) at the
        samples, for a flat batch of validated movements."""
        steps, basis, tau = self.forcing_profile(times)
        scaled = weights * self._scale(start, goal)[:, :, None]          # (B, 3, n)
        forcing = np.einsum("bdn,kn->kbd", scaled, basis[0::2 * self.substeps])
        q, eta = start.copy(), np.zeros(start.shape[:-1] + (3,))
        quaternions = np.empty((start.shape[0], times.size, 4))
        etas = np.zeros((start.shape[0], times.size, 3))
        quaternions[:, 0] = q
        for k, step in enumerate(steps):
            forcings = np.einsum("bdn,kn->kbd", scaled, basis[2 * k:2 * k + 3])
            q, eta = self.integration_step(q, eta, goal, forcings, step, tau)
            if (k + 1) % self.substeps == 0:
                sample = (k + 1) // self.substeps
                quaternions[:, sample], etas[:, sample] = q, eta
        return quaternions, etas, np.moveaxis(forcing, 0, 1), tau

    # ------------------------------------------------------------------ public API
    def phase(self, times) -> np.ndarray:
        """The phase x(t) = exp(-alpha (t - t0) / tau), shared with :class:`tdmp.DMP`."""
        return self.basis_dmp.phase(times)

    def forcing_basis(self, x) -> np.ndarray:
        """x phi_i(x) / sum_j phi_j(x): shape (..., n_basis), as :meth:`tdmp.DMP.forcing_basis`."""
        return self.basis_dmp.forcing_basis(x)

    def rollout(self, weights, start, goal, times, *, derivatives: bool = False):
        """Roll out orientation movements, all of a batch at once (a loop over time only).

        Parameters
        ----------
        weights : array_like, shape (..., 3, n_basis)
            Forcing-term weights, one row per rotation axis (x, y, z of the fixed frame).
        start, goal : array_like, shape (..., 4)
            Quaternions (w, x, y, z), scalar first (normalised here); leading axes
            broadcast against those of ``weights``.
        times : array_like, shape (T,)
        derivatives : bool
            Also return angular velocities and accelerations (fixed frame, rad/s, rad/s^2).

        Returns
        -------
        quaternions : ndarray, shape (..., T, 4)
            Unit quaternions (w, x, y, z), continuous in sign, starting at ``start``.
        angular_velocities, angular_accelerations : ndarray, shape (..., T, 3)
            Only when ``derivatives`` is true.
        """
        weights, start, goal, lead = self.movement_arrays(weights, start, goal)
        times = as_times(times)
        quaternions, etas, forcing, tau = self._integrate(weights, start, goal, times)
        shape = lead + (times.size,)
        if not derivatives:
            return quaternions.reshape(shape + (4,))
        acceleration = self._acceleration(quaternions, etas, goal[:, None], forcing, tau) / tau
        return (quaternions.reshape(shape + (4,)), (etas / tau).reshape(shape + (3,)),
                acceleration.reshape(shape + (3,)))

    def imitate(self, times, quaternions) -> np.ndarray:
        """Weights that reproduce orientation demonstrations.

        The forcing term is fitted to the demonstration's angular velocity omega and
        acceleration (f_target = tau^2 d(omega)/dt + D tau omega - K 2 log(g * conj(q)),
        by ridge least squares on the basis), then ``path_iterations`` Gauss-Newton steps
        reduce sum_t |2 log(q_t * conj(q_demo_t))|^2 along the rollout. Start and goal are
        the first and last samples; the demonstrations are made sign-continuous first.

        Parameters
        ----------
        times : array_like, shape (T,)
        quaternions : array_like, shape (T, 4) or (M, T, 4)
            Quaternions (w, x, y, z), scalar first.

        Returns
        -------
        ndarray, shape (3, n_basis) or (M, 3, n_basis)
        """
        times, demos = self._demonstrations(times, quaternions)
        single = demos.ndim == 2
        demos = demos[None] if single else demos
        weights = _fit_forcing(self, times, demos)
        if self.path_iterations:
            weights = _refine_on_path(self, times, demos, weights)
        return weights[0] if single else weights

    def arrive(self, weights, start, goal, times, *, iterations: int = 2) -> np.ndarray:
        """Weights whose orientation ends at ``goal`` and at rest (eta_T = 0).

        The counterpart of :meth:`tdmp.DMP.arrive`. Near its end the quaternion DMP is the
        linear DMP of the rotation vector to the goal, e = 2 log(g * conj(q)) (its rate is
        minus the angular velocity up to terms of order |e|): so the position DMP's arrival
        correction (the least change of the path that moves the end by a unit, per axis),
        applied to what the rollout's end misses (e_T and eta_T / tau), nearly zeroes it.
        Repeated on the new rollout it converges fast, each correction leaving a small
        fraction of the error (docs/pose.md). Movements whose end is not within 1e-12 after
        :data:`FAST_ARRIVAL_STEPS` corrections take ``iterations`` exact steps: the least
        change of the path in the metric sum_t |2 log(q_t * conj(q'_t))|^2, linearised by
        forward differences (all perturbed rollouts in one batch). With ``goal_scaling``
        and g = q0 about an axis, that axis' forcing is zero and left as it is.

        Parameters
        ----------
        weights : array_like, shape (..., 3, n_basis)
        start, goal : array_like, shape (..., 4)
            Quaternions (w, x, y, z), scalar first.
        times : array_like, shape (T,)
        iterations : int
            Exact linearisations for the movements the fast correction leaves short.

        Returns
        -------
        ndarray, shape (broadcast leading shape, 3, n_basis)
        """
        iterations = check_positive(iterations, "arrive iterations", integer=True)
        weights, start, goal, lead = self.movement_arrays(weights, start, goal)
        times = as_times(times)
        weights = weights.copy()
        short = self._fast_arrival(weights, start, goal, times)
        if np.any(short):
            flat = weights[short].reshape(-1, 3 * self.n_basis)
            block = max(1, JACOBIAN_BATCH // (3 * self.n_basis + 1))
            for first in range(0, flat.shape[0], block):
                part = slice(first, first + block)
                for _ in range(iterations):
                    flat[part] += self._arrival_step(flat[part], start[short][part],
                                                     goal[short][part], times)
            weights[short] = flat.reshape(-1, 3, self.n_basis)
        return weights.reshape(lead + (3, self.n_basis))

    def _fast_arrival(self, weights, start, goal, times) -> np.ndarray:
        """Correct ``weights`` (B, 3, n) in place by the linear DMP's arrival gain until
        the ends are within :data:`ARRIVAL_TOLERANCE`; returns which are not."""
        basis = self.basis_dmp
        gain = basis.arrival_gain(basis.rollout_map(times))            # (n_basis, 2)
        tau = self.tau_for(times)
        scale = self._scale(start, goal)                                 # (B, 3)
        usable = np.abs(scale) > 1e-9
        active = np.arange(len(weights))
        for _ in range(FAST_ARRIVAL_STEPS + 1):
            q, eta = self._integrate(weights[active], start[active], goal[active], times)[:2]
            miss = raw_rotation_vector(raw_product(goal[active],
                                                   q[:, -1] * [1.0, -1.0, -1.0, -1.0]))
            speed = eta[:, -1] / tau
            done = ~np.any((np.abs(miss) > ARRIVAL_TOLERANCE)
                           | (np.abs(speed) > ARRIVAL_TOLERANCE), axis=1)
            active = active[~done]
            miss, speed = miss[~done], speed[~done]
            if not active.size:
                break
            change = np.stack([miss, -speed], axis=-1) @ gain.T          # (b, 3, n_basis)
            if self.goal_scaling:
                ok = usable[active]
                change = np.where(ok[..., None],
                                  change / np.where(ok, scale[active], 1.0)[..., None], 0.0)
            weights[active] += change
        short = np.zeros(len(weights), dtype=bool)
        short[active] = True
        return short

    def _perturbed(self, flat, start, goal, times):
        """Rollouts of every movement of a block and of its weights perturbed one at a time:
        quaternions (m, 1 + W, T, 4), eta (m, 1 + W, T, 3) and the perturbation (m,)."""
        m, n_weights = flat.shape
        epsilon = 1e-6 * (1.0 + np.abs(flat).max(axis=1))
        candidates = flat[:, None, :] + np.concatenate(
            [np.zeros((1, n_weights)), np.eye(n_weights)])[None] * epsilon[:, None, None]
        q, eta = self._integrate(candidates.reshape(-1, 3, self.n_basis),
                                 np.repeat(start, n_weights + 1, axis=0),
                                 np.repeat(goal, n_weights + 1, axis=0), times)[:2]
        return (q.reshape(m, n_weights + 1, times.size, 4),
                eta.reshape(m, n_weights + 1, times.size, 3), epsilon)

    def _arrival_step(self, flat, start, goal, times):
        """G^-1 A^T (A G^-1 A^T)^+ (-end): the least change (metric G = J^T J of the path)
        that zeroes the end's orientation error and eta (rows A)."""
        q, eta, epsilon = self._perturbed(flat, start, goal, times)
        path = _residuals(q[:, 1:], q[:, :1]).reshape(q.shape[0], q.shape[1] - 1, -1)
        ends = np.concatenate([raw_rotation_vector(raw_product(goal[:, None], q[:, :, -1]
                                                         * [1.0, -1.0, -1.0, -1.0])),
                               eta[:, :, -1]], axis=-1)                    # (m, 1 + W, 6)
        path_jacobian = path / epsilon[:, None, None]                       # (m, W, 3T)
        end_jacobian = (ends[:, 1:] - ends[:, :1]) / epsilon[:, None, None]  # (m, W, 6)
        normal = path_jacobian @ np.swapaxes(path_jacobian, 1, 2)
        normal += (np.maximum(self.regularisation, 1e-12) * np.trace(normal, axis1=1, axis2=2)
                   / normal.shape[1] + 1e-300)[:, None, None] * np.eye(normal.shape[1])
        solved = np.linalg.solve(normal, end_jacobian)                      # G^-1 A^T
        gain = solved @ np.linalg.pinv(np.swapaxes(end_jacobian, 1, 2) @ solved, rcond=1e-12)
        return -np.einsum("mwk,mk->mw", gain, ends[:, 0])

    def path_error(self, weights, times, quaternions) -> np.ndarray:
        """The angle (radians) between each rollout and its demonstration at every sample.

        Parameters
        ----------
        weights : array_like, shape (M, 3, n_basis)
        times : array_like, shape (T,)
        quaternions : array_like, shape (M, T, 4)
            Demonstrations (w, x, y, z); start and goal are their first and last samples.

        Returns
        -------
        ndarray, shape (M, T)
        """
        times, demos = self._demonstrations(times, quaternions)
        rolled = self.rollout(weights, demos[..., 0, :], demos[..., -1, :], times)
        return np.linalg.norm(_residuals(rolled, demos), axis=-1)
