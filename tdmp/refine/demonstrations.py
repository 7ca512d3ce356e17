"""Refine every demonstration of a problem (Algorithm 1, step 1) and write the result.

:func:`refine_demonstrations` runs a refiner (:class:`tdmp.QPRefinement` or
:class:`tdmp.PI2`) on each demonstration with shared cost scales and returns a
:class:`RefinedDemonstrations`, whose :meth:`~RefinedDemonstrations.save` writes the contract's
refined-demonstrations file.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..problem.demonstration_data import Demonstrations
from ..problem.feasibility import check_feasible, check_moving
from ..util.names import REFINERS
from ..util.params import check_setting_names
from ..util.progress import Progress
from ..util.validation import TdmpError, as_float_array, check_choice
from .demo_cost import cost_normalisation
from .pi2 import PI2
from .qp import QPRefinement

__all__ = ["REFINERS", "RefinedDemonstrations", "make_refiner", "refine_demonstrations"]



def make_refiner(method: str, *, random_state: int = 0, **settings):
    """A refiner by name (a key of :data:`REFINERS`); ``settings`` go to its constructor
    (unknown ones are an error); ``random_state`` seeds the sampling refiners, the QP
    ignores it.

    One name for one thing: ``"pi2"``, ``"pibb"`` and ``"pibb-cma"`` are the values of
    :class:`tdmp.PI2`'s ``variant`` (``make_refiner("pibb-cma")`` is
    ``PI2(variant="pibb-cma")``), so ``make_refiner("pi2", variant="pibb-cma")`` (the
    Python spelling, ``tdmp refine --method pi2 --param variant=pibb-cma`` on the command
    line) is the same refiner too; a variant that contradicts the method name is refused.
    """
    check_choice(method, tuple(REFINERS), "refinement method")
    if method == "qp":
        check_setting_names(QPRefinement, settings, method)
        return QPRefinement(**settings)
    check_setting_names(PI2, settings, method)
    variant = settings.pop("variant", method)
    if method != "pi2" and variant != method:
        other = "" if variant == "pi2" else f" (or 'pi2' with variant={variant!r})"
        raise TdmpError(f"{method}: is PI2(variant={method!r}), but variant={variant!r} "
                        f"was given too; for PI2(variant={variant!r}) use the method "
                        f"{variant!r}{other}")
    return PI2(**({"variant": variant, "random_state": random_state} | settings))


@dataclass
class RefinedDemonstrations:
    """Refined weights and movements of every demonstration.

    Attributes
    ----------
    demos : Demonstrations
        Queries, times and the refined movements (rollouts of ``weights`` from each
        demonstration's own start to its own goal).
    weights : ndarray, shape (M, d, n_basis)
    cost, min_clearance, seconds : ndarray, shape (M,)
    initial_cost : ndarray, shape (M,)
        The cost r of each demonstration before refinement (same cost as ``cost``).
    rollouts : ndarray of int, shape (M,)
    feasible : ndarray of bool, shape (M,)
    method : str
    results : list of RefinementResult
        Per demonstration, with the learning curve in ``history``.
    """

    demos: Demonstrations
    weights: np.ndarray
    cost: np.ndarray
    min_clearance: np.ndarray
    rollouts: np.ndarray
    seconds: np.ndarray
    feasible: np.ndarray
    method: str
    initial_cost: np.ndarray
    results: list = field(default_factory=list)

    def save(self, path):
        """The contract's refined-demonstrations npz (atomically)."""
        return self.demos.save(path, weights=self.weights, cost=self.cost,
                               initial_cost=self.initial_cost,
                               min_clearance=self.min_clearance,
                               rollouts=self.rollouts.astype(np.int64), seconds=self.seconds,
                               feasible=self.feasible, method=np.array(self.method))


def refine_demonstrations(problem, refiner, *, pull_targets=None,
                          progress: bool | Callable[[int, int], None] | None = False
                          ) -> RefinedDemonstrations:
    """Refine each demonstration of ``problem`` with ``refiner``.

    Parameters
    ----------
    problem : tdmp.Problem
    refiner : QPRefinement or PI2
    pull_targets : ndarray, shape (M, d, n_basis), optional
        Model predictions at the demonstrations' queries for eq. 28's pull.
    progress : bool or callable
        True: "refining n of M" on stderr (:class:`tdmp.util.progress.Progress`); a
        function: ``progress(done, total)`` after each demonstration; False or None
        (default): nothing.

    Notes
    -----
    For a pose task the positions are refined (the obstacles and the cost R act on them)
    and the orientations are kept: the result's weights are (M, 6, n_basis), the refined
    position rows then the imitated orientation rows, and its movements are poses. Pull
    targets may then have 6 rows (a pose model's prediction); the position rows pull.
    """
    from ..problem.definition import Problem
    from .demo_cost import Refiner

    if not isinstance(problem, Problem):
        raise TdmpError(f"refine_demonstrations: expected a tdmp.Problem, got "
                        f"{type(problem).__name__}")
    if not isinstance(refiner, Refiner):
        raise TdmpError(f"refine_demonstrations: expected a refiner (tdmp.QPRefinement, "
                        f"tdmp.PI2 or make_refiner(name)), got {type(refiner).__name__}")
    if not (progress is None or callable(progress) or isinstance(progress, (bool, np.bool_))):
        raise TdmpError(f"refine_demonstrations: progress must be True, False or a function "
                        f"(done, total), got {progress!r}")
    pose, problem = problem, problem.position_problem
    m = problem.demos.n_demos
    if pull_targets is not None:
        pull_targets = as_float_array(pull_targets, "refine_demonstrations pull_targets")
        if pose.is_pose and pull_targets.shape[1:2] == (6,):
            pull_targets = pull_targets[:, :3]
        shape = (m, problem.demos.dim, problem.dmp.n_basis)
        if pull_targets.shape != shape:
            raise TdmpError(f"refine_demonstrations pull_targets: expected shape {shape}, "
                            f"got {pull_targets.shape}")
    # the demonstrations' own queries: one line for a task no movement can keep there
    check_moving(problem, "refine_demonstrations")
    check_feasible(problem, problem.demos.queries, "refine_demonstrations")
    normalisation = cost_normalisation(problem)
    results = []
    report = Progress(isinstance(progress, (bool, np.bool_)) and bool(progress), "refinement")
    with report.counter(m, f"refining ({refiner.method})", "demo") as counter:
        for i in range(m):
            target = None if pull_targets is None else pull_targets[i]
            results.append(refiner.refine(problem, i, normalisation, pull_target=target))
            counter.update(note=f"cost {results[-1].initial_cost:.4g} -> "
                                f"{results[-1].cost:.4g}")
            if callable(progress):
                progress(i + 1, m)
    weights = np.stack([r.weights for r in results])
    demos = problem.demos
    movements = problem.dmp.rollout(weights, demos.trajectories[:, 0],
                                    demos.trajectories[:, -1], demos.times)
    if pose.is_pose:
        orientation = pose.orientation_weights()
        quaternions = pose.demos.trajectories[..., 3:]
        movements = np.concatenate([movements, pose.orientation_dmp.rollout(
            orientation, quaternions[:, 0], quaternions[:, -1], demos.times)], axis=2)
        weights = np.concatenate([weights, orientation], axis=1)
    refined = Demonstrations(demos.queries, np.ascontiguousarray(movements), demos.times,
                             source=f"{demos.source} refined by {refiner.method}")
    return RefinedDemonstrations(
        demos=refined, weights=weights, cost=np.array([r.cost for r in results]),
        min_clearance=np.array([r.min_clearance for r in results]),
        rollouts=np.array([r.rollouts for r in results], dtype=int),
        seconds=np.array([r.seconds for r in results]),
        feasible=np.array([r.feasible for r in results], dtype=bool), method=refiner.method,
        initial_cost=np.array([r.initial_cost for r in results]), results=results)

