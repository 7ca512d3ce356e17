"""Measures of how well a generaliser does: leave-one-out and held-out errors, clearance.

All trajectory errors are measured in task space (the plane of the obstacles), so joint-space
and planar problems compare alike.
"""

from __future__ import annotations

import numpy as np

from ..problem.definition import Problem
from .base import Generaliser, extrapolation_expected

__all__ = ["dtw_distances", "leave_one_out_rollouts", "max_deviation", "regression_metrics"]


def max_deviation(paths: np.ndarray, references: np.ndarray) -> np.ndarray:
    """Largest pointwise Euclidean distance between corresponding paths: shape (n,)."""
    return np.linalg.norm(np.asarray(paths) - np.asarray(references), axis=-1).max(axis=-1)


def dtw_distances(paths: np.ndarray, references: np.ndarray) -> np.ndarray:
    """DTW distance (dtaidistance) between corresponding (T, d) paths: shape (n,)."""
    from dtaidistance import dtw_ndim

    return np.array([dtw_ndim.distance_fast(np.ascontiguousarray(a, dtype=float),
                                            np.ascontiguousarray(b, dtype=float))
                     for a, b in zip(paths, references)])


def leave_one_out_rollouts(model: Generaliser, problem: Problem) -> np.ndarray:
    """Task-space rollouts of each training sample's leave-one-out prediction: (M, T, 2)."""
    weights, goals = model.split_targets(model.leave_one_out())
    demos = problem.demos
    starts = problem.starts(demos.queries)
    if goals is None:
        goals = problem.goals(demos.queries)
    return problem.task.to_task_space(problem.dmp.rollout(weights, starts, goals, demos.times))


def regression_metrics(model: Generaliser, problem: Problem, test_queries=None,
                       test_truth=None) -> dict:
    """Leave-one-out and held-out errors of a fitted model.

    Parameters
    ----------
    model : Generaliser
        Fitted on ``problem``.
    problem : Problem
    test_queries : array_like, shape (n, k), optional
    test_truth : array_like, shape (n, T, d), optional
        Ground-truth movements (in DMP space) at the test queries (poses for a pose task:
        the metrics measure their positions).

    Returns
    -------
    dict
        ``loo_weight_error`` (sum of squared LOO weight residuals over the weights' total
        variance, eq. 16 made relative), ``loo_weight_rms``, ``loo_max_deviation`` and
        ``loo_dtw`` (mean over samples, task space, eq. 17), and for the test queries
        ``test_max_deviation`` (mean), ``test_worst_deviation``, ``test_dtw``,
        ``test_min_clearance`` and ``test_collisions``.
    """
    # A pose task's metrics are its positions' (the regression's leave-one-out is the
    # position model's); the test movements are generated as poses.
    positions = problem.position_problem
    demos, task = positions.demos, positions.task
    targets = model.targets_from(positions.demo_weights(), demos.trajectories[:, -1])
    residual = model.leave_one_out() - targets
    spread = np.sum((targets - targets.mean(axis=0)) ** 2)
    demo_paths = task.to_task_space(demos.trajectories)
    loo_paths = leave_one_out_rollouts(model, positions)
    metrics = {
        "loo_weight_error": float(np.sum(residual**2) / max(spread, 1e-300)),
        "loo_weight_rms": float(np.sqrt(np.mean(residual**2))),
        "loo_max_deviation": float(np.mean(max_deviation(loo_paths, demo_paths))),
        "loo_dtw": float(np.mean(dtw_distances(loo_paths, demo_paths))),
    }
    if test_queries is not None:
        with extrapolation_expected():     # test queries may lie beyond the bounds
            generated = model.generate(test_queries, problem=problem)
        metrics["test_min_clearance"] = float(np.min(generated.min_clearance))
        metrics["test_collisions"] = int(np.sum(generated.min_clearance < 0))
        if test_truth is not None:
            truth = np.asarray(test_truth)
            truth = task.to_task_space(truth[..., :3] if problem.is_pose else truth)
            deviation = max_deviation(generated.task_trajectories, truth)
            metrics["test_max_deviation"] = float(np.mean(deviation))
            metrics["test_worst_deviation"] = float(np.max(deviation))
            metrics["test_dtw"] = float(np.mean(dtw_distances(generated.task_trajectories,
                                                              truth)))
    return metrics
