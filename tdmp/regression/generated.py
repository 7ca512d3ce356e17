"""What a generaliser returns: predicted DMP parameters (:class:`Prediction`) and generated
movements with their clearances (:class:`Generated`)."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..util.io import write_npz

__all__ = ["Generated", "Prediction"]


class Prediction(NamedTuple):
    """What :meth:`Generaliser.predict` returns; unpacks as ``weights, goals = ...``.

    Attributes
    ----------
    weights : ndarray, shape (n, d, n_basis)
        The weights of the movement (:meth:`Generaliser.predict`: after :meth:`tdmp.DMP.arrive`;
        :meth:`Generaliser.regression_weights`: before it).
    goals : ndarray, shape (n, d), or None
        The regressed goals, or ``None`` when the task gives them.
    """

    weights: np.ndarray
    goals: np.ndarray | None


#: Marks a measurement of :class:`Generated` not taken yet.
_UNMEASURED = object()


class Generated:
    """Movements generated for a batch of queries (the contract's generated-trajectories file).

    The task-space paths, clearances and limit margins are measured on first access (then
    kept): a robot that executes the movement need not pay for the exact distances to every
    obstacle along it (most of a single-query ``generate`` otherwise, docs/benchmarks-history.md);
    the values are the same whenever they are read.

    Attributes
    ----------
    queries : ndarray, shape (n, k)
    times : ndarray, shape (T,)
    weights : ndarray, shape (n, d, n_basis)
        After :meth:`tdmp.DMP.arrive`. For a pose task (n, 6, n_basis): position rows,
        then orientation rows.
    starts, goals : ndarray, shape (n, d)
        For a pose task (n, 7): position, then quaternion (w, x, y, z).
    trajectories : ndarray, shape (n, T, d)
        In DMP space; for a pose task the poses (n, T, 7): position, then the unit
        quaternion (w, x, y, z).
    task_trajectories : ndarray, shape (n, T, 2 or 3)
        In task space (equal to ``trajectories`` without a ``task_space`` map; a pose
        task's positions).
    model_index : ndarray of int, shape (n,)
    min_clearance : ndarray, shape (n,)
        Smallest signed distance to any obstacle along the task-space path (with a serial
        arm: of any collision sphere; +inf: none).
    limit_margin : ndarray, shape (n,), or None
        Smallest distance (radians) inside the joint limits along the movement (negative:
        a limit crossed; +inf: no limits); ``None`` when the task has no joint limits.
    task_goal_error : ndarray, shape (n,), or None
        How far the task-space path ends from the task cost's ``task_goal(q)`` (with an
        arm: its tip); ``None`` when the task cost has no ``task_goal``. The paper's
        task-space goal is a term of the cost, traded against the others, not a
        constraint: this is what it left.
    """

    def __init__(self, *, queries, times, weights, starts, goals, trajectories, model_index,
                 task, task_trajectories=_UNMEASURED, min_clearance=_UNMEASURED,
                 limit_margin=_UNMEASURED, task_goal_error=_UNMEASURED):
        self.queries, self.times, self.weights = queries, times, weights
        self.starts, self.goals, self.trajectories = starts, goals, trajectories
        self.model_index = model_index
        # what the measurements are taken on: the DMP-space positions as generated (a pose
        # task's orientations are added to trajectories afterwards)
        self._task, self._positions = task, trajectories
        self._task_trajectories = task_trajectories
        self._min_clearance = min_clearance
        self._limit_margin = limit_margin
        self._task_goal_error = task_goal_error

    @property
    def task_trajectories(self) -> np.ndarray:
        if self._task_trajectories is _UNMEASURED:
            self._task_trajectories = self._task.to_task_space(self._positions)
        return self._task_trajectories

    @property
    def min_clearance(self) -> np.ndarray:
        if self._min_clearance is _UNMEASURED:
            self._min_clearance = self._task.min_clearance(self.queries, self._positions)
        return self._min_clearance

    @property
    def limit_margin(self) -> np.ndarray | None:
        if self._limit_margin is _UNMEASURED:
            task = self._task
            self._limit_margin = (task.limit_margin(self._positions).min(axis=1)
                                  if task.has_limits else None)
        return self._limit_margin

    @property
    def task_goal_error(self) -> np.ndarray | None:
        if self._task_goal_error is _UNMEASURED:
            self._task_goal_error = self._task.task_goal_error(self.queries, self._positions)
        return self._task_goal_error

    def __repr__(self) -> str:
        return (f"Generated({len(self.queries)} movement(s) of {self.times.size} samples, "
                f"{self.trajectories.shape[-1]}-D)")

    def save(self, path) -> Path:
        """Write the contract's generated-trajectories npz atomically."""
        return write_npz(path, queries=self.queries, times=self.times,
                         trajectories=np.ascontiguousarray(self.trajectories),
                         task_trajectories=np.ascontiguousarray(self.task_trajectories),
                         model_index=self.model_index, min_clearance=self.min_clearance,
                         weights=self.weights, starts=self.starts, goals=self.goals,
                         **({} if self.limit_margin is None
                            else {"limit_margin": self.limit_margin}),
                         **({} if self.task_goal_error is None
                            else {"task_goal_error": self.task_goal_error}))
