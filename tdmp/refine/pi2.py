"""PI2, PI^BB and PI^BB-CMA: the sampling-based refinement, kept as the QP's comparison.

Every variant draws K noisy parameter vectors theta_k = theta + eps_k per update (the noise
held over the movement), rolls all K out in one batched product, weights them by
probabilities that fall off exponentially with their cost, and moves theta to the weighted
average. They differ in which cost and which exploration:

* **PI2** (Theodorou, Buchli and Schaal, JMLR 2010, Table 2): for every time step i the
  cost-to-go S_{i,k} = sum_{j >= i} r_{j,k},
  P_{i,k} = exp(-h (S_{i,k} - min_k S_i) / (max_k S_i - min_k S_i)) normalised over k,
  dtheta_i = sum_k P_{i,k} M_i eps_k with M_i = R^-1 g_i g_i' / (g_i' R^-1 g_i) (g_i the
  forcing-term basis at step i, R = I); the update averages dtheta_i over time with weights
  (N - i) psi_j(t_i). Isotropic exploration, decaying geometrically.
* **PI^BB** (Stulp and Sigaud, "Robot skill learning: from reinforcement learning to
  evolution strategies", Paladyn 2013): one cost per rollout (the sum over the movement),
  the same exponential weighting, reward-weighted averaging of the perturbed parameters.
  Isotropic exploration, decaying geometrically.
* **PI^BB-CMA** (Stulp and Sigaud, "Path integral policy improvement with covariance matrix
  adaptation", ICML 2012): PI^BB whose exploration is a full covariance per DMP dimension,
  updated by the same probabilities towards sum_k P_k eps_k eps_k' (eps_k measured from the
  current mean, for reused rollouts too),
  Sigma <- (1 - c) Sigma + c sum_k P_k eps_k eps_k', with its eigenvalues bounded from below
  (``min_exploration`` of the initial standard deviation) as Stulp and Sigaud bound them, so
  that exploration cannot collapse before the cost is low; no extra decay. PI2-CMA replaces
  Sigma outright (c = 1). With K = 10 samples in a 10- to 25-dimensional space per DMP
  dimension that estimate has rank <= K and, under h = 10, an effective sample size of about
  three, so it can collapse exploration early; the learning rate c (``covariance_rate``) is
  CMA-ES's answer to the same problem (the rank-mu update's c_mu; Hansen, "The CMA evolution
  strategy: a tutorial", 2016). Measured (100 updates, reuse 5, ten generated problems,
  ``docs/refinement.md``): mean cost above the QP's 0.043 with c = 1, 0.032 with 0.5, 0.018
  with 0.2 (the default), 0.022 with 0.1; on a via-point task from a bad start (four seeds,
  the QP's optimum 4.50) c = 1 ends at 4.82-5.45, 0.2 at 4.54-4.66, 0.1 at 4.51.

Settings as the papers recommend: K = 10 rollouts per update and h = 10 (the eliteness of
Stulp and Sigaud; Theodorou et al. use the same h), the initial exploration from the
problem's own scale (a fraction of the demonstrations' RMS weight spread per coordinate, the
unit the QP's trust region uses). ``reuse`` keeps the best rollouts of the previous update in
the next weighting, Theodorou et al.'s reuse of earlier rollouts by importance sampling (their
costs are exact here: the cost is deterministic, so no re-evaluation is needed). The default,
the 5 best, lowered the mean cost above the QP's on the generated problems for every variant
(PI^BB 0.018 -> 0.012, PI2 0.061 -> 0.050, PI^BB-CMA 0.055 -> 0.018).

The refinement returns the best parameters it evaluated (best so far over the noise-free and
every noisy rollout): a feasible movement beats an infeasible one, lower cost among feasible
ones, larger clearance among infeasible ones. It therefore never returns something worse
than it started from, and its learning curve (``history``) is that of the best so far.

All variants minimise the refinement cost r of :mod:`tdmp.refine.demo_cost` (the QP's cost,
with its arrival term) with the clearance constraint as a penalty,
``penalty * max(0, clearance - d_t)^2`` per sample, in units of the mean path length.
"""

from __future__ import annotations

import time

import numpy as np

from ..util.validation import TdmpError, check_memory
from .demo_cost import (
    CostNormalisation,
    DemoCost,
    RefinementResult,
    Refiner,
)
from .pi2_settings import DEFAULT_DECAY, DEFAULTS, PI2Settings

