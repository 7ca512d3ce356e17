"""PI2 and PI^BB: the sampling-based refinement the paper uses, kept as the QP's comparison.

PI2 follows Theodorou, Buchli and Schaal (JMLR 2010, Table 2): each update draws K noisy
parameter vectors theta + eps_k (the noise held over the movement), rolls all K out in one
batched product, and for every time step i

* S_{i,k} = sum_{j >= i} r_{j,k}: the cost-to-go of rollout k from step i;
* P_{i,k} = exp(-h (S_{i,k} - min_k S_i) / (max_k S_i - min_k S_i)), normalised over k;
* dtheta_i = sum_k P_{i,k} M_i eps_k, M_i = R^-1 g_i g_i' / (g_i' R^-1 g_i) with g_i the
  forcing-term basis at step i (R = I: the projection onto g_i);

then averages over time per basis function j with weights (N - i) psi_j(t_i) and adds the
result to theta. Exploration decays geometrically. PI^BB (Stulp and Sigaud 2013) uses one cost
per rollout and reward-weighted averaging of the perturbed parameters.

Both minimise the refinement cost r of :mod:`tdmp.refinement_cost` (the QP's cost) with the
clearance constraint as a penalty, ``penalty * max(0, clearance - d_t)^2`` per sample, in
units of the mean path length.
"""

from __future__ import annotations

import time

import numpy as np

from .refinement_cost import CostNormalisation, DemoCost, RefinementResult, Refiner
from .validation import TdmpError, check_fraction, check_positive

__all__ = ["PI2"]

VARIANTS = ("pi2", "pibb")


