"""What the task NLP of :mod:`tdmp.task.nlp` is asked to solve (:class:`NLPSettings`: the
cost's weights and scales, the clearance, how predictions are lifted, IPOPT's budget and
options) and what one solve returns (:class:`NLPSolution`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..regression.rbf_casadi import OUTPUT_WEIGHTS
from ..util.validation import check_choice

__all__ = ["LIFT_MODES", "NLP_RIDGE", "NLPSettings", "NLPSolution", "ipopt_options"]

#: How the NLP lifts its predictions (``TaskOrientedRegression(lift=...)``).
LIFT_MODES = ("features", "weights", "none")
#: Tiny penalty on ||eta||^2 that keeps unused kernels' weights determined.
NLP_RIDGE = 1e-10


@dataclass
class NLPSolution:
    """What one IPOPT solve returned (only built for a successful solve)."""

    centers: np.ndarray          # normalised, (N, k)
    log_precisions: np.ndarray   # normalised, (N, k)
    eta: np.ndarray              # scaled, (N, p)
    lifted: np.ndarray           # (Q, N) features, (Q, p) scaled weights, or (0, p)
    objective: float
    stats: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class NLPSettings:
    """What the task-oriented NLP is besides its queries and its target space.

    Attributes
    ----------
    beta : float
        Weight of the task cost; alpha = 1 - beta weights imitation.
    cost_scales : dict
        Normalisers of the task cost terms (:meth:`tdmp.TaskCost.scales`).
    clearance : float
        Required signed distance in the NLP (the task's clearance plus a safety margin).
    optimise_kernels : bool
        Free the centers and spreads; otherwise they stay at their initial values.
    ridge : float
        Tiny penalty on ||eta||^2 that keeps unused kernels' weights determined.
    lift : {"weights", "features", "none"}
    kernel_anchor : (centers, log_precisions), optional
        Where ``kernel_proximity`` pulls the kernel parameters.
    kernel_proximity : float
    max_log_precision : float
        Upper bound of the (normalised) log-precisions: how sharp a kernel may become.
    imitation_scale : float
        Factor that turns the mean squared distance of the scaled coordinates into the
        relative imitation error (1 = as far from the demonstrations as their mean is).
    arrival : tdmp.problem.cost.Arrival, optional
        The arrival term added to each constrained query's task cost (default none).
    max_iterations : int
        IPOPT's iteration limit (``max_iter``).
    eta_from_data : {None, "least-squares", "average"}
        None (default): the output weights are variables. Otherwise they follow from the
        training targets and the kernels (:func:`tdmp.regression.rbf_casadi.casadi_output_weights`,
        eq. 9's least squares or eqs. 8-10's average), the variables are the kernels alone,
        and the imitation term is the leave-one-out error of eq. 14 (eq. 18 over theta =
        ({c_i, Sigma_i}, N) as the paper writes it).
    data_ridge : float
        The least squares' ridge (``RBFRegression(ridge=)``) where eta follows from the data.
    reach_task_goal : bool
        The regressed end configuration moved onto ``task_goal(q)`` before the rollout
        (:mod:`tdmp.problem.goal_reach`; in the NLP through each constrained query's
        ``reach``, its linearisation, while the grid check and ``generate`` take the exact
        reach).
    """

    beta: float
    cost_scales: dict
    clearance: float
    optimise_kernels: bool = True
    ridge: float = NLP_RIDGE
    lift: str = "weights"
    kernel_anchor: tuple | None = None
    kernel_proximity: float = 0.0
    max_log_precision: float = float(np.log(1e5))
    imitation_scale: float = 1.0
    arrival: object = None
    max_iterations: int = 500
    eta_from_data: str | None = None
    data_ridge: float = 1e-8
    reach_task_goal: bool = False

    def __post_init__(self):
        check_choice(self.lift, LIFT_MODES, "lift")
        if self.eta_from_data is not None:
            check_choice(self.eta_from_data, OUTPUT_WEIGHTS, "eta_from_data")


def ipopt_options(settings: NLPSettings) -> dict:
    """The options of the task NLP's IPOPT solver for ``settings``."""
    # METIS ordering: MUMPS' default ordering is several times slower on these KKT
    # systems (docs/benchmarks-history.md).
    ipopt = {"print_level": 0, "sb": "yes", "max_iter": int(settings.max_iterations),
             "tol": 1e-7, "acceptable_tol": 1e-5, "mu_strategy": "adaptive",
             "constr_viol_tol": 1e-7, "mumps_pivot_order": 5}
    if settings.reach_task_goal:
        # The start (LWR's model, its ends moved onto the targets) is feasible and near
        # the optimum; the reach leaves the end configuration's directions towards the
        # target weakly curved, and a cold start's barrier (from unit multipliers)
        # pushed the iterate far along them and back (docs/robots.md has the counts of
        # iterations with and without the warm start).
        ipopt["warm_start_init_point"] = "yes"
    options = {"print_time": False, "record_time": True}
    return options | {"ipopt": ipopt}