__all__ = ["PI2"]



class PI2(Refiner):
    """Sampling-based refinement of one demonstration's DMP weights (module docstring).

    Parameters
    ----------
    n_updates : int
    n_rollouts : int
        K, noisy rollouts per update.
    exploration : float
        Initial noise standard deviation, in units of the demonstrations' RMS weight spread
        per coordinate.
    decay : float, optional
        Factor applied to the exploration after every update (default
        :data:`DEFAULT_DECAY` of the variant).
    h : float
        Sharpness of the probability weighting.
    variant : {"pi2", "pibb", "pibb-cma"}
    reuse : int
        Best rollouts of the previous update weighted again with the next update's K.
    min_exploration : float
        PI^BB-CMA only: lower bound on the standard deviation along any direction, as a
        fraction of the initial one.
    covariance_rate : float
        PI^BB-CMA only: learning rate c of the covariance update, in (0, 1].
    beta : float
        Task-cost weight in [0, 1] (as for :class:`tdmp.QPRefinement`).
    pull : float
        Weight of eq. 28's pull towards a ``pull_target``.
    penalty : float
        Weight of the squared clearance violation per sample (relative to the path length).
    safety_margin : float
        Extra clearance the penalty asks for, as a fraction of the mean path length.
    end_weight, end_velocity_weight : float
        The arrival term's weights (:mod:`tdmp.refine.demo_cost`).
    random_state : int
        Seeds every :meth:`refine` call afresh (with the demonstration's index), so the same
        refiner gives the same answer twice and in any order of demonstrations (default 0:
        deterministic; each value draws other noise).

    Notes
    -----
    The settings are checked in one place, :class:`tdmp.refine.pi2_settings.PI2Settings`,
    which also groups them by what they control; ``.settings`` returns them as one.
    """

    settings_class = PI2Settings

    def __init__(self, *, n_updates: int = DEFAULTS.n_updates,
                 n_rollouts: int = DEFAULTS.n_rollouts, exploration: float = DEFAULTS.exploration,
                 decay: float | None = DEFAULTS.decay, h: float = DEFAULTS.h,
                 variant: str = DEFAULTS.variant, reuse: int = DEFAULTS.reuse,
                 min_exploration: float = DEFAULTS.min_exploration,
                 covariance_rate: float = DEFAULTS.covariance_rate, beta: float = DEFAULTS.beta,
                 pull: float = DEFAULTS.pull, penalty: float = DEFAULTS.penalty,
                 safety_margin: float = DEFAULTS.safety_margin,
                 end_weight: float = DEFAULTS.end_weight,
                 end_velocity_weight: float = DEFAULTS.end_velocity_weight,
                 random_state: int = DEFAULTS.random_state):
        self.store_settings(locals())

    @property
    def method(self) -> str:
        return self.variant

    def _step_costs(self, cost: DemoCost, weights: np.ndarray, clearance: float):
        """Per-sample costs (K, T) with the penalty, and the evaluation they came from."""
        values = cost.evaluate(weights, floor=clearance)   # charged below it only
        steps = values["steps"] + values["regulariser"][:, None] / values["steps"].shape[1]
        if len(cost.rows) and self.penalty > 0:
            length = cost.normalisation.length
            violation = np.maximum(clearance - values["distances"], 0.0) / length
            steps = steps + self.penalty * np.sum(violation**2, axis=1)
        return steps, values

    def refine(self, problem, index: int, normalisation: CostNormalisation | None = None,
               pull_target=None, initial=None) -> RefinementResult:
        """Run ``n_updates`` updates on demonstration ``index`` (see the module docstring)."""
        started = time.perf_counter()
        cost = self.cost(problem, index, normalisation, pull_target)   # validates index
        # Each update rolls out K + 1 movements (and their derivatives and distances) at once.
        check_memory(12.0 * 8 * (self.n_rollouts + self.reuse + 1) * problem.times.size
                     * max(problem.demos.dim, 2) * max(1, len(cost.rows))
                     * max(1, cost.rows.radii.size),
                     f"{self.variant} with {self.n_rollouts} rollouts per update")
        rng = np.random.default_rng([self.random_state, int(index)])
        norm = cost.normalisation
        d, n_basis = cost.shape
        clearance = problem.task.clearance + self.safety_margin * norm.length
        theta = cost.demo_weights if initial is None else cost.starting_weights(initial)
        theta = theta.copy()
        std0 = self.exploration * np.sqrt(norm.weight_spread / (d * n_basis))
        exploration = _Exploration(self.variant, d, n_basis, std0,
                                   self.decay if self.decay is not None
                                   else DEFAULT_DECAY[self.variant],
                                   self.min_exploration, self.covariance_rate)
        per_step = _PerStepUpdate(problem) if self.variant == "pi2" else None
        best = _BestSoFar(problem.task.clearance)
        reused = None  # (parameters, per-sample costs) of the previous update's best
        rollouts, history, initial_values = 0, [], None
        for _ in range(self.n_updates):
            eps = exploration.sample(rng, self.n_rollouts)
            # The noise-free movement rides along in the same batch as the K noisy ones.
            batch = np.concatenate([theta[None], theta[None] + eps])
            with np.errstate(over="ignore", invalid="ignore"):   # checked just below
                steps, values = self._step_costs(cost, batch, clearance)
            rollouts += len(batch)
            if initial_values is None:
                initial_values = (float(values["cost"][0]), float(values["min_clearance"][0]))
            if not np.all(np.isfinite(steps)):
                raise TdmpError(f"{self.variant} on demonstration {index}: rollout costs are "
                                f"not finite (diverged); lower the exploration")
            best.offer(batch, values["cost"], values["min_clearance"])
            pool_params, pool_steps = batch[1:], steps[1:]
            if reused is not None:
                pool_params = np.concatenate([pool_params, reused[0]])
                pool_steps = np.concatenate([pool_steps, reused[1]])
            pool_eps = pool_params - theta
            if per_step is not None:
                theta = theta + per_step(self._probabilities, pool_steps, pool_eps)
            else:
                probabilities = self._probabilities(pool_steps.sum(axis=1)[None, :])[0]
                exploration.adapt(probabilities, pool_eps)
                theta = theta + np.tensordot(probabilities, pool_eps, axes=1)
            exploration.decay()
            if self.reuse:
                order = np.argsort(pool_steps.sum(axis=1), kind="stable")[:self.reuse]
                reused = (pool_params[order], pool_steps[order])
            history.append((rollouts, best.cost, best.min_clearance,
                            time.perf_counter() - started))
        # The last update's mean has not been rolled out yet.
        _, values = self._step_costs(cost, theta[None], clearance)
        rollouts += 1
        best.offer(theta[None], values["cost"], values["min_clearance"])
        history.append((rollouts, best.cost, best.min_clearance, time.perf_counter() - started))
        # the whole movement's: between samples too (an arm's swept motion included); the
        # rollouts' values above the clearance were lower bounds only
        min_clearance = cost.movement_clearance(best.weights)
        return RefinementResult(
            weights=best.weights, cost=best.cost, min_clearance=min_clearance,
            feasible=min_clearance >= problem.task.clearance, rollouts=rollouts,
            seconds=time.perf_counter() - started, iterations=self.n_updates,
            status="updates done", initial_cost=initial_values[0],
            initial_min_clearance=initial_values[1], history=history)

    def _probabilities(self, costs: np.ndarray) -> np.ndarray:
        """exp(-h (S - min S) / (max S - min S)) normalised over the last axis."""
        low = costs.min(axis=-1, keepdims=True)
        span = costs.max(axis=-1, keepdims=True) - low
        scaled = np.where(span > 0, (costs - low) / np.where(span > 0, span, 1.0), 0.0)
        weights = np.exp(-self.h * scaled)
        return weights / weights.sum(axis=-1, keepdims=True)