class PI2(Refiner):
    """Policy improvement with path integrals, on one demonstration's DMP weights.

    Parameters
    ----------
    n_updates : int
    n_rollouts : int
        K, noisy rollouts per update.
    exploration : float
        Initial noise standard deviation, in units of the demonstrations' RMS weight spread
        per coordinate.
    decay : float
        Factor applied to the exploration after every update.
    h : float
        Sharpness of the probability weighting (10 in Theodorou et al.).
    variant : {"pi2", "pibb"}
    beta : float
        Task-cost weight in [0, 1] (as for :class:`tdmp.QPRefinement`).
    pull : float
        Weight of eq. 28's pull towards a ``pull_target``.
    penalty : float
        Weight of the squared clearance violation per sample (relative to the path length).
    safety_margin : float
        Extra clearance the penalty asks for, as a fraction of the mean path length.
    seed : int, optional
    """

    def __init__(self, *, n_updates: int = 100, n_rollouts: int = 10, exploration: float = 0.5,
                 decay: float = 0.97, h: float = 10.0, variant: str = "pi2", beta: float = 0.5,
                 pull: float = 0.0, penalty: float = 1e3, safety_margin: float = 1e-3,
                 seed: int | None = None):
        self.n_updates = check_positive(n_updates, "PI2 n_updates", integer=True)
        self.n_rollouts = check_positive(n_rollouts, "PI2 n_rollouts", integer=True)
        if self.n_rollouts < 2:
            raise TdmpError("PI2 n_rollouts: need at least 2 rollouts per update")
        self.exploration = check_positive(exploration, "PI2 exploration")
        self.decay = check_positive(decay, "PI2 decay")
        if self.decay > 1.0:
            raise TdmpError(f"PI2 decay: must be in (0, 1], got {decay}")
        self.h = check_positive(h, "PI2 h")
        if variant not in VARIANTS:
            raise TdmpError(f"PI2 variant: expected one of {', '.join(VARIANTS)}, got "
                            f"{variant!r}")
        self.variant = variant
        self.beta = check_fraction(beta, "PI2 beta")
        self.pull = check_positive(pull, "PI2 pull", allow_zero=True)
        self.penalty = check_positive(penalty, "PI2 penalty", allow_zero=True)
        self.safety_margin = check_positive(safety_margin, "PI2 safety_margin",
                                            allow_zero=True)
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    @property
    def method(self) -> str:
        return self.variant

    def get_params(self) -> dict:
        return {"n_updates": self.n_updates, "n_rollouts": self.n_rollouts,
                "exploration": self.exploration, "decay": self.decay, "h": self.h,
                "variant": self.variant, "beta": self.beta, "pull": self.pull,
                "penalty": self.penalty, "safety_margin": self.safety_margin,
                "seed": self.seed}

    def _step_costs(self, cost: DemoCost, weights: np.ndarray, clearance: float):
        """Per-sample costs (K, T) with the penalty, and the evaluation they came from."""
        values = cost.evaluate(weights)
        steps = values["steps"] + values["regulariser"][:, None] / values["steps"].shape[1]
        if cost.obstacles and self.penalty > 0:
            length = cost.normalisation.length
            violation = np.maximum(clearance - values["distances"], 0.0) / length
            steps = steps + self.penalty * np.sum(violation**2, axis=1)
        return steps, values

    def refine(self, problem, index: int, normalisation: CostNormalisation | None = None,
               pull_target=None, initial=None) -> RefinementResult:
        """Run ``n_updates`` updates on demonstration ``index`` (see the module docstring)."""
        started = time.perf_counter()
        cost = self.cost(problem, index, normalisation, pull_target)
        norm = cost.normalisation
        d, n_basis = cost.shape
        clearance = problem.task.clearance + self.safety_margin * norm.length
        theta = (cost.demo_weights if initial is None
                 else np.asarray(initial, dtype=float).reshape(cost.shape)).copy()
        dmp, times = problem.dmp, problem.times
        x = dmp.phase(times)
        g = dmp.forcing_basis(x)                                   # (T, n): g_i per step
        psi = g / np.maximum(x[:, None], 1e-300)                   # normalised activations
        projection = np.einsum("ti,tj->tij", g, g) / np.maximum(
            np.sum(g * g, axis=1), 1e-300)[:, None, None]          # M_i for R = I
        n_t = times.size
        time_weights = (n_t - np.arange(n_t))[:, None] * psi        # (N - i) psi_j(t_i)
        time_weights = time_weights / time_weights.sum(axis=0, keepdims=True)
        std = self.exploration * np.sqrt(norm.weight_spread / (d * n_basis))
        noise_floor = 1e-12

        rollouts, history = 0, []
        for _ in range(self.n_updates):
            eps = self.rng.standard_normal((self.n_rollouts, d, n_basis)) * std
            # The noise-free movement (the learning curve's point for theta) rides along
            # in the same batch as the K noisy ones.
            with np.errstate(over="ignore", invalid="ignore"):   # checked just below
                steps, values = self._step_costs(
                    cost, np.concatenate([theta[None], theta[None] + eps]), clearance)
            history.append((rollouts + 1, float(values["cost"][0]),
                            float(values["min_clearance"][0])))
            steps = steps[1:]
            rollouts += self.n_rollouts + 1
            if not np.all(np.isfinite(steps)):
                raise TdmpError(f"PI2 on demonstration {index}: rollout costs are not finite "
                                f"(diverged); lower the exploration")
            if self.variant == "pibb":
                total = steps.sum(axis=1)
                weights = self._probabilities(total[None, :])[0]
                theta = theta + np.tensordot(weights, eps, axes=1)
            else:
                to_go = np.cumsum(steps[:, ::-1], axis=1)[:, ::-1].T   # (T, K)
                probabilities = self._probabilities(to_go)               # (T, K)
                # dtheta_i = M_i sum_k P_ik eps_k, for every DMP dimension.
                weighted = (probabilities @ eps.reshape(len(eps), -1)).reshape(n_t, d, n_basis)
                per_step = weighted @ projection.transpose(0, 2, 1)   # M_i is symmetric
                theta = theta + np.sum(time_weights[:, None, :] * per_step, axis=0)
            std = max(std * self.decay, noise_floor)
        _, final = self._step_costs(cost, theta[None], clearance)
        rollouts += 1
        history.append((rollouts, float(final["cost"][0]), float(final["min_clearance"][0])))
        min_clearance = float(final["min_clearance"][0])
        return RefinementResult(
            weights=theta, cost=float(final["cost"][0]), min_clearance=min_clearance,
            feasible=min_clearance >= problem.task.clearance, rollouts=rollouts,
            seconds=time.perf_counter() - started, iterations=self.n_updates,
            status="updates done", history=history)

    def _probabilities(self, costs: np.ndarray) -> np.ndarray:
        """exp(-h (S - min S) / (max S - min S)) normalised over the last axis."""
        low = costs.min(axis=-1, keepdims=True)
        span = costs.max(axis=-1, keepdims=True) - low
        scaled = np.where(span > 0, (costs - low) / np.where(span > 0, span, 1.0), 0.0)
        weights = np.exp(-self.h * scaled)
        return weights / weights.sum(axis=-1, keepdims=True)
