"""A fitted model's movement for one query, executed online (:class:`tdmp.Executor`).

:meth:`tdmp.Generalizer.executor` gives a :class:`ModelExecutor`: the executor of the DMP
with the weights, start and goal that :meth:`tdmp.Generalizer.generate` rolls out for the
query (the regression's weights after :meth:`tdmp.DMP.arrive`), so that stepping it with
nothing changed reproduces ``generate``'s positions, velocities and accelerations. A new
query at any step brings that query's weights (arrived for its own start and goal) and its
goal, which the goal filter follows; the state goes on from where it is.

With model switching, the local model is chosen once, for the query the executor starts with
(by the model's default selection), and kept when the query changes: the movement has begun
to pass the obstacles the way that model's movements do, and a switch to another model
mid-movement would blend towards a movement on the other side (through the obstacle, at a
singular query). A new movement (a new executor) chooses again.
"""

from __future__ import annotations

import numpy as np

from ..online import Executor
from ..util.validation import TdmpError

__all__ = ["ModelExecutor"]


class ModelExecutor(Executor):
    """An :class:`tdmp.Executor` for a fitted model's movement at ``query``.

    Parameters
    ----------
    model : tdmp.Generalizer
        Fitted, not on a pose task.
    query : array_like, shape (k,) or (1, k)
    problem : tdmp.Problem, optional
        Supplies starts and goals (default: the problem the model was fitted on).
    goal_filter : float, None or "default"
        As :class:`tdmp.Executor`.

    Attributes
    ----------
    query : ndarray, shape (k,)
        The current query.
    model_index : int
        The local model that answers (0 for a single model), chosen for the first query.
    """

    def __init__(self, model, query, problem=None, *, goal_filter="default"):
        if model.is_pose:
            raise TdmpError(f"{type(model).__name__}.executor: a pose task's orientation "
                            f"runs on the quaternion DMP, which has no online executor; "
                            f"execute its position DMP and take orientations from generate")
        queries = self._one(model, query)
        self.model = model
        self.problem = model._problem_for(problem).position_problem
        targets, index = model._answer(queries, self.problem)
        self.model_index = int(index[0])
        weights, starts, goals = model.movement_parameters(self.problem, queries, targets)
        self.query = queries[0].copy()
        super().__init__(self.problem.dmp, weights[0], starts[0], goals[0],
                         self.problem.times, goal_filter=goal_filter)

    @staticmethod
    def _one(model, query) -> np.ndarray:
        queries = model._queries(query)
        if len(queries) != 1:
            raise TdmpError(f"executor: expected one query, got {len(queries)}")
        return queries

    def set_query(self, query) -> None:
        """A new query from now on: its weights (the chosen local model's prediction, after
        :meth:`tdmp.DMP.arrive` for the query's own start and goal) and its goal, through
        the goal filter."""
        queries = self._one(self.model, query)
        targets = self.model._local_targets(self.model_index, queries)
        weights, _, goals = self.model.movement_parameters(self.problem, queries, targets)
        self.query = queries[0].copy()
        self.set_weights(weights[0])
        self.set_goal(goals[0])

    def step(self, *, query=None, goal=None, weights=None, position=None, velocity=None):
        """As :meth:`tdmp.Executor.step`, and ``query`` (first) as :meth:`set_query`."""
        if query is not None:
            self.set_query(query)
        return super().step(goal=goal, weights=weights, position=position, velocity=velocity)