class _Exploration:
    """The sampling distribution's spread: isotropic (PI2, PI^BB) or adapted (PI^BB-CMA)."""

    def __init__(self, variant: str, d: int, n_basis: int, std0: float, decay: float,
                 min_exploration: float, covariance_rate: float):
        self.adaptive = variant == "pibb-cma"
        self.shape = (d, n_basis)
        self.std = std0
        self.rate = decay
        self.covariance_rate = covariance_rate
        if self.adaptive:
            with np.errstate(over="ignore"):
                variance = np.float64(std0) ** 2
            if not np.isfinite(variance):
                raise TdmpError(f"pibb-cma: an exploration of standard deviation {std0:.3g} "
                                f"overflows its covariance; lower the exploration")
            self.floor = (min_exploration * std0) ** 2
            # One covariance per DMP dimension (Stulp and Sigaud 2012: per degree of
            # freedom).
            self.covariance = np.repeat((variance * np.eye(n_basis))[None], d, axis=0)
            self.factor = np.sqrt(self.covariance)

    def sample(self, rng, k: int) -> np.ndarray:
        """eps, shape (k, d, n_basis)."""
        z = rng.standard_normal((k,) + self.shape)
        if not self.adaptive:
            return z * self.std
        return np.einsum("dij,kdj->kdi", self.factor, z)

    def adapt(self, probabilities: np.ndarray, eps: np.ndarray) -> None:
        """PI^BB-CMA: Sigma_d <- (1 - c) Sigma_d + c sum_k P_k eps_kd eps_kd', eigenvalues
        bounded below (the bound decays with an explicit ``decay``, as the covariance does)."""
        if not self.adaptive:
            return
        c = self.covariance_rate
        covariance = (1.0 - c) * self.covariance + c * np.einsum(
            "k,kdi,kdj->dij", probabilities, eps, eps)
        values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.transpose(0, 2, 1)))
        values = np.maximum(values, self.floor)
        self.covariance = np.einsum("dij,dj,dkj->dik", vectors, values, vectors)
        self.factor = vectors * np.sqrt(values)[:, None, :]

    def decay(self) -> None:
        self.std *= self.rate
        if self.adaptive and self.rate != 1.0:
            self.covariance = self.covariance * self.rate**2
            self.factor = self.factor * self.rate
            self.floor = self.floor * self.rate**2


