"""Discrete Dynamic Movement Primitives with an exact, precomputed affine rollout map.

The transformation system (eq. 1 of the paper, in the usual first-order form) is

    tau * dz/dt = K (g - y) - D z + f(x),      tau * dy/dt = z,      tau * dx/dt = -alpha x,

with the forcing term (eq. 2, with the factor x that makes f vanish as x -> 0)

    f(x) = s * x * sum_i phi_i(x) w_i / sum_i phi_i(x),    phi_i(x) = exp(-h_i (x - c_i)^2),

where s = 1, or s = g - y0 when ``goal_scaling`` is on. One such system runs per output
dimension, all sharing the phase x.

With the sample times and the settings fixed, the discretised rollout is affine in the start,
the goal and the weights: y_t = a_t y0 + b_t g + s R_t w (the same holds for velocities and
accelerations). :class:`RolloutMap` holds R, a and b side by side in one matrix; every
rollout, batch of rollouts, imitation and optimisation constraint is a product with it.

Discretisation: the spring-damper part is integrated exactly (matrix exponential); the forcing
term is held at its value at the midpoint of each of ``substeps`` equal sub-intervals of every
sample interval, which makes the rollout second-order accurate in the step length.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .util.params import Parameterised
from .util.validation import TdmpError, as_float_array, as_times, check_memory, check_positive

__all__ = ["DMP", "RolloutMap", "leading_shape"]


@dataclass(frozen=True)
class RolloutMap:
    """The affine map from (start, goal, weights) to positions, velocities, accelerations.

    For derivative order ``k`` (0 position, 1 velocity, 2 acceleration) and sample ``t``::

        y^(k)_t = matrix[k, t] @ [s * w, y0, g]

    i.e. the first ``n_basis`` columns of ``matrix`` respond to unit weights, the last two to
    a unit start and a unit goal. Keeping them in one matrix makes a batch of rollouts a single
    matrix product.

    Attributes
    ----------
    times : ndarray, shape (T,)
        The sample times the map was built for.
    tau : float
        Temporal scaling used.
    matrix : ndarray, shape (3, T, n_basis + 2)
    goal_scaling : bool
        Whether the forcing term is multiplied by s = (g - y0).
    """

    times: np.ndarray
    tau: float
    matrix: np.ndarray
    goal_scaling: bool

    @property
    def n_steps(self) -> int:
        return self.times.size

    @property
    def basis(self) -> np.ndarray:
        """Response to each unit weight: shape (3, T, n_basis)."""
        return self.matrix[:, :, :-2]

    @property
    def offset_start(self) -> np.ndarray:
        """Response to a unit start: shape (3, T)."""
        return self.matrix[:, :, -2]

    @property
    def offset_goal(self) -> np.ndarray:
        """Response to a unit goal: shape (3, T)."""
        return self.matrix[:, :, -1]

    def evaluate(self, weights: np.ndarray, start: np.ndarray, goal: np.ndarray,
                 order: int = 0) -> np.ndarray:
        """Apply the map of derivative ``order`` to validated, broadcast inputs.

        Parameters
        ----------
        weights : ndarray, shape (B, d, n_basis)
        start, goal : ndarray, shape (B, d)

        Returns
        -------
        ndarray, shape (B, T, d)
            A view with the time axis second; the product itself runs in (B*d, T) layout.
        """
        n_batch, d, n_basis = weights.shape
        stacked = np.empty((n_batch, d, n_basis + 2))
        stacked[:, :, :n_basis] = weights
        if self.goal_scaling:
            stacked[:, :, :n_basis] *= (goal - start)[:, :, None]
        stacked[:, :, n_basis] = start
        stacked[:, :, n_basis + 1] = goal
        out = stacked.reshape(n_batch * d, n_basis + 2) @ self.matrix[order].T
        return out.reshape(n_batch, d, self.n_steps).swapaxes(1, 2)

    def evaluate_casadi(self, weights, start, goal, order: int = 0):
        """The same map on CasADi expressions (SX or MX), built from the same matrix.

        Parameters
        ----------
        weights : casadi SX/MX/DM, shape (d, n_basis)
        start, goal : casadi SX/MX/DM, shape (d, 1)

        Returns
        -------
        casadi expression, shape (T, d)
        """
        import casadi as ca

        if self.goal_scaling:
            weights = weights * ca.repmat(goal - start, 1, weights.shape[1])
        stacked = ca.horzcat(weights, start, goal)
        return ca.mtimes(ca.DM(self.matrix[order]), stacked.T)


def _expm(matrix: np.ndarray) -> np.ndarray:
    """exp(matrix) of a small square matrix: Taylor series with scaling and squaring.

    Not scipy.linalg.expm: importing scipy.linalg costs a fresh process ~0.25 s, more than
    every rollout map of a fit together. Scaled to a 1-norm of at most 1/2, twenty terms
    leave a remainder below 0.5^21 / 21! ~ 1e-26 of the result; the squarings of a stable
    system's transition lose no more than rounding (tests/test_dmp.py pins it to scipy's).
    """
    norm = float(np.abs(matrix).sum(axis=0).max())
    squarings = max(0, int(np.ceil(np.log2(norm / 0.5)))) if norm > 0.5 else 0
    scaled = matrix / 2.0**squarings
    term = np.eye(matrix.shape[0])
    result = term.copy()
    for k in range(1, 21):
        term = term @ scaled / k
        result = result + term
    for _ in range(squarings):
        result = result @ result
    return result


@lru_cache(maxsize=256)
def discretise(stiffness: float, damping: float, tau: float, step: float):
    """Exact zero-order-hold discretisation of tau*z' = -K y - D z + u, tau*y' = z."""
    system = np.zeros((3, 3))
    system[:2, :2] = np.array([[0.0, 1.0], [-stiffness, -damping]]) / tau
    system[1, 2] = 1.0 / tau
    transition = _expm(system * step)
    return transition[:2, :2], transition[:2, 2]


def _simulate_uniform(transition, input_gain, initial, inputs) -> np.ndarray:
    """States of s_{k+1} = A s_k + b u_k, s_0 = ``initial``, for every input column at once.

    A scan by doubling (Hillis and Steele): with e_0 = s_0 and e_k = b u_{k-1}, s_k is
    sum_i A^i e_{k-i}, and after the passes with offsets 1, 2, 4, ... each entry holds the
    sum over the last 2^p terms: log2(N) vectorised products instead of N small ones in a
    Python loop (or scipy.signal.lfilter, whose import alone took ~0.9 s of a fresh process).
    Returns shape (N + 1, 2, columns).
    """
    n_steps = inputs.shape[0]
    # (state component, time, column): each pass is then one (2, 2) @ (2, N * columns)
    # product, not N stacked 2 x 2 ones
    states = np.empty((2, n_steps + 1, inputs.shape[1]))
    states[:, 0] = initial
    states[:, 1:] = input_gain[:, None, None] * inputs[None]
    offset, block = 1, transition
    while offset <= n_steps:
        earlier = states[:, :-offset].reshape(2, -1)
        # the right side is evaluated from the previous pass's values before assignment
        states[:, offset:] += (block @ earlier).reshape(2, n_steps + 1 - offset, -1)
        offset *= 2
        block = block @ block
    return states.transpose(1, 0, 2)



def leading_shape(weights: np.ndarray, start: np.ndarray, goal: np.ndarray) -> tuple:
    """The leading (batch) shape that a movement's ``weights`` (..., d, n), ``start`` and
    ``goal`` (..., d or 4) broadcast to; one line naming the three shapes otherwise."""
    try:
        return np.broadcast_shapes(weights.shape[:-2], start.shape[:-1], goal.shape[:-1])
    except ValueError:
        raise TdmpError(f"weights {weights.shape}, start {start.shape} and goal "
                        f"{goal.shape} have leading dimensions that do not broadcast"
                        ) from None


class DMP(Parameterised):
    """A discrete Dynamic Movement Primitive (eqs. 1-2), batched over movements.

    Parameters
    ----------
    n_basis : int
        Number of Gaussian basis functions of the forcing term.
    stiffness : float
        Spring constant K.
    damping : float, optional
        Damper D; default ``2 * sqrt(stiffness)`` (critically damped).
    alpha : float
        Decay rate of the canonical system; the phase falls to exp(-alpha) at t = tau.
    tau : float, optional
        Temporal scaling in seconds. Default: the duration of the times passed to
        :meth:`imitate` or :meth:`rollout`, so that a movement always spans its sample times.
    goal_scaling : bool
        Multiply the forcing term by (g - y0) (Ijspeert et al. 2013). Off by default.
    substeps : int
        Integration sub-intervals per sample interval (the forcing is held at each one's
        midpoint). 1 is accurate to well below 1e-3 of the path for 100 or more samples.
    regularisation : float
        Ridge term of the imitation least squares, relative to the mean diagonal of the
        normal equations; keeps badly covered basis functions from taking huge weights.

    Examples
    --------
    >>> import numpy as np, tdmp
    >>> t = np.linspace(0.0, 1.0, 101)
    >>> demo = np.stack([t, np.sin(np.pi * t)], axis=1)
    >>> dmp = tdmp.DMP(n_basis=20)
    >>> w = dmp.imitate(t, demo)                       # (2, 20)
    >>> y = dmp.rollout(w, demo[0], demo[-1], t)       # (101, 2)
    >>> bool(np.abs(y - demo).max() < 1e-2)
    True
    """

    #: Old (US) spelling still accepted, with a FutureWarning.
    renamed = {"regularization": "regularisation"}

    def __init__(self, n_basis: int = 25, *, stiffness: float = 100.0,
                 damping: float | None = None, alpha: float = 4.0, tau: float | None = None,
                 goal_scaling: bool = False, substeps: int = 1,
                 regularisation: float = 1e-9):
        self.n_basis = check_positive(n_basis, "DMP n_basis", integer=True)
        self.stiffness = check_positive(stiffness, "DMP stiffness")
        # None (critical damping) is kept as given, so that set_params(stiffness=...) keeps
        # the system critically damped; resolved_damping gives the value.
        self.damping = (None if damping is None
                        else check_positive(damping, "DMP damping", allow_zero=True))
        self.alpha = check_positive(alpha, "DMP alpha")
        self.tau = None if tau is None else check_positive(tau, "DMP tau")
        if not isinstance(goal_scaling, (bool, np.bool_)):
            raise TdmpError(f"DMP goal_scaling: expected True or False, got {goal_scaling!r}")
        self.goal_scaling = bool(goal_scaling)
        self.substeps = check_positive(substeps, "DMP substeps", integer=True)
        self.regularisation = check_positive(regularisation, "DMP regularisation",
                                             allow_zero=True)
        self.centers = np.exp(-self.alpha * np.linspace(0.0, 1.0, self.n_basis))
        if self.n_basis > 1:
            widths = 1.0 / np.diff(self.centers) ** 2
            self.widths = np.append(widths, widths[-1])
        else:
            self.widths = np.ones(1)
        self._maps: dict[bytes, RolloutMap] = {}
        self._imitation: dict[bytes, np.ndarray] = {}
        self._arrival: dict[bytes, np.ndarray] = {}

    # ------------------------------------------------------------------ settings
    @property
    def resolved_damping(self) -> float:
        """D: ``damping``, or 2 sqrt(K) (critical damping) when it is None."""
        return (2.0 * float(np.sqrt(self.stiffness)) if self.damping is None
                else self.damping)

    def same_system(self, other: DMP) -> bool:
        """Whether ``other`` is the same dynamical system (critical damping given as None
        or as its value alike)."""
        mine, theirs = self.get_params(), other.get_params()
        mine["damping"], theirs["damping"] = self.resolved_damping, other.resolved_damping
        return mine == theirs

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"DMP({args})"

    # ------------------------------------------------------------------ phase and basis
    def phase(self, times) -> np.ndarray:
        """Canonical system x(t) = exp(-alpha (t - t0) / tau) at ``times``."""
        times = as_times(times)
        tau = self.tau_for(times)
        return np.exp(-self.alpha * (times - times[0]) / tau)

    def forcing_basis(self, x) -> np.ndarray:
        """x * phi_i(x) / sum_j phi_j(x) for each phase value: shape (..., n_basis)."""
        x = as_float_array(x, "phase")[..., None]
        logits = -self.widths * (x - self.centers) ** 2
        # Normalised Gaussians as a softmax: no 0/0 where every phi underflows.
        logits -= logits.max(axis=-1, keepdims=True)
        phi = np.exp(logits)
        return x * phi / phi.sum(axis=-1, keepdims=True)

    def tau_for(self, times: np.ndarray) -> float:
        """The temporal scaling tau of a movement sampled at ``times``: ``tau`` when set,
        otherwise the movement's duration."""
        return self.tau if self.tau is not None else float(times[-1] - times[0])

    # ------------------------------------------------------------------ the affine map
    def rollout_map(self, times) -> RolloutMap:
        """The affine rollout map for these sample times (built once, then cached)."""
        if (type(times) is np.ndarray and times.dtype == np.float64 and times.ndim == 1
                and times.flags.c_contiguous):
            # a map is cached only for validated times: equal bytes need no second check
            # (this lookup is most of a single-query rollout's cost otherwise)
            cached = self._maps.get(times.tobytes())
            if cached is not None:
                return cached
        times = as_times(times)
        key = times.tobytes()
        cached = self._maps.get(key)
        if cached is None:
            try:
                with np.errstate(all="ignore"):   # checked: a map that is not finite fails
                    cached = self._build_map(times)
            except (np.linalg.LinAlgError, ValueError, FloatingPointError,
                    OverflowError) as exc:
                if isinstance(exc, TdmpError):
                    raise
                raise TdmpError(f"{self!r}: no rollout on these sample times "
                                f"({type(exc).__name__}); the settings are out of the range "
                                f"a DMP can be simulated in") from None
            if len(self._maps) > 32:
                self._maps.clear()
                self._imitation.clear()
                self._arrival.clear()
            self._maps[key] = cached
        return cached

    def _build_map(self, times: np.ndarray) -> RolloutMap:
        tau = self.tau_for(times)
        rel = times - times[0]
        n, sub = self.n_basis, self.substeps
        check_memory(8.0 * times.size * sub * (n + 2) * 8,
                     f"DMP(n_basis={n}, substeps={sub}) on {times.size} sample times")
        stiffness, damping = self.stiffness, self.resolved_damping
        steps = np.diff(rel) / sub
        # Midpoints of every sub-interval, in order, and the forcing inputs there.
        midpoints = (rel[:-1, None] + (np.arange(sub) + 0.5) * steps[:, None]).ravel()
        inputs = np.zeros((midpoints.size, n + 2))
        inputs[:, 1] = stiffness  # the goal enters as K * g
        inputs[:, 2:] = self.forcing_basis(np.exp(-self.alpha * midpoints / tau))
        # Columns of the state: response to unit start, unit goal, each unit weight.
        initial = np.zeros((2, n + 2))
        initial[0, 0] = 1.0
        if np.allclose(steps, steps[0], rtol=1e-12, atol=0.0):
            transition, input_gain = discretise(stiffness, damping, tau, float(steps[0]))
            states = _simulate_uniform(transition, input_gain, initial, inputs)[::sub]
        else:
            states = np.empty((midpoints.size + 1, 2, n + 2))
            states[0] = initial
            for row, step in enumerate(np.repeat(steps, sub)):
                transition, input_gain = discretise(stiffness, damping, tau, float(step))
                states[row + 1] = transition @ states[row] + np.outer(input_gain, inputs[row])
            states = states[::sub]
        position, scaled_velocity = states[:, 0], states[:, 1]
        forcing_now = np.zeros((times.size, n + 2))
        forcing_now[:, 1] = stiffness
        forcing_now[:, 2:] = self.forcing_basis(np.exp(-self.alpha * rel / tau))
        acceleration = (forcing_now - stiffness * position - damping * scaled_velocity) / (
            tau * tau)
        stacked = np.stack([position, scaled_velocity / tau, acceleration])
        # Column order of RolloutMap.matrix: weights first, then start, then goal.
        matrix = np.concatenate([stacked[:, :, 2:], stacked[:, :, :2]], axis=2)
        if not np.all(np.isfinite(matrix)):
            raise TdmpError(f"DMP: the rollout on these sample times is not finite (tau "
                            f"{tau:g} s against a time step of {float(np.min(np.diff(rel))):g} "
                            f"s and stiffness {stiffness:g}); give a larger tau")
        times = times.copy()
        for array in (matrix, times):
            array.setflags(write=False)  # shared by every caller of the cache
        return RolloutMap(times=times, tau=tau, matrix=matrix, goal_scaling=self.goal_scaling)

    def _imitation_matrix(self, rollout_map: RolloutMap) -> np.ndarray:
        key = rollout_map.times.tobytes()
        matrix = self._imitation.get(key)
        if matrix is None:
            try:
                matrix = np.linalg.solve(self._path_gram(rollout_map),
                                         rollout_map.basis[0].T)
            except np.linalg.LinAlgError:
                matrix = None
            if matrix is None or not np.all(np.isfinite(matrix)):
                raise TdmpError(f"DMP(n_basis={self.n_basis}, tau={rollout_map.tau:g}): the "
                                f"forcing basis is singular on these sample times, so no "
                                f"weights imitate a movement (a tau far below the time "
                                f"step, or regularisation=0 with more basis functions than "
                                f"samples)")
            self._imitation[key] = matrix
        return matrix

    def movement_arrays(self, weights, start, goal):
        """Validated float arrays of a batch of movements, and their broadcast leading
        shape: weights (..., d, n_basis), start and goal (..., d)."""
        weights = as_float_array(weights, "weights")
        if weights.ndim < 2 or weights.shape[-1] != self.n_basis:
            raise TdmpError(f"weights: expected shape (..., d, {self.n_basis}), "
                            f"got {weights.shape}")
        d = weights.shape[-2]
        start = as_float_array(start, "start")
        goal = as_float_array(goal, "goal")
        for name, value in (("start", start), ("goal", goal)):
            if value.ndim < 1 or value.shape[-1] != d:
                raise TdmpError(f"{name}: expected shape (..., {d}) to match weights "
                                f"{weights.shape}, got {value.shape}")
        return weights, start, goal, leading_shape(weights, start, goal)

    def _path_gram(self, rollout_map: RolloutMap) -> np.ndarray:
        """R^T R of the position basis R with the imitation's ridge (``regularisation``
        times its mean diagonal): the path metric of imitation and arrival."""
        basis = rollout_map.basis[0]
        normal = basis.T @ basis
        return normal + self.regularisation * np.trace(normal) / self.n_basis * np.eye(
            self.n_basis)

    def arrival_gain(self, rollout_map: RolloutMap) -> np.ndarray:
        """G^-1 A^T (A G^-1 A^T)^+, shape (n_basis, 2): the least change of the weights, in
        the path metric G = R^T R of the position basis R (regularised as in imitation),
        that changes the final position and velocity (rows A of the map) by a unit each."""
        key = rollout_map.times.tobytes()
        gain = self._arrival.get(key)
        if gain is None:
            rows = np.stack([rollout_map.basis[0][-1], rollout_map.basis[1][-1]])
            normal = self._path_gram(rollout_map)
            # solvable also with regularisation=0
            normal += 1e-12 * np.trace(normal) / self.n_basis * np.eye(self.n_basis)
            solved = np.linalg.solve(normal, rows.T)                  # G^-1 A^T
            gain = solved @ np.linalg.pinv(rows @ solved, rcond=1e-12)
            gain.setflags(write=False)
            self._arrival[key] = gain
        return gain

    # ------------------------------------------------------------------ public API
    def arrive(self, weights, start, goal, times) -> np.ndarray:
        """Weights whose movement ends exactly at ``goal`` and at rest.

        The rollout is affine in the weights, so the final position y_T and velocity v_T
        are linear in them (the last rows A of the rollout map); the correction is the
        least change of the movement's path (in the sense of sum_t |y_t - y'_t|^2) that
        makes y_T = g and v_T = 0 in every dimension. Where the weights already arrive it
        changes them only by rounding. Every generated movement of every method goes
        through it (:meth:`tdmp.regression.base.Generaliser.movement_parameters`): the arrival
        does not depend on the optimum a fit found, nor on the machine.

        With ``goal_scaling`` the forcing term is zero in a dimension where g = y0, and that
        dimension is left as it is. With ``n_basis`` = 1, both conditions cannot hold at once:
        the correction is then their least-squares compromise.

        Parameters
        ----------
        weights : array_like, shape (..., d, n_basis)
        start, goal : array_like, shape (..., d)
        times : array_like, shape (T,)

        Returns
        -------
        ndarray, shape of the broadcast weights
        """
        weights, start, goal, _ = self.movement_arrays(weights, start, goal)
        return self.arrive_arrays(weights, start, goal, self.rollout_map(times))

    def arrive_arrays(self, weights: np.ndarray, start: np.ndarray, goal: np.ndarray,
                       rollout_map: RolloutMap) -> np.ndarray:
        """:meth:`arrive` on validated float arrays (weights (..., d, n_basis), start and
        goal (..., d)) and the map of their times: what a caller that validated them
        once (a model's single-query ``generate``) calls."""
        # the final position and velocity only: the last rows of the map, not a rollout
        final = rollout_map.matrix[:2, -1]                              # (2, n_basis + 2)
        scaled = weights * (goal - start)[..., None] if self.goal_scaling else weights
        ends = (np.einsum("...dn,kn->...dk", scaled, final[:, :-2])
                + start[..., None] * final[:, -2] + goal[..., None] * final[:, -1])
        # errors (..., d, 2): what the final position and velocity miss
        errors = np.concatenate([goal[..., None] - ends[..., :1], -ends[..., 1:]], axis=-1)
        change = errors @ self.arrival_gain(rollout_map).T            # (..., d, n_basis)
        if self.goal_scaling:
            span = np.broadcast_to(goal - start, change.shape[:-1])
            usable = np.abs(span) > 1e-9 * max(1.0, float(np.max(np.abs(goal), initial=0.0)))
            change = np.where(usable[..., None], change / np.where(usable, span, 1.0)[..., None],
                              0.0)
        return weights + change

    def imitate(self, times, trajectories) -> np.ndarray:
        """Weights that reproduce demonstrations, by least squares on the rollout map.

        Start and goal are the first and last sample of each demonstration.

        Parameters
        ----------
        times : array_like, shape (T,)
            Strictly increasing sample times, shared by all demonstrations.
        trajectories : array_like, shape (T, d) or (M, T, d)
            Demonstrated positions.

        Returns
        -------
        ndarray, shape (d, n_basis) or (M, d, n_basis)
        """
        times = as_times(times)
        demos = as_float_array(trajectories, "trajectories", ndim=(2, 3))
        if demos.shape[-2] != times.size:
            raise TdmpError(f"trajectories: has {demos.shape[-2]} samples per demonstration "
                            f"(axis -2), but times has {times.size}")
        single = demos.ndim == 2
        demos = demos[None] if single else demos
        # Before the rollout map is built: the normal equations are n_basis x n_basis.
        check_memory(3.0 * self.n_basis * max(self.n_basis, times.size) * 8,
                     f"imitation with DMP(n_basis={self.n_basis})")
        rollout_map = self.rollout_map(times)
        start, goal = demos[:, 0, :], demos[:, -1, :]
        residual = (demos - start[:, None, :] * rollout_map.offset_start[0][:, None]
                    - goal[:, None, :] * rollout_map.offset_goal[0][:, None])
        weights = np.einsum("nt,mtd->mdn", self._imitation_matrix(rollout_map), residual)
        if self.goal_scaling:
            span = goal - start
            tiny = np.abs(span) < 1e-9 * max(1.0, float(np.abs(demos).max()))
            if np.any(tiny):
                m, j = (int(i) for i in np.argwhere(tiny)[0])
                raise TdmpError(f"trajectories: demonstration {m} has goal == start in "
                                f"dimension {j}, which goal_scaling=True cannot represent")
            weights /= span[:, :, None]
        return weights[0] if single else weights

    def rollout(self, weights, start, goal, times, *, derivatives: bool = False):
        """Roll out movements through the precomputed affine map.

        Parameters
        ----------
        weights : array_like, shape (..., d, n_basis)
        start, goal : array_like, shape (..., d)
            Leading dimensions broadcast against those of ``weights``.
        times : array_like, shape (T,)
        derivatives : bool
            Also return velocities and accelerations.

        Returns
        -------
        positions : ndarray, shape (..., T, d)
        velocities, accelerations : ndarray, shape (..., T, d)
            Only when ``derivatives`` is true.
        """
        weights, start, goal, lead = self.movement_arrays(weights, start, goal)
        d = weights.shape[-2]
        rollout_map = self.rollout_map(times)

        def flat(array, tail):
            return np.broadcast_to(array, lead + tail).reshape((-1,) + tail)

        w, y0, g = flat(weights, (d, self.n_basis)), flat(start, (d,)), flat(goal, (d,))
        orders = (0, 1, 2) if derivatives else (0,)
        out = [rollout_map.evaluate(w, y0, g, k).reshape(lead + (rollout_map.n_steps, d))
               for k in orders]
        return tuple(out) if derivatives else out[0]

    def rollout_casadi(self, weights, start, goal, times, order: int = 0):
        """Rollout as a CasADi expression of symbolic weights, start and goal.

        Built from the same :class:`RolloutMap` matrices as :meth:`rollout`.

        Parameters
        ----------
        weights : casadi SX/MX/DM, shape (d, n_basis)
        start, goal : casadi SX/MX/DM or array_like, shape (d, 1) or (d,)
        times : array_like, shape (T,)
        order : {0, 1, 2}
            Position, velocity or acceleration.

        Returns
        -------
        casadi expression, shape (T, d)
        """
        import casadi as ca

        if order not in (0, 1, 2):
            raise TdmpError(f"order: expected 0, 1 or 2, got {order!r}")
        if not isinstance(weights, (ca.SX, ca.MX, ca.DM)):
            weights = ca.DM(as_float_array(weights, "weights", ndim=2))
        if weights.shape[1] != self.n_basis:
            raise TdmpError(f"weights: expected shape (d, {self.n_basis}), got {weights.shape}")

        def column(value):
            if isinstance(value, (ca.SX, ca.MX, ca.DM)):
                return value.reshape((-1, 1)) if value.shape[1] != 1 else value
            return ca.DM(np.asarray(value, dtype=float).reshape(-1, 1))

        return self.rollout_map(times).evaluate_casadi(weights, column(start), column(goal),
                                                       order)
