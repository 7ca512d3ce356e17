"""A query whose rollout the task-oriented NLP (:mod:`tdmp.task.nlp`) and the fixed-kernel
SCP (:mod:`tdmp.task.strategy`) constrain: its samples and points between samples that carry
the clearance rows, its start and goal, its training target, and what the task cost
measures it against."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ConstrainedQuery"]


@dataclass
class ConstrainedQuery:
    """A query whose rollout the NLP constrains."""

    query: np.ndarray            # original units, (k,)
    z: np.ndarray                # normalised, (k,)
    indices: np.ndarray          # rollout samples that carry obstacle constraints
    start: np.ndarray            # (d,)
    goal: np.ndarray | None      # (d,) or None when regressed
    target: np.ndarray | None    # scaled demo target (p,) for training queries
    #: Points between samples that carry obstacle constraints too, as fractional sample
    #: positions (where the path dipped between two samples when it was last checked).
    between: np.ndarray = field(default_factory=lambda: np.zeros(0))
    #: The movement block [s * w, y0, g] (d, n_basis + 2) that the task cost's acceleration
    #: term and the arrival term are measured against (``effort="relative"``), or None.
    reference: np.ndarray | None = None
    #: With ``NLPSettings(reach_task_goal=True)``: the reach onto ``task_goal(q)`` as an
    #: affine map of the regressed goal g, (g0, reach(g0), d reach / d g at g0)
    #: (:func:`tdmp.problem.goal_reach.reach_linearisation` at the regressed end
    #: configuration of LWR, or of the network last checked).
    reach: tuple | None = None

    def constrained_rows(self, position_matrix: np.ndarray) -> np.ndarray:
        """The rollout map's rows (one per constrained point) of the samples ``indices``,
        then of the points ``between`` (the straight line between their two samples)."""
        if not self.between.size:
            return position_matrix[self.indices]
        low = np.minimum(np.floor(self.between).astype(int), len(position_matrix) - 2)
        fraction = (self.between - low)[:, None]
        blended = (1.0 - fraction) * position_matrix[low] + fraction * position_matrix[low + 1]
        return np.vstack([position_matrix[self.indices], blended])

    @property
    def points(self) -> np.ndarray:
        """Every constrained point's sample position, in the order of
        :meth:`constrained_rows`."""
        return np.concatenate([np.asarray(self.indices, dtype=float), self.between])