class _PerStepUpdate:
    """PI2's time-resolved update (Theodorou et al. 2010, Table 2, steps 3-6)."""

    def __init__(self, problem):
        dmp, times = problem.dmp, problem.times
        x = dmp.phase(times)
        g = dmp.forcing_basis(x)                                   # (T, n): g_i per step
        # psi_j(t_i) of Theodorou et al. is read here as the normalised activation (the
        # forcing basis without its phase factor), so that late basis functions still weigh.
        psi = g / np.maximum(x[:, None], 1e-300)
        self.projection = np.einsum("ti,tj->tij", g, g) / np.maximum(
            np.sum(g * g, axis=1), 1e-300)[:, None, None]          # M_i for R = I
        n_t = times.size
        weights = (n_t - np.arange(n_t))[:, None] * psi           # (N - i) psi_j(t_i)
        self.time_weights = weights / weights.sum(axis=0, keepdims=True)

    def __call__(self, probabilities_of, steps: np.ndarray, eps: np.ndarray) -> np.ndarray:
        """dtheta from per-sample costs (K, T) and noise (K, d, n)."""
        k, d, n_basis = eps.shape
        to_go = np.cumsum(steps[:, ::-1], axis=1)[:, ::-1].T          # (T, K)
        probabilities = probabilities_of(to_go)                         # (T, K)
        # dtheta_i = M_i sum_k P_ik eps_k, for every DMP dimension.
        weighted = (probabilities @ eps.reshape(k, -1)).reshape(-1, d, n_basis)
        per_step = weighted @ self.projection.transpose(0, 2, 1)      # M_i is symmetric
        return np.sum(self.time_weights[:, None, :] * per_step, axis=0)


class _BestSoFar:
    """The best parameters evaluated: feasible first, then cost; else the largest clearance."""

    def __init__(self, clearance: float):
        self.clearance = clearance
        self.weights, self.cost, self.min_clearance = None, np.inf, -np.inf

    def _key(self, cost: float, min_clearance: float) -> tuple:
        if min_clearance >= self.clearance:
            return (0, cost)
        return (1, -min_clearance)

    def offer(self, weights: np.ndarray, costs: np.ndarray, clearances: np.ndarray) -> None:
        keys = [self._key(c, m) for c, m in zip(costs, clearances)]
        i = min(range(len(keys)), key=keys.__getitem__)
        if self.weights is None or keys[i] < self._key(self.cost, self.min_clearance):
            self.weights = weights[i].copy()
            self.cost, self.min_clearance = float(costs[i]), float(clearances[i])
