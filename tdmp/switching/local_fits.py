"""The local fits of one model-switching fit: each group's LWR and task model, fitted once.

EM scores the same groups of samples in several rounds, merge checks fit the union of two
groups, and the final models are often the last round's: :class:`LocalFits` keeps every fit
by its samples (and cell, and mode) for as long as one :class:`tdmp.ModelSwitching` fit runs,
and counts the fits run and reused per round (:meth:`LocalFits.new_round`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..problem.definition import Problem
from ..problem.demonstration_data import Demonstrations
from ..regression.rbf import RBFRegression
from ..task.regression import TaskOrientedRegression
from ..util.validation import TdmpError

__all__ = ["LocalFits", "round_stats"]


def round_stats(**extra) -> dict:
    """Zeroed counters of the task fits of one EM round (or of the final models)."""
    return dict.fromkeys(("fits", "reused", "nlp_solves", "qp_solves", "ipopt_iterations"),
                         0) | {"fit_seconds": 0.0} | extra


class LocalFits:
    """Each group's LWR and task model on one problem's refined targets, fitted once.

    Parameters
    ----------
    estimator : tdmp.ModelSwitching
        The fitted switching estimator: what its targets mean (``split_targets``).
    problem : Problem
        The problem fitted on.
    targets : ndarray, shape (M, p)
        The refined demonstrations' regression targets.
    local_settings : dict
        Every local :class:`tdmp.TaskOrientedRegression`'s settings.
    report : tdmp.util.progress.Progress
        Where the fits' progress lines go.
    """

    def __init__(self, estimator, problem: Problem, targets: np.ndarray, local_settings: dict,
                 report):
        self.estimator = estimator
        self.problem = problem
        self.targets = targets
        self.local_settings = local_settings
        self.report = report
        self.bounds = np.asarray(problem.task.query_bounds, dtype=float)
        self.stats = round_stats()
        self._fitted = {}

    def new_targets(self, targets: np.ndarray) -> None:
        """Refined again (``refine_in_loop``): every earlier fit is of other targets."""
        self.targets = targets
        self._fitted = {}

    def new_round(self, **extra) -> dict:
        """Zero the counters for a round of fits (extra counters ``extra``); returns them."""
        self.stats = round_stats(**extra)
        return self.stats

    def sub_problem(self, indices, bounds=None) -> Problem:
        """The problem of the samples ``indices``: their refined movements, over ``bounds``
        (default the task's query bounds)."""
        problem = self.problem
        demos = problem.demos
        weights, _ = self.estimator.split_targets(self.targets[indices])
        trajectories = demos.trajectories[indices]
        movements = problem.dmp.rollout(weights, trajectories[:, 0], trajectories[:, -1],
                                        demos.times)
        sub = Demonstrations(demos.queries[indices], np.ascontiguousarray(movements),
                             demos.times, source=f"{demos.source} (model samples)")
        task = problem.task
        if bounds is not None:
            task = dataclasses.replace(task, query_bounds=[tuple(b) for b in bounds])
        return Problem(problem.dmp, task, sub, warn=False)

    def lwr(self, indices, task_model=None) -> RBFRegression:
        """RBF-LWR on the samples ``indices`` over the whole domain.

        Where ``task_model`` (eq. 18 on the same samples) started from an LWR with the same
        settings over the same domain (a model alone's cell is the whole domain), that LWR
        (its ``lwr_``) is this one.
        """
        key = ("lwr", tuple(int(i) for i in indices))
        if key not in self._fitted:
            lwr = RBFRegression(n_kernels=None if len(indices) > 2 else 1)
            start = getattr(task_model, "lwr_", None)
            if (start is not None and start.get_params() == lwr.get_params()
                    and np.array_equal(np.asarray(task_model.problem_.task.query_bounds),
                                       self.bounds)):
                self._fitted[key] = start
            else:
                self._fitted[key] = lwr.fit(self.sub_problem(indices))
        return self._fitted[key]

    def loo_predictions(self, labels) -> np.ndarray:
        """Each sample's prediction by its own group's LWR without it (or its targets if it
        is alone or unsorted)."""
        predictions = self.targets.copy()
        for g in range(int(labels.max()) + 1):
            members = np.flatnonzero(labels == g)
            if members.size < 2:
                continue
            predictions[members] = self.lwr(members).leave_one_out()
        return predictions

    def task_model(self, members, cell, *, full: bool = False,
                   label: str = "task model") -> TaskOrientedRegression:
        """Eq. 18 on ``members`` over ``cell``, fitted once per (samples, cell, mode).

        ``full=False`` (the EM M-step, and every final model first): LWR's kernels fixed,
        the SCP of :class:`tdmp.task.fixed_kernel_scp.FixedKernelSCP` only, returned even if its
        cell's grid is not clean (``verified_`` says so): bounded time in every round.
        ``full=True``: the whole strategy of the local settings (IPOPT if need be), for a
        final model the domain-wide check found wanting. Raises TdmpError (remembered too:
        the same group fails the same way again). ``label`` names the fit in the progress
        lines: every line of a full fit, a line of an EM fit only after seconds of silence.
        """
        bounds = np.array(cell, dtype=float)
        # A cell that is a single point along a dimension cannot be a query domain.
        flat = bounds[:, 1] <= bounds[:, 0]
        span = self.bounds[:, 1] - self.bounds[:, 0]
        bounds[flat, 0] -= 1e-6 * span[flat]
        bounds[flat, 1] += 1e-6 * span[flat]
        key = (tuple(int(i) for i in members), bounds.tobytes(), full)
        stats = self.stats
        if key not in self._fitted:
            # Two samples leave leave-one-out nothing to choose: one kernel.
            options = ({"n_kernels": 1} | self.local_settings if len(members) < 3
                       else dict(self.local_settings))
            options["require_verified"] = False
            if not full and options.get("parameters", "weights") == "weights":
                # bounded time per round: the fixed-kernel SCP only (eq. 18 over the
                # kernels, parameters="kernels", is an IPOPT phase every time)
                options["optimise_kernels"] = False
            # the cells are checked on their grids; one network's certificate is not
            # model switching's (tdmp.task.certificate)
            model = TaskOrientedRegression(**({"certify": False} | options))
            # the one long fit of model switching (IPOPT) says everything it does
            model.report_to(self.report.nested(f"{label} ({len(members)} samples)",
                                               quiet=not full))
            try:
                self._fitted[key] = model.fit(self.sub_problem(members, bounds))
            except TdmpError as exc:
                self._fitted[key] = exc
            stats["fits"] += 1
            stats["fit_seconds"] += getattr(model, "fit_seconds_", 0.0)
            for name, count in model.solve_counts().items():
                stats[name] += count
        else:
            stats["reused"] += 1
        result = self._fitted[key]
        if isinstance(result, TdmpError):
            raise result
        return result
