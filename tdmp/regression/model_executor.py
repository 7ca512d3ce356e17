"""A fitted model's movement for one query, executed online (:class:`tdmp.Executor`).

:meth:`tdmp.Generaliser.executor` gives a :class:`ModelExecutor`: the executor of the DMP
with the weights, start and goal that :meth:`tdmp.Generaliser.generate` rolls out for the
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

import warnings

import numpy as np

from ..online import Executor, OrientationExecutor, State
from ..util.validation import ExtrapolationWarning, TdmpError, check_flag, outside_bounds

__all__ = ["ModelExecutor"]


class ModelExecutor(Executor):
    """An :class:`tdmp.Executor` for a fitted model's movement at ``query``.

    Parameters
    ----------
    model : tdmp.Generaliser
        Fitted; on a pose task the orientation steps beside the position
        (:attr:`orientation`).
    query : array_like, shape (k,) or (1, k)
    problem : tdmp.Problem, optional
        Supplies starts and goals (default: the problem the model was fitted on).
    goal_filter : float, None or "default"
        As :class:`tdmp.Executor`.
    strict : bool
        Refuse queries outside ``query_bounds`` (TdmpError), at the start and at every
        later query; otherwise they are executed with an :class:`tdmp.ExtrapolationWarning`,
        as :meth:`tdmp.Generaliser.generate` does.

    Explicit arguments of :meth:`step` win over a new query's: ``step(query=q, goal=g)``
    moves towards ``g``, ``step(query=q, weights=w)`` uses ``w``.

    Attributes
    ----------
    query : ndarray, shape (k,)
        The current query.
    model_index : int
        The local model that answers (0 for a single model), chosen for the first query.
    orientation : tdmp.online.OrientationExecutor or None
        A pose task's orientation movement (None otherwise).
    """

    def __init__(self, model, query, problem=None, *, goal_filter="default",
                 strict: bool = False):
        self.model = model
        self.strict = check_flag(strict, "executor strict")
        self.pose_problem = model.resolve_problem(problem)
        queries = self._one(query)
        self.problem = self.pose_problem.position_problem
        targets, index = model.predict_targets_and_models(queries, self.problem)
        self.model_index = int(index[0])
        weights, starts, goals = model.movement_parameters(self.problem, queries, targets)
        self.query = queries[0].copy()
        # the model's sample times: those generate rolls out on
        super().__init__(self.problem.dmp, weights[0], starts[0], goals[0], model.times_,
                         goal_filter=goal_filter)
        self.orientation = None
        if model.is_pose:
            weights, starts, goals = self._orientation_parameters(queries)
            self.orientation = OrientationExecutor(
                self.pose_problem.orientation_dmp, weights[0], starts[0], goals[0],
                model.times_, goal_filter=goal_filter)

    def _orientation_parameters(self, queries):
        """A pose task's orientation weights, starts and goals at ``queries``, as
        :meth:`tdmp.Generaliser.generate` makes them (after :meth:`tdmp.QuaternionDMP.arrive`)."""
        problem = self.pose_problem
        starts = problem.start_orientations(queries)
        goals = problem.goal_orientations(queries)
        weights = problem.orientation_dmp.arrive(self.model.orientation_.predict(queries),
                                                 starts, goals, self.model.times_)
        return weights, starts, goals

    def _one(self, query) -> np.ndarray:
        """One validated query (1, k), refused or warned about outside the query bounds."""
        queries = self.model.checked_queries(query)
        if len(queries) != 1:
            raise TdmpError(f"executor: expected one query, got {len(queries)}")
        _, outside = outside_bounds(queries, self.pose_problem.task.query_bounds)
        if outside and self.strict:
            raise TdmpError(f"executor: {outside}; refused with strict=True")
        if outside:
            warnings.warn(f"{outside}; executing it anyway (extrapolation)",
                          ExtrapolationWarning, stacklevel=3)
        return queries

    def set_query(self, query) -> None:
        """A new query from now on: its weights (the chosen local model's prediction, after
        :meth:`tdmp.DMP.arrive` for the query's own start and goal) and its goal, through
        the goal filter."""
        queries = self._one(query)
        targets = self.model.local_targets(self.model_index, queries)
        weights, _, goals = self.model.movement_parameters(self.problem, queries, targets)
        self.query = queries[0].copy()
        self.set_weights(weights[0])
        self.set_goal(goals[0])
        if self.orientation is not None:
            weights, _, goals = self._orientation_parameters(queries)
            self.orientation.set_weights(weights[0])
            self.orientation.set_goal(goals[0])

    @property
    def state(self) -> State:
        """As :attr:`tdmp.Executor.state`; for a pose task the pose (7,) (position, then
        quaternion), the linear and angular velocity (6,) and acceleration (6,)."""
        moved = super().state
        return moved if self.orientation is None else self._pose(moved,
                                                                 self.orientation.state)

    @staticmethod
    def _pose(moved: State, turned: State) -> State:
        return State(moved.time, *(np.concatenate([a, b]) for a, b in zip(moved[1:],
                                                                          turned[1:])))

    def step(self, *, query=None, goal=None, weights=None, position=None, velocity=None):
        """As :meth:`tdmp.Executor.step`, and ``query`` (first) as :meth:`set_query`.

        For a pose task ``goal``, ``weights``, ``position`` and ``velocity`` are the position
        part's (the orientation's through :attr:`orientation`, a
        :class:`tdmp.online.OrientationExecutor`), and the state returned is the pose's
        (:attr:`state`)."""
        if query is not None:
            self.set_query(query)
        moved = super().step(goal=goal, weights=weights, position=position, velocity=velocity)
        if self.orientation is None:
            return moved
        return self._pose(moved, self.orientation.step())
